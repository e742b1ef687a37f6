//! The one gate every MCAP file passes before the `mcap` crate reads it.
//!
//! The crate trusts the lengths a file declares: a header length of 2^64−1
//! panics inside its linear reader, a string length of 2^32−1 makes it
//! allocate 4 GiB before it notices the file is 60 bytes long (foxglove/mcap
//! #1479 and #1480 were bugs of this kind). A recording comes from disk —
//! a power cut, a bad SD card, a file someone copied in — so it is hostile
//! input. [`check`] walks the file's record structure (MCAP spec, linear
//! layout: magic, records, magic) and every length-prefixed field of the
//! records mwr reads, against the bytes that actually remain, before anything
//! is allocated; [`read_guarded`] then runs the crate's reader with a panic
//! turned into an error for that file, for the bugs a structural check
//! cannot foresee. Both: the check keeps allocations bounded by the file's
//! size (a panic cannot be caught when the allocator aborts), the guard
//! keeps a crate bug from taking the daemon down.
//!
//! This file uses nothing but `std` so that the recording fuzz target
//! (`fuzz/fuzz_targets/recording_reader.rs`) can include it as it is.

use std::fmt;

/// The MCAP magic, at both ends of a file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Why a file is not a readable recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damaged {
    /// Byte offset of the problem in the file.
    pub offset: usize,
    /// What is wrong there.
    pub what: String,
}

impl fmt::Display for Damaged {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} at byte {}", self.what, self.offset)
    }
}

impl std::error::Error for Damaged {}

fn damaged(offset: usize, what: impl Into<String>) -> Damaged {
    Damaged { offset, what: what.into() }
}

/// A cursor over one record's body, that refuses to read past its end.
struct Body<'a> {
    bytes: &'a [u8],
    at: usize,
    /// The body's offset in the file, for messages.
    base: usize,
    opcode: u8,
}

impl<'a> Body<'a> {
    fn take(&mut self, n: u64, field: &str) -> Result<&'a [u8], Damaged> {
        let left = (self.bytes.len() - self.at) as u64;
        if n > left {
            return Err(damaged(
                self.base + self.at,
                format!("record 0x{:02x}: {field} needs {n} bytes, {left} remain in the record", self.opcode),
            ));
        }
        let s = &self.bytes[self.at..self.at + n as usize];
        self.at += n as usize;
        Ok(s)
    }
    fn fixed(&mut self, n: u64, field: &str) -> Result<(), Damaged> {
        self.take(n, field).map(|_| ())
    }
    fn u32(&mut self, field: &str) -> Result<u32, Damaged> {
        let b = self.take(4, field)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self, field: &str) -> Result<u64, Damaged> {
        let b = self.take(8, field)?;
        Ok(u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
    }
    /// A string: u32 length, UTF-8 bytes.
    fn string(&mut self, field: &str) -> Result<&'a [u8], Damaged> {
        let n = self.u32(field)?;
        let s = self.take(n as u64, field)?;
        std::str::from_utf8(s).map_err(|_| {
            damaged(self.base + self.at, format!("record 0x{:02x}: {field} is not UTF-8", self.opcode))
        })?;
        Ok(s)
    }
    /// Bytes with a u32 length (a schema's data) or u64 length (the rest).
    fn bytes32(&mut self, field: &str) -> Result<&'a [u8], Damaged> {
        let n = self.u32(field)?;
        self.take(n as u64, field)
    }
    fn bytes64(&mut self, field: &str) -> Result<&'a [u8], Damaged> {
        let n = self.u64(field)?;
        self.take(n, field)
    }
    /// A map or array: u32 byte length, then entries that must fill it
    /// exactly (`entry` reads one from the sub-cursor).
    fn group(&mut self, field: &str, entry: fn(&mut Body<'a>) -> Result<(), Damaged>) -> Result<(), Damaged> {
        let base = self.base + self.at + 4;
        let bytes = self.bytes32(field)?;
        let mut inner = Body { bytes, at: 0, base, opcode: self.opcode };
        while inner.at < inner.bytes.len() {
            entry(&mut inner)?;
        }
        Ok(())
    }
}

fn string_pair<'a>(b: &mut Body<'a>) -> Result<(), Damaged> {
    b.string("map key")?;
    b.string("map value").map(|_| ())
}

fn u16_u64<'a>(b: &mut Body<'a>) -> Result<(), Damaged> {
    b.fixed(10, "map entry")
}

fn u64_u64<'a>(b: &mut Body<'a>) -> Result<(), Damaged> {
    b.fixed(16, "array entry")
}

