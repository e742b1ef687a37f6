//! `mwr sim` serves the twin over a real pseudo-terminal: open the printed
//! path with tokio-serial, handshake, and receive samples at the sample rate.

use std::io::BufRead;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use firmware_proto::{HostMsg, McuMsg, PROTOCOL_VERSION, StreamDecoder};
use mwr::session::encode_into;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio_serial::SerialPortBuilderExt;

struct Killed(Child);
impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[tokio::test]
async fn handshake_and_samples_over_the_pty() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_mwr"))
        .arg("sim")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn mwr sim");
    let mut first = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap()).read_line(&mut first).unwrap();
    let _guard = Killed(child);
    let path = first.trim().to_string();
    assert!(path.starts_with("/dev/pts/"), "first line was {first:?}");

    let mut port = tokio_serial::new(&path, 115_200).open_native_async().expect("open pty");
    let mut out = Vec::new();
    encode_into(&HostMsg::Hello { protocol_version: PROTOCOL_VERSION }, &mut out);
    port.write_all(&out).await.unwrap();

    let mut dec = StreamDecoder::<McuMsg>::new();
    let mut buf = [0u8; 512];
    let mut reply = None;
    let mut samples = Vec::new();
    let start = Instant::now();
    let mut counting_since = None;
    while start.elapsed() < Duration::from_secs(5) {
        let n = tokio::time::timeout(Duration::from_millis(200), port.read(&mut buf))
            .await
            .expect("the twin went silent")
            .unwrap();
        dec.extend(&buf[..n]);
        while let Some(m) = dec.next_message() {
            match m {
                McuMsg::HelloReply(r) => {
                    reply = Some(r);
                    counting_since = Some(Instant::now());
                }
                McuMsg::Sample(s) if counting_since.is_some() => samples.push(s),
                _ => {}
            }
        }
        if counting_since.is_some_and(|t| t.elapsed() >= Duration::from_secs(1)) {
            break;
        }
    }
    let reply = reply.expect("no HelloReply");
    assert_eq!(reply.protocol_version, PROTOCOL_VERSION);
    let elapsed = counting_since.unwrap().elapsed().as_secs_f64();
    // The sample rate is the MCU's: every sample, in sequence, one period
    // apart on its clock.
    assert!(samples.windows(2).all(|w| w[1].seq == w[0].seq + 1), "samples lost on the pty");
    let span_us = samples.last().unwrap().t_us.wrapping_sub(samples[0].t_us) as f64;
    let per = span_us / (samples.len() - 1) as f64;
    assert!((per - reply.sample_period_us as f64).abs() < 50.0, "{per} µs per sample");
    // In wall time the twin's world stands still while this machine is
    // stalled (a VM host pausing CPUs): how many samples a wall second
    // holds says how busy the host was, so it is printed, not asserted. A
    // twin paced to the clock never runs ahead of it, whatever the load.
    let rate = samples.len() as f64 / elapsed;
    let want = 1e6 / reply.sample_period_us as f64;
    eprintln!("{rate:.1} samples per wall second (nominal {want})");
    assert!(rate < 1.05 * want, "{rate:.1} samples/s: the twin ran ahead of the clock ({want} nominal)");
}
