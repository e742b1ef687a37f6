// The path editor and the saved paths: click to add, drag to move,
// shift-click to delete, drag a heading handle to turn; presets, smooth
// curves and heading references are computed by the daemon (one
// implementation, in Rust: the editor shows its preview); import and
// export JSON and CSV.

import { api, attempt, alertUser } from './api.js';
import { $, button, row } from './dom.js';

export class PathEditor {
  constructor(field, onSaved) {
    this.field = field;
    this.points = [];
    this.headings = []; // one per point: degrees, or null (interpolated)
    this.undoStack = [];
    this.previewSeq = 0;
    this.savedId = null;
    this.onSaved = onSaved;
    this.paths = [];
    field.on('add', w => this.edit(() => { this.points.push(round(w)); this.headings.push(null); }));
    field.on('move', (i, w) => { this.points[i] = round(w); this.savedId = null; this.sync(false); });
    field.on('heading', (i, deg) => { this.headings[i] = deg; this.savedId = null; this.sync(false); });
    field.on('moved', () => this.sync());
    field.on('remove', i => this.edit(() => { this.points.splice(i, 1); this.headings.splice(i, 1); }));
    this._bind();
    this.sync();
  }

  edit(fn) {
    this.undoStack.push({ points: this.points.map(p => ({ ...p })), headings: [...this.headings] });
    if (this.undoStack.length > 100) this.undoStack.shift();
    fn();
    this.savedId = null;
    this.sync();
  }

  setPoints(pts, savedId = null, headings = null) {
    this.edit(() => { this.points = pts.map(round); this.headings = headings ?? pts.map(() => null); });
    this.savedId = savedId;
    this.sync();
  }

  /// The heading as the API takes it.
  heading() {
    const mode = $('path-heading').value;
    if (mode === 'tangent') return { mode, offset_deg: Number($('path-heading-offset').value) || 0 };
    if (mode === 'waypoints') return { mode, headings_deg: this.headings };
    return { mode: 'hold' };
  }

  /// The body of `POST /api/paths` (and of its preview).
  body() {
    const name = $('path-name').value.trim() || 'path';
    return { name, points: this.points.map(p => [p.x, p.y]), smooth: $('path-smooth').checked, heading: this.heading() };
  }

  /// Asks the daemon what the path will be (curve, heading marks); while
  /// dragging (`now` false) at most every 150 ms.
  preview(now = true) {
    clearTimeout(this.previewTimer);
    if (!now) { this.previewTimer = setTimeout(() => this.preview(), 150); return; }
    const seq = ++this.previewSeq;
    const note = $('path-preview-note');
    if (this.points.length < 2) { this.field.setPreview(null, []); note.textContent = ''; return; }
    api('POST', '/api/paths/preview', this.body()).then(r => {
      if (seq !== this.previewSeq) return;
      this.field.setPreview($('path-smooth').checked ? r.curve.map(([x, y]) => ({ x, y })) : null, r.heading_marks);
      note.textContent = $('path-smooth').checked ? `curve ${r.length_mm.toFixed(0)} mm` : '';
    }, e => {
      if (seq !== this.previewSeq) return;
      this.field.setPreview(null, []);
      note.textContent = e.message;
    });
  }

  sync(previewNow = true) {
    const waypoints = $('path-heading').value === 'waypoints';
    this.field.setEditor(this.points, waypoints ? this.headings : null);
    $('path-offset-label').classList.toggle('hidden', $('path-heading').value !== 'tangent');
    this.preview(previewNow);
    const len = this.points.reduce((s, p, i) => i ? s + Math.hypot(p.x - this.points[i - 1].x, p.y - this.points[i - 1].y) : 0, 0);
    const saved = this.savedId ? ` · saved as #${this.savedId}` : (this.points.length ? ' · not saved' : '');
    $('path-info').textContent = `${this.points.length} points · ${len.toFixed(0)} mm${saved}`;
    // A path on the server (drawn and saved, or generated there) is not saved again.
    $('path-save').disabled = Boolean(this.savedId) || this.points.length < 2;
    $('path-save').textContent = this.savedId ? `saved as #${this.savedId}` : 'save to server';
  }