/// Checks one record's fields (those of the spec's opcodes; an unknown
/// opcode is skipped, as the spec asks). `in_chunk` records are those a
/// chunk may hold.
fn check_record(opcode: u8, body: &[u8], base: usize, depth: u8) -> Result<(), Damaged> {
    let mut b = Body { bytes: body, at: 0, base, opcode };
    match opcode {
        0x01 => {
            b.string("profile")?;
            b.string("library")?;
        }
        0x02 => b.fixed(20, "footer")?,
        0x03 => {
            b.fixed(2, "schema id")?;
            b.string("schema name")?;
            b.string("schema encoding")?;
            b.bytes32("schema data")?;
        }
        0x04 => {
            b.fixed(4, "channel ids")?;
            b.string("topic")?;
            b.string("message encoding")?;
            b.group("channel metadata", string_pair)?;
        }
        0x05 => b.fixed(22, "message header")?,
        0x06 => {
            if depth > 0 {
                return Err(damaged(base, "a chunk inside a chunk"));
            }
            b.fixed(16, "chunk times")?;
            let size = b.u64("uncompressed size")?;
            b.fixed(4, "uncompressed crc")?;
            let compression = b.string("compression")?;
            if !compression.is_empty() {
                return Err(damaged(
                    base,
                    format!(
                        "a chunk compressed with {:?}: mwr writes and reads uncompressed recordings",
                        String::from_utf8_lossy(compression)
                    ),
                ));
            }
            let records_base = base + b.at + 8;
            let records = b.bytes64("chunk records")?;
            if size != records.len() as u64 {
                return Err(damaged(
                    base,
                    format!("chunk says {size} bytes uncompressed, holds {}", records.len()),
                ));
            }
            check_records(records, records_base, depth + 1)?;
        }
        0x07 => {
            b.fixed(2, "channel id")?;
            b.group("message index", u64_u64)?;
        }
        0x08 => {
            b.fixed(32, "chunk index offsets")?;
            b.group("message index offsets", u16_u64)?;
            b.fixed(8, "message index length")?;
            b.string("compression")?;
            b.fixed(16, "chunk sizes")?;
        }
        0x09 => {
            b.fixed(16, "attachment times")?;
            b.string("attachment name")?;
            b.string("media type")?;
            b.bytes64("attachment data")?;
            b.fixed(4, "attachment crc")?;
        }
        0x0a => {
            b.fixed(40, "attachment index")?;
            b.string("attachment name")?;
            b.string("media type")?;
        }
        0x0b => {
            b.fixed(42, "statistics")?;
            b.group("channel message counts", u16_u64)?;
        }
        0x0c => {
            b.string("metadata name")?;
            b.group("metadata", string_pair)?;
        }
        0x0d => {
            b.fixed(16, "metadata index")?;
            b.string("metadata name")?;
        }
        0x0e => b.fixed(17, "summary offset")?,
        0x0f => b.fixed(4, "data end")?,
        _ => {}
    }
    Ok(())
}

/// Walks `bytes` as a sequence of whole records: opcode, u64 length, body.
/// (An unknown opcode is skipped, as the spec asks; [`check`] refuses one
/// at the top level, where mwr's writer uses none.)
fn check_records(bytes: &[u8], base: usize, depth: u8) -> Result<(), Damaged> {
    let mut at = 0;
    while at < bytes.len() {
        if bytes.len() - at < 9 {
            return Err(damaged(base + at, format!("{} bytes where a record needs 9", bytes.len() - at)));
        }
        let opcode = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap_or([0; 8]));
        let left = (bytes.len() - at - 9) as u64;
        if len > left {
            return Err(damaged(
                base + at,
                format!("record 0x{opcode:02x} declares {len} bytes, {left} remain"),
            ));
        }

        let body = &bytes[at + 9..at + 9 + len as usize];
        check_record(opcode, body, base + at + 9, depth)?;
        at += 9 + len as usize;
    }
    Ok(())
}

/// The largest record a file cut short may have been writing, bytes: mwr's
/// chunks are a few MB; a length beyond this is damage, not a cut.
const MAX_CUT_RECORD: u64 = 1 << 30;

/// What [`check`] found in a readable file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Checked {
    /// Bytes that hold whole records (the magic included): the whole file,
    /// or where a file cut short by a crash stops making sense.
    pub readable: usize,
    /// The file ends inside a record, or without its footer and magic.
    pub cut: bool,
}

