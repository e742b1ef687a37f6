// A run's recording as the dashboard apps open it: read with the MCAP
// project's own JavaScript reader (@mcap/core), every channel through the
// checks of tests/foxglove_channels.cjs — a JSON channel's schema through
// Lichtblick's parser rules and its first message decoded with it, a
// protobuf channel's first message decoded from the recorded descriptor.
// Every message of every JSON channel is then decoded, and the last
// recorded status — the run's outcome — must agree field for field with
// GET /api/status read after the run (tests/status_agree.cjs).
// Run by tests/mcap_reader.sh:  node mcap_channels.cjs FILE.mcap DUMP_DIR STATUS.json
'use strict';
const fs = require('fs');
const { McapStreamReader } = require('@mcap/core');
const { checkChannels } = require('./foxglove_channels.cjs');
const rules = require('./lichtblick_rules.cjs');
const status = require('./status_agree.cjs');

const [file, dumpDir, statusFile] = process.argv.slice(2);

function fail(why) {
  console.error(`mcap channels: FAIL: ${why}`);
  process.exit(1);
}

const reader = new McapStreamReader({ validateCrcs: true });
reader.append(fs.readFileSync(file));
const schemas = new Map();
const channels = new Map();
const first = new Map();
const all = new Map(); // channel id -> every message's bytes
for (let rec; (rec = reader.nextRecord());) {
  if (rec.type === 'Schema') schemas.set(rec.id, rec);
  else if (rec.type === 'Channel') channels.set(rec.id, rec);
  else if (rec.type === 'Message') {
    if (!first.has(rec.channelId)) first.set(rec.channelId, rec.data);
    if (!all.has(rec.channelId)) all.set(rec.channelId, []);
    all.get(rec.channelId).push(rec.data);
  }
}
if (!reader.done()) fail('the file does not end where an MCAP file ends');
const list = [...channels.values()].map(ch => {
  const s = schemas.get(ch.schemaId);
  if (!s) fail(`${ch.topic} has no schema`);
  return { topic: ch.topic, schemaName: s.name, schemaEncoding: s.encoding, schema: s.data, message: first.get(ch.id) };
});
const { results, definitions } = checkChannels(list, dumpDir);
for (const r of results) console.log(`mcap channels: ${r.ok ? 'ok  ' : 'FAIL'} ${r.topic} — ${r.how}`);
const rejected = results.filter(r => !r.ok);
if (rejected.length) fail(`${rejected.length} of ${results.length} recorded channels would be dropped by the apps`);
console.log(`mcap channels: all ${results.length} recorded channels parse and decode`);

let decoded = 0;
for (const ch of channels.values()) {
  const def = definitions[ch.topic];
  if (!def) continue;
  (all.get(ch.id) || []).forEach((data, i) => {
    try {
      rules.decode(def, JSON.parse(Buffer.from(data).toString()));
      decoded++;
    } catch (e) {
      fail(`${ch.topic} message ${i}: ${e.message}`);
    }
  });
}
console.log(`mcap channels: all ${decoded} messages of the JSON channels decode`);

const statusChannel = [...channels.values()].find(ch => ch.topic === '/mwr/status');
if (!statusChannel) fail('no /mwr/status channel');
const recorded = all.get(statusChannel.id) || [];
if (recorded.length === 0) fail('no status recorded');
const last = JSON.parse(Buffer.from(recorded[recorded.length - 1]).toString());
if (last.run.state === 'running') fail('the last recorded status shows the run still running');
const api = JSON.parse(fs.readFileSync(statusFile, 'utf8'));
const agree = status.differences(api, last);
if (agree.differences.length) fail(`/api/status and the recorded /mwr/status disagree:\n  ${agree.differences.join('\n  ')}`);
console.log(`mcap channels: the recording's last status (run ${last.run.id} ${last.run.state}) agrees with /api/status field for field (${agree.fields} fields)`);
