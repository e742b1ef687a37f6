// Foxglove as a remote control, checked with Foxglove's own client
// (@foxglove/ws-protocol): a geometry_msgs/Twist JSON channel as the
// Teleop panel publishes it, the run defaults as parameters, and the
// e-stop, its clear and stop-run as services. Judged from the daemon's own
// ticks (/api/ws), /api/config, /api/status and the twin's true pose.
// Run by tests/foxglove_control.sh:
//   node foxglove_control.cjs on|off ws://127.0.0.1:FOXGLOVE http://127.0.0.1:HTTP
'use strict';
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const WebSocket = require('ws');

const [mode, foxgloveUrl, httpUrl] = process.argv.slice(2);
const TICK_S = 0.015;
const sleep = ms => new Promise(r => setTimeout(r, ms));
const enc = v => new TextEncoder().encode(JSON.stringify(v));

function fail(why) {
  console.error(`foxglove control (${mode}): FAIL: ${why}`);
  process.exit(1);
}

async function api(method, path, body) {
  const r = await fetch(httpUrl + path, {
    method,
    headers: body ? { 'Content-Type': 'application/json' } : {},
    body: body ? JSON.stringify(body) : undefined,
  });
  const v = await r.json();
  if (!r.ok) fail(`${method} ${path}: ${r.status} ${JSON.stringify(v)}`);
  return v;
}

const truth = async () => (await api('GET', '/api/sim/truth')).pose;

/// Every tick of /api/ws: { t_s, moving, lease }.
async function ticks() {
  const seen = [];
  const ws = new WebSocket(httpUrl.replace(/^http/, 'ws') + '/api/ws');
  ws.on('message', raw => {
    const t = JSON.parse(raw.toString());
    seen.push({ t_s: t.t_s, moving: [t.pwm1, t.pwm2, t.pwm3, t.pwm4].some(p => p !== 0), lease: t.teleop_lease_until_s });
  });
  await new Promise((ok, bad) => { ws.on('open', ok); ws.on('error', bad); });
  return { seen, close: () => ws.close() };
}

async function connect() {
  const client = new FoxgloveClient({ ws: new WebSocket(foxgloveUrl, ['foxglove.sdk.v1']) });
  const state = { info: null, services: new Map(), statuses: [], params: new Map(), responses: new Map(), failures: new Map() };
  client.on('error', e => fail(`client error: ${e}`));
  client.on('serverInfo', i => { state.info = i; });
  client.on('status', s => state.statuses.push(s));
  client.on('advertiseServices', list => { for (const s of list) state.services.set(s.name, s); });
  client.on('parameterValues', p => state.params.set(p.id, p.parameters));
  client.on('serviceCallResponse', r => state.responses.set(r.callId, JSON.parse(Buffer.from(r.data.buffer, r.data.byteOffset, r.data.byteLength).toString())));
  client.on('serviceCallFailure', f => state.failures.set(f.callId, f.message));
  for (let i = 0; i < 100 && !(state.info && state.services.size >= 3); i++) await sleep(50);
  if (!state.info) fail('no serverInfo');
  for (const cap of ['clientPublish', 'parameters', 'services']) {
    if (!state.info.capabilities.includes(cap)) fail(`capability ${cap} not offered: ${state.info.capabilities}`);
  }
  for (const name of ['/mwr/estop', '/mwr/estop_clear', '/mwr/stop_run']) {
    if (!state.services.has(name)) fail(`service ${name} not advertised: ${[...state.services.keys()]}`);
  }
  return { client, state };
}

async function waitFor(what, pred, ms = 5000) {
  for (let t = 0; t < ms; t += 20) {
    const v = pred();
    if (v) return v;
    await sleep(20);
  }
  fail(`timed out waiting for ${what}`);
}

let callId = 0;
async function call(client, state, name) {
  const id = ++callId;
  client.sendServiceCallRequest({ serviceId: state.services.get(name).id, callId: id, encoding: 'json', data: enc({}) });
  return waitFor(`${name}'s answer`, () => state.responses.get(id) ?? (state.failures.has(id) ? { failure: state.failures.get(id) } : null));
}

async function param(client, state, verb, arg) {
  const id = `${verb}-${++callId}`;
  if (verb === 'get') client.getParameters(arg, id); else client.setParameters(arg, id);
  return waitFor(`parameters ${id}`, () => state.params.get(id), 3000);
}

const TWIST = { linear: { x: 0.08, y: 0, z: 0 }, angular: { x: 0, y: 0, z: 0 } };

