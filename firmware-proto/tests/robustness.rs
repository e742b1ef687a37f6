//! The decoder against a hostile line: arbitrary bytes, bit flips, garbage bursts.

use firmware_proto::{
    Flags, FrameDecoder, FrameError, HostMsg, MAX_ENCODED_LEN, MAX_FRAME_LEN, McuMsg, Sample, StreamDecoder,
    encode_frame,
};
use proptest::prelude::*;

// The frozen messages are for the vector test; this target uses the list.
#[allow(dead_code)]
#[path = "common/vectors_msgs.rs"]
mod msgs;

fn wire<T: serde::Serialize>(m: &T) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(m, &mut out).unwrap();
    out[..n].to_vec()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Never panics, and every byte is accounted for.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let mut host = FrameDecoder::<MAX_ENCODED_LEN>::new();
        let mut mcu = FrameDecoder::<MAX_ENCODED_LEN>::new();
        for &b in &bytes {
            let _ = host.push::<McuMsg>(b);
            let _ = mcu.push::<HostMsg>(b);
        }
        prop_assert_eq!(host.stats().bytes, bytes.len() as u64);
        let mut inner = bytes.clone();
        inner.retain(|&b| b != 0);
        let _ = firmware_proto::decode_frame::<McuMsg>(&mut inner);
    }

    /// After any burst of garbage, every following frame is recovered.
    #[test]
    fn frames_after_garbage_are_recovered(
        garbage in prop::collection::vec(any::<u8>(), 0..300),
        seqs in prop::collection::vec(any::<u32>(), 1..10),
    ) {
        let msgs: Vec<McuMsg> = seqs.iter().map(|&s| McuMsg::Sample(Sample {
            seq: s, t_us: s.wrapping_mul(7), mice: [[1, 65_534], [3, 65_532]],
            applied_cmd_seq: s / 2, flags: Flags::MOTORS_IDLE, battery_mv: 12_000,
        })).collect();
        let mut stream = garbage.clone();
        for m in &msgs {
            stream.extend(wire(m));
        }
        let mut dec = StreamDecoder::<McuMsg>::new();
        dec.extend(&stream);
        let mut got = Vec::new();
        while let Some(m) = dec.next_message() {
            got.push(m);
        }
        // Garbage may, with vanishing odds, contain a valid frame of its own;
        // the real frames must all come out, in order, at the end.
        prop_assert!(got.len() >= msgs.len());
        prop_assert_eq!(&got[got.len() - msgs.len()..], &msgs[..]);
    }
}

/// Flip every single bit of every vector frame: nothing may decode.
#[test]
fn every_single_bit_flip_is_rejected() {
    let frames: Vec<Vec<u8>> = msgs::HOST.iter().map(wire).chain(msgs::MCU.iter().map(wire)).collect();
    let mut flips = 0;
    for f in &frames {
        for i in 0..f.len() {
            for bit in 0..8 {
                let mut g = f.clone();
                g[i] ^= 1 << bit;
                let mut a = FrameDecoder::<MAX_ENCODED_LEN>::new();
                let mut b = FrameDecoder::<MAX_ENCODED_LEN>::new();
                let mut ok = 0;
                a.feed::<HostMsg>(&g, |r| ok += r.is_ok() as usize);
                b.feed::<McuMsg>(&g, |r| ok += r.is_ok() as usize);
                // A trailing delimiter flipped away leaves the frame pending:
                // close it, as the next frame's leading delimiter would.
                a.feed::<HostMsg>(&[0], |r| ok += r.is_ok() as usize);
                b.feed::<McuMsg>(&[0], |r| ok += r.is_ok() as usize);
                assert_eq!(ok, 0, "frame {f:02x?} with byte {i} bit {bit} flipped decoded");
                flips += 1;
            }
        }
    }
    assert!(flips > 1000);
}

#[test]
fn oversize_frames_are_counted_and_dropped() {
    let mut dec = StreamDecoder::<McuMsg>::new();
    dec.extend(&[0x11; 3 * MAX_ENCODED_LEN]);
    dec.extend(&wire(&McuMsg::Pong { nonce: 5 }));
    assert_eq!(dec.next_frame(), Some(Err(FrameError::Oversize)));
    assert_eq!(dec.next_frame(), Some(Ok(McuMsg::Pong { nonce: 5 })));
    assert_eq!(dec.stats().oversize, 1);
}

#[test]
fn corrupt_frames_are_counted_by_kind() {
    let mut dec = StreamDecoder::<McuMsg>::new();
    let mut f = wire(&McuMsg::Pong { nonce: 5 });
    f[3] ^= 0x10; // a data byte: CRC error
    dec.extend(&f);
    dec.extend(&[0, 0x05, 0x01, 0]); // COBS code runs past the end
    assert!(matches!(dec.next_frame(), Some(Err(FrameError::Crc { .. }))));
    assert!(matches!(dec.next_frame(), Some(Err(FrameError::Cobs))));
    let s = dec.stats();
    assert_eq!((s.crc_errors, s.cobs_errors, s.frames_ok), (1, 1, 0));
}