  async save() {
    if (this.savedId) return this.savedId;
    if (this.points.length < 2) { alertUser('a path needs at least two points: click the field to add some'); return null; }
    const body = this.body();
    const name = body.name;
    const r = await attempt('saving the path', () => api('POST', '/api/paths', body));
    if (!r) return null;
    this.savedId = r.id;
    this.sync();
    alertUser(`saved path #${r.id} “${name}”`, 'info', 3000);
    await this.refresh();
    this.onSaved?.(r.id);
    return r.id;
  }

  async preset() {
    const kind = $('preset-kind').value;
    const num = id => Number($(id).value);
    const preset = { kind };
    if (kind === 'line') { preset.alpha0_deg = num('preset-alpha'); preset.length_mm = num('preset-length'); }
    if (kind === 'eight' || kind === 'infinity') preset.size_mm = num('preset-size');
    if (kind === 'circle') preset.radius_mm = num('preset-radius');
    const label = kind === 'line' ? `line α0=${preset.alpha0_deg}°` : kind;
    const mode = $('path-heading').value === 'tangent' ? this.heading() : { mode: 'hold' };
    const r = await attempt('generating the preset', () => api('POST', '/api/paths', { name: label, preset, heading: mode }));
    if (!r) return;
    await this.load(r.id);
    await this.refresh();
    this.onSaved?.(r.id);
  }

  async load(id) {
    const p = await attempt('loading the path', () => api('GET', `/api/paths/${id}`));
    if (!p) return;
    $('path-name').value = p.name;
    $('path-smooth').checked = p.smooth;
    $('path-heading').value = p.heading.mode;
    if (p.heading.mode === 'tangent') $('path-heading-offset').value = p.heading.offset_deg;
    const headings = p.heading.mode === 'waypoints' ? p.heading.headings_deg : null;
    this.setPoints(p.points.map(([x, y]) => ({ x, y })), p.id, headings);
    this.field.fit(this.points);
    this.field.follow = false;
  }

  async refresh() {
    const r = await attempt('listing paths', () => api('GET', '/api/paths'));
    if (!r) return;
    this.paths = r.paths;
    $('paths-body').replaceChildren(...r.paths.slice().reverse().map(p => {
      const load = button('load', () => this.load(p.id));
      const del = button('delete', async () => {
        if (await attempt('deleting the path', () => api('DELETE', `/api/paths/${p.id}`)) !== undefined) this.refresh();
      });
      return row([p.id, p.name, { text: `${p.length_mm.toFixed(0)} mm`, class: 'num' }, { text: p.n_points, class: 'num' },
        { children: [load, ' ', del] }]);
    }));
    const sel = $('run-path');
    const keep = sel.value;
    sel.replaceChildren(...r.paths.slice().reverse().map(p => new Option(`#${p.id} ${p.name}`, p.id)));
    if (keep && r.paths.some(p => String(p.id) === keep)) sel.value = keep;
    sel.dispatchEvent(new Event('change'));
  }

  importFile(file) {
    const reader = new FileReader();
    reader.onload = () => {
      try {
        const text = String(reader.result);
        const pts = parsePoints(text, file.name);
        if (pts.length < 2) throw new Error('fewer than two points');
        // An exported path also says how it is built: smooth, and where the robot faces.
        const shape = shapeOf(text);
        $('path-smooth').checked = Boolean(shape.smooth);
        $('path-heading').value = shape.heading?.mode ?? 'hold';
        if (shape.heading?.mode === 'tangent') $('path-heading-offset').value = shape.heading.offset_deg ?? 0;
        const headings = shape.heading?.mode === 'waypoints' && shape.heading.headings_deg?.length === pts.length
          ? shape.heading.headings_deg : null;
        if (shape.heading?.mode === 'waypoints' && !headings) $('path-heading').value = 'hold';
        this.setPoints(pts, null, headings);
        this.field.fit(this.points);
        $('path-name').value = file.name.replace(/\.(json|csv)$/i, '');
        alertUser(`imported ${pts.length} points from ${file.name}`, 'info', 3000);
      } catch (e) {
        alertUser(`importing ${file.name}: ${e.message}`);
      }
    };
    reader.onerror = () => alertUser(`reading ${file.name} failed`);
    reader.readAsText(file);
  }

