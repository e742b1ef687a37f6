//! The few peripherals the firmware core needs, as traits a board implements.
//!
//! A real board backs them with a timer, four PWM channels plus direction
//! pins, a UART transmit queue and an ADC; the twin backs them with its
//! simulated clock and motors.

/// A free-running microsecond counter; it may wrap (all arithmetic on it is
/// wrapping).
pub trait Clock {
    /// Microseconds since boot, modulo 2³².
    fn now_us(&self) -> u32;
}

/// Four signed PWM channels, wheel 1..4 at index 0..3.
pub trait Pwm {
    /// Applies the duties (`-255..=255`, sign = direction) at once.
    fn set_duty(&mut self, duty: [i16; 4]);
}

/// The UART's transmit side. Writes must not block: a board queues the
/// bytes for its TX interrupt or DMA.
pub trait SerialTx {
    /// Queues bytes for transmission.
    fn write(&mut self, bytes: &[u8]);
}

/// Battery voltage measurement.
pub trait Battery {
    /// Current battery voltage in millivolts.
    fn millivolts(&mut self) -> u16;
}
