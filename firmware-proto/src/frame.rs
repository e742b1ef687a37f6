//! Framing: postcard body, CRC-32, COBS, and a `0x00` delimiter on each side.
//!
//! ```text
//! wire  = 0x00 ‖ COBS(body ‖ crc32_le(body)) ‖ 0x00
//! body  = postcard(message)
//! ```
//!
//! The leading delimiter is what makes the link self-healing: line noise
//! merges with *something* before the next `0x00`, and because every frame
//! starts with its own `0x00`, that something is never the next good frame.

use crc::{CRC_32_ISO_HDLC, Crc};
use serde::{Serialize, de::DeserializeOwned};

/// CRC-32/ISO-HDLC (the zlib/Ethernet CRC): poly `0x04C11DB7`, reflected in
/// and out, init and xorout `0xFFFFFFFF`, check value `0xCBF43926`.
pub const CRC: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// Bytes of CRC after the postcard body.
pub const CRC_LEN: usize = 4;

/// Largest postcard encoding of any message (the largest today is a
/// [`Sample`](crate::Sample) at 32 bytes; the rest is headroom).
pub const MAX_MSG_LEN: usize = 48;

/// Largest body + CRC before COBS.
pub const MAX_BODY_LEN: usize = MAX_MSG_LEN + CRC_LEN;

/// Largest COBS-encoded frame, delimiters excluded. The stream decoder drops
/// anything longer as oversize.
pub const MAX_ENCODED_LEN: usize = cobs::max_encoding_length(MAX_BODY_LEN);

/// Largest frame on the wire, both delimiters included; size transmit
/// buffers with it.
pub const MAX_FRAME_LEN: usize = MAX_ENCODED_LEN + 2;

/// Why a message could not be framed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The message encodes to more than [`MAX_MSG_LEN`] bytes.
    #[error("message longer than {MAX_MSG_LEN} bytes")]
    MessageTooLong,
    /// The output buffer is shorter than the frame.
    #[error("output buffer too small for the frame")]
    BufferTooSmall,
}

/// Why received bytes are not a valid frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// More than [`MAX_ENCODED_LEN`] bytes arrived without a delimiter.
    #[error("frame longer than {MAX_ENCODED_LEN} bytes")]
    Oversize,
    /// The COBS encoding is invalid.
    #[error("invalid COBS encoding")]
    Cobs,
    /// Fewer bytes than a tag and a CRC.
    #[error("frame too short ({0} bytes decoded)")]
    TooShort(usize),
    /// The CRC does not match the body.
    #[error("CRC mismatch: frame says {received:#010x}, body gives {computed:#010x}")]
    Crc {
        /// CRC carried by the frame.
        received: u32,
        /// CRC computed over the received body.
        computed: u32,
    },
    /// The CRC matched but the body is not a known message.
    #[error("body is not a valid message")]
    Decode,
    /// The body holds a message followed by extra bytes.
    #[error("{0} trailing bytes after the message")]
    TrailingBytes(usize),
}

/// Writes `msg` as one complete wire frame (both delimiters) into `out`;
/// returns the number of bytes written.
pub fn encode_frame<T: Serialize>(msg: &T, out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut body = [0u8; MAX_BODY_LEN];
    let n = postcard::serialize_with_flavor(msg, Body { buf: &mut body, len: 0 })
        .map_err(|_| EncodeError::MessageTooLong)?;
    let crc = CRC.checksum(&body[..n]);
    body[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let body = &body[..n + CRC_LEN];

    if out.len() < cobs::max_encoding_length(body.len()) + 2 {
        return Err(EncodeError::BufferTooSmall);
    }
    out[0] = 0;
    let m = cobs::try_encode(body, &mut out[1..]).map_err(|_| EncodeError::BufferTooSmall)?;
    out[m + 1] = 0;
    Ok(m + 2)
}

/// A postcard storage flavor over a fixed body buffer that writes byte by
/// byte: postcard's own `Slice` copies each varint with `memcpy`, a call that
/// costs more than the two or three bytes it moves (measurable on the twin,
/// and on a Cortex-M0).
struct Body<'a> {
    buf: &'a mut [u8; MAX_BODY_LEN],
    len: usize,
}

