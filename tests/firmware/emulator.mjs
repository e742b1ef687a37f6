// The RP2040 firmware in rp2040js, its UART0 on this process's stdin/stdout
// and its world emulated at the pins.
//
// Usage: node emulator.mjs FIRMWARE.elf   (environment below)
//
// Boot: the release ELF's loadable segments go into the emulated flash and
// the core starts from the vector table after boot2 (0x10000100), as boot2
// would leave it: rp2040js maps the flash directly, so boot2's XIP set-up
// has nothing to do, and the firmware is built without rp2040-hal's ROM
// intrinsics, so no bootrom is needed (the B1 bootrom's float library is
// licensed for use on an RP2040 only).
//
// The world, where the board's wires are (PINS, JSON; default the
// README's table): two PS/2 mice (`ps2_mouse.mjs`) on their clock/data
// pins; each motor channel's magnitude read from the PWM slice of its pin
// and its direction from its DIR pin; the battery on ADC0 through the
// 100 kΩ / 22 kΩ divider (BATTERY_MV). With PLANT (a command, e.g.
// `mwr sim --plant`), the duties drive the twin's plant one physics step at
// a time and the mice report what its mice counted; every 10 ms a line
// goes to TRUTH_OUT: `t_ms x_mm y_mm heading_deg x1 y1 x2 y2 d1 d2 d3 d4`
// (the true pose, the mice's counts, the four duties).
//
// Time: the emulator runs in virtual time, skipping the core's WFI sleeps,
// paced to the wall clock (never ahead of it; FREE_RUN=1: as fast as it
// can). Bytes from stdin reach UART0 at 115200 baud of virtual time.
//
// Faults, by a line written to the file CONTROL (read every 10 ms, then
// removed): `hang` (the main loop stops: a branch-to-self where the core is,
// so the hardware watchdog must reset the chip), `unplug N` / `plug N`
// (mouse N's cable), `garble N` (mouse N's next byte has a wrong parity bit).
//
// On stderr, lines starting `rp2040js:` — a report every 5 s
// (virtual_per_wall), every change of the motor duties and of the LED
// (LOG_PWM=1), every reset and fault.
import { readFileSync, openSync, closeSync, writeSync, readSync, existsSync, unlinkSync, mkdtempSync } from 'node:fs';
import { execFileSync, spawn } from 'node:child_process';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { Simulator, ConsoleLogger, LogLevel } from '../node/node_modules/rp2040js/dist/esm/index.js';
import { Ps2Mouse } from './ps2_mouse.mjs';

const UART_BYTE_NS = 10 / 115200 * 1e9;
const CHUNK_NS = 100_000; // 0.1 ms of virtual time between looks at the world
const CYCLE_NS = 8;       // 125 MHz
const FREE_RUN = !!process.env.FREE_RUN;
const PINS = JSON.parse(process.env.PINS || '{"pwm":[2,4,6,8],"dir":[3,5,7,9],"mice":[[10,11],[12,13]],"adc":26,"led":25}');
const log = (s) => console.error(`rp2040js: t ${(sim.clock.nanos / 1e6).toFixed(2)} ms ${s}`);

function loadElf(path) {
  const elf = readFileSync(path);
  const dv = new DataView(elf.buffer, elf.byteOffset, elf.byteLength);
  if (dv.getUint32(0, false) !== 0x7f454c46) throw new Error(`${path}: not an ELF file`);
  const phoff = dv.getUint32(28, true), phentsize = dv.getUint16(42, true), phnum = dv.getUint16(44, true);
  const image = new Uint8Array(2 * 1024 * 1024).fill(0xff);
  let bytes = 0;
  for (let i = 0; i < phnum; i++) {
    const o = phoff + i * phentsize;
    const type = dv.getUint32(o, true), off = dv.getUint32(o + 4, true);
    const paddr = dv.getUint32(o + 12, true), filesz = dv.getUint32(o + 16, true);
    if (type === 1 && filesz > 0 && paddr >= 0x10000000 && paddr + filesz <= 0x10200000) {
      image.set(elf.subarray(off, off + filesz), paddr - 0x10000000);
      bytes += filesz;
    }
  }
  return { image, bytes };
}

