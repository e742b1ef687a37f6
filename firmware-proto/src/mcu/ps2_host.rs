//! The host side of the PS/2 protocol, pin-independent: reset, remote mode,
//! and polling with Read Data. A board calls [`Ps2Host::on_clock_fall`]
//! from its clock-pin interrupt (with the data pin's level),
//! [`Ps2Host::poll`] from its main loop, and after each applies
//! [`Ps2Host::drive`] to its two open-drain pins.
//!
//! **Why remote mode.** In stream mode a mouse sends whenever it likes and
//! a packet lost to noise is motion lost for good. In remote mode it sends
//! only when asked, and a packet with a bad parity bit is asked for again
//! (`Resend`: a mouse answers with its whole last packet), so dead
//! reckoning loses nothing to the cable. Packet bytes are held until the
//! packet is complete and only then handed on.
//!
//! **The wire** (both lines open-collector, pulled up; the device always
//! drives the clock, 10–16.7 kHz):
//! - device → host: 11 bits, each read by the host on a falling clock edge:
//!   start (0), eight data bits LSB first, odd parity, stop (1);
//! - host → device: the host holds the clock low for at least 100 µs
//!   (inhibit), pulls data low (request to send) and releases the clock;
//!   the device clocks, and on each falling edge the host puts out the next
//!   bit — eight data bits, parity, then releases data (stop); on the 11th
//!   falling edge the device holds data low: the acknowledge bit.
//! - every command is answered `0xFA` (acknowledge), `0xFE` (resend it) or
//!   `0xFC` (error); Reset is then followed by `0xAA 0x00` after the
//!   device's self-test (up to ~750 ms); Read Data by the 3-byte packet.

/// The clock is held low this long before a request to send (≥ 100 µs).
pub const INHIBIT_US: u32 = 120;
/// A transmission starts only once the bus has been quiet this long: a
/// device that just sent its stop bit still holds the clock low for half a
/// bit, and an inhibit then would make it send the byte again.
pub const QUIET_BEFORE_SEND_US: u32 = 100;
/// A frame whose next clock edge is this late is abandoned (a bit is
/// 60–100 µs; a frame is about 1 ms).
pub const BIT_TIMEOUT_US: u32 = 2_000;
/// An answer (acknowledge, packet byte) must start within this (the
/// specification allows the device 20 ms).
pub const RESPONSE_TIMEOUT_US: u32 = 25_000;
/// The self-test after Reset takes up to 750 ms.
pub const SELF_TEST_TIMEOUT_US: u32 = 1_000_000;
/// After a failed initialisation, Reset again after this.
pub const RETRY_US: u32 = 500_000;
/// Read Data every 10 ms: a poll is ~4 ms of wire time (one command, four
/// bytes back), and the firmware's 25 ms mouse timeout needs a margin.
pub const POLL_PERIOD_US: u32 = 10_000;
/// After this many polls in a row given up, the mouse is no longer called
/// ready (it is still polled, and answers again as soon as it is back): a
/// mouse unplugged after it came up leaves the host polling, not resetting.
pub const MISSED_POLLS_DOWN: u8 = 2;
/// A packet is asked for again this many times before the poll is given up.
pub const MAX_RESENDS: u8 = 3;
/// After a garbled byte, the rest of the device's packet is let pass: the
/// `Resend` goes out once the bus has been quiet this long.
pub const QUIET_BEFORE_RESEND_US: u32 = 1_500;

/// Reset.
pub const CMD_RESET: u8 = 0xFF;
/// Send the last byte again.
pub const CMD_RESEND: u8 = 0xFE;
/// Remote mode: report only when polled.
pub const CMD_SET_REMOTE: u8 = 0xF0;
/// Poll: answer with one movement packet.
pub const CMD_READ_DATA: u8 = 0xEB;
/// Set resolution; the argument that follows is 0..=3 (1, 2, 4, 8 counts/mm).
pub const CMD_SET_RESOLUTION: u8 = 0xE8;
/// Acknowledge.
pub const ACK: u8 = 0xFA;
/// Self-test passed.
pub const BAT_OK: u8 = 0xAA;
/// Error.
pub const ERROR: u8 = 0xFC;

/// The resolution the host sets: 3 = 8 counts per mm (125 µm per count).
pub const RESOLUTION: u8 = 3;
/// Micrometres per count at [`RESOLUTION`].
pub const UM_PER_COUNT: u16 = 125;

