// The Drive tab: driving by hand over /api/teleop/ws, and go-to.
//
// Keys (W/S forward and back, A/D left and right, Q/E turn; shift slow),
// the on-screen pad and a gamepad (left stick to move, right stick to turn,
// button A held as the deadman) all set one command, sent every 50 ms while
// anything is held. Each command holds for the daemon's 250 ms lease, so a
// page that stops sending — closed, frozen, its socket lost — stops the
// robot within the lease; releasing, blurring the tab or losing the socket
// sends the stop at once. On the field, a right-click is "go here" (drag
// before releasing to set the heading at the target).

import { api, attempt, alertUser, wsUrl } from './api.js';
import { $, fmt } from './dom.js';

const SEND_MS = 50;
const SLOW = 0.25;
const STICK_DEADZONE = 0.12;
const KEYS = { KeyW: 'fwd', KeyS: 'back', KeyA: 'left', KeyD: 'right', KeyQ: 'ccw', KeyE: 'cw' };

export class DriveView {
  constructor(field) {
    this.field = field;
    this.active = false;
    this.held = new Set();   // keys and pad buttons held now
    this.slow = false;
    this.sending = false;    // a command other than zero was sent and not yet stopped
    this.ws = null;
    this.pad = null;         // the gamepad's command while its deadman is held
    this.padDeadman = false;
    this._bind();
    setInterval(() => this._tick(), SEND_MS);
  }

  speed() { return Number($('drive-speed').value); }
  turn() { return Number($('drive-turn').value); }

  /// The command everything held asks for now (robot frame: x right, y forward).
  command() {
    if (this.pad) return this.pad;
    const k = this.slow ? SLOW : 1, h = this.held;
    const axis = (plus, minus) => (h.has(plus) ? 1 : 0) - (h.has(minus) ? 1 : 0);
    return {
      vx_mm_s: axis('right', 'left') * this.speed() * k,
      vy_mm_s: axis('fwd', 'back') * this.speed() * k,
      omega_deg_s: axis('ccw', 'cw') * this.turn() * k,
    };
  }

  show(on) {
    this.active = on;
    if (!on) this.release('left the Drive tab');
  }

  /// Stops now: everything released, a zero command sent.
  release(why) {
    this.held.clear();
    this.pad = null;
    if (this.sending) {
      this.sending = false;
      this._send({ vx_mm_s: 0, vy_mm_s: 0, omega_deg_s: 0 });
      $('drive-state').textContent = `stopped (${why})`;
    }
  }

  _socket() {
    if (this.ws && this.ws.readyState <= WebSocket.OPEN) return this.ws;
    const ws = new WebSocket(wsUrl('/api/teleop/ws'));
    ws.onmessage = e => {
      let r;
      try { r = JSON.parse(e.data); } catch { return; }
      if (r.ok === false) {
        $('drive-state').textContent = `refused: ${r.error}`;
        if (this.sending) alertUser(`drive: ${r.error}`, 'error', 4000);
        this.held.clear();
        this.pad = null;
        this.sending = false;
      }
    };
    // The daemon stops the robot when the socket goes; say so, and let go.
    ws.onclose = () => { if (this.ws === ws) { this.ws = null; this.release('connection lost'); } };
    this.ws = ws;
    return ws;
  }

  _send(c) {
    const ws = this._socket();
    const msg = JSON.stringify(c);
    if (ws.readyState === WebSocket.OPEN) ws.send(msg);
    else ws.addEventListener('open', () => ws.send(msg), { once: true });
  }

  _tick() {
    this._pollPad();
    if (!this.active) return;
    const c = this.command();
    const moving = c.vx_mm_s || c.vy_mm_s || c.omega_deg_s;
    if (moving) {
      this.sending = true;
      this._send(c);
      $('drive-state').textContent = this.pad ? 'driving (gamepad)' : 'driving';
    } else if (this.sending) {
      this.release('released');
    }
  }