impl postcard::ser_flavors::Flavor for Body<'_> {
    type Output = usize;

    #[inline]
    fn try_extend(&mut self, data: &[u8]) -> postcard::Result<()> {
        for &b in data {
            self.try_push(b)?;
        }
        Ok(())
    }

    #[inline]
    fn try_push(&mut self, data: u8) -> postcard::Result<()> {
        if self.len >= MAX_MSG_LEN {
            return Err(postcard::Error::SerializeBufferFull);
        }
        self.buf[self.len] = data;
        self.len += 1;
        Ok(())
    }

    fn finalize(self) -> postcard::Result<usize> {
        Ok(self.len)
    }
}

/// Decodes one frame **in place**: `encoded` is what arrived between two
/// delimiters (no `0x00` inside). The buffer is overwritten with the body.
pub fn decode_frame<T: DeserializeOwned>(encoded: &mut [u8]) -> Result<T, FrameError> {
    if encoded.len() > MAX_ENCODED_LEN {
        return Err(FrameError::Oversize);
    }
    if encoded.contains(&0) {
        return Err(FrameError::Cobs);
    }
    let n = cobs::decode_in_place(encoded).map_err(|_| FrameError::Cobs)?;
    if n < 1 + CRC_LEN {
        return Err(FrameError::TooShort(n));
    }
    let (body, crc) = encoded[..n].split_at(n - CRC_LEN);
    let received = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    let computed = CRC.checksum(body);
    if received != computed {
        return Err(FrameError::Crc { received, computed });
    }
    let (msg, rest) = postcard::take_from_bytes(body).map_err(|_| FrameError::Decode)?;
    if !rest.is_empty() {
        return Err(FrameError::TrailingBytes(rest.len()));
    }
    Ok(msg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{HostMsg, McuMsg};

    #[test]
    fn crc_parameters_match_the_documented_check_value() {
        assert_eq!(CRC.checksum(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn round_trip_and_delimiters() {
        let msg = HostMsg::SetPwm { seq: 7, duty: [255, -255, 0, 1] };
        let mut out = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(&msg, &mut out).unwrap();
        assert_eq!(out[0], 0);
        assert_eq!(out[n - 1], 0);
        assert!(!out[1..n - 1].contains(&0));
        assert_eq!(decode_frame::<HostMsg>(&mut out[1..n - 1]), Ok(msg));
    }

    #[test]
    fn short_buffer_is_an_error_not_a_panic() {
        let mut out = [0u8; 4];
        assert_eq!(encode_frame(&HostMsg::Stop, &mut out), Err(EncodeError::BufferTooSmall));
    }

    #[test]
    fn trailing_bytes_are_rejected() {
        // A valid `Stop` body (tag 2) with one junk byte, correctly CRC'd.
        let body = [2u8, 9];
        let mut raw = [0u8; 6];
        raw[..2].copy_from_slice(&body);
        raw[2..].copy_from_slice(&CRC.checksum(&body).to_le_bytes());
        let mut enc = [0u8; 8];
        let m = cobs::try_encode(&raw, &mut enc).unwrap();
        assert_eq!(decode_frame::<HostMsg>(&mut enc[..m]), Err(FrameError::TrailingBytes(1)));
    }

    #[test]
    fn wrong_direction_is_a_decode_error() {
        // Tag 9 exists in neither enum.
        let body = [9u8];
        let mut raw = [0u8; 5];
        raw[0] = body[0];
        raw[1..].copy_from_slice(&CRC.checksum(&body).to_le_bytes());
        let mut enc = [0u8; 8];
        let m = cobs::try_encode(&raw, &mut enc).unwrap();
        assert_eq!(decode_frame::<McuMsg>(&mut enc[..m]), Err(FrameError::Decode));
    }
}
