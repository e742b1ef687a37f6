// The daemon's status is declared once (src/status.rs); this checks that
// what a dashboard receives on /mwr/status — live from the Foxglove server,
// or recorded in a run's MCAP — is that same status: the same fields, field
// for field, as GET /api/status minus the API's own extras, and the same
// values for what does not change between the two reads (the run and its
// figures, the calibration, the bring-up, the e-stop, the faults, the
// link's phase and firmware). Used by tests/foxglove_client.cjs and
// tests/mcap_channels.cjs.
'use strict';

/// Fields only the HTTP API has: who is connected, the twin, the URLs.
const API_ONLY = ['ws_clients', 'foxglove_clients', 'sim', 'foxglove_url', 'foxglove_app_url'];
/// Parts that hold still while nothing runs.
const STABLE = ['run', 'calibration', 'doctor', 'estop', 'faults', 'link.state', 'link.firmware', 'mice.um_per_count'];

function fieldPaths(v, prefix, out) {
  if (v !== null && typeof v === 'object' && !Array.isArray(v)) {
    for (const [k, x] of Object.entries(v)) {
      const p = prefix ? `${prefix}.${k}` : k;
      out.add(p);
      fieldPaths(x, p, out);
    }
  } else if (Array.isArray(v)) {
    v.forEach(x => fieldPaths(x, `${prefix}[]`, out));
  }
  return out;
}

function at(v, path) {
  return path.split('.').reduce((o, k) => (o == null ? undefined : o[k]), v);
}

/// The differences between `api` (GET /api/status) and `published` (a
/// /mwr/status message), as lines; empty when they agree.
function differences(api, published) {
  const mine = { ...api };
  for (const k of API_ONLY) delete mine[k];
  const a = fieldPaths(mine, '', new Set());
  const b = fieldPaths(published, '', new Set());
  const out = [];
  for (const p of a) if (!b.has(p)) out.push(`${p}: in /api/status, not in /mwr/status`);
  for (const p of b) if (!a.has(p)) out.push(`${p}: in /mwr/status, not in /api/status`);
  for (const p of STABLE) {
    const [x, y] = [JSON.stringify(at(mine, p)), JSON.stringify(at(published, p))];
    if (x !== y) out.push(`${p}: ${x} in /api/status, ${y} in /mwr/status`);
  }
  return { differences: out, fields: a.size };
}

module.exports = { differences, API_ONLY };
