// The Foxglove server as Foxglove's own client sees it: @foxglove/ws-protocol
// (over the `ws` package), decoding with protobufjs from the schemas the
// server advertises. Run by tests/foxglove_client.sh:
//   node foxglove_client.cjs ws://127.0.0.1:PORT http://127.0.0.1:PORT
// Checks: the advertised topics and schemas; during a run, one /mwr/error
// message per tick of the run (counted against the run's own telemetry
// rows, not against the clock) and poses that each match a pose /api/ws
// sent within 0.01 mm.
'use strict';
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const WebSocket = require('ws');
const protobuf = require('protobufjs');
const descriptor = require('protobufjs/ext/descriptor');

const [foxgloveUrl, httpUrl] = process.argv.slice(2);
const wsUrl = httpUrl.replace(/^http/, 'ws') + '/api/ws';

const EXPECTED = {
  '/mwr/pose': ['foxglove.PoseInFrame', 'protobuf'],
  '/tf': ['foxglove.FrameTransform', 'protobuf'],
  '/mwr/scene/robot': ['foxglove.SceneUpdate', 'protobuf'],
  '/mwr/scene/path': ['foxglove.SceneUpdate', 'protobuf'],
  '/mwr/scene/trail': ['foxglove.SceneUpdate', 'protobuf'],
  '/mwr/scene/reference': ['foxglove.SceneUpdate', 'protobuf'],
  '/mwr/error': ['mwr.Error', 'jsonschema'],
  '/mwr/wheels': ['mwr.Wheels', 'jsonschema'],
  '/mwr/mice': ['mwr.Mice', 'jsonschema'],
  '/mwr/link': ['mwr.Link', 'jsonschema'],
  '/mwr/loop': ['mwr.Loop', 'jsonschema'],
  '/mwr/run': ['mwr.RunState', 'jsonschema'],
};

function fail(why) {
  console.error(`foxglove client: FAIL: ${why}`);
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

const sleep = ms => new Promise(r => setTimeout(r, ms));

async function main() {
  setTimeout(() => fail('timed out after 120 s'), 120_000).unref();
  // The SDK server speaks `foxglove.sdk.v1` (the same protocol as
  // `foxglove.websocket.v1`, renamed); FoxgloveClient uses whatever
  // subprotocol its socket negotiated.
  const client = new FoxgloveClient({ ws: new WebSocket(foxgloveUrl, ['foxglove.sdk.v1']) });
  const channels = new Map();
  let poseType = null;
  let poseSub = null;
  let errorSub = null;
  const errorRuns = new Map(); // run_id -> /mwr/error messages
  const fxPoses = []; // [receivedAtMs, x_mm, y_mm]
  client.on('error', e => fail(`client error: ${e}`));
  client.on('advertise', list => {
    for (const ch of list) channels.set(ch.topic, ch);
    const pose = channels.get('/mwr/pose');
    if (pose && poseSub === null) {
      const set = descriptor.FileDescriptorSet.decode(Buffer.from(pose.schema, 'base64'));
      poseType = protobuf.Root.fromDescriptor(set).lookupType(pose.schemaName);
      poseSub = client.subscribe(pose.id);
    }
    const error = channels.get('/mwr/error');
    if (error && errorSub === null) errorSub = client.subscribe(error.id);
  });
  client.on('message', ({ subscriptionId, data }) => {
    if (subscriptionId === errorSub) {
      const e = JSON.parse(Buffer.from(data.buffer, data.byteOffset, data.byteLength).toString());
      if (e.run_id != null) errorRuns.set(e.run_id, (errorRuns.get(e.run_id) || 0) + 1);
      return;
    }
    if (subscriptionId !== poseSub) return;
    const m = poseType.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
    const frame = m.frame_id ?? m.frameId;
    if (frame !== 'world') fail(`pose in frame ${frame}`);
    fxPoses.push([Date.now(), m.pose.position.x * 1000, m.pose.position.y * 1000]);
  });

  const wsPoses = []; // [receivedAtMs, runId, x_mm, y_mm]
  const ws = new WebSocket(wsUrl);
  ws.on('message', raw => {
    const t = JSON.parse(raw.toString());
    wsPoses.push([Date.now(), t.run_id, t.pose.x_mm, t.pose.y_mm]);
  });
  await new Promise((ok, bad) => { ws.on('open', ok); ws.on('error', bad); });

  for (let i = 0; i < 100 && (channels.size < Object.keys(EXPECTED).length || poseSub === null || errorSub === null); i++) await sleep(50);
  for (const [topic, [schema, encoding]] of Object.entries(EXPECTED)) {
    const ch = channels.get(topic);
    if (!ch) fail(`${topic} not advertised (got ${[...channels.keys()].join(', ')})`);
    if (ch.schemaName !== schema || ch.schemaEncoding !== encoding) {
      fail(`${topic}: schema ${ch.schemaName} (${ch.schemaEncoding}), expected ${schema} (${encoding})`);
    }
  }
  console.log(`foxglove client: ${channels.size} channels advertised with their schemas`);

  const path = await api('POST', '/api/paths', { name: 'fx line', preset: { kind: 'line', alpha0_deg: 30, length_mm: 150 } });
  const run = await api('POST', '/api/runs', { path_id: path.id, speed_mm_s: 30 });
  for (;;) {
    await sleep(200);
    const r = await api('GET', `/api/runs/${run.id}`);
    if (r.state !== 'running') {
      if (r.state !== 'completed') fail(`run ${run.id} ${r.state}: ${r.reason}`);
      break;
    }
  }
  await sleep(500);
  client.close();
  ws.close();
  const telemetry = await (await fetch(`${httpUrl}/api/runs/${run.id}/telemetry?format=ndjson`)).text();
  const rows = telemetry.split('\n').filter(Boolean).length;

  const during = wsPoses.filter(p => p[1] === run.id);
  if (during.length === 0) fail('no /api/ws message carried the run');
  const [t0, t1] = [during[0][0], during[during.length - 1][0]];
  const fx = fxPoses.filter(p => p[0] >= t0 && p[0] <= t1);
  // Each Foxglove pose is one of the poses /api/ws sent (same tick).
  let worst = 0;
  for (const [, x, y] of fx) {
    let best = Infinity;
    for (const [, , wx, wy] of wsPoses) best = Math.min(best, Math.hypot(x - wx, y - wy));
    worst = Math.max(worst, best);
  }
  // Every tick of the run reached this client: the run's telemetry rows,
  // and the tick that ended it.
  const ticks = errorRuns.get(run.id) || 0;
  console.log(`foxglove client: ${ticks} /mwr/error messages of run ${run.id} for its ${rows} telemetry rows; ` +
    `${fx.length} poses while it ran, largest distance to an /api/ws pose ${worst.toExponential(2)} mm`);
  if (ticks < rows || ticks > rows + 1) fail(`${ticks} ticks of run ${run.id} received, ${rows} recorded`);
  if (fx.length === 0) fail('no Foxglove pose while the run ran');
  if (worst > 0.01) fail(`a Foxglove pose is ${worst} mm from every /api/ws pose`);
  console.log('foxglove client: OK');
  process.exit(0);
}

main().catch(e => fail(e.stack || e));
