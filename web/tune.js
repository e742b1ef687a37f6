// The Tune button of the Run tab: POST /api/tune for the form's
// controller, its progress from GET /api/tune, then the tuned gains and
// the twin's prediction per path. Applied gains become the form's values.

import { api, attempt, alertUser } from './api.js';
import { $, fmt, row } from './dom.js';

export class TunePanel {
  /// `runs`: the run panel, whose form names the controller and takes the result.
  constructor(runs) {
    this.runs = runs;
    this.watching = false;
    $('tune-start').onclick = () => this.start();
    $('tune-stop').onclick = () => attempt('stopping the tune', () => api('POST', '/api/tune/stop', {}));
  }

  async start() {
    const body = { controller: $('cfg-controller').value, apply: $('tune-apply').checked };
    const j = await attempt('starting the tune', () => api('POST', '/api/tune', body));
    if (!j) return;
    this.show(j);
    this.watch();
  }

  /// Polls until the tune ends (also picks up a tune started elsewhere, on load).
  async watch() {
    if (this.watching) return;
    this.watching = true;
    try {
      for (;;) {
        const s = await attempt('reading the tune', () => api('GET', '/api/tune'));
        if (!s || !s.job) return;
        this.show(s.job);
        if (s.job.state !== 'running') { this.ended(s.job); return; }
        await new Promise(r => setTimeout(r, 400));
      }
    } finally {
      this.watching = false;
    }
  }

  show(j) {
    const p = j.progress;
    const what = j.state === 'running' ? `tuning ${j.controller}: candidate ${p.evaluations}/${p.max_evaluations}` : `tune of ${j.controller} ${j.state}`;
    $('tune-status').textContent = `${what} · best cost ${fmt(p.best_cost, 3)} (the start's 1) · ${fmt(j.wall_s)} s · on ${j.tuned_on}`;
    $('tune-start').disabled = j.state === 'running';
    $('tune-stop').disabled = j.state !== 'running';
    const r = j.result;
    $('tune-result').classList.toggle('hidden', !r);
    if (!r) return;
    $('tune-gains').textContent = r.gains.map(g => `${g.name} ${fmt(g.from, 2)} → ${fmt(g.to, 2)}`).join(' · ');
    const num = text => ({ text, class: 'num' });
    $('tune-body').replaceChildren(...r.paths.map(p => row([
      p.path,
      num(fmt(p.default.iae_mm_s, 2)), num(fmt(p.tuned.iae_mm_s, 2)),
      num(`${p.iae_change_pct > 0 ? '+' : ''}${fmt(p.iae_change_pct, 0)} %`),
      num(fmt(p.tuned.final_error_mm, 2)), num(fmt(p.tuned.duration_s)),
    ])));
  }

  async ended(j) {
    if (j.state === 'failed') { alertUser(`the tune failed: ${j.error}`); return; }
    if (j.applied) {
      await this.runs.loadDefaults();
      alertUser(`the tuned ${j.controller} gains are now the defaults for new runs`, 'info', 4000);
    } else if (j.error) {
      alertUser(`tune ${j.state}: ${j.error}`);
    }
  }
}
