//! The MCU firmware core: hardware-independent, `no_std`, allocation-free.
//!
//! [`ps2_host`] is the host side of the PS/2 protocol a board runs per
//! mouse (pin-independent; the board moves the bits).
//!
//! A board's `main` owns a [`Firmware`] and calls three methods:
//! [`Firmware::on_uart_byte`] from the UART receive path,
//! [`Firmware::on_mouse_byte`] from each PS/2 driver, and [`Firmware::poll`]
//! from its main loop at least once per millisecond. Everything the MCU does
//! — the protocol, the watchdog, PS/2 decoding, sampling — happens here, so
//! the twin and a real robot run the same logic.

pub mod hal;
pub mod ps2;
pub mod ps2_host;
pub mod watchdog;

use hal::{Battery, Clock, Pwm, SerialTx};
use ps2::Ps2Decoder;
use watchdog::Watchdog;

use crate::decoder::FrameDecoder;
use crate::frame::{MAX_FRAME_LEN, encode_frame};
use crate::message::{FaultCode, Flags, HelloReply, HostMsg, MAX_DUTY, McuMsg, Sample};
use crate::{FIRMWARE_VERSION, PROTOCOL_VERSION};

/// Watchdog timeout after boot, until a `Configure` changes it.
pub const DEFAULT_WATCHDOG_MS: u16 = 100;
/// Sample period after boot.
pub const DEFAULT_SAMPLE_PERIOD_US: u32 = 5_000;
/// Accepted watchdog range; `Configure` values are clamped into it.
pub const WATCHDOG_MS_RANGE: (u16, u16) = (20, 2_000);
/// Accepted sample period range.
pub const SAMPLE_PERIOD_US_RANGE: (u32, u32) = (1_000, 100_000);
/// A mouse that sent no packet for this long is flagged as timed out.
pub const MOUSE_TIMEOUT_US: u32 = 25_000;
/// Resolution reported unless a board sets its own (the twin's mice).
pub const UM_PER_COUNT: u16 = 10;

/// Per-mouse state: the decoder and the wrapping cumulative counters.
#[derive(Debug, Clone, Copy, Default)]
struct Mouse {
    decoder: Ps2Decoder,
    counts: [u16; 2],
    last_packet_us: u32,
    timed_out: bool,
    sync_reported: bool,
}

/// The firmware core over a board's peripherals.
#[derive(Debug)]
pub struct Firmware<C, P, T, B> {
    clock: C,
    pwm: P,
    tx: T,
    battery: B,
    rx: FrameDecoder,
    mice: [Mouse; 2],
    watchdog: Watchdog,
    duty: [i16; 4],
    sample_period_us: u32,
    next_sample_us: u32,
    sample_seq: u32,
    applied_cmd_seq: u32,
    reset_since_hello: bool,
    latched: Flags,
    um_per_count: u16,
}

impl<C: Clock, P: Pwm, T: SerialTx, B: Battery> Firmware<C, P, T, B> {
    /// Boots: motors off, default configuration, the reset flag raised.
    pub fn new(clock: C, mut pwm: P, tx: T, battery: B) -> Self {
        pwm.set_duty([0; 4]);
        let now = clock.now_us();
        let mouse = Mouse { last_packet_us: now, ..Mouse::default() };
        Self {
            clock,
            pwm,
            tx,
            battery,
            rx: FrameDecoder::new(),
            mice: [mouse; 2],
            watchdog: Watchdog::new(DEFAULT_WATCHDOG_MS),
            duty: [0; 4],
            sample_period_us: DEFAULT_SAMPLE_PERIOD_US,
            next_sample_us: now.wrapping_add(DEFAULT_SAMPLE_PERIOD_US),
            sample_seq: 0,
            applied_cmd_seq: 0,
            reset_since_hello: true,
            latched: Flags::empty(),
            um_per_count: UM_PER_COUNT,
        }
    }

    /// The mice's resolution this board reports at handshake (a PS/2 mouse
    /// at 8 counts/mm is 125 µm per count); default [`UM_PER_COUNT`].
    pub fn set_um_per_count(&mut self, um: u16) {
        self.um_per_count = um.max(1);
    }

    /// The clock, for boards (and the twin) that drive it.
    pub fn clock_mut(&mut self) -> &mut C {
        &mut self.clock
    }

    /// The PWM peripheral.
    pub fn pwm(&self) -> &P {
        &self.pwm
    }

    /// The transmit side, e.g. to drain a software queue.
    pub fn tx_mut(&mut self) -> &mut T {
        &mut self.tx
    }

    /// The battery monitor.
    pub fn battery_mut(&mut self) -> &mut B {
        &mut self.battery
    }

    /// Duties currently applied.
    pub const fn duty(&self) -> [i16; 4] {
        self.duty
    }

    /// Frame counts of the receive path.
    pub fn rx_stats(&self) -> &crate::DecoderStats {
        self.rx.stats()
    }

    /// One byte from the UART.
    pub fn on_uart_byte(&mut self, byte: u8) {
        match self.rx.push::<HostMsg>(byte) {
            None => {}
            Some(Ok(msg)) => self.handle(msg),
            Some(Err(_)) => self.latched = self.latched.with(Flags::RX_ERROR),
        }
    }

