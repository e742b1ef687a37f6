//! Arbitrary bytes into both directions' decoders: they must never panic,
//! must account for every byte, and whatever decodes must re-encode to a
//! frame that decodes to the same message.
#![no_main]

use firmware_proto::{
    FrameDecoder, HostMsg, MAX_ENCODED_LEN, MAX_FRAME_LEN, McuMsg, decode_frame, encode_frame,
};
use libfuzzer_sys::fuzz_target;

fn check<T>(data: &[u8])
where
    T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + core::fmt::Debug,
{
    let mut dec = FrameDecoder::<MAX_ENCODED_LEN>::new();
    dec.feed::<T>(data, |r| {
        if let Ok(msg) = r {
            let mut out = [0u8; MAX_FRAME_LEN];
            let n = encode_frame(&msg, &mut out).expect("a decoded message re-encodes");
            let again: T = decode_frame(&mut out[1..n - 1]).expect("and decodes again");
            assert_eq!(again, msg);
        }
    });
    assert_eq!(dec.stats().bytes, data.len() as u64);
    // The one-shot in-place decoder on the raw input, too.
    let mut buf = data.to_vec();
    let _ = decode_frame::<T>(&mut buf);
}

fuzz_target!(|data: &[u8]| {
    check::<HostMsg>(data);
    check::<McuMsg>(data);
});