/// What the host pulls low now; a released line floats high.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Drive {
    /// Hold the clock line low.
    pub clock_low: bool,
    /// Hold the data line low.
    pub data_low: bool,
}

/// Counters, for a board's diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Ps2Stats {
    /// Bytes received with good framing and parity.
    pub bytes_ok: u32,
    /// Frames with a bad start, stop or parity bit.
    pub frame_errors: u32,
    /// Resend requests the host made.
    pub resends: u32,
    /// Answers that did not come in time.
    pub timeouts: u32,
    /// Times the host (re)initialised the mouse.
    pub resets: u32,
    /// Movement packets delivered.
    pub packets: u32,
    /// Polls given up after [`MAX_RESENDS`] (their motion is lost).
    pub lost_packets: u32,
}

/// The bit level: idle (listening), sending, or receiving.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Wire {
    Idle,
    /// A byte to send once the bus has been quiet for `quiet_us`.
    Pending {
        byte: u8,
        quiet_us: u32,
    },
    Inhibit {
        since_us: u32,
        byte: u8,
    },
    Send {
        byte: u8,
        edges: u8,
    },
    Receive {
        bits: u16,
        edges: u8,
        last_us: u32,
    },
}

/// What the host waits for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Await {
    /// Failed; Reset again at `until_us`.
    Backoff { until_us: u32 },
    /// The answer to a command; `next` says what comes after its `ACK`.
    Ack { cmd: u8, then: Then },
    /// `0xAA` after Reset.
    SelfTest,
    /// The device id after `0xAA`.
    DeviceId,
    /// Ready; the next poll at `at_us`.
    Ready { at_us: u32 },
    /// Byte `n` (0..3) of a movement packet; those before it in `bytes`.
    Packet { n: u8, bytes: [u8; 3] },
}

/// What follows an acknowledged command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Then {
    SelfTest,
    SendResolution,
    SendRemote,
    Ready,
    Packet,
}

/// One mouse, from the host's side.
#[derive(Debug, Clone, Copy)]
pub struct Ps2Host {
    wire: Wire,
    wait: Await,
    deadline_us: u32,
    /// The last byte sent, for a device that asks for it again.
    last_sent: u8,
    resends: u8,
    drive: Drive,
    last_edge_us: u32,
    /// A byte that was about to go out when the device began a frame.
    pending_after_frame: Option<(u8, u32)>,
    poll_started_us: u32,
    /// Polls given up since the last packet.
    missed_polls: u8,
    stats: Ps2Stats,
}

fn odd_parity(byte: u8) -> bool {
    byte.count_ones().is_multiple_of(2)
}

impl Ps2Host {
    /// A host that resets the mouse on its first poll.
    pub const fn new() -> Self {
        Self {
            wire: Wire::Idle,
            wait: Await::Backoff { until_us: 0 },
            deadline_us: 0,
            last_sent: 0,
            resends: 0,
            drive: Drive { clock_low: false, data_low: false },
            last_edge_us: 0,
            pending_after_frame: None,
            poll_started_us: 0,
            missed_polls: 0,
            stats: Ps2Stats {
                bytes_ok: 0,
                frame_errors: 0,
                resends: 0,
                timeouts: 0,
                resets: 0,
                packets: 0,
                lost_packets: 0,
            },
        }
    }

    /// The lines to pull low now.
    pub const fn drive(&self) -> Drive {
        self.drive
    }

    /// Whether the mouse is initialised, being polled and answering.
    pub const fn ready(&self) -> bool {
        (matches!(self.wait, Await::Ready { .. } | Await::Packet { .. })
            || matches!(self.wait, Await::Ack { then: Then::Packet, .. }))
            && self.missed_polls < MISSED_POLLS_DOWN
    }

    /// The counters.
    pub const fn stats(&self) -> &Ps2Stats {
        &self.stats
    }

