// The run panel (controller, reference, speed, gains — live), start and
// stop, the run history with metrics, and replay of a stored run.

import { api, attempt, alertUser } from './api.js';
import { button } from './paths.js';

const $ = id => document.getElementById(id);
const fmt = (v, d = 1) => (Number.isFinite(v) ? v.toFixed(d) : '–');
// Three significant digits, without exponents for the usual range.
const sig = v => (!Number.isFinite(v) ? '–' : Math.abs(v) >= 1000 ? v.toFixed(0) : Number(v.toPrecision(3)).toString());

export class RunPanel {
  constructor(field, editor) {
    this.field = field;
    this.editor = editor;
    this.activeRun = null;
    this.replay = null;
    this._bind();
  }

  async loadConfig() {
    const c = await attempt('reading the run defaults', () => api('GET', '/api/config'));
    if (!c) return;
    $('cfg-controller').value = c.controller;
    $('cfg-reference').value = c.reference;
    $('cfg-speed').value = c.speed_mm_s;
    $('cfg-poskp').value = c.pos_kp;
    $('cfg-headkp').value = c.head_kp;
  }

  config() {
    return {
      controller: $('cfg-controller').value,
      reference: $('cfg-reference').value,
      speed_mm_s: Number($('cfg-speed').value),
      pos_kp: Number($('cfg-poskp').value),
      head_kp: Number($('cfg-headkp').value),
    };
  }

  async pushConfig() {
    const r = await attempt('changing the settings', () => api('PUT', '/api/config', this.config()));
    if (r) $('cfg-note').textContent = this.activeRun ? `applied to run #${this.activeRun}` : 'saved as defaults for new runs';
  }

  async start() {
    let pathId = Number($('run-path').value);
    if (this.editor.points.length >= 2 && !this.editor.savedId) {
      pathId = await this.editor.save();
      if (!pathId) return;
    } else if (this.editor.savedId) {
      pathId = this.editor.savedId;
    }
    if (!pathId) { alertUser('no path to run: draw one on the field or generate a preset, and save it'); return; }
    const body = { path_id: pathId, ...this.config() };
    const r = await attempt('starting the run', () => api('POST', '/api/runs', body));
    if (!r) return;
    this.activeRun = r.id;
    await this.showReference(r.id);
    this.field.layers.trail = [];
    this.field.follow = true;
    alertUser(`run #${r.id} started`, 'info', 2500);
  }

  async stop() {
    if (!this.activeRun) { alertUser('no run is active'); return; }
    await attempt('stopping the run', () => api('POST', `/api/runs/${this.activeRun}/stop`));
  }

  /// From the status poll: the daemon's view of the active run.
  status(run) {
    const was = this.activeRun;
    this.activeRun = run ? run.id : null;
    if (run && this.referenceOf !== run.id) this.showReference(run.id);
    if (run) {
      const m = run.metrics;
      $('run-live').textContent = `run #${run.id} · ${run.tuning.controller} · ${fmt(run.t_s)} s · IAE ${fmt(m.iae, 2)} · max ${fmt(m.max_error_mm, 2)} mm`;
    } else if (was) {
      this.finished(was);
    }
  }

  /// Shows the path of a run started anywhere (this page, a script, another browser).
  async showReference(id) {
    this.referenceOf = id;
    const r = await attempt('reading the run', () => api('GET', `/api/runs/${id}`));
    const p = r && await attempt('loading the run path', () => api('GET', `/api/paths/${r.path_id}`));
    if (p) this.field.layers.reference = p.points.map(([x, y]) => ({ x, y }));
  }

  async finished(id) {
    const r = await attempt('reading the finished run', () => api('GET', `/api/runs/${id}`));
    if (!r) return;
    $('run-state').textContent = `#${id} ${r.state}`;
    $('run-live').textContent = `run #${id} ${r.state}${r.reason ? ` (${r.reason})` : ''} · IAE ${fmt(r.metrics.iae, 2)} · max ${fmt(r.metrics.max_error_mm, 2)} mm · ${fmt(r.metrics.duration_s)} s`;
    if (r.state !== 'completed') alertUser(`run #${id} ${r.state}: ${r.reason || ''}`, r.state === 'aborted' ? 'info' : 'error');
    this.history();
  }

