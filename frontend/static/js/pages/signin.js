// Sign-in: username and password (POST /api/auth/login sets the HttpOnly session cookie).

import { api } from "../api.js";
import { h, field } from "../dom.js";
import { navigate, render as rerender } from "../router.js";
import { setSession } from "../session.js";
import { store } from "../store.js";

export function render(main) {
  const username = h("input", { name: "username", autocomplete: "username", required: true });
  const password = h("input", {
    name: "password",
    type: "password",
    autocomplete: "current-password",
    required: true,
  });
  const error = h("p", { class: "form-error", role: "alert", hidden: true });
  const submit = h("button", { type: "submit", class: "primary" }, "Sign in");
  const form = h(
    "form",
    { class: "card signin", "aria-labelledby": "signin-title" },
    h("h1", { id: "signin-title" }, "Sign in to DDTV Bench"),
    store.session
      ? h("p", {}, `You are signed in as ${store.session.name} (${store.session.role}). Sign in again to switch user.`)
      : h("p", { class: "muted" }, "Use your console account, or the one-time sign-in link the server printed at its first start."),
    field("Username", username),
    field("Password", password),
    error,
    h("div", { class: "actions" }, submit),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    error.hidden = true;
    submit.disabled = true;
    try {
      await api("POST", "/api/auth/login", { username: username.value, password: password.value }, { quiet401: true });
      const me = await api("GET", "/api/auth/me");
      setSession(me);
      if (location.pathname === "/signin-form") navigate("/", { replace: true });
      else rerender();
    } catch (err) {
      error.textContent = err.status === 401 ? "Wrong username or password." : err.message;
      error.hidden = false;
      password.select();
    } finally {
      submit.disabled = false;
    }
  });
  main.append(form);
  username.focus();
}
