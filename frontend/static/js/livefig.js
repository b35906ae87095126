// Live run figures: fixed-size typed ring buffers (memory stays flat however long the run)
// and Plotly.react at most every MIN_FRAME_MS, driven by requestAnimationFrame.

import { draw, runFigures } from "./plots.js";

const SERIES = [
  "t_s",
  "omega_ref_rad_s",
  "omega_act_l_rad_s",
  "omega_act_r_rad_s",
  "T_ref_total_Nm",
  "T_act_total_Nm",
  "mu_pct",
  "slope_deg",
];
const MIN_FRAME_MS = 80; // about 12 redraws per second at most
// SVG markers cost a DOM node each (about 40 us apiece here, software rendering): the live
// mu scatter shows at most this many points of the window; the stored view shows them all.
const MAX_LIVE_MARKERS = 600;

class Ring {
  constructor(capacity) {
    this.capacity = capacity;
    this.data = SERIES.map(() => new Float64Array(capacity));
    this.start = 0;
    this.length = 0;
  }

  push(values) {
    const at = (this.start + this.length) % this.capacity;
    for (let s = 0; s < SERIES.length; s += 1) this.data[s][at] = values[s];
    if (this.length < this.capacity) this.length += 1;
    else this.start = (this.start + 1) % this.capacity;
  }

  last(s) {
    return this.length ? this.data[s][(this.start + this.length - 1) % this.capacity] : NaN;
  }

  /** Plain arrays of the rows with t >= tFrom (NaN as null, for plotly). */
  window(tFrom) {
    const out = SERIES.map(() => []);
    const t = this.data[0];
    for (let i = 0; i < this.length; i += 1) {
      const k = (this.start + i) % this.capacity;
      if (t[k] < tFrom) continue;
      for (let s = 0; s < SERIES.length; s += 1) {
        const v = this.data[s][k];
        out[s].push(Number.isNaN(v) ? null : v);
      }
    }
    return out;
  }
}

export class LiveFigures {
  /**
   * @param {{speed: HTMLElement, torque: HTMLElement, mu: HTMLElement, slope: HTMLElement}} els
   * @param {number} radiusM drive-wheel radius (rad/s to km/h)
   */
  constructor(els, radiusM, { windowS = 60, hz = 50, onDraw = () => {} } = {}) {
    this.els = els;
    this.kmh = radiusM * 3.6;
    this.hz = hz;
    this.onDraw = onDraw;
    this.frame = null;
    this.lastDraw = 0;
    this.dirty = false;
    this.draws = 0;
    this.destroyed = false;
    this.setWindow(windowS);
  }

  setWindow(windowS) {
    const old = this.ring;
    this.windowS = windowS;
    this.ring = new Ring(Math.ceil(windowS * this.hz * 1.5) + 64);
    if (old) {
      const rows = old.window(-Infinity);
      for (let i = 0; i < rows[0].length; i += 1) this.ring.push(rows.map((c) => c[i] ?? NaN));
    }
    this.schedule();
  }

  /** Start again from the server's history message (every (re)connection sends one). */
  reset(columns, rows) {
    this.ring = new Ring(this.ring.capacity);
    this.push(columns, rows);
  }

  push(columns, rows) {
    const idx = SERIES.map((name) => columns.indexOf(name));
    if (idx[0] < 0) return;
    let lastT = this.ring.last(0);
    for (const row of rows) {
      const t = row[idx[0]];
      if (t === null || (!Number.isNaN(lastT) && t <= lastT)) continue; // already have it
      this.ring.push(idx.map((i) => (i < 0 || row[i] === null ? NaN : row[i])));
      lastT = t;
    }
    this.schedule();
  }

  latest(name) {
    return this.ring.last(SERIES.indexOf(name));
  }

  schedule() {
    this.dirty = true;
    if (this.frame === null && !this.destroyed) {
      this.frame = requestAnimationFrame(() => this.tick());
    }
  }

  tick() {
    this.frame = null;
    if (this.destroyed || !this.dirty) return;
    const now = performance.now();
    if (now - this.lastDraw < MIN_FRAME_MS) {
      this.frame = requestAnimationFrame(() => this.tick());
      return;
    }
    this.lastDraw = now;
    this.dirty = false;
    this.redraw();
    this.drawMs = performance.now() - now;
  }

  redraw() {
    const tLast = this.ring.last(0);
    const tFrom = Number.isNaN(tLast) ? 0 : tLast - this.windowS;
    const [t, wRef, wL, wR, tRef, tAct, mu, slope] = this.ring.window(tFrom);
    const k = this.kmh;
    const scale = (a) => a.map((v) => (v === null ? null : v * k));
    const step = Math.ceil(t.length / MAX_LIVE_MARKERS);
    const figs = runFigures({
      t,
      vRef: scale(wRef),
      vL: scale(wL),
      vR: scale(wR),
      tRef,
      tAct,
      mu,
      slope,
    });
    if (step > 1) {
      const keep = (_, i) => i % step === 0;
      figs.mu.data[0].x = t.filter(keep);
      figs.mu.data[0].y = mu.filter(keep);
      figs.mu.layout.title.text += ` — live: 1 sample in ${step}`;
    }
    const x0 = Math.max(0, Number.isNaN(tLast) ? 0 : tLast - this.windowS);
    const range = [x0, x0 + this.windowS];
    for (const [key, fig] of Object.entries(figs)) {
      fig.layout.xaxis.range = range;
      fig.layout.xaxis.autorange = false;
      fig.layout.uirevision = undefined;
      draw(this.els[key], fig);
    }
    this.draws += 1;
    this.onDraw(t.length);
  }

  destroy() {
    this.destroyed = true;
    if (this.frame !== null) cancelAnimationFrame(this.frame);
    this.frame = null;
  }
}
