// The calibration view: start the procedure, follow it, inspect the
// figures and R² of a result, and make it the active calibration.

import { api, apiBlob, attempt, alertUser } from './api.js';
import { $, el, button, row } from './dom.js';

export class CalibrationView {
  constructor() {
    this.lastState = null;
    $('cal-start').onclick = async () => {
      const r = await attempt('starting calibration', () => api('POST', '/api/calibration/run', {
        activate: $('cal-activate').checked, single_wheel: $('cal-single-wheel').checked }));
      if (r) alertUser(`calibrating: about ${Math.round(r.estimated_s / 60)} min; keep ${r.area_mm[0].toFixed(0)} × ${r.area_mm[1].toFixed(0)} mm clear`, 'info');
    };
    $('cal-stop').onclick = () => attempt('stopping calibration', () => api('POST', '/api/calibration/stop', {}));
  }

  /// From the status poll.
  status(cal) {
    $('cal-active').textContent = cal.name;
    const job = cal.job;
    const p = $('cal-progress');
    const state = job ? job.state : 'idle';
    if (!job) {
      $('cal-state').textContent = 'idle';
    } else if (job.state === 'running') {
      p.max = job.progress.steps_total; p.value = job.progress.steps_done;
      const cur = job.progress.current;
      const left = Math.max(0, Math.round(job.progress.remaining_s / 60));
      $('cal-state').textContent = `step ${job.progress.steps_done + 1}/${job.progress.steps_total}${cur ? ` · ${cur.wheel ? `wheel ${cur.wheel} alone (${cur.actuation})` : cur.actuation} at PWM ${cur.pwm}` : ''} · about ${left} min left`;
    } else if (job.state === 'fitting') {
      $('cal-state').textContent = 'fitting…';
    } else if (job.state === 'done') {
      p.value = p.max;
      $('cal-state').textContent = `done: calibration #${job.calibration_id}${job.active ? ' (now active)' : ''}`;
      if (this.lastState !== 'done') { this.refresh(); this.show(job.calibration_id); }
    } else if (job.state === 'failed') {
      $('cal-state').textContent = `failed: ${job.reason}`;
      if (this.lastState !== 'failed') alertUser(`calibration failed: ${job.reason}`);
    }
    this.lastState = state;
  }

  /// What the default sweep will take, shown before it is started.
  async plan() {
    const r = await attempt('reading the calibration plan', () => api('GET', '/api/calibration/run'));
    if (!r) return;
    const p = r.default_plan;
    $('cal-plan').textContent = `The default sweep: ${p.steps} steps, about ${Math.round(p.estimated_s / 60)} min on a real robot; keep ${p.area_mm[0].toFixed(0)} × ${p.area_mm[1].toFixed(0)} mm clear around it.`;
  }

  async refresh() {
    this.plan();
    const r = await attempt('listing calibrations', () => api('GET', '/api/calibrations'));
    if (!r) return;
    $('cals-body').replaceChildren(...r.calibrations.slice().reverse().map(c => {
      const actions = [button('show', () => this.show(c.id)), ' ',
        button('make active', async () => {
          if (await attempt('activating', () => api('POST', `/api/calibrations/${c.id}/activate`, {}))) {
            alertUser(`calibration #${c.id} is now active`, 'info', 3000);
            this.refresh();
          }
        })];
      const tr = row([c.id, c.name, c.active ? 'yes' : '', { children: actions }]);
      if (c.active) tr.className = 'active';
      return tr;
    }));
  }

  async show(id) {
    const f = await attempt('loading the calibration', () => api('GET', `/api/calibrations/${id}`));
    if (!f) return;
    const num = (text) => ({ text, class: 'num' });
    const rows = Object.entries(f.actuations).map(([name, a]) => row([
      name, num(a.dead_zone_pwm), num(a.r2 != null ? a.r2.toFixed(5) : '–'),
      num(a.rmse_pwm != null ? a.rmse_pwm.toFixed(2) : '–'), num(a.points),
    ]));
    const head = el('tr', {}, ['actuation', 'dead zone', 'R²', 'RMSE [PWM]', 'steps'].map(h => el('th', {}, h)));
    const title = `calibration #${id}: ${f.name}${f.complete ? '' : ' (incomplete)'} · v_max ${f.v_max_mm_s} mm/s`;
    const figures = ['step_responses.svg', 'fits.svg', 'velocity_vs_pwm.svg'].map(name => {
      const img = el('img', { alt: name });
      apiBlob(`/api/calibrations/${id}/plots/${name}`)
        .then(b => { img.src = URL.createObjectURL(b); })
        .catch(e => alertUser(`figure ${name} could not be loaded: ${e.message}`));
      return img;
    });
    $('cal-detail').replaceChildren(
      el('h3', {}, title),
      el('table', { class: 'list' }, el('thead', {}, head), el('tbody', {}, rows)),
      ...figures,
    );
  }
}
