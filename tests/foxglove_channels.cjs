// Every channel as the dashboard apps take it, shared by the live check
// (tests/foxglove_client.cjs) and the recording check
// (tests/mcap_channels.cjs): a JSON channel's schema through the rules of
// Lichtblick's parser (tests/lichtblick_rules.cjs) and one of its messages
// decoded with the definition it gives; a protobuf channel's message
// decoded with protobufjs from the FileDescriptorSet the channel carries.
// Each channel's schema and first message are also written to `dumpDir`
// (under target/) for whoever wants to run another parser over them.
'use strict';
const fs = require('fs');
const path = require('path');
const protobuf = require('protobufjs');
const descriptor = require('protobufjs/ext/descriptor');
const rules = require('./lichtblick_rules.cjs');

/// `channels`: [{ topic, schemaName, schemaEncoding, schema: Uint8Array|string,
/// messageEncoding, message: Uint8Array }]. Returns { results, definitions }:
/// a line per channel, and each JSON channel's definition by topic.
function checkChannels(channels, dumpDir) {
  const results = [];
  const definitions = {};
  fs.mkdirSync(dumpDir, { recursive: true });
  for (const ch of channels) {
    const schemaBytes = typeof ch.schema === 'string' ? Buffer.from(ch.schema) : Buffer.from(ch.schema);
    const file = path.join(dumpDir, ch.topic.replace(/^\//, '').replace(/\//g, '.'));
    try {
      if (ch.schemaEncoding === 'jsonschema') {
        fs.writeFileSync(`${file}.schema.json`, schemaBytes);
        const def = rules.definition(JSON.parse(schemaBytes.toString()));
        definitions[ch.topic] = def;
        if (!ch.message) throw new Error('no message to decode');
        fs.writeFileSync(`${file}.message.json`, Buffer.from(ch.message));
        rules.decode(def, JSON.parse(Buffer.from(ch.message).toString()));
        results.push({ topic: ch.topic, ok: true, how: `${ch.schemaName}: schema parsed, a message decoded` });
      } else if (ch.schemaEncoding === 'protobuf') {
        const set = descriptor.FileDescriptorSet.decode(schemaBytes);
        const type = protobuf.Root.fromDescriptor(set).lookupType(ch.schemaName);
        if (!ch.message) throw new Error('no message to decode');
        const decoded = type.toObject(type.decode(Buffer.from(ch.message)), { defaults: false });
        if (Object.keys(decoded).length === 0) throw new Error('the message decoded to nothing');
        results.push({ topic: ch.topic, ok: true, how: `${ch.schemaName}: decoded with protobufjs (${Object.keys(decoded).join(', ')})` });
      } else {
        throw new Error(`schema encoding ${ch.schemaEncoding}`);
      }
    } catch (e) {
      results.push({ topic: ch.topic, ok: false, how: `${ch.schemaName}: ${e.message}` });
    }
  }
  return { results, definitions };
}

module.exports = { checkChannels };
