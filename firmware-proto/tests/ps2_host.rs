//! The PS/2 host against a simulated mouse on a simulated open-collector
//! bus, clock edge by clock edge: initialisation, remote-mode polling,
//! resend on a garbled byte, a mouse that is absent or re-plugged.

use std::collections::VecDeque;

use firmware_proto::mcu::ps2::Ps2Decoder;
use firmware_proto::mcu::ps2_host::{Drive, Ps2Host, RESOLUTION};

/// Half a clock period of the simulated mouse, µs (12.5 kHz).
const HALF_US: u64 = 40;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Idle,
    Send { bit: u8, low: bool },
    Recv { k: u8, low: bool },
}

/// A PS/2 mouse as the specification describes it.
struct Mouse {
    clk_low: bool,
    dat_low: bool,
    phase: Phase,
    t_next: u64,
    out: VecDeque<u8>,
    frame: u16,
    sending: u8,
    rx: u16,
    last_packet: Vec<u8>,
    remote: bool,
    resolution: Option<u8>,
    want_arg: bool,
    self_test_at: Option<u64>,
    motion: [i32; 2],
    /// Frames still to send with a wrong parity bit.
    bad_parity: u32,
    /// Commands received, in order.
    log: Vec<u8>,
    present: bool,
}

fn parity(b: u8) -> bool {
    b.count_ones().is_multiple_of(2)
}

impl Mouse {
    fn new() -> Self {
        Mouse {
            clk_low: false,
            dat_low: false,
            phase: Phase::Idle,
            t_next: 0,
            out: VecDeque::new(),
            frame: 0,
            sending: 0,
            rx: 0,
            last_packet: Vec::new(),
            remote: false,
            resolution: None,
            want_arg: false,
            self_test_at: None,
            motion: [0; 2],
            bad_parity: 0,
            log: Vec::new(),
            present: true,
        }
    }

    fn data_high(&self, host: Drive) -> bool {
        !(host.data_low || self.dat_low)
    }

    /// Advances to `t`; returns the data level at a falling clock edge.
    fn tick(&mut self, t: u64, host: Drive) -> Option<bool> {
        if !self.present {
            return None;
        }
        if host.clock_low {
            // Inhibited: a byte being sent is sent again later.
            if let Phase::Send { .. } = self.phase {
                self.out.push_front(self.sending);
            }
            self.phase = Phase::Idle;
            self.clk_low = false;
            self.dat_low = false;
            self.t_next = t + 100;
            return None;
        }
        if t < self.t_next {
            return None;
        }
        match self.phase {
            Phase::Idle => {
                if host.data_low {
                    self.rx = 0;
                    self.phase = Phase::Recv { k: 1, low: false };
                    self.t_next = t + HALF_US;
                } else if let Some(at) = self.self_test_at.filter(|at| t >= *at) {
                    let _ = at;
                    self.self_test_at = None;
                    self.out.extend([0xAA, 0x00]);
                } else if let Some(b) = self.out.pop_front() {
                    let p = parity(b) ^ (self.bad_parity > 0);
                    self.bad_parity = self.bad_parity.saturating_sub(1);
                    self.frame = (b as u16) << 1 | (p as u16) << 9 | 1 << 10;
                    self.sending = b;
                    self.dat_low = true; // start bit
                    self.phase = Phase::Send { bit: 0, low: false };
                    self.t_next = t + HALF_US / 2;
                }
                None
            }
            Phase::Send { bit, low: false } => {
                self.clk_low = true;
                self.phase = Phase::Send { bit, low: true };
                self.t_next = t + HALF_US;
                Some(self.data_high(host))
            }
            Phase::Send { bit, low: true } => {
                self.clk_low = false;
                if bit == 10 {
                    self.phase = Phase::Idle;
                    self.dat_low = false;
                    self.t_next = t + 3 * HALF_US;
                } else {
                    self.dat_low = self.frame >> (bit + 1) & 1 == 0;
                    self.phase = Phase::Send { bit: bit + 1, low: false };
                    self.t_next = t + HALF_US;
                }
                None
            }
            Phase::Recv { k, low: false } => {
                if k == 11 {
                    self.dat_low = true; // acknowledge
                }
                self.clk_low = true;
                self.phase = Phase::Recv { k, low: true };
                self.t_next = t + HALF_US;
                Some(self.data_high(host))
            }
            Phase::Recv { k, low: true } => {
                self.clk_low = false;
                if k <= 10 && self.data_high(host) {
                    self.rx |= 1 << (k - 1);
                }
                if k == 11 {
                    self.dat_low = false;
                    self.phase = Phase::Idle;
                    self.t_next = t + 500;
                    self.received(t);
                } else {
                    self.phase = Phase::Recv { k: k + 1, low: false };
                    self.t_next = t + HALF_US;
                }
                None
            }
        }
    }

    fn received(&mut self, t: u64) {
        let b = self.rx as u8;
        if (self.rx >> 8 & 1 == 1) != parity(b) || self.rx >> 9 & 1 == 0 {
            self.out.push_back(0xFE);
            return;
        }
        self.log.push(b);
        // Any command cancels what the mouse was still sending.
        self.out.clear();
        if b == 0xFE {
            // A mouse resends its whole last packet.
            self.out.extend(self.last_packet.iter().copied());
            return;
        }
        self.last_packet = vec![0xFA];
        if self.want_arg {
            self.want_arg = false;
            self.resolution = Some(b);
            self.out.push_back(0xFA);
            return;
        }
        match b {
            0xFF => {
                self.out.push_back(0xFA);
                self.remote = false;
                self.self_test_at = Some(t + 500_000);
            }
            0xF0 => {
                self.remote = true;
                self.out.push_back(0xFA);
            }
            0xE8 => {
                self.want_arg = true;
                self.out.push_back(0xFA);
            }
            0xEB => {
                let [x, y] = self.motion.map(|m| m.clamp(-256, 255));
                self.motion[0] -= x;
                self.motion[1] -= y;
                let b0 = 0x08 | ((x < 0) as u8) << 4 | ((y < 0) as u8) << 5;
                self.out.extend([0xFA, b0, x as u8, y as u8]);
                self.last_packet = vec![b0, x as u8, y as u8];
            }
            _ => self.out.push_back(0xFA),
        }
    }
}

