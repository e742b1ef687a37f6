// Wiring: tabs, the field, the live WebSocket (reconnecting), the status
// poll, E-STOP (button and space bar), live charts, the frame-rate meter.

import { api, attempt, alertUser, wsUrl } from './api.js';
import { $ } from './dom.js';
import { Field } from './field.js';
import { Chart } from './charts.js';
import { PathEditor } from './paths.js';
import { RunPanel } from './runs.js';
import { TunePanel } from './tune.js';
import { CalibrationView } from './calibration.js';
import { RobotView } from './robot.js';
import { DriveView } from './drive.js';

const field = new Field($('field'));
const editor = new PathEditor(field, id => { $('run-path').value = id; $('run-path').dispatchEvent(new Event('change')); });
const runs = new RunPanel(field, editor);
const tunes = new TunePanel(runs);
const cal = new CalibrationView();
const robot = new RobotView(field);
const drive = new DriveView(field);
let robotTab = false;
const errChart = new Chart($('chart-error'), { series: [{ name: 'cross-track error', color: '#d62728' }], unit: 'mm' });
const pwmChart = new Chart($('chart-pwm'), {
  series: ['#1f77b4', '#ff7f0e', '#2ca02c', '#9467bd'].map((color, i) => ({ name: `wheel ${i + 1}`, color })),
  unit: 'PWM',
});

// ---- tabs ----
for (const b of document.querySelectorAll('.tabs button')) {
  b.onclick = () => {
    for (const o of document.querySelectorAll('.tabs button')) o.setAttribute('aria-selected', String(o === b));
    for (const t of document.querySelectorAll('.tab')) t.classList.toggle('hidden', t.id !== `tab-${b.dataset.tab}`);
    field.editing = b.dataset.tab === 'path';
    field.goingTo = b.dataset.tab === 'drive';
    drive.show(b.dataset.tab === 'drive');
    // The history's table needs a wider panel than the forms.
    document.querySelector('aside').classList.toggle('wide', b.dataset.tab === 'history');
    if (b.dataset.tab === 'history') runs.history();
    if (b.dataset.tab === 'calibration') cal.refresh();
    robotTab = b.dataset.tab === 'robot';
    if (robotTab) robot.poll();
  };
}

// ---- field tools ----
$('fit').onclick = () => { field.follow = false; field.fit([...editor.points, ...field.reference(), ...field.lastTrail()]); };
$('follow').onclick = () => { field.follow = !field.follow; };
$('clear-trail').onclick = () => field.clearTrail();
field.on('cursor', w => { $('cursor').textContent = `x ${w.x.toFixed(1)} mm, y ${w.y.toFixed(1)} mm`; });

// ---- E-STOP ----
async function estop() {
  // Fire first, report after: nothing may delay the request.
  const req = api('POST', '/api/estop', {});
  $('estop').classList.add('latched');
  await attempt('E-STOP', () => req);
}
$('estop').onclick = estop;
$('estop-clear').onclick = () => attempt('clearing the e-stop', () => api('POST', '/api/estop/clear', {}));
document.addEventListener('keydown', e => {
  const typing = ['INPUT', 'SELECT', 'TEXTAREA'].includes(document.activeElement?.tagName);
  if (e.code === 'Space' && !typing) { e.preventDefault(); estop(); }
});

// ---- live telemetry ----
let messages = 0, frames = 0, received = 0;
let lastMsg = null;
let headingRef = '';
let ws = null, wsBackoff = 250, wsDownSince = null;

function connect() {
  ws = new WebSocket(wsUrl());
  ws.onopen = () => {
    wsBackoff = 250;
    if (wsDownSince) alertUser('live telemetry reconnected', 'info', 2500);
    wsDownSince = null;
  };
  ws.onmessage = e => {
    messages++;
    received++;
    let m;
    try { m = JSON.parse(e.data); } catch { return; }
    // One message per control tick: the fields of a telemetry row (`Tick`).
    lastMsg = m;
    field.setPose(m);
    // The shadow twin's prediction while a run drives (a calibration with traces is active).
    field.setModel(m.model_x_mm != null ? { x_mm: m.model_x_mm, y_mm: m.model_y_mm, heading_deg: m.model_heading_deg } : null);
    if (!runs.replay) field.setTarget(m.ref_x_mm != null ? { x: m.ref_x_mm, y: m.ref_y_mm, heading_deg: m.ref_heading_deg } : null);
    headingRef = (m.ref_heading_deg != null ? `heading reference ${m.ref_heading_deg.toFixed(1)}° · error ${m.heading_error_deg.toFixed(1)}°` : '') +
      (m.model_error_mm != null ? ` · model error ${m.model_error_mm.toFixed(1)} mm (the dashed ghost: the fitted twin's prediction)` : '');
    field.pushTrail({ x: m.x_mm, y: m.y_mm });
    errChart.push(m.t_s, [m.error_mm ?? NaN]);
    pwmChart.push(m.t_s, [m.pwm1, m.pwm2, m.pwm3, m.pwm4]);
  };
  ws.onclose = () => {
    if (!wsDownSince) {
      wsDownSince = Date.now();
      alertUser('live telemetry lost; reconnecting…', 'error', 4000);
    }
    setTimeout(connect, wsBackoff);
    wsBackoff = Math.min(wsBackoff * 2, 4000);
  };
  ws.onerror = () => ws.close();
}
connect();

