// The Foxglove server as the dashboard apps see it: Foxglove's own client
// @foxglove/ws-protocol (over the `ws` package) subscribes to every
// channel; each JSON channel's schema goes through Lichtblick's parser
// rules and one of its messages is decoded with the definition, each
// protobuf channel's message is decoded with protobufjs from its
// advertised descriptor (tests/foxglove_channels.cjs). During a run it
// counts one /mwr/tick message per tick of the run (against the run's own
// telemetry rows, not the clock), and checks that the poses match /api/ws.
// Run by tests/foxglove_client.sh:
//   node foxglove_client.cjs ws://127.0.0.1:PORT http://127.0.0.1:PORT DUMP_DIR
'use strict';
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const WebSocket = require('ws');
const protobuf = require('protobufjs');
const descriptor = require('protobufjs/ext/descriptor');
const { checkChannels } = require('./foxglove_channels.cjs');
const layout = require('./foxglove_layout.cjs');
const status = require('./status_agree.cjs');

const [foxgloveUrl, httpUrl, dumpDir] = process.argv.slice(2);
const wsUrl = httpUrl.replace(/^http/, 'ws') + '/api/ws';

const EXPECTED = {
  '/mwr/pose': ['foxglove.PoseInFrame', 'protobuf'],
  '/tf': ['foxglove.FrameTransform', 'protobuf'],
  '/mwr/scene/robot': ['foxglove.SceneUpdate', 'protobuf'],
  '/mwr/scene/path': ['foxglove.SceneUpdate', 'protobuf'],
  '/mwr/scene/trail': ['foxglove.SceneUpdate', 'protobuf'],
  '/mwr/scene/reference': ['foxglove.SceneUpdate', 'protobuf'],
  '/mwr/tick': ['mwr.Tick', 'jsonschema'],
  '/mwr/status': ['mwr.Status', 'jsonschema'],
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

/// A client offering only `protocols`: resolves with the subprotocol the
/// server answered and the first advertisement, or the refusal's status
/// and body.
function tryProtocols(protocols) {
  return new Promise(resolve => {
    const sock = new WebSocket(foxgloveUrl, protocols);
    sock.on('unexpected-response', (req, res) => {
      let body = '';
      res.on('data', d => (body += d));
      res.on('end', () => resolve({ refused: res.statusCode, body }));
    });
    const client = new FoxgloveClient({ ws: sock });
    client.on('advertise', list => {
      resolve({ protocol: sock.protocol, topics: list.map(c => c.topic) });
      client.close();
    });
    client.on('error', () => {});
  });
}

async function main() {
  setTimeout(() => fail('timed out after 180 s'), 180_000).unref();
  // The protocol's old name — what @foxglove/ws-protocol 0.8 and Lichtblick
  // before 1.21 offer — is served; a name no app uses is refused with a
  // body that says which apps connect.
  const old = await tryProtocols([FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
  if (old.protocol !== 'foxglove.websocket.v1' || !old.topics.includes('/mwr/tick')) {
    fail(`a client offering ${FoxgloveClient.SUPPORTED_SUBPROTOCOL} got ${JSON.stringify(old)}`);
  }
  const bogus = await tryProtocols(['foxglove.websocket.v0']);
  if (bogus.refused !== 400 || !/Lichtblick 1\.21/.test(bogus.body) || !/foxglove\.websocket\.v0/.test(bogus.body)) {
    fail(`a client offering foxglove.websocket.v0 got ${JSON.stringify(bogus)}`);
  }
  console.log(`foxglove client: offering ${FoxgloveClient.SUPPORTED_SUBPROTOCOL} (the old name) works: ${old.topics.length} channels; ` +
    `offering foxglove.websocket.v0 is refused: ${bogus.refused} "${bogus.body.trim().slice(0, 90)}…"`);

  // The SDK server speaks `foxglove.sdk.v1` (the same protocol as
  // `foxglove.websocket.v1`, renamed); FoxgloveClient uses whatever
  // subprotocol its socket negotiated.
  const client = new FoxgloveClient({ ws: new WebSocket(foxgloveUrl, ['foxglove.sdk.v1']) });
  const channels = new Map(); // topic -> advertised channel
  const subs = new Map(); // subscription id -> topic
  const first = new Map(); // topic -> first message's bytes
  let lastStatus = null; // the latest /mwr/status
  let runningStatus = null; // one while the run drove (more fields)
  const runTicks = new Map(); // run_id -> /mwr/tick messages
  const fxPoses = []; // [receivedAtMs, x_mm, y_mm]
  let poseType = null;
  client.on('error', e => fail(`client error: ${e}`));
  client.on('advertise', list => {
    for (const ch of list) {
      if (channels.has(ch.topic)) continue;
      channels.set(ch.topic, ch);
      subs.set(client.subscribe(ch.id), ch.topic);
      if (ch.topic === '/mwr/pose') {
        const set = descriptor.FileDescriptorSet.decode(Buffer.from(ch.schema, 'base64'));
        poseType = protobuf.Root.fromDescriptor(set).lookupType(ch.schemaName);
      }
    }
  });
  client.on('message', ({ subscriptionId, data }) => {
    const topic = subs.get(subscriptionId);
    const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
    if (!first.has(topic)) first.set(topic, Buffer.from(bytes));
    if (topic === '/mwr/status') {
      lastStatus = JSON.parse(Buffer.from(bytes).toString());
      if (lastStatus.run.state === 'running') runningStatus = lastStatus;
    } else if (topic === '/mwr/tick') {
      const t = JSON.parse(Buffer.from(bytes).toString());
      if (t.run_id != null) runTicks.set(t.run_id, (runTicks.get(t.run_id) || 0) + 1);
    } else if (topic === '/mwr/pose') {
      const m = poseType.decode(bytes);
      const frame = m.frame_id ?? m.frameId;
      if (frame !== 'world') fail(`pose in frame ${frame}`);
      fxPoses.push([Date.now(), m.pose.position.x * 1000, m.pose.position.y * 1000]);
    }
  });

  const wsPoses = []; // [receivedAtMs, runId, x_mm, y_mm]
  const ws = new WebSocket(wsUrl);
  ws.on('message', raw => {
    const t = JSON.parse(raw.toString());
    wsPoses.push([Date.now(), t.run_id, t.x_mm, t.y_mm]);
  });
  await new Promise((ok, bad) => { ws.on('open', ok); ws.on('error', bad); });

  for (let i = 0; i < 100 && channels.size < Object.keys(EXPECTED).length; i++) await sleep(50);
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
  // The status as /api/status serves it and as /mwr/status publishes it,
  // once the run has ended and nothing moves.
  await sleep(1000);
  const apiStatus = await api('GET', '/api/status');
  const published = lastStatus;
  client.close();
  ws.close();
  if (!published) fail('no /mwr/status message');
  if (published.run.id !== run.id || published.run.state !== 'completed') {
    fail(`/mwr/status shows run ${published.run.id} ${published.run.state}, expected ${run.id} completed`);
  }
  const agree = status.differences(apiStatus, published);
  if (agree.differences.length) fail(`/api/status and /mwr/status disagree:\n  ${agree.differences.join('\n  ')}`);
  const stored = await api('GET', `/api/runs/${run.id}`);
  if (JSON.stringify(published.run.metrics) !== JSON.stringify(stored.metrics)) {
    fail(`/mwr/status metrics ${JSON.stringify(published.run.metrics)} differ from the stored run's ${JSON.stringify(stored.metrics)}`);
  }
  console.log(`foxglove client: /api/status and /mwr/status agree field for field (${agree.fields} fields; the run's final metrics as stored)`);

  // Every channel as the apps parse it: schemas from the advertisement
  // (base64 for binary encodings), the first message received.
  const { results, definitions } = checkChannels([...channels.values()].map(ch => ({
    topic: ch.topic,
    schemaName: ch.schemaName,
    schemaEncoding: ch.schemaEncoding,
    schema: ch.schemaEncoding === 'protobuf' ? Buffer.from(ch.schema, 'base64') : ch.schema,
    message: first.get(ch.topic),
  })), dumpDir);
  for (const r of results) console.log(`foxglove client: ${r.ok ? 'ok  ' : 'FAIL'} ${r.topic} — ${r.how}`);
  const rejected = results.filter(r => !r.ok);
  if (rejected.length) fail(`${rejected.length} of ${results.length} channels would be dropped by the apps`);
  // The statuses with the most fields decode too: the run's, and its end.
  const rules = require('./lichtblick_rules.cjs');
  for (const [what, m] of [['while running', runningStatus], ['after the run', published]]) {
    if (!m) fail(`no /mwr/status ${what}`);
    try {
      rules.decode(definitions['/mwr/status'], m);
    } catch (e) {
      fail(`/mwr/status ${what}: ${e.message}`);
    }
  }
  try {
    for (const line of layout.checkFile('dashboards/mwr.foxglove-layout.json', definitions, new Set(channels.keys()))) {
      console.log(`foxglove client: layout: ${line}`);
    }
  } catch (e) {
    fail(`layout: ${e.message}`);
  }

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
  // Every tick of the run reached this client: one per telemetry row.
  const ticks = runTicks.get(run.id) || 0;
  console.log(`foxglove client: ${ticks} /mwr/tick messages of run ${run.id} for its ${rows} telemetry rows; ` +
    `${fx.length} poses while it ran, largest distance to an /api/ws pose ${worst.toExponential(2)} mm`);
  if (ticks !== rows) fail(`${ticks} ticks of run ${run.id} received, ${rows} recorded`);
  if (fx.length === 0) fail('no Foxglove pose while the run ran');
  if (worst > 0.01) fail(`a Foxglove pose is ${worst} mm from every /api/ws pose`);
  console.log('foxglove client: OK');
  process.exit(0);
}

main().catch(e => fail(e.stack || e));
