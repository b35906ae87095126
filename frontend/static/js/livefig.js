// The live run figure: fixed-size typed ring buffers (memory stays flat however long the
// run) and Plotly.react at most every MIN_FRAME_MS, driven by requestAnimationFrame.
//
// What a redraw costs is mostly plotly's per-point work, so the window is thinned before it
// is drawn, on a grid fixed in run time (the picture does not shimmer as the window moves):
// each line keeps the lowest and the highest sample of every 1/LIVE_BUCKETS of the window
// (min/max decimation: every peak stays), and the mu scatter keeps every step-th sample.
// `make bench` (bench/console.py) measures the redraw rate during a 500 Hz run.

import { draw, EXPERIMENT_COLUMNS, experimentFigure, runFigure, sideFigure } from "./plots.js";

/** The columns the live figure keeps (and the page asks the stored series for). */
export const SERIES = [
  "t_s",
  "omega_ref_rad_s",
  "omega_act_l_rad_s",
  "omega_act_r_rad_s",
  "T_ref_total_Nm",
  "T_act_total_Nm",
  "mu_pct",
  "slope_deg",
  // per side, drawn in the second figure once a row carries them
  "T_ref_l_Nm",
  "T_act_l_Nm",
  "T_ref_r_Nm",
  "T_act_r_Nm",
  "mu_l_pct",
  "mu_r_pct",
  "curvature_1_m",
  // an open-loop experiment's run draws these instead (experimentFigure)
  ...EXPERIMENT_COLUMNS,
];
/** The per-side columns: a row with any of them set shows the per-side figure. */
const SIDE_SERIES = ["T_ref_l_Nm", "T_act_l_Nm", "T_ref_r_Nm", "T_act_r_Nm", "mu_l_pct", "mu_r_pct"];
const MIN_FRAME_MS = 66; // about 15 redraws per second at most
// SVG markers cost a DOM node each (about 40 us apiece here, software rendering): the live
// mu scatter shows at most this many points of the window; the stored view shows them all.
const MAX_LIVE_MARKERS = 300;
// buckets of min/max decimation across the window: 2 points each, a point per 2 px or so
const LIVE_BUCKETS = 300;
// the series drawn as lines: [column, runFigure's key, a speed (rad/s, shown in km/h)]
const LINES = [
  ["omega_ref_rad_s", "vRef", true],
  ["omega_act_l_rad_s", "vL", true],
  ["omega_act_r_rad_s", "vR", true],
  ["T_ref_total_Nm", "tRef", false],
  ["T_act_total_Nm", "tAct", false],
  ["slope_deg", "slope", false],
];
// an open-loop experiment's lines: [column, experimentFigure's key]
const EXPERIMENT_LINES = [
  ["T_D_cmd_l_Nm", "cmdL"],
  ["T_D_cmd_r_Nm", "cmdR"],
  ["T_D_l_Nm", "tDL"],
  ["T_D_r_Nm", "tDR"],
  ["omega_meas_l_rad_s", "wL"],
  ["omega_meas_r_rad_s", "wR"],
];
const SIDE_LINES = [
  ["T_ref_l_Nm", "tRefL"],
  ["T_act_l_Nm", "tActL"],
  ["T_ref_r_Nm", "tRefR"],
  ["T_act_r_Nm", "tActR"],
  ["curvature_1_m", "kappa"],
];
// the per-side figure is redrawn at most every SIDE_MIN_MS (about 5 per second): it would
// double what a redraw costs otherwise; the last rows are always drawn (a timer)
const SIDE_MIN_MS = 200;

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

  /** Appends every row of ``other``, oldest first. */
  extend(other) {
    other.each(-Infinity, (k) => this.push(other.data.map((column) => column[k])));
  }

  /** Calls fn(k) with the ring index of every row with t >= tFrom, oldest first. */
  each(tFrom, fn) {
    const t = this.data[0];
    for (let i = 0; i < this.length; i += 1) {
      const k = (this.start + i) % this.capacity;
      if (t[k] >= tFrom) fn(k);
    }
  }

  /**
   * Series s from tFrom on, decimated: per bucket of bucketS seconds (a grid fixed in t),
   * its lowest and its highest value in time order; a bucket with no value is a gap
   * (null). Values are multiplied by scale.
   * @returns {{x: number[], y: (number|null)[]}}
   */
  minMax(s, tFrom, bucketS, scale = 1) {
    const t = this.data[0];
    const v = this.data[s];
    const x = [];
    const y = [];
    let bucket = NaN;
    let lo = -1;
    let hi = -1;
    let first = -1;
    const flush = () => {
      if (first < 0) return;
      if (lo < 0) {
        x.push(t[first]);
        y.push(null);
      } else {
        const [a, b] = t[lo] <= t[hi] ? [lo, hi] : [hi, lo];
        x.push(t[a]);
        y.push(v[a] * scale);
        if (b !== a) {
          x.push(t[b]);
          y.push(v[b] * scale);
        }
      }
    };
    this.each(tFrom, (k) => {
      const b = Math.floor(t[k] / bucketS);
      if (b !== bucket) {
        flush();
        bucket = b;
        lo = -1;
        hi = -1;
        first = k;
      }
      const value = v[k];
      if (Number.isNaN(value)) return;
      if (lo < 0 || value < v[lo]) lo = k;
      if (hi < 0 || value > v[hi]) hi = k;
    });
    flush();
    return { x, y };
  }

  /** Series s from tFrom on, every step-th sample of a grid fixed in t (hz samples/s). */
  thinned(s, tFrom, step, hz) {
    const t = this.data[0];
    const v = this.data[s];
    const x = [];
    const y = [];
    this.each(tFrom, (k) => {
      if (step > 1 && Math.round(t[k] * hz) % step !== 0) return;
      x.push(t[k]);
      y.push(Number.isNaN(v[k]) ? null : v[k]);
    });
    return { x, y };
  }

  count(tFrom) {
    let n = 0;
    this.each(tFrom, () => {
      n += 1;
    });
    return n;
  }
}