/// The bus, stepped every 5 µs; the host's decoded motion summed.
struct Bus {
    t: u64,
    host: Ps2Host,
    mouse: Mouse,
    decoder: Ps2Decoder,
    got: [i64; 2],
}

impl Bus {
    fn new() -> Self {
        Bus { t: 0, host: Ps2Host::new(), mouse: Mouse::new(), decoder: Ps2Decoder::new(), got: [0; 2] }
    }

    fn run_us(&mut self, us: u64, mut each_ms: impl FnMut(&mut Mouse)) {
        let end = self.t + us;
        while self.t < end {
            self.t += 5;
            if self.t.is_multiple_of(1000) {
                each_ms(&mut self.mouse);
            }
            let now = self.t as u32;
            self.host.poll(now);
            if let Some(level) = self.mouse.tick(self.t, self.host.drive())
                && let Some(packet) = self.host.on_clock_fall(level, now)
            {
                for b in packet {
                    if let Some(Ok(p)) = self.decoder.push(b, now) {
                        self.got[0] += p.dx as i64;
                        self.got[1] += p.dy as i64;
                    }
                }
            }
        }
    }
}

#[test]
fn resets_sets_resolution_and_remote_mode_then_polls() {
    let mut bus = Bus::new();
    bus.run_us(700_000, |_| {});
    assert!(bus.host.ready(), "{:?}", bus.host.stats());
    assert!(bus.mouse.remote, "remote mode set");
    assert_eq!(bus.mouse.resolution, Some(RESOLUTION));
    assert_eq!(&bus.mouse.log[..4], &[0xFF, 0xE8, RESOLUTION, 0xF0]);
    let polls_before = bus.mouse.log.iter().filter(|b| **b == 0xEB).count();
    bus.run_us(1_000_000, |_| {});
    let polls = bus.mouse.log.iter().filter(|b| **b == 0xEB).count() - polls_before;
    assert!((95..=101).contains(&polls), "{polls} polls in a second");
    assert_eq!(bus.host.stats().frame_errors, 0);
}

#[test]
fn every_count_arrives_even_through_garbled_bytes() {
    let mut bus = Bus::new();
    bus.run_us(700_000, |_| {});
    let mut moved = [0i64; 2];
    let mut ms = 0u64;
    bus.run_us(2_000_000, |m| {
        ms += 1;
        // 3 counts right and 1 back per millisecond, now and then a burst.
        let (dx, dy) = if ms.is_multiple_of(250) { (200, -180) } else { (3, -1) };
        m.motion[0] += dx;
        m.motion[1] += dy;
        moved[0] += dx as i64;
        moved[1] += dy as i64;
        if ms.is_multiple_of(37) {
            m.bad_parity = 1;
        }
    });
    bus.run_us(50_000, |_| {});
    assert!(bus.host.stats().resends > 20, "{:?}", bus.host.stats());
    assert_eq!(bus.host.stats().lost_packets, 0);
    assert_eq!(bus.got, moved, "no count lost: {:?}", bus.host.stats());
}

#[test]
fn an_absent_mouse_leaves_the_lines_released_and_is_retried() {
    let mut bus = Bus::new();
    bus.mouse.present = false;
    bus.run_us(1_200_000, |_| {});
    assert!(!bus.host.ready());
    assert!(bus.host.stats().timeouts >= 2 && bus.host.stats().resets >= 2, "{:?}", bus.host.stats());
    // Between attempts nothing is held low.
    let mut released = 0;
    for _ in 0..100_000 {
        bus.run_us(5, |_| {});
        released += (bus.host.drive() == Drive::default()) as u32;
    }
    assert!(released > 90_000, "{released}");
    // Plugged in later: it comes up.
    bus.mouse.present = true;
    bus.run_us(1_500_000, |_| {});
    assert!(bus.host.ready(), "{:?}", bus.host.stats());
}

/// A bus whose mouse has come up.
fn mouse_up() -> Bus {
    let mut bus = Bus::new();
    bus.run_us(700_000, |_| {});
    assert!(bus.host.ready(), "{:?}", bus.host.stats());
    bus
}

#[test]
fn a_mouse_that_stops_answering_is_not_ready_until_it_answers_again() {
    let mut bus = mouse_up();
    bus.mouse.present = false;
    bus.run_us(30_000, |_| {});
    assert!(bus.host.ready(), "one poll missed is not yet an absent mouse");
    bus.run_us(120_000, |_| {});
    assert!(!bus.host.ready(), "{:?}", bus.host.stats());
    bus.mouse.present = true;
    bus.run_us(50_000, |_| {});
    assert!(bus.host.ready(), "{:?}", bus.host.stats());
}

#[test]
fn a_replugged_mouse_is_set_up_again() {
    let mut bus = mouse_up();
    // The mouse resets itself: stream mode, then 0xAA 0x00.
    bus.mouse.remote = false;
    bus.mouse.resolution = None;
    bus.mouse.out.extend([0xAA, 0x00]);
    bus.run_us(100_000, |_| {});
    assert!(bus.mouse.remote && bus.mouse.resolution == Some(RESOLUTION), "{:x?}", bus.mouse.log);
    assert!(bus.host.ready());
}
