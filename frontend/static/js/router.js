// Client-side routing by location.pathname (the server answers index.html for each page).

const routes = [];
let cleanup = null;
let rendering = 0;
let guard = () => null;
let prepare = async () => {};

/** ``fn(path)`` returns a route to show instead (the sign-in form), or null. */
export function setGuard(fn) {
  guard = fn;
}

/** ``fn()`` runs (and is awaited) before every page but the guard's renders: what all
 * pages need first. */
export function setPrepare(fn) {
  prepare = fn;
}

/** Register ``pattern`` (a RegExp on the path) to ``load`` (returns the page module). */
export function route(pattern, load, title) {
  routes.push({ pattern, load, title });
}

export function navigate(path, { replace = false } = {}) {
  if (replace) history.replaceState(null, "", path);
  else history.pushState(null, "", path);
  render();
}

export function params() {
  return new URLSearchParams(location.search);
}

/** Change the query string without a new page. */
export function setParams(values) {
  const q = params();
  for (const [k, v] of Object.entries(values)) {
    if (v === null || v === undefined || v === "") q.delete(k);
    else q.set(k, v);
  }
  const s = q.toString();
  history.replaceState(null, "", `${location.pathname}${s ? `?${s}` : ""}`);
}

export async function render(override) {
  const main = document.getElementById("main");
  const token = ++rendering;
  if (cleanup) {
    try {
      cleanup();
    } catch (err) {
      console.warn("page cleanup failed", err);
    }
    cleanup = null;
  }
  const path = location.pathname;
  let found = override || (path === "/signin-form" ? null : guard(path));
  let match = null;
  if (!found) {
    for (const r of routes) {
      match = r.pattern.exec(path);
      if (match) {
        found = r;
        break;
      }
    }
  }
  main.replaceChildren();
  if (!found) {
    main.append(Object.assign(document.createElement("h1"), { textContent: "Page not found" }));
    document.title = "Not found · DDTV Bench";
    return;
  }
  document.title = `${found.title} · DDTV Bench`;
  markNav(path);
  const [page] = await Promise.all([found.load(), override ? null : prepare()]);
  if (token !== rendering) return;
  const result = await page.render(main, match ? match.slice(1) : []);
  if (token !== rendering) {
    if (typeof result === "function") result();
    return;
  }
  cleanup = typeof result === "function" ? result : null;
}

function markNav(path) {
  for (const a of document.querySelectorAll("#nav a")) {
    const href = a.getAttribute("href");
    const current = href === "/" ? path === "/" : path === href || path.startsWith(`${href}/`);
    if (current) a.setAttribute("aria-current", "page");
    else a.removeAttribute("aria-current");
  }
}

export function installLinks() {
  document.addEventListener("click", (event) => {
    if (event.defaultPrevented || event.button !== 0) return;
    if (event.metaKey || event.ctrlKey || event.shiftKey || event.altKey) return;
    const a = event.target.closest("a[href]");
    if (!a || a.hasAttribute("download") || a.target || a.dataset.external !== undefined) return;
    const url = new URL(a.href, location.href);
    if (url.origin !== location.origin) return;
    if (url.pathname.startsWith("/api/") || url.pathname.startsWith("/static/") || url.pathname === "/docs") {
      return;
    }
    if (url.pathname === location.pathname && url.search === location.search && url.hash) return;
    event.preventDefault();
    navigate(url.pathname + url.search);
  });
  window.addEventListener("popstate", () => render());
}
