//! Two PS/2 mice on GPIO: mouse 1 on GP10 (clock) / GP11 (data), mouse 2 on
//! GP12 / GP13, through a level shifter (the mice are 5 V devices).
//!
//! Each line is open-drain: the pin's output is set low once, and "pull
//! low" / "release" switch its output enable. The protocol is
//! `firmware_proto::mcu::ps2_host`; this module only moves bits: each
//! clock line's falling edge raises `IO_IRQ_BANK0`, whose handler reads
//! the data line and steps that mouse's host; complete movement packets
//! wait in a small queue for the main loop.

use core::cell::RefCell;

use critical_section::Mutex;
use embedded_hal::digital::InputPin;
use firmware_proto::mcu::ps2_host::{Drive, Ps2Host};
use rp2040_hal::gpio::bank0::{Gpio10, Gpio11, Gpio12, Gpio13};
use rp2040_hal::gpio::{
    DynPinId, FunctionNull, FunctionSioOutput, Interrupt, OutputEnableOverride, Pin, PinState, PullDown,
    PullUp,
};
use rp2040_hal::pac::{self, interrupt};

type Line = Pin<DynPinId, FunctionSioOutput, PullUp>;
type Unused<I> = Pin<I, FunctionNull, PullDown>;

/// Packets waiting for the main loop, per mouse (two polls' worth).
const QUEUE: usize = 4;

/// One mouse: its host state machine, its lines, its packets.
struct Mouse {
    host: Ps2Host,
    clock: Line,
    data: Line,
    queue: [[u8; 3]; QUEUE],
    queued: usize,
    applied: Drive,
}

impl Mouse {
    fn new(clock: Line, data: Line) -> Self {
        let mut m = Self {
            host: Ps2Host::new(),
            clock,
            data,
            queue: [[0; 3]; QUEUE],
            queued: 0,
            applied: Drive::default(),
        };
        release(&mut m.clock, true);
        release(&mut m.data, true);
        m
    }

    fn apply(&mut self) {
        let d = self.host.drive();
        if d != self.applied {
            // Pull before release: from inhibit (clock low) to request to
            // send (data low, clock released) the mouse must never see both
            // lines released, which would read as an idle bus.
            if d.data_low {
                release(&mut self.data, false);
            }
            release(&mut self.clock, !d.clock_low);
            if !d.data_low {
                release(&mut self.data, true);
            }
            self.applied = d;
        }
    }
}

fn release(line: &mut Line, released: bool) {
    line.set_output_enable_override(if released {
        OutputEnableOverride::Disable
    } else {
        OutputEnableOverride::Enable
    });
}

fn line<I: rp2040_hal::gpio::PinId + rp2040_hal::gpio::ValidFunction<FunctionSioOutput>>(
    p: Unused<I>,
) -> Line {
    p.into_pull_type::<PullUp>().into_push_pull_output_in_state(PinState::Low).into_dyn_pin()
}

struct Shared {
    timer: rp2040_hal::Timer,
    mice: [Mouse; 2],
}

static SHARED: Mutex<RefCell<Option<Shared>>> = Mutex::new(RefCell::new(None));

/// Sets the lines up (released) and enables the clock-edge interrupt.
pub fn start(
    timer: rp2040_hal::Timer,
    mouse1: (Unused<Gpio10>, Unused<Gpio11>),
    mouse2: (Unused<Gpio12>, Unused<Gpio13>),
) {
    let mice = [Mouse::new(line(mouse1.0), line(mouse1.1)), Mouse::new(line(mouse2.0), line(mouse2.1))];
    for m in &mice {
        m.clock.set_interrupt_enabled(Interrupt::EdgeLow, true);
    }
    critical_section::with(|cs| SHARED.borrow(cs).replace(Some(Shared { timer, mice })));
    // SAFETY: the handler only touches `SHARED`, which is set up above.
    unsafe { pac::NVIC::unmask(pac::Interrupt::IO_IRQ_BANK0) };
}

/// Packets taken from both mice's queues: `(mouse, bytes)`.
pub struct Packets {
    items: [(usize, [u8; 3]); 2 * QUEUE],
    n: usize,
}

impl Packets {
    /// In arrival order per mouse.
    pub fn iter(&self) -> impl Iterator<Item = (usize, [u8; 3])> + '_ {
        self.items[..self.n].iter().copied()
    }
}

/// From the main loop: timeouts and the next poll of each mouse; returns
/// the packets that arrived and whether both mice are initialised.
///
/// The time is read inside the critical section: read before it, a clock
/// edge taken in between would be newer than "now", the host's timeout
/// arithmetic would wrap, and the frame arriving would be declared dead
/// (found by running this firmware in rp2040js: no mouse ever came up).
pub fn poll() -> (Packets, bool) {
    let mut out = Packets { items: [(0, [0; 3]); 2 * QUEUE], n: 0 };
    let mut ready = true;
    critical_section::with(|cs| {
        if let Some(s) = SHARED.borrow(cs).borrow_mut().as_mut() {
            let now_us = s.timer.get_counter_low();
            for (i, m) in s.mice.iter_mut().enumerate() {
                m.host.poll(now_us);
                m.apply();
                ready &= m.host.ready();
                for p in &m.queue[..m.queued] {
                    out.items[out.n] = (i, *p);
                    out.n += 1;
                }
                m.queued = 0;
            }
        }
    });
    (out, ready)
}

#[interrupt]
fn IO_IRQ_BANK0() {
    critical_section::with(|cs| {
        let mut shared = SHARED.borrow(cs).borrow_mut();
        let Some(s) = shared.as_mut() else { return };
        let now = s.timer.get_counter_low();
        for m in &mut s.mice {
            if !m.clock.interrupt_status(Interrupt::EdgeLow) {
                continue;
            }
            m.clock.clear_interrupt(Interrupt::EdgeLow);
            let data_high = m.data.as_input().is_high().unwrap_or(true);
            if let Some(p) = m.host.on_clock_fall(data_high, now)
                && m.queued < QUEUE
            {
                m.queue[m.queued] = p;
                m.queued += 1;
            }
            m.apply();
        }
    });
}