const sim = new Simulator();
const mcu = sim.rp2040;
mcu.logger = new ConsoleLogger(LogLevel.Error);
const { image, bytes: flashed } = loadElf(process.argv[2]);
let resets = 0;
// rp2040js's core reset sets only SP and PC; a chip reset also leaves
// thread mode, clears PRIMASK, the NVIC and a pending WFI.
function boot() {
  mcu.flash.set(image);
  Object.assign(mcu.core, {
    waiting: false, PM: false, IPSR: 0, currentMode: 0, SPSEL: 0, nPRIV: false, eventRegistered: false,
    pendingInterrupts: 0, enabledInterrupts: 0, interruptPriorities: [0xffffffff, 0, 0, 0],
    pendingNMI: false, pendingPendSV: false, pendingSVCall: false, pendingSystick: false,
    interruptsUpdated: false, SHPR2: 0, SHPR3: 0, VTOR: 0x10000100,
  });
  mcu.core.reset();
}
boot();
// A watchdog reset, as the chip's (PSM: everything but the oscillators):
// every pin back to no function (its output off: the H-bridges' inputs read
// low through their pull-downs), the PWM slices off, the core from the
// flash image's vector table.
const watchdog = mcu.peripherals[0x40058];
watchdog.onWatchdogTrigger = () => {
  resets++;
  log(`watchdog reset ${resets} (motors ${motors().join(' ')} before it)`);
  for (const pin of mcu.gpio) pin.ctrl = 0x1f;
  mcu.pwm.reset();
  watchdog.enable = watchdog.timer.enable = watchdog.alarm.enable = false;
  boot();
  if (process.env.LOG_PWM) watchMotors();
};

const mice = PINS.mice.map(([clk, dat], i) => new Ps2Mouse(sim, clk, dat, `mouse ${i + 1}`, log));
const batteryMv = Number(process.env.BATTERY_MV || 11800);
mcu.adc.channelValues[PINS.adc - 26] = Math.round(batteryMv * 22 / 122 / 3300 * 4095);

// Channel c's duty: its PWM pin's slice ((pin / 2) mod 8) and output (A on
// even pins, B on odd), as 0..255 of the slice's period, signed by its DIR pin.
function motors() {
  return PINS.pwm.map((pin, c) => {
    const slice = mcu.pwm.channels[(pin >> 1) & 7];
    const cc = pin & 1 ? slice.cc >>> 16 : slice.cc & 0xffff;
    const on = (slice.csr & 1) === 1 && mcu.gpio[pin].functionSelect === 4;
    const duty = on ? Math.min(255, Math.round(cc / (slice.top + 1) * 255)) : 0;
    return mcu.gpio[PINS.dir[c]].outputValue ? -duty : duty;
  });
}

// The plant, one line each way per physics step, over two FIFOs read and
// written synchronously: the emulator waits for the world as a chip would
// not have to, so the plant never lags the firmware.
let plant = null;
if (process.env.PLANT) {
  const dir = mkdtempSync(join(tmpdir(), 'mwr-plant-'));
  execFileSync('mkfifo', [join(dir, 'in'), join(dir, 'out')]);
  // Each side opens its own end: the plant only reads its input, so when
  // this process dies the plant reads the end of it and exits.
  const toPlant = openSync(join(dir, 'in'), 'r+'), fromPlant = openSync(join(dir, 'out'), 'r+');
  const plantIn = openSync(join(dir, 'in'), 'r'), plantOut = openSync(join(dir, 'out'), 'w');
  const child = spawn('sh', ['-c', `exec ${process.env.PLANT}`], { stdio: [plantIn, plantOut, 'inherit'] });
  closeSync(plantIn);
  closeSync(plantOut);
  child.on('exit', (code) => { console.error(`rp2040js: the plant exited (${code})`); process.exit(3); });
  // Killed, this process closes its end of the FIFOs and the plant reads
  // the end of its input; on a normal exit it is ended here.
  process.on('exit', () => child.kill());
  const buf = Buffer.alloc(256);
  let pending = '';
  const readLine = () => {
    while (!pending.includes('\n')) pending += buf.toString('latin1', 0, readSync(fromPlant, buf));
    const i = pending.indexOf('\n');
    const line = pending.slice(0, i);
    pending = pending.slice(i + 1);
    return line;
  };
  const header = readLine().split(' ');
  if (header[0] !== 'mwr-plant') throw new Error(`the plant said ${header.join(' ')}`);
  plant = { stepNs: Number(header[2]) * 1000, nextNs: 0, last: [0, 0, 0, 0], truth: null, readLine, toPlant };
  plant.truth = process.env.TRUTH_OUT ? openSync(process.env.TRUTH_OUT, 'w') : null;
}
let nextTruthNs = 0;
function stepPlant() {
  writeSync(plant.toPlant, motors().join(' ') + '\n');
  const v = plant.readLine().split(' ').map(Number);
  mice[0].move(v[0] - plant.last[0], v[1] - plant.last[1]);
  mice[1].move(v[2] - plant.last[2], v[3] - plant.last[3]);
  plant.last = v.slice(0, 4);
  if (plant.truth !== null && sim.clock.nanos >= nextTruthNs) {
    writeSync(plant.truth, `${(sim.clock.nanos / 1e6).toFixed(1)} ${v[4]} ${v[5]} ${v[6]} ${v.slice(0, 4).join(' ')} ${motors().join(' ')}\n`);
    nextTruthNs += 10e6;
  }
}