  exportAs(kind) {
    if (!this.points.length) { alertUser('nothing to export: the editor is empty'); return; }
    const name = $('path-name').value.trim() || 'path';
    const text = kind === 'json'
      ? JSON.stringify(this.body(), null, 1)
      : 'x_mm,y_mm\n' + this.points.map(p => `${p.x},${p.y}`).join('\n') + '\n';
    const a = document.createElement('a');
    a.href = URL.createObjectURL(new Blob([text], { type: kind === 'json' ? 'application/json' : 'text/csv' }));
    a.download = `${name}.${kind}`;
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 1000);
  }

  _bind() {
    $('path-save').onclick = () => this.save();
    $('path-name').oninput = () => { if (this.savedId) { this.savedId = null; this.sync(); } };
    $('path-clear').onclick = () => this.edit(() => { this.points = []; this.headings = []; });
    $('path-undo').onclick = () => {
      if (!this.undoStack.length) return;
      ({ points: this.points, headings: this.headings } = this.undoStack.pop());
      this.savedId = null;
      this.sync();
    };
    const shapeChanged = () => { this.savedId = null; this.sync(); };
    $('path-heading').onchange = shapeChanged;
    $('path-heading-offset').oninput = shapeChanged;
    $('path-smooth').onchange = shapeChanged;
    $('preset-make').onclick = () => this.preset();
    $('preset-kind').onchange = e => {
      const k = e.target.value;
      document.querySelectorAll('.p-line').forEach(el => el.classList.toggle('hidden', k !== 'line'));
      document.querySelectorAll('.p-shape').forEach(el => el.classList.toggle('hidden', k !== 'eight' && k !== 'infinity'));
      document.querySelectorAll('.p-circle').forEach(el => el.classList.toggle('hidden', k !== 'circle'));
    };
    $('path-import').onchange = e => { if (e.target.files[0]) this.importFile(e.target.files[0]); e.target.value = ''; };
    $('path-export-json').onclick = () => this.exportAs('json');
    $('path-export-csv').onclick = () => this.exportAs('csv');
  }
}

/// The `smooth` and `heading` of an exported JSON path, or `{}`.
function shapeOf(text) {
  try {
    const v = JSON.parse(text);
    return v && !Array.isArray(v) ? { smooth: v.smooth, heading: v.heading } : {};
  } catch { return {}; }
}

function round(p) { return { x: Math.round(p.x * 10) / 10, y: Math.round(p.y * 10) / 10 }; }

/// JSON: `{points: [[x, y], …]}` or `[[x, y], …]`; CSV: `x,y` rows, optional header.
export function parsePoints(text, name) {
  if (/\.json$/i.test(name) || /^\s*[[{]/.test(text)) {
    const v = JSON.parse(text);
    const arr = Array.isArray(v) ? v : v.points;
    if (!Array.isArray(arr)) throw new Error('expected {"points": [[x_mm, y_mm], …]}');
    return arr.map((p, i) => {
      const [x, y] = Array.isArray(p) ? p : [p.x_mm ?? p.x, p.y_mm ?? p.y];
      if (!Number.isFinite(x) || !Number.isFinite(y)) throw new Error(`point ${i + 1} is not two numbers`);
      return { x, y };
    });
  }
  const rows = text.split(/\r?\n/).map(l => l.trim()).filter(Boolean);
  return rows.filter((l, i) => !(i === 0 && /[a-z]/i.test(l))).map((l, i) => {
    const [x, y] = l.split(/[,;\s]+/).map(Number);
    if (!Number.isFinite(x) || !Number.isFinite(y)) throw new Error(`line ${i + 1} is not "x_mm,y_mm"`);
    return { x, y };
  });
}