  _pollPad() {
    const pads = navigator.getGamepads ? [...navigator.getGamepads()].filter(p => p && p.connected) : [];
    const p = pads[0];
    $('drive-pad').textContent = p ? `gamepad: ${p.id} — hold A to drive` : 'no gamepad (press a button on one to connect it)';
    if (!p || !this.active) { this.pad = null; return; }
    const deadman = Boolean(p.buttons[0]?.pressed);
    if (!deadman) {
      if (this.padDeadman) { this.padDeadman = false; this.pad = null; this.release('gamepad released'); }
      return;
    }
    this.padDeadman = true;
    const a = i => { const v = p.axes[i] ?? 0; return Math.abs(v) < STICK_DEADZONE ? 0 : v; };
    // Sticks: left x right, left y down (so forward is −y); right x turns clockwise.
    this.pad = {
      vx_mm_s: a(0) * this.speed(),
      vy_mm_s: -a(1) * this.speed(),
      omega_deg_s: -a(2) * this.turn(),
    };
    if (!this.pad.vx_mm_s && !this.pad.vy_mm_s && !this.pad.omega_deg_s) this.pad = { vx_mm_s: 0, vy_mm_s: 0, omega_deg_s: 0 };
  }

  /// The status's teleop part: commanded and measured, drawn and written.
  status(t) {
    const c = t.commanded, m = t.measured;
    this.field.setVelocity(t.active ? c : null, t.active ? m : null);
    const v = x => x ? `${fmt(x.vx_mm_s, 0)}, ${fmt(x.vy_mm_s, 0)} mm/s, ${fmt(x.omega_deg_s, 0)}°/s` : '–';
    $('drive-cmd').textContent = v(c);
    $('drive-meas').textContent = v(m);
    if (!t.active && t.ended && !this.sending) $('drive-ended').textContent = `last session: ${t.ended}`;
  }

  /// A go-to (from the field's right-click or the buttons).
  async goto(body, label) {
    const r = await attempt(label, () => api('POST', '/api/goto', { ...body, controller: $('drive-controller').value || undefined }));
    if (r) $('drive-goto').textContent = `${label}: run ${r.id}`;
  }

  _bind() {
    const typing = () => ['INPUT', 'SELECT', 'TEXTAREA'].includes(document.activeElement?.tagName);
    document.addEventListener('keydown', e => {
      if (!this.active || typing() || e.ctrlKey || e.metaKey || e.altKey) return;
      this.slow = e.shiftKey;
      if (KEYS[e.code]) { e.preventDefault(); this.held.add(KEYS[e.code]); this._tick(); }
    });
    document.addEventListener('keyup', e => {
      this.slow = e.shiftKey;
      if (KEYS[e.code]) { this.held.delete(KEYS[e.code]); this._tick(); }
    });
    window.addEventListener('blur', () => this.release('the window lost focus'));
    document.addEventListener('visibilitychange', () => { if (document.hidden) this.release('the tab was hidden'); });
    window.addEventListener('pagehide', () => this.release('the page closed'));
    for (const b of document.querySelectorAll('#drive-pad-buttons button[data-move]')) {
      const move = b.dataset.move;
      const up = () => { this.held.delete(move); this._tick(); };
      b.addEventListener('pointerdown', e => { e.preventDefault(); b.setPointerCapture(e.pointerId); this.held.add(move); this._tick(); });
      b.addEventListener('pointerup', up);
      b.addEventListener('pointercancel', up);
      b.addEventListener('lostpointercapture', up);
    }
    $('drive-speed').oninput = () => { $('drive-speed-v').textContent = `${this.speed()} mm/s`; };
    $('drive-turn').oninput = () => { $('drive-turn-v').textContent = `${this.turn()}°/s`; };
    $('drive-stop').onclick = () => { this.release('stop pressed'); attempt('stop', () => api('POST', '/api/teleop/stop', {})); };
    $('drive-home').onclick = async () => {
      const r = await attempt('back to start', () => api('POST', '/api/goto/start', {}));
      if (r) $('drive-goto').textContent = `back to start: run ${r.id}`;
    };
    this.field.on('goto', (w, heading) => {
      const body = { x_mm: Math.round(w.x * 10) / 10, y_mm: Math.round(w.y * 10) / 10 };
      if (heading != null) body.heading_deg = heading;
      const label = `go to (${fmt(body.x_mm)}, ${fmt(body.y_mm)})${heading != null ? ` at ${heading}°` : ''}`;
      this.goto(body, label);
    });
  }
}
