// Rolling time-series charts on a canvas (last `span` seconds).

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
    const all = this.data.flat();
    if (!all.length) { g.fillStyle = '#999'; g.fillText('no data yet', 8, 16); return; }
    const tMax = Math.max(...all.map(p => p[0])), tMin = tMax - this.span;
    let lo = Math.min(0, ...all.map(p => p[1])), hi = Math.max(1e-9, ...all.map(p => p[1]));
    if (hi - lo < 1e-6) hi = lo + 1;
    const pad = (hi - lo) * 0.08; lo -= pad; hi += pad;
    const L = 42, R = 6, T = 6, B = 16;
    const x = t => L + (t - tMin) / this.span * (w - L - R);
    const y = v => T + (hi - v) / (hi - lo) * (h - T - B);
    g.strokeStyle = '#eee'; g.fillStyle = '#777'; g.font = '10px sans-serif';
    for (let k = 0; k <= 4; k++) {
      const v = lo + (hi - lo) * k / 4;
      g.beginPath(); g.moveTo(L, y(v)); g.lineTo(w - R, y(v)); g.stroke();
      g.fillText(v.toFixed(Math.abs(hi - lo) < 10 ? 1 : 0), 2, y(v) + 3);
    }
    g.fillText(`-${this.span} s`, L, h - 3); g.fillText('now', w - R - 20, h - 3);
    this.data.forEach((d, i) => {
      g.strokeStyle = this.series[i].color; g.lineWidth = 1.4; g.beginPath();
      d.forEach(([t, v], k) => k ? g.lineTo(x(t), y(v)) : g.moveTo(x(t), y(v)));
      g.stroke();
    });
    this.series.forEach((s, i) => { g.fillStyle = s.color; g.fillText(s.name, L + 6 + i * 46, T + 10); });
  }
}
