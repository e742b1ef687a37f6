//! The wire protocol between the mwr host daemon and the robot's MCU, and
//! the MCU firmware core that speaks it.
//!
//! - [`message`]: what travels, both directions ([`HostMsg`], [`McuMsg`]).
//! - [`frame`]: how one message becomes bytes — postcard, CRC-32, COBS, delimiters.
//! - [`decoder`]: a fixed-buffer streaming decoder, used on both ends.
//! - [`stream`] (feature `std`): the host's chunk-oriented decoder.
//! - [`mcu`]: the firmware core a real MCU (and the twin) runs.
//!
//! `PROTOCOL.md` beside this crate specifies every byte, with test vectors.
#![no_std]
#![warn(missing_docs)]
#![forbid(unsafe_code)]

#[cfg(feature = "std")]
extern crate std;

pub mod decoder;
pub mod frame;
pub mod mcu;
pub mod message;
#[cfg(feature = "std")]
pub mod stream;

pub use decoder::{DecoderStats, FrameDecoder};
pub use frame::{CRC, EncodeError, FrameError, MAX_ENCODED_LEN, MAX_FRAME_LEN, decode_frame, encode_frame};
pub use message::{FaultCode, Flags, HelloReply, HostMsg, MAX_DUTY, McuMsg, Sample};
#[cfg(feature = "std")]
pub use stream::StreamDecoder;

/// Protocol version spoken by this crate; both ends must agree.
pub const PROTOCOL_VERSION: u16 = 2;

/// The UART speed of the link, baud (8N1): what every mwr firmware and the
/// twin speak unless told otherwise.
pub const BAUD: u32 = 115_200;

/// Version of the firmware core, `[major, minor, patch]`.
pub const FIRMWARE_VERSION: [u8; 3] = [0, 2, 0];
