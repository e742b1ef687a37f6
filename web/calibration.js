// The calibration view: start the procedure, follow it, inspect the
// figures and R² of a result, and make it the active calibration.

import { api, attempt, alertUser } from './api.js';
import { button } from './paths.js';

const $ = id => document.getElementById(id);

export class CalibrationView {
  constructor() {
    this.lastJob = null;
    $('cal-start').onclick = async () => {
      const r = await attempt('starting calibration', () => api('POST', '/api/calibration/run', {}));
      if (r) alertUser(`calibrating: about ${Math.round(r.estimated_s / 60)} min; keep ${r.area_mm[0].toFixed(0)} × ${r.area_mm[1].toFixed(0)} mm clear`, 'info');
    };
    $('cal-stop').onclick = () => attempt('stopping calibration', () => api('POST', '/api/calibration/stop'));
  }

  /// From the status poll.
  status(cal) {
    $('cal-active').textContent = cal.name;
    const job = cal.job;
    const p = $('cal-progress');
    if (!job) { $('cal-state').textContent = 'idle'; return; }
    if (job.state === 'running') {
      p.max = job.progress.steps_total; p.value = job.progress.steps_done;
      const cur = job.progress.current;
      $('cal-state').textContent = `step ${job.progress.steps_done + 1}/${job.progress.steps_total}${cur ? ` · ${cur[0]} at PWM ${cur[1]}` : ''}`;
    } else if (job.state === 'fitting') {
      $('cal-state').textContent = 'fitting…';
    } else if (job.state === 'done') {
      p.value = p.max;
      $('cal-state').textContent = `done: calibration #${job.calibration_id}`;
      if (this.lastJob?.state !== 'done') { this.refresh(); this.show(job.calibration_id); }
    } else if (job.state === 'failed') {
      $('cal-state').textContent = `failed: ${job.reason}`;
      if (this.lastJob?.state !== 'failed') alertUser(`calibration failed: ${job.reason}`);
    }
    this.lastJob = job;
  }

  async refresh() {
    const r = await attempt('listing calibrations', () => api('GET', '/api/calibrations'));
    if (!r) return;
    $('cals-body').replaceChildren(...r.calibrations.slice().reverse().map(c => {
      const tr = document.createElement('tr');
      tr.className = c.active ? 'active' : '';
      tr.innerHTML = `<td>${c.id}</td><td></td><td>${c.active ? 'yes' : ''}</td><td></td>`;
      tr.children[1].textContent = c.name;
      tr.lastChild.append(button('show', () => this.show(c.id)), ' ',
        button('make active', async () => {
          if (await attempt('activating', () => api('POST', `/api/calibrations/${c.id}/activate`))) {
            alertUser(`calibration #${c.id} is now active`, 'info', 3000);
            this.refresh();
          }
        }));
      return tr;
    }));
  }

  async show(id) {
    const f = await attempt('loading the calibration', () => api('GET', `/api/calibrations/${id}`));
    if (!f) return;
    const rows = Object.entries(f.actuations).map(([name, a]) =>
      `<tr><td>${name}</td><td class="num">${a.dead_zone_pwm}</td><td class="num">${a.r2 != null ? a.r2.toFixed(5) : '–'}</td>` +
      `<td class="num">${a.rmse_pwm != null ? a.rmse_pwm.toFixed(2) : '–'}</td><td class="num">${a.points}</td></tr>`).join('');
    const d = $('cal-detail');
    d.innerHTML = `<h3>calibration #${id}: ${escapeHtml(f.name)}${f.complete ? '' : ' (incomplete)'} · v_max ${f.v_max_mm_s} mm/s</h3>` +
      `<table class="list"><thead><tr><th>actuation</th><th>dead zone</th><th>R²</th><th>RMSE [PWM]</th><th>steps</th></tr></thead><tbody>${rows}</tbody></table>`;
    for (const name of ['step_responses.svg', 'fits.svg', 'velocity_vs_pwm.svg']) {
      const img = document.createElement('img');
      img.alt = name;
      img.src = `/api/calibrations/${id}/plots/${name}`;
      img.onerror = () => alertUser(`figure ${name} could not be loaded`);
      d.append(img);
    }
  }
}

function escapeHtml(s) {
  return String(s).replace(/[&<>"]/g, c => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;' }[c]));
}
