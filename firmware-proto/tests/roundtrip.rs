//! Every message survives encode → decode, for arbitrary field values.

use firmware_proto::{
    FaultCode, Flags, FrameDecoder, HelloReply, HostMsg, MAX_FRAME_LEN, McuMsg, Sample, decode_frame,
    encode_frame,
};
use proptest::prelude::*;

fn host_msg() -> impl Strategy<Value = HostMsg> {
    prop_oneof![
        any::<u16>().prop_map(|v| HostMsg::Hello { protocol_version: v }),
        (any::<u32>(), any::<[i16; 4]>()).prop_map(|(seq, duty)| HostMsg::SetPwm { seq, duty }),
        Just(HostMsg::Stop),
        (any::<u16>(), any::<u32>())
            .prop_map(|(w, s)| HostMsg::Configure { watchdog_ms: w, sample_period_us: s }),
        any::<u32>().prop_map(|nonce| HostMsg::Ping { nonce }),
    ]
}

fn fault_code() -> impl Strategy<Value = FaultCode> {
    prop_oneof![
        Just(FaultCode::ProtocolMismatch),
        Just(FaultCode::InvalidDuty),
        Just(FaultCode::WatchdogTripped),
        Just(FaultCode::MouseTimeout),
        Just(FaultCode::MouseSync),
    ]
}

fn mcu_msg() -> impl Strategy<Value = McuMsg> {
    prop_oneof![
        (any::<u16>(), any::<[u8; 3]>(), any::<u16>(), any::<u32>(), any::<u16>()).prop_map(
            |(p, f, u, s, w)| McuMsg::HelloReply(HelloReply {
                protocol_version: p,
                firmware_version: f,
                um_per_count: u,
                sample_period_us: s,
                watchdog_ms: w,
            })
        ),
        (any::<u32>(), any::<u32>(), any::<[[u16; 2]; 2]>(), any::<u32>(), any::<u8>(), any::<u16>())
            .prop_map(|(seq, t_us, mice, a, f, b)| McuMsg::Sample(Sample {
                seq,
                t_us,
                mice,
                applied_cmd_seq: a,
                flags: Flags(f),
                battery_mv: b,
            })),
        any::<u32>().prop_map(|nonce| McuMsg::Pong { nonce }),
        (fault_code(), any::<u32>()).prop_map(|(code, detail)| McuMsg::Fault { code, detail }),
        (any::<u16>(), any::<u32>())
            .prop_map(|(w, s)| McuMsg::Configured { watchdog_ms: w, sample_period_us: s }),
    ]
}

fn round_trip<T>(msg: &T) -> Result<(), TestCaseError>
where
    T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + core::fmt::Debug,
{
    let mut out = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(msg, &mut out)
        .map_err(|e| TestCaseError::fail(format!("does not fit a frame: {e:?}")))?;
    prop_assert_eq!(out[0], 0);
    prop_assert_eq!(out[n - 1], 0);
    prop_assert!(!out[1..n - 1].contains(&0));
    let decoded: T = decode_frame(&mut out[1..n - 1])
        .map_err(|e| TestCaseError::fail(format!("does not decode: {e:?}")))?;
    prop_assert_eq!(&decoded, msg);
    Ok(())
}

proptest! {
    #[test]
    fn host_messages_round_trip(msg in host_msg()) {
        round_trip(&msg)?;
    }

    #[test]
    fn mcu_messages_round_trip(msg in mcu_msg()) {
        round_trip(&msg)?;
    }

    /// A stream of frames split at arbitrary points decodes to the same messages.
    #[test]
    fn streams_survive_any_chunking(msgs in prop::collection::vec(mcu_msg(), 1..20), cut in 1usize..17) {
        let mut wire = Vec::new();
        for m in &msgs {
            let mut out = [0u8; MAX_FRAME_LEN];
            let n = encode_frame(m, &mut out).unwrap();
            wire.extend_from_slice(&out[..n]);
        }
        let mut dec = FrameDecoder::<{ firmware_proto::MAX_ENCODED_LEN }>::new();
        let mut got = Vec::new();
        for chunk in wire.chunks(cut) {
            dec.feed::<McuMsg>(chunk, |r| got.push(r.unwrap()));
        }
        prop_assert_eq!(got, msgs);
        prop_assert_eq!(dec.stats().frames_bad(), 0);
    }
}

/// The worst-case message sizes stay within the documented limits.
#[test]
fn worst_case_sizes_fit() {
    let big_sample = McuMsg::Sample(Sample {
        seq: u32::MAX,
        t_us: u32::MAX,
        mice: [[u16::MAX; 2]; 2],
        applied_cmd_seq: u32::MAX,
        flags: Flags(0xFF),
        battery_mv: u16::MAX,
    });
    let body = postcard::to_stdvec(&big_sample).unwrap();
    assert_eq!(body.len(), 32, "largest message, as PROTOCOL.md states");
    let set = HostMsg::SetPwm { seq: u32::MAX, duty: [i16::MIN; 4] };
    assert!(postcard::to_stdvec(&set).unwrap().len() <= 32);
    let mut out = [0u8; MAX_FRAME_LEN];
    assert!(encode_frame(&big_sample, &mut out).is_ok());
}
