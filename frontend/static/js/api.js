// The campaign server's HTTP API, same origin, with the HttpOnly session cookie.

const listeners = { unauthorized: [], reachable: [] };

export function onUnauthorized(fn) {
  listeners.unauthorized.push(fn);
}

export function onReachable(fn) {
  listeners.reachable.push(fn);
}

function tell(kind, value) {
  for (const fn of listeners[kind]) fn(value);
}

export class ApiError extends Error {
  constructor(status, detail) {
    super(ApiError.describe(status, detail));
    this.status = status;
    this.detail = detail;
  }

  static describe(status, detail) {
    if (status === 0) return "the server cannot be reached";
    if (typeof detail === "string") return detail;
    if (Array.isArray(detail)) {
      return detail.map((d) => `${(d.loc || []).filter((p) => p !== "body").join(".")}: ${d.msg}`).join("; ");
    }
    return `HTTP ${status}`;
  }

  /** The 422 details as [{path: "track.front_kg", msg}], "body"/"query" left out. */
  get fields() {
    if (!Array.isArray(this.detail)) return [];
    return this.detail.map((d) => ({
      path: (d.loc || []).filter((p, i) => !(i === 0 && (p === "body" || p === "query"))).join("."),
      msg: String(d.msg || "").replace(/^Value error, /, ""),
    }));
  }
}

/** ``fetch`` and the answer as JSON (or text); ApiError for anything but 2xx. */
export async function api(method, url, body, { quiet401 = false } = {}) {
  const opts = { method, credentials: "same-origin", headers: { Accept: "application/json" } };
  if (body instanceof FormData) opts.body = body;
  else if (body !== undefined) {
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(url, opts);
  } catch {
    tell("reachable", false);
    throw new ApiError(0, null);
  }
  tell("reachable", true);
  if (response.status === 204) return null;
  const type = response.headers.get("content-type") || "";
  const data = type.includes("json") ? await response.json() : await response.text();
  if (!response.ok) {
    if (response.status === 401 && !quiet401) tell("unauthorized", data);
    throw new ApiError(response.status, data && typeof data === "object" ? data.detail : data);
  }
  return data;
}

export const get = (url) => api("GET", url);
export const post = (url, body) => api("POST", url, body === undefined ? {} : body);
export const put = (url, body) => api("PUT", url, body);
export const del = (url) => api("DELETE", url);

/** A query string from an object, empty values left out. */
export function query(params) {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(params)) {
    if (v !== undefined && v !== null && v !== "") q.set(k, v);
  }
  const s = q.toString();
  return s ? `?${s}` : "";
}

/** ``GET /api/runs/{id}/series`` for ``columns`` and, where the run has them, ``optional``
 * ones (a run from before a column was added does not: the server answers 422 naming the
 * columns it knows, and the question is asked again with those of ``optional`` it has).
 * ``params``: points, t_from, t_to. */
export async function runSeries(runId, columns, optional = [], params = {}) {
  const ask = (cols) => get(`/api/runs/${runId}/series${query({ ...params, columns: cols.join(",") })}`);
  try {
    return await ask([...columns, ...optional]);
  } catch (err) {
    const known = err instanceof ApiError && err.status === 422 ? /\(known: ([^)]*)\)/.exec(err.message) : null;
    if (!known || !optional.length) throw err;
    const have = new Set(known[1].split(",").map((c) => c.trim()));
    return ask([...columns, ...optional.filter((c) => have.has(c))]);
  }
}