    /// A falling edge of the clock, with the data line's level. Returns a
    /// complete movement packet (for [`super::ps2::Ps2Decoder`]) when one
    /// has arrived intact.
    pub fn on_clock_fall(&mut self, data_high: bool, now_us: u32) -> Option<[u8; 3]> {
        self.last_edge_us = now_us;
        match self.wire {
            Wire::Send { byte, edges } => {
                let edges = edges + 1;
                match edges {
                    1..=8 => self.drive.data_low = (byte >> (edges - 1)) & 1 == 0,
                    9 => self.drive.data_low = !odd_parity(byte),
                    10 => self.drive.data_low = false,
                    _ => {
                        // The acknowledge bit: the device holds data low.
                        self.wire = Wire::Idle;
                        self.deadline_us = now_us.wrapping_add(RESPONSE_TIMEOUT_US);
                        if data_high {
                            self.stats.frame_errors += 1;
                            self.fail_transaction(now_us);
                        }
                        return None;
                    }
                }
                self.wire = Wire::Send { byte, edges };
                None
            }
            Wire::Inhibit { .. } => None,
            Wire::Idle | Wire::Pending { .. } => {
                // A start bit (data low) begins a frame.
                // (A device that starts sending first wins; a pending byte
                // waits for the bus to be quiet again.)
                if !data_high {
                    if let Wire::Pending { byte, quiet_us } = self.wire {
                        self.pending_after_frame = Some((byte, quiet_us));
                    }
                    self.wire = Wire::Receive { bits: 0, edges: 1, last_us: now_us };
                }
                None
            }
            Wire::Receive { mut bits, edges, last_us } => {
                if now_us.wrapping_sub(last_us) > BIT_TIMEOUT_US {
                    // The previous frame died; this edge may start a new one.
                    self.stats.frame_errors += 1;
                    self.wire = Wire::Idle;
                    return self.on_clock_fall(data_high, now_us);
                }
                // Bit `edges` of the frame: 0 start, 1–8 data, 9 parity, 10 stop.
                if data_high {
                    bits |= 1 << edges;
                }
                let edges = edges + 1;
                if edges < 11 {
                    self.wire = Wire::Receive { bits, edges, last_us: now_us };
                    return None;
                }
                self.wire = match self.pending_after_frame.take() {
                    Some((byte, quiet_us)) => Wire::Pending { byte, quiet_us },
                    None => Wire::Idle,
                };
                let byte = (bits >> 1) as u8;
                let parity = bits >> 9 & 1 == 1;
                let stop = bits >> 10 & 1 == 1;
                if !stop || parity != odd_parity(byte) {
                    self.stats.frame_errors += 1;
                    self.garbled(now_us);
                    return None;
                }
                self.stats.bytes_ok += 1;
                if matches!(self.wire, Wire::Pending { byte: CMD_RESEND, .. }) {
                    // The rest of a garbled packet: it comes again.
                    return None;
                }
                self.on_byte(byte, now_us)
            }
        }
    }

    /// Housekeeping from the main loop: timeouts, the end of an inhibit,
    /// the next poll.
    pub fn poll(&mut self, now_us: u32) {
        match self.wire {
            Wire::Pending { byte, quiet_us } => {
                if now_us.wrapping_sub(self.last_edge_us) >= quiet_us {
                    self.wire = Wire::Inhibit { since_us: now_us, byte };
                    self.drive = Drive { clock_low: true, data_low: false };
                }
                return;
            }
            Wire::Inhibit { since_us, byte } => {
                if now_us.wrapping_sub(since_us) >= INHIBIT_US {
                    // Request to send: data low, clock released.
                    self.drive = Drive { clock_low: false, data_low: true };
                    self.wire = Wire::Send { byte, edges: 0 };
                }
                return;
            }
            Wire::Receive { last_us, .. } if now_us.wrapping_sub(last_us) > BIT_TIMEOUT_US => {
                self.stats.frame_errors += 1;
                self.wire = Wire::Idle;
            }
            _ => {}
        }
        let late = (now_us.wrapping_sub(self.deadline_us) as i32) > 0;
        match self.wait {
            Await::Backoff { until_us } if (now_us.wrapping_sub(until_us) as i32) >= 0 => {
                self.stats.resets += 1;
                self.command(CMD_RESET, Then::SelfTest, now_us);
            }
            Await::Backoff { .. } => {}
            Await::Ready { at_us } if (now_us.wrapping_sub(at_us) as i32) >= 0 && self.wire == Wire::Idle => {
                self.poll_started_us = now_us;
                self.command(CMD_READ_DATA, Then::Packet, now_us);
            }
            Await::Ready { .. } => {}
            // No answer (or no device clocking our command in): give up.
            _ if late && !matches!(self.wire, Wire::Receive { .. }) => {
                self.stats.timeouts += 1;
                self.fail_transaction(now_us);
            }
            _ => {}
        }
    }

    /// Starts sending `cmd`: inhibit first.
    fn command(&mut self, cmd: u8, then: Then, now_us: u32) {
        self.resends = 0;
        self.wait = Await::Ack { cmd, then };
        self.send(cmd, now_us);
    }