let lastMotors = '';
let lastLed = null;
let lastRxNs = 0;
function watchMotors() {
  const m = motors().join(' ');
  if (m !== lastMotors) {
    log(`motors ${m} (last byte in at ${(lastRxNs / 1e6).toFixed(2)} ms)`);
    lastMotors = m;
  }
  const led = mcu.gpio[PINS.led].outputValue;
  if (led !== lastLed) {
    log(`led ${led ? 'on' : 'off'}`);
    lastLed = led;
  }
}

function control() {
  const file = process.env.CONTROL;
  if (!file || !existsSync(file)) return;
  const lines = readFileSync(file, 'utf8').split('\n').filter((l) => l.trim());
  unlinkSync(file);
  for (const line of lines) {
    const [what, n] = line.trim().split(/\s+/);
    const mouse = mice[Number(n) - 1];
    if (what === 'hang') {
      const pc = mcu.core.PC & ~1;
      mcu.flash[pc - 0x10000000] = 0xfe; mcu.flash[pc - 0x10000000 + 1] = 0xe7; // b .
    } else if (what === 'unplug' && mouse) mouse.plug(false);
    else if (what === 'plug' && mouse) mouse.plug(true);
    else if (what === 'garble' && mouse) mouse.garbleNext();
    else { log(`control: unknown ${JSON.stringify(line)}`); continue; }
    log(`control: ${line.trim()} (pc 0x${(mcu.core.PC >>> 0).toString(16)})`);
  }
}

const rx = [];
let nextRxNs = 0;
process.stdin.on('data', (d) => { for (const b of d) rx.push(b); });
process.stdin.on('end', () => process.exit(0));
let tx = [];
mcu.uart[0].onByte = (b) => tx.push(b);

const wall0 = process.hrtime.bigint();
let lastReport = 0;
let nextLookNs = 0;
console.error(`rp2040js: ${flashed} bytes flashed, starting at the vector table`);

// Virtual time slips when the host falls behind by more than this: it is
// never run faster than the wall clock to catch up, which would hand the
// daemon a burst of a past second's samples.
const MAX_LAG_NS = 50e6;
let slippedNs = 0;

function run() {
  let wallNs = Number(process.hrtime.bigint() - wall0) - slippedNs;
  if (!FREE_RUN && wallNs - sim.clock.nanos > MAX_LAG_NS) {
    slippedNs += wallNs - sim.clock.nanos - MAX_LAG_NS;
    wallNs = sim.clock.nanos + MAX_LAG_NS;
  }
  // Up to 20 ms of virtual time per turn of the event loop, never past the wall clock.
  const until = FREE_RUN ? sim.clock.nanos + 20e6 : Math.min(sim.clock.nanos + 20e6, wallNs);
  while (sim.clock.nanos < until) {
    const chunkEnd = Math.min(sim.clock.nanos + CHUNK_NS, until, plant ? plant.nextNs : Infinity);
    while (sim.clock.nanos < chunkEnd) {
      // In WFI, skip to the next event (an alarm of a timer or a mouse).
      if (mcu.core.waiting) sim.clock.tick(Math.max(1, Math.min(sim.clock.nanosToNextAlarm, chunkEnd - sim.clock.nanos)));
      else sim.clock.tick(mcu.core.executeInstruction() * CYCLE_NS);
    }
    if (plant && sim.clock.nanos >= plant.nextNs) { stepPlant(); plant.nextNs += plant.stepNs; }
    while (rx.length && sim.clock.nanos >= nextRxNs) {
      mcu.uart[0].feedByte(rx.shift());
      lastRxNs = sim.clock.nanos;
      nextRxNs = sim.clock.nanos + UART_BYTE_NS;
    }
    if (sim.clock.nanos >= nextLookNs) {
      nextLookNs += 1e6;
      if (process.env.LOG_PWM) watchMotors();
      if (nextLookNs % 10e6 === 0) control();
    }
  }
  if (tx.length) { process.stdout.write(Buffer.from(tx)); tx = []; }
  if (wallNs - lastReport > 5e9) {
    lastReport = wallNs;
    const wall = wallNs + slippedNs;
    console.error(`rp2040js: virtual ${(sim.clock.nanos / 1e9).toFixed(2)} s, wall ${(wall / 1e9).toFixed(2)} s, virtual_per_wall ${(sim.clock.nanos / wall).toFixed(3)}, slipped ${(slippedNs / 1e6).toFixed(0)} ms; pc 0x${(mcu.core.PC >>> 0).toString(16)}; led ${mcu.gpio[PINS.led].outputValue ? 'on' : 'off'}; mice ${mice.map((m) => JSON.stringify(m.stats)).join(' ')}`);
  }
  setImmediate(run);
}
run();
