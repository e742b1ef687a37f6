//! The firmware core on a fake board: watchdog timing, PS/2 into samples,
//! handshake, command validation.

use firmware_proto::mcu::hal::{Battery, Clock, Pwm, SerialTx};
use firmware_proto::mcu::ps2::Ps2Packet;
use firmware_proto::mcu::{DEFAULT_SAMPLE_PERIOD_US, Firmware, MOUSE_TIMEOUT_US};
use firmware_proto::{
    FaultCode, Flags, HostMsg, MAX_FRAME_LEN, McuMsg, PROTOCOL_VERSION, Sample, StreamDecoder, encode_frame,
};

struct FakeClock(u32);
impl Clock for FakeClock {
    fn now_us(&self) -> u32 {
        self.0
    }
}
#[derive(Default)]
struct FakePwm(Vec<[i16; 4]>);
impl Pwm for FakePwm {
    fn set_duty(&mut self, duty: [i16; 4]) {
        self.0.push(duty);
    }
}
#[derive(Default)]
struct FakeTx(Vec<u8>);
impl SerialTx for FakeTx {
    fn write(&mut self, bytes: &[u8]) {
        self.0.extend_from_slice(bytes);
    }
}
struct FakeBattery;
impl Battery for FakeBattery {
    fn millivolts(&mut self) -> u16 {
        12_200
    }
}

type Fw = Firmware<FakeClock, FakePwm, FakeTx, FakeBattery>;

struct Bench {
    fw: Fw,
    host: StreamDecoder<McuMsg>,
    t_us: u32,
}

impl Bench {
    fn new() -> Self {
        Self::at(0)
    }
    fn at(t_us: u32) -> Self {
        let fw = Firmware::new(FakeClock(t_us), FakePwm::default(), FakeTx::default(), FakeBattery);
        Self { fw, host: StreamDecoder::new(), t_us }
    }
    fn send(&mut self, msg: &HostMsg) {
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(msg, &mut buf).unwrap();
        for &b in &buf[..n] {
            self.fw.on_uart_byte(b);
        }
    }
    /// Advances time in 1 ms steps, polling as a board's main loop would.
    fn run_ms(&mut self, ms: u32) {
        for _ in 0..ms {
            self.t_us = self.t_us.wrapping_add(1000);
            self.fw.clock_mut().0 = self.t_us;
            self.fw.poll();
        }
    }
    fn received(&mut self) -> Vec<McuMsg> {
        let bytes = std::mem::take(&mut self.fw.tx_mut().0);
        self.host.extend(&bytes);
        let mut v = Vec::new();
        while let Some(r) = self.host.next_frame() {
            v.push(r.expect("the MCU only sends valid frames"));
        }
        v
    }
    fn samples(&mut self) -> Vec<Sample> {
        self.received()
            .into_iter()
            .filter_map(|m| if let McuMsg::Sample(s) = m { Some(s) } else { None })
            .collect()
    }
    fn mouse(&mut self, m: usize, pkt: Ps2Packet) {
        for b in pkt.to_bytes() {
            self.fw.on_mouse_byte(m, b);
        }
    }
}

fn pkt(dx: i16, dy: i16) -> Ps2Packet {
    Ps2Packet { dx, dy, x_overflow: false, y_overflow: false, buttons: 0 }
}

#[test]
fn boots_with_motors_off_and_reset_flag_until_hello() {
    let mut b = Bench::new();
    assert_eq!(b.fw.pwm().0, vec![[0; 4]]);
    b.run_ms(12);
    let s = b.samples();
    assert_eq!(s.len(), 2, "one sample per 5 ms");
    assert!(s.iter().all(|s| s.flags.contains(Flags::RESET) && s.flags.contains(Flags::MOTORS_IDLE)));
    b.send(&HostMsg::Hello { protocol_version: PROTOCOL_VERSION });
    b.run_ms(5);
    let msgs = b.received();
    let McuMsg::HelloReply(r) = msgs[0] else { panic!("expected HelloReply, got {msgs:?}") };
    assert_eq!(r.protocol_version, PROTOCOL_VERSION);
    assert_eq!(r.um_per_count, 10);
    assert_eq!(r.sample_period_us, DEFAULT_SAMPLE_PERIOD_US);
    let McuMsg::Sample(s) = msgs[1] else { panic!() };
    assert!(!s.flags.contains(Flags::RESET));
}

