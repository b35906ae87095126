// A websocket that reconnects by itself with exponential backoff (plus jitter).
// Every (re)connection to a run starts with its "history" message, so the page catches up.

const MIN_DELAY_MS = 500;
const MAX_DELAY_MS = 10000;
const STABLE_MS = 10000; // open this long: the next drop starts the backoff again

export class LiveSocket {
  /**
   * @param {string} path e.g. "/ws/runs/12?hz=50"
   * @param {{onMessage: (msg: object) => void, onState?: (state: object) => void,
   *          onRefused?: (reason: string) => void}} handlers
   */
  constructor(path, { onMessage, onState = () => {}, onRefused = () => {} }) {
    this.path = path;
    this.onMessage = onMessage;
    this.onState = onState;
    this.onRefused = onRefused;
    this.attempt = 0;
    this.ws = null;
    this.timer = null;
    this.closed = false;
    this.state = { name: "connecting", retryInS: null, attempt: 0 };
  }

  url() {
    const scheme = location.protocol === "https:" ? "wss:" : "ws:";
    return `${scheme}//${location.host}${this.path}`;
  }

  start() {
    this.closed = false;
    this._connect();
    return this;
  }

  _set(name, extra = {}) {
    this.state = { name, attempt: this.attempt, retryInS: null, ...extra };
    this.onState(this.state);
  }

  _connect() {
    if (this.closed) return;
    this._set(this.attempt ? "reconnecting" : "connecting");
    const ws = new WebSocket(this.url());
    this.ws = ws;
    let openedAt = 0;
    ws.onopen = () => {
      openedAt = performance.now();
      this._set("open");
    };
    ws.onmessage = (event) => {
      this.attempt = 0; // a connection that delivers is a good one: back off from scratch
      let msg;
      try {
        msg = JSON.parse(event.data);
      } catch {
        return;
      }
      this.onMessage(msg);
    };
    ws.onclose = (event) => {
      if (this.ws !== ws) return;
      this.ws = null;
      if (this.closed) return;
      if (openedAt && performance.now() - openedAt > STABLE_MS) this.attempt = 0;
      if (event.code === 1008) {
        // refused (signed out, or no such run): retrying will not help until that changes
        this.onRefused(event.reason || "refused");
        this._set("refused", { reason: event.reason });
        this._retry(MAX_DELAY_MS);
        return;
      }
      this._retry();
    };
  }

  _retry(fixedMs) {
    this.attempt += 1;
    const base = Math.min(MAX_DELAY_MS, MIN_DELAY_MS * 2 ** (this.attempt - 1));
    const delay = fixedMs ?? base * (0.75 + Math.random() * 0.5);
    this._set("waiting", { retryInS: delay / 1000 });
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this._connect(), delay);
  }

  /** Drop the connection now (for tests and for "reconnect" buttons); it comes back. */
  drop() {
    if (this.ws) this.ws.close(4000, "dropped by the page");
  }

  close() {
    this.closed = true;
    clearTimeout(this.timer);
    if (this.ws) {
      const ws = this.ws;
      this.ws = null;
      ws.onclose = null;
      ws.onmessage = null;
      if (ws.readyState === WebSocket.CONNECTING) ws.onopen = () => ws.close(1000);
      else ws.close(1000);
    }
    this._set("closed");
  }
}

export function describeSocket(state) {
  switch (state.name) {
    case "open":
      return "live";
    case "connecting":
      return "connecting…";
    case "reconnecting":
      return `reconnecting (attempt ${state.attempt})…`;
    case "waiting":
      return `link lost — retrying in ${Math.max(1, Math.round(state.retryInS))} s`;
    case "refused":
      return `refused: ${state.reason || "sign in again"}`;
    default:
      return state.name;
  }
}