export class LiveFigures {
  /**
   * @param {{run: HTMLElement, sides?: HTMLElement}} els the run figure's element and the
   *   per-side figure's (shown, by ``onSides``, once a row carries per-side values)
   * @param {number} radiusM drive-wheel radius (rad/s to km/h)
   * @param {{experiment?: boolean}} options ``experiment``: the run is an open-loop
   *   experiment (its figure is experimentFigure's; no per-side load figure)
   */
  constructor(els, radiusM, { windowS = 60, hz = 50, experiment = false, onDraw = () => {}, onSides = () => {} } = {}) {
    this.els = els;
    this.experiment = experiment;
    this.onSides = onSides;
    this.sides = false; // a row with a per-side value seen
    this.sideDraws = 0;
    this.lastSideDraw = -Infinity;
    this.sideTimer = null;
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
    if (old) this.ring.extend(old);
    this.schedule();
  }

  /** Start again from the server's history message (every (re)connection sends one). */
  reset(columns, rows) {
    this.ring = new Ring(this.ring.capacity);
    this.push(columns, rows);
  }

  /** Older rows (from stored data) in front of what the ring holds: only those before its
   * first row are taken, so a late answer never duplicates or reorders anything. */
  prepend(columns, rows) {
    const idx = SERIES.map((name) => columns.indexOf(name));
    if (idx[0] < 0) return;
    const firstT = this.ring.length ? this.first() : Infinity;
    const ring = new Ring(this.ring.capacity);
    let lastT = -Infinity;
    for (const row of rows) {
      const t = row[idx[0]];
      if (t === null || t >= firstT || t <= lastT) continue;
      ring.push(idx.map((i) => (i < 0 || row[i] === null ? NaN : row[i])));
      lastT = t;
    }
    this.seeSides(columns, rows);
    ring.extend(this.ring);
    this.ring = ring;
    this.schedule();
  }