    /// One byte from mouse `m` (0 = mouse 1 at the centre, 1 = mouse 2).
    /// Out-of-range indices are ignored.
    pub fn on_mouse_byte(&mut self, m: usize, byte: u8) {
        let now = self.clock.now_us();
        let Some(mouse) = self.mice.get_mut(m) else {
            return;
        };
        match mouse.decoder.push(byte, now) {
            None => {}
            Some(Ok(p)) => {
                mouse.last_packet_us = now;
                mouse.timed_out = false;
                mouse.sync_reported = false;
                if p.x_overflow || p.y_overflow {
                    self.latched = self.latched.with(Flags::mouse_overflow(m));
                }
                // An overflowed axis carries no usable value. Counters wrap
                // (two's complement), which the host undoes by differencing.
                if !p.x_overflow {
                    mouse.counts[0] = mouse.counts[0].wrapping_add(p.dx as u16);
                }
                if !p.y_overflow {
                    mouse.counts[1] = mouse.counts[1].wrapping_add(p.dy as u16);
                }
            }
            Some(Err(ps2::Ps2Error::Sync)) if !mouse.sync_reported => {
                mouse.sync_reported = true;
                self.send(&McuMsg::Fault { code: FaultCode::MouseSync, detail: m as u32 });
            }
            Some(Err(ps2::Ps2Error::Sync)) => {}
        }
    }

    /// Housekeeping: watchdog, mouse timeouts and, when due, one `Sample`.
    pub fn poll(&mut self) {
        let now = self.clock.now_us();
        if self.watchdog.check(now) {
            self.apply_duty([0; 4]);
            let detail = self.applied_cmd_seq;
            self.send(&McuMsg::Fault { code: FaultCode::WatchdogTripped, detail });
        }
        for m in 0..2 {
            let mouse = &mut self.mice[m];
            if !mouse.timed_out && now.wrapping_sub(mouse.last_packet_us) > MOUSE_TIMEOUT_US {
                mouse.timed_out = true;
                self.send(&McuMsg::Fault { code: FaultCode::MouseTimeout, detail: m as u32 });
            }
        }
        // Signed difference: due when `now` is at or past `next_sample_us`.
        if (now.wrapping_sub(self.next_sample_us) as i32) >= 0 {
            self.emit_sample(now);
            self.next_sample_us = self.next_sample_us.wrapping_add(self.sample_period_us);
            // Far behind (a stalled board)? Restart the schedule rather than burst.
            if (now.wrapping_sub(self.next_sample_us) as i32) >= 0 {
                self.next_sample_us = now.wrapping_add(self.sample_period_us);
            }
        }
    }

    fn emit_sample(&mut self, now: u32) {
        let mut mice = [[0u16; 2]; 2];
        let mut flags = self.latched;
        for (m, mouse) in self.mice.iter().enumerate() {
            mice[m] = mouse.counts;
            if mouse.timed_out {
                flags = flags.with(Flags::mouse_timeout(m));
            }
        }
        if self.watchdog.tripped() {
            flags = flags.with(Flags::WATCHDOG_TRIPPED);
        }
        if self.reset_since_hello {
            flags = flags.with(Flags::RESET);
        }
        if self.duty == [0; 4] {
            flags = flags.with(Flags::MOTORS_IDLE);
        }
        self.latched = Flags::empty();
        self.sample_seq = self.sample_seq.wrapping_add(1);
        let sample = Sample {
            seq: self.sample_seq,
            t_us: now,
            mice,
            applied_cmd_seq: self.applied_cmd_seq,
            flags,
            battery_mv: self.battery.millivolts(),
        };
        self.send(&McuMsg::Sample(sample));
    }

    fn handle(&mut self, msg: HostMsg) {
        match msg {
            HostMsg::Hello { protocol_version } => {
                self.apply_duty([0; 4]);
                self.watchdog.disarm();
                self.reset_since_hello = false;
                self.send(&McuMsg::HelloReply(HelloReply {
                    protocol_version: PROTOCOL_VERSION,
                    firmware_version: FIRMWARE_VERSION,
                    um_per_count: self.um_per_count,
                    sample_period_us: self.sample_period_us,
                    watchdog_ms: self.watchdog.timeout_ms(),
                }));
                if protocol_version != PROTOCOL_VERSION {
                    let detail = protocol_version as u32;
                    self.send(&McuMsg::Fault { code: FaultCode::ProtocolMismatch, detail });
                }
            }
            HostMsg::SetPwm { seq, duty } => {
                if duty.iter().any(|d| d.unsigned_abs() > MAX_DUTY as u16) {
                    self.send(&McuMsg::Fault { code: FaultCode::InvalidDuty, detail: seq });
                    return;
                }
                self.applied_cmd_seq = seq;
                self.apply_duty(duty);
                self.watchdog.feed(self.clock.now_us());
            }
            HostMsg::Stop => {
                self.apply_duty([0; 4]);
                self.watchdog.disarm();
            }
            HostMsg::Configure { watchdog_ms, sample_period_us } => {
                let wd = watchdog_ms.clamp(WATCHDOG_MS_RANGE.0, WATCHDOG_MS_RANGE.1);
                let sp = sample_period_us.clamp(SAMPLE_PERIOD_US_RANGE.0, SAMPLE_PERIOD_US_RANGE.1);
                self.watchdog.set_timeout_ms(wd);
                self.sample_period_us = sp;
                self.next_sample_us = self.clock.now_us().wrapping_add(sp);
                self.send(&McuMsg::Configured { watchdog_ms: wd, sample_period_us: sp });
            }
            HostMsg::Ping { nonce } => self.send(&McuMsg::Pong { nonce }),
        }
    }

    fn apply_duty(&mut self, duty: [i16; 4]) {
        self.duty = duty;
        self.pwm.set_duty(duty);
    }

    fn send(&mut self, msg: &McuMsg) {
        let mut buf = [0u8; MAX_FRAME_LEN];
        // Every McuMsg fits MAX_FRAME_LEN (asserted by the protocol tests).
        if let Ok(n) = encode_frame(msg, &mut buf) {
            self.tx.write(&buf[..n]);
        }
    }
}
