// What the dashboard apps accept of a JSON channel, written for mwr's
// tests: Lichtblick (and the Foxglove app it forked from) turn a channel's
// JSON Schema into message definitions and drop the channel ("Failed to
// parse channel schema") when the schema has anything else. The rules below
// are the ones Lichtblick's own parser enforces — read from
// packages/mcap-support/src/parseJsonSchema.ts of lichtblick-suite/lichtblick
// (3845f41, 2026), reimplemented here in our own words because its code may
// not be copied into this repository — and were checked against that parser
// on every channel mwr publishes (the closing note of issue 20):
//
// - the root, and every nested object, is `"type": "object"` with `properties`;
// - a field is `boolean`, `string` (plain, or `contentEncoding: base64`),
//   `number`/`integer`, a nested `object`, or an `array` whose `items` is
//   one of those (never an array of arrays);
// - `oneOf` only as a set of numeric constants (an enum of numbers);
// - nothing else: no union of types (`["integer", "null"]`), no `null`, no
//   field without a `type` (`$ref`, `anyOf`, `{}`).
//
// `definition(schema)` returns the message definition the app would build
// (or throws with the app's kind of message); `decode(definition, value)`
// checks a message against it as the app's readers would use it.
'use strict';

const PRIMITIVE = { boolean: 'bool', string: 'string', number: 'float64', integer: 'float64' };

function fail(path, why) {
  throw new Error(`${path.join('.') || '(root)'}: ${why}`);
}

function objectDefinition(schema, path) {
  if (schema.type !== 'object') fail(path, `expected "type": "object", got ${JSON.stringify(schema.type)}`);
  if (schema.properties === null || typeof schema.properties !== 'object') fail(path, 'an object without "properties"');
  const fields = {};
  for (const [name, field] of Object.entries(schema.properties)) {
    fields[name] = fieldDefinition(field, path.concat(name));
  }
  return { kind: 'object', fields };
}

function fieldDefinition(field, path) {
  if (Array.isArray(field.oneOf)) {
    if (field.oneOf.every(a => typeof a.const === 'number')) return { kind: 'number' };
    fail(path, 'oneOf alternatives must have number values');
  }
  if (field.type in PRIMITIVE) {
    if (field.type === 'string' && field.contentEncoding !== undefined && field.contentEncoding !== 'base64') {
      fail(path, `unsupported contentEncoding ${JSON.stringify(field.contentEncoding)}`);
    }
    return { kind: field.type === 'integer' ? 'number' : field.type, base64: field.contentEncoding === 'base64' };
  }
  if (field.type === 'object') return objectDefinition(field, path);
  if (field.type === 'array') {
    const items = field.items;
    if (items === null || typeof items !== 'object') fail(path, 'an array without "items"');
    if (items.type in PRIMITIVE) {
      if (items.type === 'string' && items.contentEncoding !== undefined) {
        fail(path, `unsupported contentEncoding ${JSON.stringify(items.contentEncoding)} for array items`);
      }
      return { kind: 'array', items: { kind: items.type === 'integer' ? 'number' : items.type } };
    }
    if (items.type === 'object') return { kind: 'array', items: objectDefinition(items, path.concat('[]')) };
    fail(path, `unsupported type ${JSON.stringify(items.type)} for array items`);
  }
  fail(path, `unsupported type ${JSON.stringify(field.type)}`);
}

/// The message definition of a JSON channel's schema, or an Error naming
/// the first thing the apps reject.
function definition(schema) {
  return objectDefinition(schema, []);
}

/// Checks `value` against `def`: every field it carries is one the
/// definition has, of the kind it says (an absent field is fine: the apps
/// read it as undefined).
function decode(def, value, path = []) {
  switch (def.kind) {
    case 'object': {
      if (value === null || typeof value !== 'object' || Array.isArray(value)) fail(path, `expected an object, got ${JSON.stringify(value)}`);
      for (const [k, v] of Object.entries(value)) {
        if (!(k in def.fields)) fail(path.concat(k), 'a field the schema does not declare');
        decode(def.fields[k], v, path.concat(k));
      }
      return;
    }
    case 'array':
      if (!Array.isArray(value)) fail(path, `expected an array, got ${JSON.stringify(value)}`);
      value.forEach((v, i) => decode(def.items, v, path.concat(String(i))));
      return;
    case 'number':
      if (typeof value !== 'number') fail(path, `expected a number, got ${JSON.stringify(value)}`);
      return;
    case 'bool':
    case 'boolean':
      if (typeof value !== 'boolean') fail(path, `expected a boolean, got ${JSON.stringify(value)}`);
      return;
    case 'string':
      if (typeof value !== 'string') fail(path, `expected a string, got ${JSON.stringify(value)}`);
      return;
    default:
      fail(path, `unknown kind ${def.kind}`);
  }
}

/// The definition a message path (`/topic.field.sub[2]`) reaches, or an
/// Error: for checking a layout's plot and state paths against the schemas.
function resolvePath(defsByTopic, messagePath) {
  const m = /^(\/[^.]+)(.*)$/.exec(messagePath);
  if (!m) throw new Error(`${messagePath}: not a message path`);
  let def = defsByTopic[m[1]];
  if (!def) throw new Error(`${messagePath}: no channel ${m[1]}`);
  for (const part of m[2].match(/\.[A-Za-z_0-9]+|\[\d+\]/g) || []) {
    if (part.startsWith('[')) {
      if (def.kind !== 'array') throw new Error(`${messagePath}: ${part} indexes a ${def.kind}`);
      def = def.items;
    } else {
      const name = part.slice(1);
      if (def.kind !== 'object' || !(name in def.fields)) throw new Error(`${messagePath}: no field ${name}`);
      def = def.fields[name];
    }
  }
  return def;
}

module.exports = { definition, decode, resolvePath };
