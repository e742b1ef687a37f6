// The run panel: the settings of the next run (loaded from the defaults,
// saved as defaults only on request), live retuning of the run that
// drives, start and stop, the run history with metrics, and replay of a
// stored run.

import { api, apiText, attempt, alertUser, download } from './api.js';
import { $, button, fmt, options, row, sig } from './dom.js';

export class RunPanel {
  constructor(field, editor) {
    this.field = field;
    this.editor = editor;
    this.activeRun = null; // the daemon's active run id, from the status poll
    this.lastState = null; // the last finished run's state, for the header
    this.replay = null;
    this._bind();
  }

  /// The choices (from GET /api/options) and the defaults (GET /api/config).
  async load() {
    const o = await attempt('reading the run options', () => api('GET', '/api/options'));
    if (o) {
      options($('cfg-controller'), o.controllers);
      options($('cfg-reference'), o.references);
    }
    await this.loadDefaults();
  }

  async loadDefaults() {
    const c = await attempt('reading the run defaults', () => api('GET', '/api/config'));
    if (!c) return;
    // What the form does not show (tolerances, lag_plus's gains) is kept as loaded.
    this.loaded = c;
    $('cfg-controller').value = c.controller;
    $('cfg-reference').value = c.reference;
    $('cfg-speed').value = c.speed_mm_s;
    $('cfg-poskp').value = c.pos_kp;
    $('cfg-headkp').value = c.head_kp;
    this.explainReference();
  }

  /// Which reference the next run will drive the chosen path with, and
  /// why: `auto` is decided by the path's shape (the daemon says how, in
  /// each path's `auto_reference`).
  explainReference() {
    const chosen = $('cfg-reference').value;
    const path = (this.editor.paths ?? []).find(p => String(p.id) === $('run-path').value);
    let text = '';
    if (chosen !== 'auto') text = `reference: ${chosen}, as chosen`;
    else if (path?.auto_reference) text = `reference: auto → ${path.auto_reference.reference} for #${path.id}: ${path.auto_reference.why}`;
    else text = 'reference: auto → profile for a path that turns the robot or is smooth, ramp otherwise';
    $('cfg-reference-why').textContent = text;
  }

  config() {
    return {
      ...(this.loaded ?? {}),
      controller: $('cfg-controller').value,
      reference: $('cfg-reference').value,
      speed_mm_s: Number($('cfg-speed').value),
      pos_kp: Number($('cfg-poskp').value),
      head_kp: Number($('cfg-headkp').value),
    };
  }

  /// A change of the form: the run that drives takes it at once (its
  /// reference cannot change while it drives); otherwise it is for the next run.
  async changed(id) {
    if (id === 'cfg-reference') this.explainReference();
    if (!this.activeRun) { $('cfg-note').textContent = 'settings of the next run (not saved as defaults)'; return; }
    if (id === 'cfg-reference') { $('cfg-note').textContent = 'the reference applies to the next run'; return; }
    const { controller, speed_mm_s, pos_kp, head_kp } = this.config();
    const run = this.activeRun;
    const r = await attempt('retuning the run', () => api('PUT', `/api/runs/${run}/tuning`, { controller, speed_mm_s, pos_kp, head_kp }));
    if (r) $('cfg-note').textContent = `applied to run #${run}`;
  }

  async saveDefaults() {
    const r = await attempt('saving the defaults', () => api('PUT', '/api/config', this.config()));
    if (r) alertUser('saved as the defaults for new runs', 'info', 2500);
  }