#[test]
fn protocol_mismatch_is_reported() {
    let mut b = Bench::new();
    b.send(&HostMsg::Hello { protocol_version: PROTOCOL_VERSION + 1 });
    let msgs = b.received();
    assert!(matches!(msgs[0], McuMsg::HelloReply(r) if r.protocol_version == PROTOCOL_VERSION));
    assert_eq!(
        msgs[1],
        McuMsg::Fault { code: FaultCode::ProtocolMismatch, detail: (PROTOCOL_VERSION + 1) as u32 }
    );
}

/// The watchdog trips 100 ms (± one sample period) after the last command,
/// and the next command re-arms it.
#[test]
fn watchdog_trips_at_100ms_and_rearms() {
    let mut b = Bench::new();
    b.send(&HostMsg::Hello { protocol_version: PROTOCOL_VERSION });
    b.run_ms(3);
    let t_cmd = b.t_us;
    b.send(&HostMsg::SetPwm { seq: 1, duty: [100, -100, 100, -100] });
    assert_eq!(b.fw.duty(), [100, -100, 100, -100]);
    let mut tripped_at = None;
    for _ in 0..200 {
        b.run_ms(1);
        if b.fw.duty() == [0; 4] {
            tripped_at = Some(b.t_us - t_cmd);
            break;
        }
    }
    let dt = tripped_at.expect("watchdog never tripped");
    let period = DEFAULT_SAMPLE_PERIOD_US;
    assert!((100_000 - period..=100_000 + period).contains(&dt), "tripped after {dt} µs");
    b.run_ms(6);
    let msgs = b.received();
    assert!(msgs.contains(&McuMsg::Fault { code: FaultCode::WatchdogTripped, detail: 1 }));
    let last = msgs.iter().rev().find_map(|m| if let McuMsg::Sample(s) = m { Some(*s) } else { None });
    assert!(last.unwrap().flags.contains(Flags::WATCHDOG_TRIPPED));

    // Re-arm: a new command drives again, clears the flag, and trips again later.
    b.send(&HostMsg::SetPwm { seq: 2, duty: [50; 4] });
    assert_eq!(b.fw.duty(), [50; 4]);
    b.run_ms(6);
    let s = b.samples();
    assert!(!s.last().unwrap().flags.contains(Flags::WATCHDOG_TRIPPED));
    assert_eq!(s.last().unwrap().applied_cmd_seq, 2);
    b.run_ms(100);
    assert_eq!(b.fw.duty(), [0; 4], "the re-armed watchdog trips again");
}

#[test]
fn commands_every_15ms_keep_the_motors_running() {
    let mut b = Bench::new();
    for seq in 1..100 {
        b.send(&HostMsg::SetPwm { seq, duty: [80; 4] });
        b.run_ms(15);
        assert_eq!(b.fw.duty(), [80; 4]);
    }
}

#[test]
fn stop_disarms_without_a_trip() {
    let mut b = Bench::new();
    b.send(&HostMsg::SetPwm { seq: 1, duty: [80; 4] });
    b.send(&HostMsg::Stop);
    assert_eq!(b.fw.duty(), [0; 4]);
    b.run_ms(300);
    let msgs = b.received();
    let trip = McuMsg::Fault { code: FaultCode::WatchdogTripped, detail: 1 };
    assert!(!msgs.contains(&trip), "{msgs:?}");
    let samples: Vec<&Sample> =
        msgs.iter().filter_map(|m| if let McuMsg::Sample(s) = m { Some(s) } else { None }).collect();
    assert_eq!(samples.len(), 60);
    assert!(!samples.iter().any(|s| s.flags.contains(Flags::WATCHDOG_TRIPPED)));
}

#[test]
fn out_of_range_duty_is_refused() {
    let mut b = Bench::new();
    b.send(&HostMsg::SetPwm { seq: 9, duty: [256, 0, 0, 0] });
    assert_eq!(b.fw.duty(), [0; 4]);
    assert_eq!(b.received(), vec![McuMsg::Fault { code: FaultCode::InvalidDuty, detail: 9 }]);
}

/// The counters as signed values (what the host gets by differencing from 0).
fn signed(m: [[u16; 2]; 2]) -> [[i16; 2]; 2] {
    m.map(|a| a.map(|c| c as i16))
}

