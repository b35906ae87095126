// The operator console: sign-in check, top bar, routes, the shared E-STOP.

import { onUnauthorized } from "./js/api.js";
import { h, mount } from "./js/dom.js";
import { installEstop } from "./js/estop.js";
import { installLinks, render, route, setGuard, setPrepare } from "./js/router.js";
import { checkSession, setSession } from "./js/session.js";
import { meta, renderConnection, store } from "./js/store.js";

const page = (name) => () => import(`./js/pages/${name}.js`);
const SIGNIN = { load: page("signin"), title: "Sign in" };

route(/^\/$/, page("dashboard"), "Dashboard");
route(/^\/runs\/?$/, page("runs"), "Runs");
route(/^\/runs\/(\d+)\/?$/, page("run"), "Run");
route(/^\/profiles\/?$/, page("profiles"), "Vehicle profiles");
route(/^\/cycles\/?$/, page("cycles"), "Driving cycles");
route(/^\/schedules\/?$/, page("schedules"), "Schedules");
route(/^\/benches\/?$/, page("benches"), "Benches");
route(/^\/benches\/([^/]+)\/?$/, page("benches"), "Bench");
route(/^\/compare\/?$/, page("compare"), "Compare runs");
route(/^\/validation\/?$/, page("validation"), "Model validation");
route(/^\/studies\/?$/, page("studies"), "Studies");
route(/^\/studies\/([0-9a-f]+)\/?$/, page("studies"), "Study");
route(/^\/signin-form\/?$/, page("signin"), "Sign in");

setGuard(() => (store.session ? null : SIGNIN));
setPrepare(() => (store.session ? meta() : null)); // the run vocabulary (needs a sign-in)

onUnauthorized(() => {
  if (!store.session) return;
  setSession(null);
  render(SIGNIN);
});

async function main() {
  installLinks();
  installEstop();
  try {
    await checkSession();
  } catch (err) {
    mount(document.getElementById("main"), h("p", { class: "form-error" }, `The server did not answer: ${err.message}`));
    renderConnection();
    return;
  }
  await render();
}

main();
