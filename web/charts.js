// Rolling time-series charts on a canvas (last `span` seconds): round tick
// values (1, 2 or 5 times a power of ten), the unit on the axis, the legend
// in a band of its own above the plot so it never covers a trace.

/// Round tick values covering [lo, hi]: about `target` of them, each a
/// multiple of 1, 2 or 5 × 10^k.
export function niceTicks(lo, hi, target = 5) {
  if (!(hi > lo)) return [lo];
  const raw = (hi - lo) / Math.max(1, target - 1);
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map(m => m * mag).find(s => s >= raw);
  const ticks = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9; v += step) ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return ticks;
}

/// A tick label with as many decimals as the step needs, never "-0".
export function tickLabel(v, step) {
  const d = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  const s = v.toFixed(d);
  return Number(s) === 0 ? (0).toFixed(d) : s;
}

export class Chart {
  constructor(canvas, { series, span = 10, unit = '' }) {
    this.c = canvas;
    this.series = series; // [{ name, color }]
    this.span = span;
    this.unit = unit;
    this.data = series.map(() => []); // [[t, v], ...]
  }

  push(t, values) {
    values.forEach((v, i) => { if (Number.isFinite(v)) this.data[i].push([t, v]); });
    const cut = t - this.span;
    for (const d of this.data) {
      let k = 0;
      while (k < d.length && d[k][0] < cut) k++;
      if (k) d.splice(0, k);
    }
  }

  clear() { this.data = this.series.map(() => []); }

  draw() {
    const c = this.c;
    const dpr = window.devicePixelRatio || 1;
    const w = c.clientWidth, h = c.clientHeight;
    if (c.width !== Math.round(w * dpr)) { c.width = Math.round(w * dpr); c.height = Math.round(h * dpr); }
    const g = c.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, w, h);
    g.font = '10px sans-serif';
    // The legend: its own band at the top.
    let lx = 46;
    this.series.forEach(s => {
      g.fillStyle = s.color; g.fillRect(lx, 6, 12, 3);
      g.fillStyle = '#444'; g.fillText(s.name, lx + 16, 11);
      lx += 22 + g.measureText(s.name).width;
    });
    const all = this.data.flat();
    if (!all.length) { g.fillStyle = '#999'; g.fillText('no data yet', 46, 34); return; }
    const tMax = Math.max(...all.map(p => p[0])), tMin = tMax - this.span;
    let lo = Math.min(0, ...all.map(p => p[1])), hi = Math.max(0, ...all.map(p => p[1]));
    if (hi - lo < 1e-6) hi = lo + 1;
    const ticks = niceTicks(lo, hi, 5);
    const step = ticks.length > 1 ? ticks[1] - ticks[0] : 1;
    lo = Math.min(lo, ticks[0]); hi = Math.max(hi, ticks[ticks.length - 1]);
    const L = 44, R = 6, T = 18, B = 16;
    const x = t => L + (t - tMin) / this.span * (w - L - R);
    const y = v => T + (hi - v) / (hi - lo) * (h - T - B);
    g.strokeStyle = '#eee'; g.fillStyle = '#777';
    for (const v of ticks) {
      g.beginPath(); g.moveTo(L, y(v)); g.lineTo(w - R, y(v)); g.stroke();
      const label = tickLabel(v, step);
      g.fillText(label, L - 4 - g.measureText(label).width, y(v) + 3);
    }
    if (this.unit) { g.fillStyle = '#555'; g.fillText(this.unit, 4, 11); }
    g.fillStyle = '#777';
    g.fillText(`−${this.span} s`, L, h - 3); g.fillText('now', w - R - 20, h - 3);
    this.data.forEach((d, i) => {
      g.strokeStyle = this.series[i].color; g.lineWidth = 1.4; g.beginPath();
      d.forEach(([t, v], k) => k ? g.lineTo(x(t), y(v)) : g.moveTo(x(t), y(v)));
      g.stroke();
    });
  }
}