#[test]
fn mouse_packets_accumulate_into_wrapping_counters() {
    let mut b = Bench::new();
    b.run_ms(4);
    b.mouse(0, pkt(10, -20));
    b.mouse(0, pkt(-256, 255));
    b.mouse(1, pkt(-1, 7));
    b.run_ms(1);
    let s = b.samples();
    assert_eq!(s.len(), 1);
    assert_eq!(signed(s[0].mice), [[10 - 256, -20 + 255], [-1, 7]]);
    b.run_ms(5);
    let later = b.samples()[0];
    assert_eq!(signed(later.mice), [[10 - 256, -20 + 255], [-1, 7]], "cumulative: unchanged without packets");
    // 300 packets of +255 carry mouse 2's x past 2^16: the counter wraps, the difference does not.
    let before = later.mice[1][0];
    for _ in 0..300 {
        b.mouse(1, pkt(255, 0));
    }
    b.run_ms(5);
    let after = b.samples()[0].mice[1][0];
    assert_eq!(after.wrapping_sub(before), (300u32 * 255 % 65536) as u16);
    assert!(after < before, "it wrapped");
}

#[test]
fn overflow_packets_are_flagged_and_their_axis_dropped() {
    let mut b = Bench::new();
    b.run_ms(4);
    b.mouse(1, Ps2Packet { dx: 255, dy: 3, x_overflow: true, y_overflow: false, buttons: 0 });
    b.run_ms(1);
    let s = b.samples()[0];
    assert_eq!(s.mice[1], [0, 3], "x overflowed: not counted");
    assert!(s.flags.contains(Flags::MOUSE2_OVERFLOW));
    assert!(!s.flags.contains(Flags::MOUSE1_OVERFLOW));
    b.run_ms(5);
    assert!(!b.samples()[0].flags.contains(Flags::MOUSE2_OVERFLOW), "latched for one sample only");
}

#[test]
fn silent_mouse_times_out_and_recovers() {
    let mut b = Bench::new();
    let steps = MOUSE_TIMEOUT_US / 1000 + 5;
    for _ in 0..steps {
        b.mouse(0, pkt(0, 0));
        b.run_ms(1);
    }
    let msgs = b.received();
    assert!(msgs.contains(&McuMsg::Fault { code: FaultCode::MouseTimeout, detail: 1 }));
    let last = msgs.iter().rev().find_map(|m| if let McuMsg::Sample(s) = m { Some(*s) } else { None });
    let flags = last.unwrap().flags;
    assert!(flags.contains(Flags::MOUSE2_TIMEOUT) && !flags.contains(Flags::MOUSE1_TIMEOUT));
    b.mouse(1, pkt(1, 1));
    b.mouse(0, pkt(0, 0));
    b.run_ms(5);
    assert!(!b.samples().last().unwrap().flags.contains(Flags::MOUSE2_TIMEOUT));
}

#[test]
fn corrupt_command_raises_rx_error_and_is_ignored() {
    let mut b = Bench::new();
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(&HostMsg::SetPwm { seq: 1, duty: [99; 4] }, &mut buf).unwrap();
    buf[4] ^= 0x01;
    for &x in &buf[..n] {
        b.fw.on_uart_byte(x);
    }
    assert_eq!(b.fw.duty(), [0; 4]);
    b.run_ms(5);
    assert!(b.samples()[0].flags.contains(Flags::RX_ERROR));
    assert_eq!(b.fw.rx_stats().crc_errors, 1);
}

#[test]
fn configure_clamps_and_applies() {
    let mut b = Bench::new();
    b.send(&HostMsg::Configure { watchdog_ms: 1, sample_period_us: 10_000 });
    assert_eq!(b.received(), vec![McuMsg::Configured { watchdog_ms: 20, sample_period_us: 10_000 }]);
    b.run_ms(100);
    assert_eq!(b.samples().len(), 10);
}

#[test]
fn sample_schedule_survives_clock_wrap() {
    let mut b = Bench::at(u32::MAX - 20_000);
    b.run_ms(40);
    let s = b.samples();
    assert_eq!(s.len(), 8);
    assert!(s.windows(2).all(|w| w[1].seq == w[0].seq + 1));
}
