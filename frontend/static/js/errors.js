// The server's 422 messages next to the fields they name (``data-path`` on the control).

import { ApiError } from "./api.js";

export function clearErrors(form) {
  for (const el of form.querySelectorAll(".field-error")) {
    el.hidden = true;
    el.textContent = "";
  }
  for (const el of form.querySelectorAll("[aria-invalid]")) el.removeAttribute("aria-invalid");
  const box = form.querySelector(".form-error");
  if (box) {
    box.hidden = true;
    box.textContent = "";
  }
}

function control(form, path) {
  return path ? form.querySelector(`[data-path="${CSS.escape(path)}"]`) : null;
}

/** The control for ``path``: itself, or a more precise one named at the start of the
 * message ("inner_radius_m: must be smaller…"), or the nearest parent path that has one. */
function locate(form, path, msg) {
  const named = /^([A-Za-z_][A-Za-z0-9_]*): (.*)$/s.exec(msg);
  if (named) {
    const inner = control(form, path ? `${path}.${named[1]}` : named[1]);
    if (inner) return [inner, named[2]];
  }
  const parts = path ? path.split(".") : [];
  const rest = [];
  while (parts.length) {
    const el = control(form, parts.join("."));
    // say what inside the field is wrong ("slope: unknown column"), but not "(rows)"
    const inner = rest.filter((p) => !/^\(.*\)$/.test(p)).join(".");
    if (el) return [el, inner ? `${inner}: ${msg}` : msg];
    rest.unshift(parts.pop());
  }
  return [null, msg];
}

function say(el, text) {
  const errId = el.getAttribute("aria-describedby");
  const err = errId ? document.getElementById(errId) : null;
  el.setAttribute("aria-invalid", "true");
  if (!err) return false;
  err.textContent = err.hidden || !err.textContent ? text : `${err.textContent}; ${text}`;
  err.hidden = false;
  return true;
}

/** Run ``action`` when ``form`` is submitted: its errors cleared first, ``button`` (if any)
 * disabled while it runs, and whatever it throws shown in the form by :func:`showErrors`. */
export function onSubmit(form, button, action) {
  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    clearErrors(form);
    if (button) button.disabled = true;
    try {
      await action();
    } catch (err) {
      showErrors(form, err);
    } finally {
      if (button) button.disabled = false;
    }
  });
}

/** Show ``error`` in ``form``: field messages next to their fields, the rest in its
 * ``.form-error`` box. Returns the number of field messages placed. */
export function showErrors(form, error) {
  clearErrors(form);
  const rest = [];
  let placed = 0;
  if (error instanceof ApiError && error.status === 422 && error.fields.length) {
    for (const { path, msg } of error.fields) {
      const [el, text] = locate(form, path, msg);
      if (el && say(el, text)) placed += 1;
      else rest.push(path ? `${path}: ${msg}` : msg);
    }
  } else {
    rest.push(error instanceof Error ? error.message : String(error));
  }
  const box = form.querySelector(".form-error");
  if (rest.length && box) {
    box.textContent = rest.join("\n");
    box.hidden = false;
  }
  return placed;
}