    fn send(&mut self, byte: u8, now_us: u32) {
        self.last_sent = byte;
        let quiet_us = if byte == CMD_RESEND { QUIET_BEFORE_RESEND_US } else { QUIET_BEFORE_SEND_US };
        self.wire = Wire::Pending { byte, quiet_us };
        self.deadline_us = now_us.wrapping_add(RESPONSE_TIMEOUT_US);
    }

    /// A frame arrived garbled: ask for the packet again, a few times.
    fn garbled(&mut self, now_us: u32) {
        let expecting = !matches!(self.wait, Await::Backoff { .. } | Await::Ready { .. });
        if expecting && self.resends < MAX_RESENDS {
            self.resends += 1;
            self.stats.resends += 1;
            let last = self.last_sent;
            self.send(CMD_RESEND, now_us);
            // Not acknowledged: the device sends its whole last packet again.
            self.last_sent = last;
            if let Await::Packet { .. } = self.wait {
                self.wait = Await::Packet { n: 0, bytes: [0; 3] };
            }
        } else {
            self.fail_transaction(now_us);
        }
    }

    /// A poll that went wrong is given up (the next one comes); anything
    /// else going wrong starts the initialisation over.
    fn fail_transaction(&mut self, now_us: u32) {
        self.wire = Wire::Idle;
        self.drive = Drive::default();
        self.wait = match self.wait {
            Await::Packet { .. } | Await::Ack { then: Then::Packet, .. } => {
                self.stats.lost_packets += 1;
                self.missed_polls = self.missed_polls.saturating_add(1);
                Await::Ready { at_us: now_us.wrapping_add(POLL_PERIOD_US) }
            }
            _ => Await::Backoff { until_us: now_us.wrapping_add(RETRY_US) },
        };
    }

    fn on_byte(&mut self, byte: u8, now_us: u32) -> Option<[u8; 3]> {
        self.deadline_us = now_us.wrapping_add(RESPONSE_TIMEOUT_US);
        match self.wait {
            Await::Ack { cmd, then } => match byte {
                ACK => {
                    self.resends = 0;
                    match then {
                        Then::SelfTest => {
                            self.wait = Await::SelfTest;
                            self.deadline_us = now_us.wrapping_add(SELF_TEST_TIMEOUT_US);
                        }
                        Then::SendResolution => self.command(RESOLUTION, Then::SendRemote, now_us),
                        Then::SendRemote => self.command(CMD_SET_REMOTE, Then::Ready, now_us),
                        Then::Ready => self.wait = Await::Ready { at_us: now_us },
                        Then::Packet => self.wait = Await::Packet { n: 0, bytes: [0; 3] },
                    }
                }
                // The acknowledge of a Read Data was garbled and asked for
                // again: the mouse answers with the movement packet itself.
                b if then == Then::Packet && self.resends > 0 && b & 0x08 != 0 => {
                    self.wait = Await::Packet { n: 1, bytes: [b, 0, 0] };
                }
                CMD_RESEND if self.resends < MAX_RESENDS => {
                    // The device did not get it: send the command again.
                    self.resends += 1;
                    self.stats.resends += 1;
                    self.send(cmd, now_us);
                }
                _ => self.fail_transaction(now_us),
            },
            Await::SelfTest => {
                if byte == BAT_OK {
                    self.wait = Await::DeviceId;
                } else {
                    self.fail_transaction(now_us);
                }
            }
            Await::DeviceId => {
                // 0x00 is a standard mouse; any id will do in remote mode.
                self.command(CMD_SET_RESOLUTION, Then::SendResolution, now_us);
            }
            Await::Packet { n, mut bytes } => {
                bytes[n as usize] = byte;
                if n < 2 {
                    self.wait = Await::Packet { n: n + 1, bytes };
                    return None;
                }
                self.resends = 0;
                self.missed_polls = 0;
                self.stats.packets += 1;
                // Polls keep their rhythm whatever a transaction took.
                let next = self.poll_started_us.wrapping_add(POLL_PERIOD_US);
                let at_us = if (now_us.wrapping_sub(next) as i32) > 0 { now_us } else { next };
                self.wait = Await::Ready { at_us };
                return Some(bytes);
            }
            Await::Ready { .. } | Await::Backoff { .. } => {
                // Unsolicited: a mouse that reset itself (re-plugged) says
                // 0xAA 0x00; it is in stream mode again, so initialise it.
                if byte == BAT_OK {
                    self.wait = Await::DeviceId;
                }
            }
        }
        None
    }
}

impl Default for Ps2Host {
    fn default() -> Self {
        Self::new()
    }
}