  /** t of the oldest row held (NaN when empty). */
  first() {
    return this.ring.length ? this.ring.data[0][this.ring.start] : NaN;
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
    this.seeSides(columns, rows);
    this.schedule();
  }

  /** Notes the first rows with a per-side value (a run from before skid steering has none). */
  seeSides(columns, rows) {
    if (this.sides || !this.els.sides || this.experiment) return;
    const idx = SIDE_SERIES.map((name) => columns.indexOf(name)).filter((i) => i >= 0);
    if (!idx.length) return;
    if (rows.some((row) => idx.some((i) => row[i] !== null && Number.isFinite(row[i])))) {
      this.sides = true;
      this.onSides();
    }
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
    const bucketS = this.windowS / LIVE_BUCKETS;
    const d = { x: {} }; // every series on times of its own (thinned on its own)
    let fig;
    if (this.experiment) {
      for (const [column, key] of EXPERIMENT_LINES) {
        const line = this.ring.minMax(SERIES.indexOf(column), tFrom, bucketS);
        [d[key], d.x[key]] = [line.y, line.x];
      }
      fig = experimentFigure(d);
    } else {
      for (const [column, key, speed] of LINES) {
        const line = this.ring.minMax(SERIES.indexOf(column), tFrom, bucketS, speed ? this.kmh : 1);
        [d[key], d.x[key]] = [line.y, line.x];
      }
      const step = Math.ceil((this.windowS * this.hz) / MAX_LIVE_MARKERS);
      const mu = this.ring.thinned(SERIES.indexOf("mu_pct"), tFrom, step, this.hz);
      [d.mu, d.x.mu] = [mu.y, mu.x];
      fig = runFigure(d, { muNote: step > 1 ? ` — live: 1 sample in ${step}` : "" });
    }
    const x0 = Math.max(0, tFrom);
    fig.layout.xaxis.range = [x0, x0 + this.windowS];
    fig.layout.xaxis.autorange = false;
    fig.layout.uirevision = undefined;
    draw(this.els.run, fig);
    if (this.sides && this.els.sides) this.sidesSoon();
    this.draws += 1;
    this.onDraw(this.ring.count(tFrom));
  }

  sidesSoon() {
    const wait = SIDE_MIN_MS - (performance.now() - this.lastSideDraw);
    if (wait <= 0) this.redrawSides();
    else if (this.sideTimer === null) {
      this.sideTimer = setTimeout(() => {
        this.sideTimer = null;
        if (!this.destroyed) this.redrawSides();
      }, wait);
    }
  }

  redrawSides() {
    this.lastSideDraw = performance.now();
    const tLast = this.ring.last(0);
    const tFrom = Number.isNaN(tLast) ? 0 : tLast - this.windowS;
    const bucketS = this.windowS / LIVE_BUCKETS;
    const step = Math.ceil((this.windowS * this.hz) / MAX_LIVE_MARKERS);
    const d = { x: {} };
    for (const [column, key] of SIDE_LINES) {
      const line = this.ring.minMax(SERIES.indexOf(column), tFrom, bucketS);
      [d[key], d.x[key]] = [line.y, line.x];
    }
    for (const [column, key] of [["mu_l_pct", "muL"], ["mu_r_pct", "muR"]]) {
      const mu = this.ring.thinned(SERIES.indexOf(column), tFrom, step, this.hz);
      [d[key], d.x[key]] = [mu.y, mu.x];
    }
    const fig = sideFigure(d, { muNote: step > 1 ? ` — live: 1 sample in ${step}` : "" });
    const x0 = Math.max(0, tFrom);
    fig.layout.xaxis.range = [x0, x0 + this.windowS];
    fig.layout.xaxis.autorange = false;
    fig.layout.uirevision = undefined;
    draw(this.els.sides, fig);
    this.sideDraws += 1;
  }

  destroy() {
    this.destroyed = true;
    clearTimeout(this.sideTimer);
    if (this.frame !== null) cancelAnimationFrame(this.frame);
    this.frame = null;
  }
}
