// REST client and user-visible errors. Every failure ends up in words on
// screen: the API's own message when it sent one, else what went wrong.

const params = new URLSearchParams(location.search);
if (params.get('token')) localStorage.setItem('mwr-token', params.get('token'));
export const token = () => localStorage.getItem('mwr-token') || '';

export function alertUser(message, kind = 'error', ms = 8000) {
  const box = document.getElementById('alerts');
  const el = document.createElement('div');
  el.className = kind === 'error' ? 'alert' : 'alert info';
  el.textContent = message;
  const x = document.createElement('button');
  x.textContent = '×';
  x.setAttribute('aria-label', 'dismiss');
  x.onclick = () => el.remove();
  el.prepend(x);
  box.append(el);
  while (box.children.length > 4) box.firstChild.remove();
  if (ms) setTimeout(() => el.remove(), ms);
}

export class ApiError extends Error {
  constructor(status, message) { super(message); this.status = status; }
}

export async function api(method, path, body) {
  const headers = {};
  if (token()) headers.Authorization = `Bearer ${token()}`;
  let payload;
  if (body !== undefined) {
    headers['Content-Type'] = 'application/json';
    payload = typeof body === 'string' ? body : JSON.stringify(body);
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

/// Runs an action, showing any error to the user; returns its result or undefined.
export async function attempt(what, fn) {
  try {
    return await fn();
  } catch (e) {
    alertUser(`${what}: ${e.message}`);
    return undefined;
  }
}

export function wsUrl() {
  const proto = location.protocol === 'https:' ? 'wss' : 'ws';
  const t = token() ? `?token=${encodeURIComponent(token())}` : '';
  return `${proto}://${location.host}/api/ws${t}`;
}
