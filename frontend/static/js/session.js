// Who is signed in, and the top bar that shows it on every page.

import { api } from "./api.js";
import { h, mount } from "./dom.js";
import { navigate } from "./router.js";
import { renderConnection, startShared, stopShared, store } from "./store.js";

const NAV = [
  ["/", "Dashboard"],
  ["/runs", "Runs"],
  ["/profiles", "Profiles"],
  ["/cycles", "Cycles"],
  ["/schedules", "Schedules"],
  ["/benches", "Benches"],
  ["/compare", "Compare"],
  ["/validation", "Validation"],
  ["/studies", "Studies"],
];

function renderTop() {
  const nav = document.getElementById("nav");
  const who = document.getElementById("who");
  const s = store.session;
  if (!s) {
    nav.replaceChildren();
    mount(who, h("span", { class: "muted" }, "not signed in"));
    return;
  }
  mount(nav, h("ul", {}, NAV.map(([href, label]) => h("li", {}, h("a", { href }, label)))));
  mount(
    who,
    h("span", { class: "who-name", "data-testid": "who" }, "Signed in as ", h("strong", {}, s.name)),
    h("span", { class: `role role-${s.role}`, "data-testid": "role" }, s.role),
    h("button", { type: "button", class: "link-button", onclick: signOut }, "Sign out"),
  );
}

async function signOut() {
  try {
    await api("POST", "/api/auth/logout", {});
  } finally {
    setSession(null);
    navigate("/signin-form", { replace: true });
  }
}

export function setSession(session) {
  const before = store.session ? `${store.session.name}/${store.session.role}` : null;
  const after = session ? `${session.name}/${session.role}` : null;
  store.session = session;
  renderTop();
  renderConnection();
  if (before !== after) {
    if (session) startShared();
    else stopShared();
  }
}

/** Who is signed in (null when nobody is). */
export async function checkSession() {
  // 200 either way (signed in or not): no 401 in the browser console before signing in
  const probe = await api("GET", "/api/auth/session");
  setSession(probe.signed_in ? probe : null);
  return store.session;
}