// ---- rendering at the display's rate, decoupled from telemetry ----
function frame() {
  frames++;
  field.draw();
  errChart.draw();
  pwmChart.draw();
  $('run-heading').textContent = headingRef;
  // During a replay the header shows the replayed pose, marked as such.
  const shown = runs.replayPose ?? lastMsg;
  if (shown) {
    $('pose').textContent = `${shown.x_mm.toFixed(1)}, ${shown.y_mm.toFixed(1)} mm, ${shown.heading_deg.toFixed(1)}°${runs.replayPose ? ' (replay)' : ''}`;
  }
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);
setInterval(() => {
  $('perf').textContent = `${frames} fps · ${messages} msg/s`;
  $('perf').dataset.fps = frames;
  $('perf').dataset.msgs = messages;
  $('perf').dataset.total = received;
  frames = 0; messages = 0;
}, 1000);

// ---- status poll ----
let statusFailures = 0;
async function poll() {
  try {
    const s = await api('GET', '/api/status');
    statusFailures = 0;
    const link = s.link.state;
    $('link-state').textContent = link;
    $('link-pill').className = `pill ${link === 'ready' ? 'ok' : link === 'mismatch' || link === 'disconnected' ? 'bad' : 'warn'}`;
    $('link-pill').title = s.link.last_error ? `last error: ${s.link.last_error}` : `${s.link.port} · ${s.link.frames_ok} frames ok, ${s.link.frames_bad} bad, ${s.link.reconnects} reconnects`;
    const p99 = s.loop.period_ms.p99;
    $('loop-p99').textContent = p99.toFixed(2);
    $('loop-pill').className = `pill ${Math.abs(p99 - s.loop.period_ms.nominal) <= 0.2 ? 'ok' : 'warn'}`;
    $('estop').classList.toggle('latched', s.estop);
    const faults = s.faults.filter(f => !f.startsWith('the robot link') && !f.startsWith('the e-stop'));
    if (s.link.degraded) faults.push(`link degraded: ${(s.link.loss_fraction * 100).toFixed(0)} % of samples lost`);
    const fx = $('foxglove');
    if (s.foxglove_app_url && fx.href !== s.foxglove_app_url) {
      fx.href = s.foxglove_app_url;
      fx.title = `open the live robot in Foxglove (${s.foxglove_url}; layout: dashboards/mwr.foxglove-layout.json)`;
    }
    fx.classList.toggle('hidden', !s.foxglove_app_url);
    $('faults').textContent = faults.join(' · ');
    $('faults').classList.toggle('hidden', faults.length === 0);
    $('estop-clear').classList.toggle('hidden', !s.estop);
    runs.status(s.run);
    drive.status(s.teleop);
    $('run-state').textContent = runs.label();
    cal.status(s.calibration);
    robot.status(s);
    if (robotTab) robot.poll();
  } catch (e) {
    if (++statusFailures === 3) alertUser(`status unavailable: ${e.message}`);
    $('link-state').textContent = 'daemon unreachable';
    $('link-pill').className = 'pill bad';
  }
}
setInterval(poll, 500);
poll();

// ---- the fleet link (VDA 5050 over MQTT, `--mqtt`) ----
async function pollFleet() {
  try {
    const f = await api('GET', '/api/fleet');
    const pill = $('fleet-pill');
    pill.classList.toggle('hidden', f.state === 'off');
    if (f.state === 'off') return;
    $('fleet-state').textContent = f.order_id ? `${f.state} · order ${f.order_id}` : f.state;
    pill.className = `pill ${f.state === 'online' ? 'ok' : f.state === 'offline' ? 'bad' : 'warn'}`;
    pill.title = `${f.topic} on ${f.broker} · ${f.connects} connections, ${f.messages_in} in, ${f.messages_out} out`
      + (f.last_error ? ` · last error: ${f.last_error}` : '')
      + (f.order_id ? ' · REST runs wait until the fleet order ends' : '');
  } catch (e) { /* the status poll reports an unreachable daemon */ }
}
setInterval(pollFleet, 2000);
pollFleet();

robot.load();
editor.refresh();
runs.load();
runs.history();
tunes.watch();
field.fit([{ x: -250, y: -250 }, { x: 250, y: 250 }]);