async function on() {
  const { client, state } = await connect();
  const t = await ticks();
  const ch = client.advertise({ topic: '/cmd_vel', encoding: 'json', schemaName: 'geometry_msgs/Twist' });
  // The Teleop panel's messages at 10 Hz for 1.5 s, then nothing.
  const p0 = await truth();
  for (let i = 0; i < 15; i++) { client.sendMessage(ch, enc(TWIST)); await sleep(100); }
  await sleep(800);
  const p1 = await truth();
  const dy = p1.y_mm - p0.y_mm, dx = p1.x_mm - p0.x_mm;
  if (!(dy > 15 && Math.abs(dx) < dy / 4)) fail(`the Twist drove (${dx.toFixed(1)}, ${dy.toFixed(1)}) mm, not forward`);
  const lease = Math.max(...t.seen.filter(s => s.lease != null).map(s => s.lease));
  if (!Number.isFinite(lease)) fail('no tick carried a lease');
  const late = t.seen.filter(s => s.t_s > lease && s.moving);
  if (late.length) fail(`${late.length} ticks drove after the lease ended at ${lease}`);
  const first = t.seen.find(s => s.t_s > lease);
  const after = first.t_s - lease;
  if (after > TICK_S + 0.004) fail(`the first tick after the lease came ${(after * 1e3).toFixed(1)} ms after it`);
  const info = state.statuses.find(s => /publish at 5 Hz/.test(s.message));
  if (!info) fail(`no status told the client about the lease: ${JSON.stringify(state.statuses)}`);
  console.log(`foxglove control: a Twist at 10 Hz drove ${dy.toFixed(1)} mm forward; stopped at the lease (first tick ${(after * 1e3).toFixed(1)} ms after it)`);

  // Parameters: the run defaults, validated as PUT /api/config.
  const got = await param(client, state, 'get', ['run.pos_kp', 'run.controller']);
  const kp = got.find(p => p.name === 'run.pos_kp');
  if (!kp || kp.value !== (await api('GET', '/api/config')).pos_kp) fail(`run.pos_kp read ${JSON.stringify(got)}`);
  await param(client, state, 'set', [{ name: 'run.pos_kp', value: 3.25 }]);
  if ((await api('GET', '/api/config')).pos_kp !== 3.25) fail('run.pos_kp = 3.25 did not reach /api/config');
  const before = state.statuses.length;
  await param(client, state, 'set', [{ name: 'run.pos_kp', value: 50 }]);
  const refusal = await waitFor('the refusal of pos_kp 50', () => state.statuses.slice(before).find(s => /pos_kp/.test(s.message)));
  if ((await api('GET', '/api/config')).pos_kp !== 3.25) fail('an out-of-range pos_kp changed /api/config');
  console.log(`foxglove control: run.pos_kp read ${kp.value}, set to 3.25 (GET /api/config agrees); 50 refused: "${refusal.message}"`);

  // The e-stop service stops a moving robot.
  const driving = setInterval(() => client.sendMessage(ch, enc(TWIST)), 100);
  await waitFor('the robot moving', () => t.seen.some(s => s.moving && s.t_s > lease + 0.2));
  const answer = await call(client, state, '/mwr/estop');
  clearInterval(driving);
  if (answer.success !== true) fail(`/mwr/estop answered ${JSON.stringify(answer)}`);
  const stoppedAt = Number(/at ([0-9.]+) s/.exec(answer.message)?.[1]);
  await sleep(300);
  const moving = t.seen.filter(s => s.t_s >= stoppedAt && s.moving);
  if (!Number.isFinite(stoppedAt) || moving.length) fail(`after the e-stop at ${stoppedAt}: ${moving.length} ticks drove`);
  if (!(await api('GET', '/api/status')).estop) fail('/api/status does not show the e-stop');
  const cleared = await call(client, state, '/mwr/estop_clear');
  if (cleared.success !== true || (await api('GET', '/api/status')).estop) fail(`/mwr/estop_clear: ${JSON.stringify(cleared)}`);
  const noRun = await call(client, state, '/mwr/stop_run');
  if (!/no run is running/.test(noRun.failure ?? '')) fail(`/mwr/stop_run without a run: ${JSON.stringify(noRun)}`);
  console.log(`foxglove control: /mwr/estop stopped the moving robot ("${answer.message}"), /mwr/estop_clear cleared it, /mwr/stop_run without a run: "${noRun.failure}"`);
  t.close();
  client.close();
}

async function off() {
  const { client, state } = await connect();
  const t = await ticks();
  const config = await api('GET', '/api/config');
  const ch = client.advertise({ topic: '/cmd_vel', encoding: 'json', schemaName: 'geometry_msgs/Twist' });
  const p0 = await truth();
  for (let i = 0; i < 10; i++) { client.sendMessage(ch, enc(TWIST)); await sleep(100); }
  await sleep(300);
  const p1 = await truth();
  const refused = state.statuses.filter(s => /--foxglove-control/.test(s.message));
  if (!refused.length) fail(`no status named --foxglove-control: ${JSON.stringify(state.statuses)}`);
  if (t.seen.some(s => s.moving) || Math.hypot(p1.x_mm - p0.x_mm, p1.y_mm - p0.y_mm) > 0.5) fail('the robot moved without --foxglove-control');
  await param(client, state, 'set', [{ name: 'run.pos_kp', value: 3.25 }]);
  if ((await api('GET', '/api/config')).pos_kp !== config.pos_kp) fail('a parameter was set without --foxglove-control');
  const e = await call(client, state, '/mwr/estop');
  if (!/--foxglove-control/.test(e.failure ?? '')) fail(`/mwr/estop without the flag: ${JSON.stringify(e)}`);
  if ((await api('GET', '/api/status')).estop) fail('the e-stop latched from a refused call');
  console.log(`foxglove control off: 10 Twists refused (${refused.length} statuses: "${refused[0].message.slice(0, 60)}…"), the robot did not move; a parameter write and /mwr/estop refused`);
  t.close();
  client.close();
}

setTimeout(() => fail('timed out after 120 s'), 120_000).unref();
(mode === 'on' ? on() : off()).then(() => process.exit(0), e => fail(e.stack || e));
