// The Robot tab: the description in use, the firmware, battery and live
// mouse counts, and the bring-up — a short motion test in which the mice
// judge the wiring, a hand turn that measures the mouse spacing, a push
// along a ruler that measures each mouse's scale, and the
// proposed description shown as a diff and applied on request.

import { api, attempt, alertUser } from './api.js';
import { $, el, row, fmt } from './dom.js';

export class RobotView {
  constructor(field) {
    this.field = field;
    this.sim = false;
    this.lastState = null;
    this.proposed = null;
    $('doctor-start').onclick = () => this.start();
    $('doctor-stop').onclick = () => attempt('stopping the bring-up', () => api('POST', '/api/doctor/stop', {}));
    $('doctor-turned').onclick = () => attempt('hand turn', () => api('POST', '/api/doctor/hand_turn', { done: true }));
    $('doctor-skip').onclick = () => attempt('hand turn', () => api('POST', '/api/doctor/hand_turn', { done: false }));
    $('doctor-simulate').onclick = () => this.simulateTurn();
    $('doctor-pushed').onclick = () => this.pushed();
    $('doctor-push-skip').onclick = () => attempt('measured push', () => api('POST', '/api/doctor/hand_push', {}));
    $('doctor-simulate-push').onclick = () => this.simulatePush();
    $('doctor-apply').onclick = () => this.apply();
  }

  async start() {
    const ok = window.confirm(
      'The robot will drive each wheel alone, forward and back, for half a second each ' +
      '(about 10 s, a few millimetres of motion). Keep the E-STOP at hand (space bar). Start?');
    if (!ok) return;
    const r = await attempt('starting the bring-up', () => api('POST', '/api/doctor/run', {}));
    if (r) alertUser(`bring-up: motion test for about ${Math.round(r.motion_s)} s`, 'info', 4000);
  }

  async simulateTurn() {
    // The twin only: a person turning it one full turn over 3 s.
    const r = await attempt('turning the twin', () => api('POST', '/api/sim/faults', { kind: 'hand_turn', turns: 1, duration_s: 3 }));
    if (!r) return;
    $('doctor-simulate').disabled = true;
    setTimeout(async () => {
      $('doctor-simulate').disabled = false;
      await attempt('hand turn', () => api('POST', '/api/doctor/hand_turn', { done: true }));
    }, 3300);
  }

  pushed() {
    const length_mm = Number($('doctor-push-mm').value);
    return attempt('measured push', () => api('POST', '/api/doctor/hand_push', { length_mm }));
  }

  async simulatePush() {
    // The twin only: a person pushing it 300 mm straight ahead over 3 s.
    const r = await attempt('pushing the twin', () => api('POST', '/api/sim/faults', { kind: 'hand_push', forward_mm: 300, duration_s: 3 }));
    if (!r) return;
    $('doctor-simulate-push').disabled = true;
    $('doctor-push-mm').value = 300;
    setTimeout(async () => {
      $('doctor-simulate-push').disabled = false;
      await this.pushed();
    }, 3300);
  }

  async apply() {
    if (!this.proposed) return;
    const r = await attempt('applying the description', () => api('PUT', '/api/robot', this.proposed));
    if (!r) return;
    alertUser(r.written_to ? `robot description applied and written to ${r.written_to}` :
      'robot description applied (not written: it comes from the config file\'s [robot] table)', 'info', 6000);
    this.field.setRobot(r.robot);
    this.describe(r.robot.description);
  }

  async load() {
    const r = await attempt('reading the robot', () => api('GET', '/api/robot'));
    if (r) { this.field.setRobot(r); this.describe(r.description); }
  }

