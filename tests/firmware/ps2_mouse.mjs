// A PS/2 mouse at two GPIO pins of rp2040js, in the emulator's virtual time.
//
// Both lines are open-drain and pulled up: a line is low when the host
// (the firmware: its pin driven, output low) or the device pulls it. The
// device always makes the clock, here at 12.5 kHz (80 µs a bit; PS/2
// allows 10–16.7 kHz). It answers as a real mouse in remote mode does:
// Reset → FA, then AA 00 after its self-test; Set Remote Mode, Set
// Resolution (and its argument) → FA; Read Data → FA and the 3-byte packet
// of the motion since the last one; Resend → the last reply again.
import { GPIOPinState } from '../node/node_modules/rp2040js/dist/esm/index.js';

const HALF_US = 40;
const SELF_TEST_US = 400_000;
const BETWEEN_BYTES_US = 100;

export class Ps2Mouse {
  /** `log(text)` writes a line stamped with the emulator's virtual time. */
  constructor(sim, clockPin, dataPin, name, log = () => {}) {
    this.log = log;
    this.clock = sim.clock;
    this.pins = { clock: sim.rp2040.gpio[clockPin], data: sim.rp2040.gpio[dataPin] };
    this.name = name;
    this.dev = { clock: false, data: false }; // the device pulling low
    this.level = { clock: null, data: null };
    this.out = [];          // bytes to send
    this.last = [];         // the last reply, for Resend
    this.busy = false;      // clocking a byte either way
    this.argFor = null;     // a command waiting for its argument byte
    this.dx = 0; this.dy = 0;
    this.unplugged = false;
    this.garble = false;    // the next byte sent gets a wrong parity bit
    this.stats = { commands: 0, parityErrors: 0, aborted: 0, packets: 0, resends: 0, garbled: 0 };
    this.alarm = this.clock.createAlarm(() => this.step());
    this.steps = [];
    for (const p of Object.values(this.pins)) p.addListener(() => this.update());
    this.update(true);
  }

  hostLow(line) { return this.pins[line].value === GPIOPinState.Low; }
  line(line) { return !(this.dev[line] || this.hostLow(line)); }

  update(force = false) {
    for (const l of ['clock', 'data']) {
      const v = this.line(l);
      if (force || v !== this.level[l]) { this.level[l] = v; this.pins[l].setInputValue(v); }
    }
    if (this.unplugged) return;
    if (!this.busy && this.hostLow('data') && !this.hostLow('clock') && !this.pendingRx) {
      // Request to send: the host released the clock with data held low.
      this.pendingRx = true;
      this.run([[50, () => this.receive()]]);
    } else if (!this.busy && !this.hostLow('clock') && this.out.length && !this.steps.length) {
      this.run([[BETWEEN_BYTES_US, () => this.send()]]);
    }
  }

  // A list of [delay µs, action] done in virtual time, one after the other.
  run(steps, tag = '') {
    this.steps.push(...steps.map(([us, f]) => ({ us, f, tag })));
    if (!this.alarm.scheduled) this.next();
  }
  first(steps, tag) { this.steps.unshift(...steps.map(([us, f]) => ({ us, f, tag }))); }
  next() { if (this.steps.length && !this.alarm.scheduled) this.alarm.schedule(Math.max(1, this.steps[0].us * 1000)); }
  step() {
    this.alarm.scheduled = false; // rp2040js leaves it set while the callback runs
    if (!this.steps.length) return; // unplugged while a step was due
    const { f } = this.steps.shift();
    f();
    this.next();
  }

  pull(line, low) { this.dev[line] = low; this.update(); }

  /** Host → device: 11 clocks; data bits, parity and stop read while the clock is high. */
  receive() {
    this.pendingRx = false;
    if (!this.hostLow('data') || this.hostLow('clock')) return;
    this.busy = true;
    const bits = [];
    const s = [];
    for (let k = 1; k <= 11; k++) {
      s.push([0, () => { this.pull('clock', true); if (k === 11) this.pull('data', true); }]);
      s.push([HALF_US, () => this.pull('clock', false)]);
      s.push([HALF_US / 2, () => { if (k <= 10) bits.push(this.line('data') ? 1 : 0); }]);
      s.push([HALF_US / 2, () => { if (k === 11) { this.pull('data', false); this.busy = false; this.received(bits); } }]);
    }
    this.first(s, 'rx');
  }

