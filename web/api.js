// REST client and user-visible errors. Every failure ends up in words on
// screen: the API's own message when it sent one, else what went wrong.

import { el } from './dom.js';

const params = new URLSearchParams(location.search);
if (params.get('token')) localStorage.setItem('mwr-token', params.get('token'));
export const token = () => localStorage.getItem('mwr-token') || '';

export function alertUser(message, kind = 'error', ms = 8000) {
  const box = document.getElementById('alerts');
  const x = el('button', { 'aria-label': 'dismiss' }, '×');
  const a = el('div', { class: kind === 'error' ? 'alert' : 'alert info' }, x, message);
  x.onclick = () => a.remove();
  box.append(a);
  while (box.children.length > 4) box.firstChild.remove();
  if (ms) setTimeout(() => a.remove(), ms);
}

export class ApiError extends Error {
  constructor(status, message) { super(message); this.status = status; }
}

/// A request to the daemon. Mutating requests always carry a JSON body
/// (`{}` when there is nothing to say).
export async function api(method, path, body) {
  const headers = {};
  if (token()) headers.Authorization = `Bearer ${token()}`;
  let payload;
  if (method !== 'GET' && method !== 'DELETE') {
    headers['Content-Type'] = 'application/json';
    payload = typeof body === 'string' ? body : JSON.stringify(body ?? {});
  }
  let res;
  try {
    res = await fetch(path, { method, headers, body: payload });
  } catch (e) {
    throw new ApiError(0, `cannot reach the daemon (${e.message})`);
  }
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = text; }
  if (!res.ok) {
    const why = data && data.error ? data.error : `${res.status} ${res.statusText}`;
    throw new ApiError(res.status, res.status === 401 ? `${why} — open the page with ?token=… to authenticate` : why);
  }
  return data;
}

/// A GET of anything that is not JSON (CSV, NDJSON, SVG), with the token:
/// images and download links cannot carry the header themselves.
export async function apiBlob(path) {
  const headers = token() ? { Authorization: `Bearer ${token()}` } : {};
  const r = await fetch(path, { headers });
  if (!r.ok) throw new ApiError(r.status, `${r.status} ${r.statusText}`);
  return r.blob();
}

export async function apiText(path) {
  return (await apiBlob(path)).text();
}

/// Saves a GET response as a file.
export async function download(path, filename) {
  const a = document.createElement('a');
  a.href = URL.createObjectURL(await apiBlob(path));
  a.download = filename;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}

/// Runs an action, showing any error to the user; returns its result or undefined.
export async function attempt(what, fn) {
  try {
    return await fn();
  } catch (e) {
    alertUser(`${what}: ${e.message}`);
    return undefined;
  }
}

export function wsUrl(path = '/api/ws') {
  const proto = location.protocol === 'https:' ? 'wss' : 'ws';
  const t = token() ? `?token=${encodeURIComponent(token())}` : '';
  return `${proto}://${location.host}${path}${t}`;
}