  describe(d) {
    const m = d.motors, mice = d.mice;
    const wheel = k => `channel ${m[k].channel}${m[k].inverted ? ', inverted' : ''}`;
    const mouse = k => `${mice[k].rotation_deg}°${mice[k].mirror_x ? ', x mirrored' : ''}${mice[k].mirror_y ? ', y mirrored' : ''} · scale ${mice[k].counts_scale}`;
    $('robot-desc').replaceChildren(...[
      ['name', d.name],
      ['mouse spacing D', `${d.mouse_spacing_mm} mm`],
      ['wheels', `half wheelbase ${d.wheels.half_wheelbase_mm} mm, half track ${d.wheels.half_track_mm} mm, Ø ${d.wheels.diameter_mm} mm`],
      ['wheel 1 (front-right)', wheel('wheel1')], ['wheel 2 (front-left)', wheel('wheel2')],
      ['wheel 3 (rear-right)', wheel('wheel3')], ['wheel 4 (rear-left)', wheel('wheel4')],
      ['mouse 1 (centre)', mouse('mouse1')], ['mouse 2 (ahead)', mouse('mouse2')],
      ['limits', `PWM ≤ ${d.pwm_limit}, v ≤ ${d.v_max_mm_s} mm/s`],
    ].map(([k, v]) => row([k, v])));
  }

  /// From the status poll.
  status(s) {
    this.sim = s.sim;
    $('doctor-simulate').classList.toggle('hidden', !s.sim);
    $('doctor-simulate-push').classList.toggle('hidden', !s.sim);
    $('robot-firmware').textContent = s.link.firmware ?? '–';
    $('robot-battery').textContent = s.link.battery_mv != null ? `${(s.link.battery_mv / 1000).toFixed(2)} V` : '–';
    const mm = c => fmt(c * s.mice.um_per_count / 1000, 2);
    const { mouse1: m1, mouse2: m2 } = s.mice;
    const c = [[m1.counts_x, m1.counts_y], [m2.counts_x, m2.counts_y]];
    $('robot-counts').textContent =
      `mouse 1: ${c[0][0]}, ${c[0][1]} (${mm(c[0][0])}, ${mm(c[0][1])} mm)${m1.timeout ? ' — NOT REPORTING' : ''} · ` +
      `mouse 2: ${c[1][0]}, ${c[1][1]} (${mm(c[1][0])}, ${mm(c[1][1])} mm)${m2.timeout ? ' — NOT REPORTING' : ''}`;
  }

  /// The bring-up's state, polled while the tab is open.
  async poll() {
    const r = await api('GET', '/api/doctor').catch(() => null);
    if (!r) return;
    const job = r.job;
    const state = job ? (job.state === 'running' ? job.stage.step : job.state) : 'idle';
    const hand = state === 'hand_turn';
    $('doctor-hand').classList.toggle('hidden', !hand);
    $('doctor-push').classList.toggle('hidden', state !== 'hand_push');
    $('doctor-stop').disabled = !job || job.state !== 'running';
    if (!job) $('doctor-state').textContent = 'not run yet';
    else if (job.state === 'running') {
      const st = job.stage;
      $('doctor-state').textContent = st.step === 'motion' ? `test ${st.test}/${st.of}: ${st.label}` :
        st.step === 'quiet' ? 'standing still: measuring the mice' :
        st.step === 'hand_turn' ? `waiting for the hand turn (${Math.round(st.timeout_in_s)} s left)` :
        st.step === 'hand_push' ? `waiting for the measured push (${Math.round(st.timeout_in_s)} s left)` : st.step;
    } else if (job.state === 'failed') {
      $('doctor-state').textContent = `stopped: ${job.reason}`;
    } else if (job.state === 'done' && this.lastState !== 'done') {
      this.report(job.diagnosis);
    }
    this.lastState = state;
  }

  report(d) {
    $('doctor-state').textContent = d.changed ? 'done: the robot differs from its description' : 'done: the robot matches its description';
    $('doctor-findings').replaceChildren(...d.findings.map(f => el('li', { class: `finding ${f.severity}` }, f.text)));
    $('doctor-diff').textContent = d.diff || '(no change)';
    this.proposed = d.changed ? d.proposed : null;
    $('doctor-result').classList.remove('hidden');
    $('doctor-apply').disabled = !d.changed;
  }
}
