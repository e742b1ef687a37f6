//! The hex test vectors of PROTOCOL.md, asserted byte for byte.

#[path = "common/vectors_msgs.rs"]
mod msgs;

use firmware_proto::{HostMsg, MAX_FRAME_LEN, McuMsg, decode_frame, encode_frame};

fn unhex(s: &str) -> Vec<u8> {
    s.split_whitespace().map(|b| u8::from_str_radix(b, 16).unwrap()).collect()
}

/// Same order as `msgs::HOST`, then `msgs::MCU`; copied from PROTOCOL.md.
const HOST_WIRE: &[&str] = &[
    "00 01 06 02 d3 73 d7 af 00",
    "00 08 01 ac 02 f0 01 ef 01 07 fd 03 90 65 fc c9 00",
    "00 06 02 a1 8e 0c 3c 00",
    "00 09 03 64 88 27 26 b4 7f 2a 00",
    "00 0b 04 ef fd b6 f5 0d 26 96 72 22 00",
];

const MCU_WIRE: &[&str] = &[
    "00 01 02 02 02 02 09 0a 88 27 64 a0 0f 65 f9 00",
    "00 19 01 d2 09 90 cb f8 02 ee ff 03 19 c0 b8 02 03 ac 02 44 a8 5f 58 f7 40 b8 00",
    "00 0b 02 ef fd b6 f5 0d 3b 75 2b f4 00",
    "00 09 03 01 ac 02 0c 88 8f de 00",
    "00 09 04 64 88 27 9f 8c a8 b7 00",
];

fn check<T>(msg: &T, wire: &str)
where
    T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + core::fmt::Debug,
{
    let want = unhex(wire);
    let mut out = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(msg, &mut out).unwrap();
    assert_eq!(&out[..n], &want[..], "encoding of {msg:?}");
    let mut inner = want[1..want.len() - 1].to_vec();
    assert_eq!(&decode_frame::<T>(&mut inner).unwrap(), msg);
}

#[test]
fn host_vectors() {
    assert_eq!(msgs::HOST.len(), HOST_WIRE.len());
    for (m, w) in msgs::HOST.iter().zip(HOST_WIRE) {
        check::<HostMsg>(m, w);
    }
}

#[test]
fn mcu_vectors() {
    assert_eq!(msgs::MCU.len(), MCU_WIRE.len());
    for (m, w) in msgs::MCU.iter().zip(MCU_WIRE) {
        check::<McuMsg>(m, w);
    }
}

/// Version 1's `Hello` and `HelloReply`: their encoding never changes.
const FROZEN_WIRE: [&str; 2] =
    ["00 01 06 01 69 22 de 36 00", "00 01 02 01 02 01 09 0a 88 27 64 ed 7a 7e f1 00"];

#[test]
fn hello_and_its_reply_are_frozen() {
    check::<HostMsg>(&msgs::FROZEN_HOST, FROZEN_WIRE[0]);
    check::<McuMsg>(&msgs::FROZEN_MCU, FROZEN_WIRE[1]);
}

#[test]
fn protocol_md_carries_the_same_vectors() {
    let doc = include_str!("../PROTOCOL.md");
    for w in HOST_WIRE.iter().chain(MCU_WIRE).chain(&FROZEN_WIRE) {
        assert!(doc.contains(w), "PROTOCOL.md lacks the vector `{w}`");
    }
}