  async start() {
    let pathId = Number($('run-path').value);
    if (this.editor.points.length >= 1 && !this.editor.savedId) {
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
    this.field.clearTrail();
    this.field.follow = true;
    alertUser(`run #${r.id} started`, 'info', 2500);
  }

  async stop() {
    if (!this.activeRun) { alertUser('no run is active'); return; }
    await attempt('stopping the run', () => api('POST', `/api/runs/${this.activeRun}/stop`, {}));
  }

  /// The header's run label.
  label() {
    if (this.activeRun) return `#${this.activeRun} running`;
    return this.lastState ? `#${this.lastState.id} ${this.lastState.state}` : 'none';
  }

  /// From the status poll: the daemon's view of the run (`state` is
  /// `running` while one drives).
  status(status) {
    const run = status.state === 'running' ? status : null;
    const was = this.activeRun;
    this.activeRun = run ? run.id : null;
    if (run && this.referenceOf !== run.id) this.showReference(run.id);
    if (run) {
      const m = run.metrics;
      const model = m.model_error_median_mm != null ? ` · model error ${fmt(m.model_error_median_mm, 1)} mm (median)` : '';
      $('run-live').textContent = `run #${run.id} · ${run.tuning.controller} · ${fmt(run.t_s)} s · IAE ${fmt(m.iae_mm_s, 2)} mm·s · max ${fmt(m.max_error_mm, 2)} mm${model}`;
      // The shadow twin's warning, once per run: never a stop by itself.
      if (run.model_warning && this.warnedOf !== run.id) {
        this.warnedOf = run.id;
        alertUser(`run #${run.id}: ${run.model_warning}`, 'error', 12000);
      }
    } else if (was) {
      this.finished(was);
    }
  }

  /// Shows the path of a run started anywhere (this page, a script, another browser).
  async showReference(id) {
    this.referenceOf = id;
    const r = await attempt('reading the run', () => api('GET', `/api/runs/${id}`));
    const p = r && await attempt('loading the run path', () => api('GET', `/api/paths/${r.path_id}`));
    if (p) this.field.setReference((p.curve ?? p.points).map(([x, y]) => ({ x, y })));
  }

  async finished(id) {
    const r = await attempt('reading the finished run', () => api('GET', `/api/runs/${id}`));
    if (!r) return;
    this.lastState = { id, state: r.state };
    const end = r.metrics.final_error_mm == null ? '' : ` · ended ${fmt(r.metrics.final_error_mm, 2)} mm from the end`;
    $('run-live').textContent = `run #${id} ${r.state}${r.reason ? ` (${r.reason.replace('_', ' ')})` : ''} · IAE ${fmt(r.metrics.iae_mm_s, 2)} mm·s · max ${fmt(r.metrics.max_error_mm, 2)} mm${end} · ${fmt(r.metrics.duration_s)} s`;
    if (r.state !== 'completed') alertUser(`run #${id} ${r.state}: ${r.reason || ''}`, r.state === 'aborted' ? 'info' : 'error');
    this.history();
  }

  async history() {
    const r = await attempt('listing runs', () => api('GET', '/api/runs?limit=200'));
    if (!r) return;
    const names = new Map(this.editor.paths.map(p => [p.id, p.name]));
    $('runs-body').replaceChildren(...r.runs.map(run => {
      const m = run.metrics;
      const csv = button('csv', () => attempt('downloading the CSV', () => download(`/api/runs/${run.id}/telemetry?format=csv`, `run-${run.id}.csv`)));
      csv.title = 'the telemetry, one row per control tick';
      const mcap = button('mcap', () => attempt('downloading the recording', () => download(`/api/runs/${run.id}/recording.mcap`, `run-${run.id}.mcap`)));
      mcap.title = 'the run as MCAP: open it in Foxglove or Lichtblick, or replay it with `mwr replay`';
      const replay = button('replay', () => this.openReplay(run));
      replay.title = 'show the run on the field, with a time slider';
      const num = text => ({ text, class: 'num' });
      const started = new Date(run.started_at_unix_s * 1000);
      const two = n => String(n).padStart(2, '0');
      const when = `${two(started.getMonth() + 1)}-${two(started.getDate())} ${two(started.getHours())}:${two(started.getMinutes())}`;
      return row([
        run.id,
        { text: when, title: started.toString(), class: 'when' },
        names.get(run.path_id) ?? `#${run.path_id}`, run.controller,
        { text: m.settled === 'stalled' ? 'completed (stalled)' : run.state, class: `state-${run.state}`, title: run.reason ?? undefined },
        num(fmt(m.iae_mm_s, 2)), num(sig(m.ise_mm2_s)), num(sig(m.max_error_mm)),
        num(fmt(m.final_error_mm, 2)), num(fmt(m.duration_s)),
        { class: 'actions', children: [replay, csv, mcap] },
      ]);
    }));
  }

  async openReplay(run) {
    const rows = await attempt('loading telemetry', async () =>
      (await apiText(`/api/runs/${run.id}/telemetry?format=ndjson`)).split('\n').filter(Boolean).map(l => JSON.parse(l)));
    if (!rows) return;
    if (!rows.length) { alertUser(`run #${run.id} has no telemetry`); return; }
    const path = await attempt('loading the run path', () => api('GET', `/api/paths/${run.path_id}`));
    this.replay = {
      run, rows,
      reference: path ? (path.curve ?? path.points).map(([x, y]) => ({ x, y })) : null,
    };
    $('replay-bar').classList.remove('hidden');
    $('replay-label').textContent = `replay run #${run.id} (${run.controller}, ${run.state})`;
    $('replay-slider').value = 1000;
    this.seek(1000);
    this.field.follow = false;
    this.field.fit(rows.map(r => ({ x: r.x_mm, y: r.y_mm })));
  }

  seek(v) {
    if (!this.replay) return;
    const { rows, reference } = this.replay;
    const n = Math.max(1, Math.round(v / 1000 * rows.length));
    const last = rows[n - 1];
    this.field.setReplay({
      path: rows.slice(0, n).map(r => ({ x: r.x_mm, y: r.y_mm })),
      reference,
      robot: { x_mm: last.x_mm, y_mm: last.y_mm, heading_deg: last.heading_deg },
    });
    this.field.setTarget({ x: last.ref_x_mm, y: last.ref_y_mm, heading_deg: last.ref_heading_deg });
    $('replay-time').textContent = `${(last.run_t_s ?? 0).toFixed(2)} s · e ${(last.error_mm ?? 0).toFixed(2)} mm`;
    this.replayPose = last;
  }

  closeReplay() {
    this.replay = null;
    this.replayPose = null;
    this.field.setReplay(null);
    this.field.setTarget(null);
    $('replay-bar').classList.add('hidden');
    this.field.follow = true;
  }

  _bind() {
    for (const id of ['cfg-controller', 'cfg-reference', 'cfg-speed', 'cfg-poskp', 'cfg-headkp']) $(id).onchange = () => this.changed(id);
    $('run-path').addEventListener('change', () => this.explainReference());
    $('cfg-save').onclick = () => this.saveDefaults();
    $('cfg-reset').onclick = () => this.loadDefaults();
    $('run-start').onclick = () => this.start();
    $('run-stop').onclick = () => this.stop();
    $('runs-refresh').onclick = () => this.history();
    $('replay-slider').oninput = e => this.seek(Number(e.target.value));
    $('replay-close').onclick = () => this.closeReplay();
    $('pose-reset').onclick = async () => {
      if (await attempt('resetting the pose', () => api('POST', '/api/pose/reset', {}))) {
        this.field.clearTrail();
        alertUser('pose reset to the origin', 'info', 2500);
      }
    };
  }
}