  received(bits) {
    let byte = 0;
    for (let i = 0; i < 8; i++) byte |= bits[i] << i;
    const ones = bits.slice(0, 9).reduce((a, b) => a + b, 0);
    if (ones % 2 !== 1 || bits[9] !== 1) { this.stats.parityErrors++; this.reply([0xfe]); return; }
    this.stats.commands++;
    this.out = []; // a command cancels what was still to be sent
    if (this.argFor !== null) { this.argFor = null; this.reply([0xfa]); return; }
    switch (byte) {
      case 0xff: this.reply([0xfa]); this.run([[SELF_TEST_US, () => this.reply([0xaa, 0x00])]]); break;
      case 0xfe: this.stats.resends++; this.log(`${this.name} Resend received`); this.reply(this.last.length ? this.last : [0xfa], false); break;
      case 0xe8: case 0xf3: this.argFor = byte; this.reply([0xfa]); break;
      case 0xeb: this.reply([0xfa, ...this.packet()]); break;
      default: this.reply([0xfa]);
    }
  }

  reply(bytes, remember = true) {
    if (remember) this.last = bytes.slice(bytes[0] === 0xfa && bytes.length > 1 ? 1 : 0);
    this.out.push(...bytes);
    this.update();
  }

  packet() {
    const clamp = (v) => Math.max(-255, Math.min(255, v));
    const x = clamp(Math.trunc(this.dx)), y = clamp(Math.trunc(this.dy));
    this.dx -= x; this.dy -= y;
    this.stats.packets++;
    return [0x08 | (x < 0 ? 0x10 : 0) | (y < 0 ? 0x20 : 0), x & 0xff, y & 0xff];
  }

  /** Device → host: start, 8 data bits LSB first, odd parity, stop; abandoned if the host inhibits. */
  send() {
    if (this.busy || !this.out.length) return;
    if (this.hostLow('clock') || this.hostLow('data')) return; // inhibited or a command coming
    this.busy = true;
    const byte = this.out[0];
    const bits = [0];
    let ones = 0;
    for (let i = 0; i < 8; i++) { const b = (byte >> i) & 1; bits.push(b); ones += b; }
    // A garbled byte counts once it has reached the host whole: a frame the
    // host inhibits is sent again, still garbled.
    const garbled = this.garble;
    bits.push((ones % 2 ? 0 : 1) ^ (garbled ? 1 : 0), 1);
    const s = [];
    bits.forEach((b, k) => {
      s.push([0, () => { if (this.hostLow('clock')) { this.abort(); } else this.pull('data', !b); }]);
      s.push([HALF_US / 2, () => this.busy && this.pull('clock', true)]);
      s.push([HALF_US, () => this.busy && this.pull('clock', false)]);
      s.push([HALF_US / 2, () => {
        if (this.busy && k === 10) {
          this.pull('data', false); this.busy = false; this.out.shift();
          if (garbled) { this.garble = false; this.stats.garbled++; this.log(`${this.name} garbled byte delivered`); }
          this.update();
        }
      }]);
    });
    this.first(s, 'tx');
  }

  abort() {
    this.stats.aborted++;
    this.busy = false;
    this.steps = this.steps.filter((x) => x.tag !== 'tx');
    this.dev = { clock: false, data: false };
    this.update();
  }

  /** The cable: unplugged, both lines float high and nothing answers; plugged
   *  in again, the mouse powers up — its self-test, then AA 00 — as a
   *  hot-plugged PS/2 mouse does. */
  plug(on) {
    if (on === !this.unplugged) return;
    this.unplugged = !on;
    this.steps = []; this.out = []; this.busy = false; this.pendingRx = false; this.argFor = null;
    this.dev = { clock: false, data: false };
    this.dx = 0; this.dy = 0;
    this.update();
    if (on) this.run([[SELF_TEST_US, () => this.reply([0xaa, 0x00])]]);
  }

  /** The next byte this mouse sends reaches the host with a wrong parity bit. */
  garbleNext() { this.garble = true; }

  /** Motion to report, in counts (x, y as the mouse sees them). */
  move(dx, dy) { this.dx += dx; this.dy += dy; }
}