/// Checks that `bytes` is an MCAP file whose every declared length fits
/// the bytes that remain. A file cut short by a crash — it ends without its
/// closing magic, inside or after a record the writer was writing — is
/// readable up to its last whole record; anything else that does not fit
/// is [`Damaged`].
pub fn check(bytes: &[u8]) -> Result<Checked, Damaged> {
    if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC[..] {
        return Err(damaged(0, "no MCAP magic: not an MCAP file"));
    }
    let mut at = MAGIC.len();
    loop {
        let rest = &bytes[at..];
        if rest == &MAGIC[..] {
            return Ok(Checked { readable: bytes.len(), cut: false });
        }
        if rest.is_empty() {
            return Ok(Checked { readable: at, cut: true });
        }
        if !(0x01..=0x0f).contains(&rest[0]) {
            return Err(damaged(at, format!("unknown record opcode 0x{:02x}", rest[0])));
        }
        if rest.len() < 9 {
            return Ok(Checked { readable: at, cut: true });
        }
        let len = u64::from_le_bytes(rest[1..9].try_into().unwrap_or([0; 8]));
        if len > (rest.len() - 9) as u64 {
            // The writer streams a chunk: its length reads 2^64−1 until the
            // chunk is finished and the length written over it.
            let chunk_in_progress = rest[0] == 0x06 && len == u64::MAX;
            if len > MAX_CUT_RECORD && !chunk_in_progress {
                return Err(damaged(at, format!("record 0x{:02x} declares {len} bytes", rest[0])));
            }
            return Ok(Checked { readable: at, cut: true });
        }
        let end = at + 9 + len as usize;
        check_records(&bytes[at..end], at, 0)?;
        at = end;
    }
}

/// [`check`]s the file, then runs `read` on its readable part with a panic
/// inside it (a bug of the MCAP crate on bytes the check let through)
/// turned into [`Damaged`].
pub fn read_guarded<T>(bytes: &[u8], read: impl FnOnce(&[u8], Checked) -> T) -> Result<T, Damaged> {
    let checked = check(bytes)?;
    let part = &bytes[..checked.readable];
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read(part, checked))).map_err(|p| {
        let why = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".into());
        damaged(0, format!("the MCAP reader failed on it: {why}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
        let mut r = vec![opcode];
        r.extend((body.len() as u64).to_le_bytes());
        r.extend(body);
        r
    }

    fn string(s: &[u8]) -> Vec<u8> {
        let mut r = (s.len() as u32).to_le_bytes().to_vec();
        r.extend(s);
        r
    }

    fn file(records: &[Vec<u8>]) -> Vec<u8> {
        let mut f = MAGIC.to_vec();
        records.iter().for_each(|r| f.extend(r));
        f.extend(MAGIC);
        f
    }

    #[test]
    fn a_well_formed_file_passes_and_lengths_past_the_end_do_not() {
        let header = record(0x01, &[string(b""), string(b"mwr")].concat());
        let whole = file(std::slice::from_ref(&header));
        assert_eq!(check(&whole), Ok(Checked { readable: whole.len(), cut: false }));
        let after = 8 + header.len();
        assert_eq!(check(&whole[..after]), Ok(Checked { readable: after, cut: true }), "cut after a record");
        assert_eq!(check(&whole[..after - 3]), Ok(Checked { readable: 8, cut: true }), "cut inside one");

        let mut huge = MAGIC.to_vec();
        huge.push(0x01);
        huge.extend(u64::MAX.to_le_bytes());
        let e = check(&huge).unwrap_err();
        assert!(e.what.contains("declares 18446744073709551615 bytes"), "{e}");
        huge[8] = 0x06;
        assert_eq!(check(&huge), Ok(Checked { readable: 8, cut: true }), "a chunk the writer was writing");

        let long_name = record(0x01, &[u32::MAX.to_le_bytes().to_vec(), vec![0; 4]].concat());
        let e = check(&file(&[long_name])).unwrap_err();
        assert!(e.what.contains("profile needs 4294967295 bytes"), "{e}");

        let mut ff = MAGIC.to_vec();
        ff.extend(vec![0xff; 65536]);
        assert!(check(&ff).is_err());
        assert!(check(b"not mcap").unwrap_err().what.contains("no MCAP magic"));
    }

    #[test]
    fn chunks_are_checked_inside_and_compressed_ones_refused() {
        let inner = record(0x05, &[0u8; 22]);
        let chunk = |size: u64, compression: &[u8], records: &[u8]| {
            let mut b = vec![0u8; 16];
            b.extend(size.to_le_bytes());
            b.extend([0u8; 4]);
            b.extend(string(compression));
            b.extend((records.len() as u64).to_le_bytes());
            b.extend(records);
            record(0x06, &b)
        };
        assert!(check(&file(&[chunk(inner.len() as u64, b"", &inner)])).is_ok_and(|c| !c.cut));
        assert!(check(&file(&[chunk(1 << 40, b"", &inner)])).unwrap_err().what.contains("uncompressed"));
        assert!(
            check(&file(&[chunk(inner.len() as u64, b"zstd", &inner)])).unwrap_err().what.contains("zstd")
        );
        let short_message = record(0x05, &[0u8; 3]);
        let e = check(&file(&[chunk(short_message.len() as u64, b"", &short_message)])).unwrap_err();
        assert!(e.what.contains("message header"), "{e}");
    }

    #[test]
    fn a_panic_in_the_reader_is_an_error_for_that_file() {
        let f = file(&[]);
        let r: Result<(), _> = read_guarded(&f, |_, _| panic!("index out of range"));
        assert!(r.unwrap_err().what.contains("index out of range"));
        assert_eq!(read_guarded(&f, |b, _| b.len()), Ok(16));
    }
}