  async history() {
    const r = await attempt('listing runs', () => api('GET', '/api/runs?limit=200'));
    if (!r) return;
    const names = new Map(this.editor.paths.map(p => [p.id, p.name]));
    $('runs-body').replaceChildren(...r.runs.map(run => {
      const tr = document.createElement('tr');
      const m = run.metrics;
      tr.innerHTML = `<td>${run.id}</td><td></td><td>${run.controller}</td><td class="state-${run.state}">${run.state}</td>` +
        `<td class="num">${fmt(m.iae, 2)}</td><td class="num">${sig(m.ise)}</td><td class="num">${sig(m.max_error_mm)}</td><td class="num">${fmt(m.duration_s)}</td><td class="actions"></td>`;
      tr.children[1].textContent = names.get(run.path_id) ?? `#${run.path_id}`;
      if (run.reason) tr.children[3].title = run.reason;
      const csv = document.createElement('a');
      csv.href = `/api/runs/${run.id}/telemetry?format=csv`;
      csv.textContent = 'csv';
      csv.download = `run-${run.id}.csv`;
      tr.lastChild.append(button('replay', () => this.openReplay(run)), ' ', csv);
      return tr;
    }));
  }

  async openReplay(run) {
    const res = await attempt('loading telemetry', async () => {
      const r = await fetch(`/api/runs/${run.id}/telemetry?format=ndjson`);
      if (!r.ok) throw new Error(`${r.status} ${r.statusText}`);
      return (await r.text()).split('\n').filter(Boolean).map(l => JSON.parse(l));
    });
    if (!res) return;
    if (!res.length) { alertUser(`run #${run.id} has no telemetry`); return; }
    const path = await attempt('loading the run path', () => api('GET', `/api/paths/${run.path_id}`));
    this.replay = { run, rows: res };
    this.field.layers.replay = {
      path: [],
      reference: path ? path.points.map(([x, y]) => ({ x, y })) : null,
      robot: null,
    };
    $('replay-bar').classList.remove('hidden');
    $('replay-label').textContent = `replay run #${run.id} (${run.controller}, ${run.state})`;
    $('replay-slider').value = 1000;
    this.seek(1000);
    this.field.follow = false;
    this.field.fit(res.map(r => ({ x: r.x_mm, y: r.y_mm })));
  }

  seek(v) {
    if (!this.replay) return;
    const rows = this.replay.rows;
    const n = Math.max(1, Math.round(v / 1000 * rows.length));
    const last = rows[n - 1];
    const L = this.field.layers.replay;
    L.path = rows.slice(0, n).map(r => ({ x: r.x_mm, y: r.y_mm }));
    L.robot = { x_mm: last.x_mm, y_mm: last.y_mm, heading_deg: last.heading_deg };
    this.field.layers.target = { x: last.ref_x_mm, y: last.ref_y_mm };
    $('replay-time').textContent = `${last.t_s.toFixed(2)} s · e ${last.error_mm.toFixed(2)} mm`;
  }

  closeReplay() {
    this.replay = null;
    this.field.layers.replay = null;
    this.field.layers.target = null;
    $('replay-bar').classList.add('hidden');
    this.field.follow = true;
  }

  _bind() {
    for (const id of ['cfg-controller', 'cfg-reference', 'cfg-speed', 'cfg-poskp', 'cfg-headkp']) $(id).onchange = () => this.pushConfig();
    $('run-start').onclick = () => this.start();
    $('run-stop').onclick = () => this.stop();
    $('runs-refresh').onclick = () => this.history();
    $('replay-slider').oninput = e => this.seek(Number(e.target.value));
    $('replay-close').onclick = () => this.closeReplay();
    $('pose-reset').onclick = async () => {
      if (await attempt('resetting the pose', () => api('POST', '/api/pose/reset', {}))) {
        this.field.layers.trail = [];
        alertUser('pose reset to the origin', 'info', 2500);
      }
    };
  }
}
