//! Prints the hex test vectors of PROTOCOL.md: `cargo run -p firmware-proto --example vectors`.
use firmware_proto::*;

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect::<Vec<_>>().join(" ")
}

fn show<T: serde::Serialize + core::fmt::Debug>(m: &T) {
    let body = postcard::to_stdvec(m).unwrap();
    let mut out = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(m, &mut out).unwrap();
    println!(
        "{m:?}\n  body  {}\n  crc   {:08x}\n  wire  {}",
        hex(&body),
        CRC.checksum(&body),
        hex(&out[..n])
    );
}

fn main() {
    for m in vectors::HOST {
        show(m);
    }
    for m in vectors::MCU {
        show(m);
    }
    show(&vectors::FROZEN_HOST);
    show(&vectors::FROZEN_MCU);
}

mod vectors {
    include!("../tests/common/vectors_msgs.rs");
}
