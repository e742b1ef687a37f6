// Runs Lichtblick's parseJsonSchema (compiled by tests/lichtblick_parser.sh
// from a Lichtblick checkout) on every dumped JSON channel: the schema must
// parse, and the dumped message must post-process with what it returned.
//   node lichtblick_parser.cjs PARSER.cjs DIR...
'use strict';
const fs = require('fs');
const path = require('path');

const [parserFile, ...dirs] = process.argv.slice(2);
const { parseJsonSchema } = require(path.resolve(parserFile));
let accepted = 0;
const rejected = [];
for (const dir of dirs) {
  for (const f of fs.readdirSync(dir).filter(n => n.endsWith('.schema.json')).sort()) {
    const channel = `${path.basename(dir)}/${f.replace('.schema.json', '')}`;
    const schema = JSON.parse(fs.readFileSync(path.join(dir, f), 'utf8'));
    try {
      const { datatypes, postprocessValue } = parseJsonSchema(schema, schema.title || 'mwr');
      const message = path.join(dir, f.replace('.schema.json', '.message.json'));
      postprocessValue(JSON.parse(fs.readFileSync(message, 'utf8')));
      console.log(`lichtblick parser: ok   ${channel} (${datatypes.size} datatypes, its message post-processed)`);
      accepted++;
    } catch (e) {
      console.log(`lichtblick parser: FAIL ${channel}: ${e.message}`);
      rejected.push(channel);
    }
  }
}
// The parser is strict where mwr's old schemas were not: a nullable field.
let strict = false;
try {
  parseJsonSchema({ type: 'object', properties: { t_s: { type: ['number', 'null'] } } }, 'probe');
} catch (e) {
  strict = true;
  console.log(`lichtblick parser: a nullable field is rejected, as it should be (${e.message})`);
}
if (!strict) rejected.push('(the parser accepted a nullable field: not the parser this check expects)');
console.log(`lichtblick parser: ${accepted} channels accepted, ${rejected.length} rejected`);
if (accepted === 0 || rejected.length) process.exit(1);
