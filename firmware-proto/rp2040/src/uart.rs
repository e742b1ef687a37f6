//! The host link: UART0 at 115200 baud on GP0 (TX) and GP1 (RX). Neither
//! direction ever blocks: received bytes are read as the FIFO has them,
//! and the core's frames wait in a queue the main loop drains into the
//! FIFO as it empties.

use firmware_proto::mcu::hal::SerialTx;
use fugit::HertzU32;
use rp2040_hal::gpio::bank0::{Gpio0, Gpio1};
use rp2040_hal::gpio::{FunctionNull, FunctionUart, Pin, PullDown};
use rp2040_hal::pac::{RESETS, UART0};
use rp2040_hal::uart::{DataBits, Enabled, StopBits, UartConfig, UartPeripheral};

type Pins = (Pin<Gpio0, FunctionUart, PullDown>, Pin<Gpio1, FunctionUart, PullDown>);

/// Bytes the queue holds: 1.4 s of samples' worth would be absurd; this is
/// 30 ms of frames at the line's full rate.
const QUEUE: usize = 512;

/// The core's transmit queue. When the line cannot keep up, whole writes
/// are dropped (the host counts the missing samples and bridges them).
pub struct TxQueue {
    buf: [u8; QUEUE],
    head: usize,
    len: usize,
    /// Writes dropped for want of room.
    pub dropped: u32,
}

impl TxQueue {
    /// Empty.
    pub const fn new() -> Self {
        Self { buf: [0; QUEUE], head: 0, len: 0, dropped: 0 }
    }

    /// The bytes waiting, oldest first, as up to two slices.
    fn waiting(&self) -> (&[u8], &[u8]) {
        let end = self.head + self.len;
        if end <= QUEUE {
            (&self.buf[self.head..end], &[])
        } else {
            (&self.buf[self.head..], &self.buf[..end - QUEUE])
        }
    }

    fn consume(&mut self, n: usize) {
        self.head = (self.head + n) % QUEUE;
        self.len -= n;
    }
}

impl SerialTx for TxQueue {
    fn write(&mut self, bytes: &[u8]) {
        if bytes.len() > QUEUE - self.len {
            self.dropped += 1;
            return;
        }
        for &b in bytes {
            self.buf[(self.head + self.len) % QUEUE] = b;
            self.len += 1;
        }
    }
}

/// The UART.
pub struct Link {
    uart: UartPeripheral<Enabled, UART0, Pins>,
}

impl Link {
    /// UART0, 8N1.
    pub fn new(
        uart: UART0,
        tx: Pin<Gpio0, FunctionNull, PullDown>,
        rx: Pin<Gpio1, FunctionNull, PullDown>,
        baud: HertzU32,
        peripheral_clock: HertzU32,
        resets: &mut RESETS,
    ) -> Self {
        let pins: Pins = (tx.into_function(), rx.into_function());
        let uart = UartPeripheral::new(uart, pins, resets)
            .enable(UartConfig::new(baud, DataBits::Eight, None, StopBits::One), peripheral_clock)
            .expect("115200 baud is reachable from the peripheral clock");
        Self { uart }
    }

    /// What the receive FIFO holds now (a line error drops the bytes; the
    /// core's frame CRC would have refused them anyway).
    pub fn read<'b>(&mut self, buf: &'b mut [u8]) -> &'b [u8] {
        match self.uart.read_raw(buf) {
            Ok(n) => &buf[..n],
            Err(_) => &buf[..0],
        }
    }

    /// Moves queued bytes into the transmit FIFO while it has room.
    pub fn write(&mut self, q: &mut TxQueue) {
        loop {
            let (first, _) = q.waiting();
            if first.is_empty() {
                return;
            }
            match self.uart.write_raw(first) {
                Ok(rest) => {
                    let sent = first.len() - rest.len();
                    q.consume(sent);
                    if sent == 0 {
                        return;
                    }
                }
                Err(_) => return,
            }
        }
    }
}
