//! Damaged recordings: the daemon starts with them in `recordings/` and
//! sets each one aside (or recovers what a crash left), and `mwr replay`
//! ends with an error naming the file — never a panic, a runaway
//! allocation or a hang.

use crate::support;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use support::{Daemon, limit_address_space, temp_dir};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
/// The address space the hostile files are read under: a 4 GiB
/// allocation fails (and the allocator aborts) within it.
const FOUR_GIB: u64 = 4 << 30;

/// The three files of the hostile probe.
fn hostile() -> Vec<(&'static str, Vec<u8>)> {
    let mut ff = MAGIC.to_vec();
    ff.extend(vec![0xff; 64 * 1024]);
    let mut huge_header = MAGIC.to_vec();
    huge_header.push(0x01);
    huge_header.extend(u64::MAX.to_le_bytes());
    huge_header.extend([0; 32]);
    let mut long_name = MAGIC.to_vec();
    long_name.push(0x01);
    long_name.extend(12u64.to_le_bytes());
    long_name.extend(u32::MAX.to_le_bytes());
    long_name.extend([b'a'; 8]);
    long_name.extend(MAGIC);
    vec![("ff.mcap", ff), ("huge-header.mcap", huge_header), ("long-name.mcap", long_name)]
}

/// `mwr replay FILE [ARGS]` under 4 GiB of address space: its exit code,
/// stderr and how long it took.
fn replay_with(file: &Path, args: &[&str]) -> (i32, String, Duration) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mwr"));
    limit_address_space(&mut cmd, FOUR_GIB);
    let t = Instant::now();
    let out = cmd.arg("replay").arg(file).args(args).output().expect("run mwr replay");
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned(), t.elapsed())
}

fn replay(file: &Path) -> (i32, String, Duration) {
    replay_with(file, &[])
}

#[test]
fn hostile_recordings_are_set_aside_and_refused_by_replay() {
    let data = temp_dir("damaged");
    let dir = data.join("recordings");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, bytes) in hostile() {
        std::fs::write(dir.join(name), bytes).unwrap();
        let (code, err, took) = replay(&dir.join(name));
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains(&format!("{} is not a readable recording", dir.join(name).display())), "{err}");
        assert!(took < Duration::from_secs(2), "{name}: {took:?}");
        eprintln!("{name}: {}", err.trim());
    }
    let d = Daemon::start_limited(&data, &[], FOUR_GIB);
    for (name, _) in hostile() {
        assert!(!dir.join(name).exists(), "{name} is still among the recordings");
        assert!(dir.join("damaged").join(name).exists(), "{name} was not set aside");
        assert!(
            d.logged().contains(&format!("damaged recording set aside file={}", dir.join(name).display()))
        );
    }
    let (code, runs) = d.get("/api/runs");
    assert_eq!(code, 200, "{runs}");
}

/// A real recording cut at every 1 kB boundary: `mwr replay` refuses each
/// cut (exit 2, naming the file) and with `--partial` replays what it
/// holds or refuses it; the daemon starts, moves every cut to `damaged/`
/// as it was, and puts a complete recovered file in its place when the
/// cut holds whole records.
#[test]
fn a_recording_cut_anywhere_is_set_aside_and_recovered() {
    let src = temp_dir("damaged-src");
    let d = Daemon::start(&src, &["--stale-ms", "250"]);
    let path = d.line(0.0, 20.0);
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path},"speed_mm_s":30}}"#));
    assert_eq!(code, 201, "{v}");
    let id = v["id"].as_i64().unwrap();
    d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(30), |r| r["state"] != "running");
    let (code, whole) = d.get_raw(&format!("/api/runs/{id}/recording.mcap"));
    assert_eq!(code, 200);
    drop(d);

    let data = temp_dir("damaged-cuts");
    let dir = data.join("recordings");
    std::fs::create_dir_all(&dir).unwrap();
    let cuts: Vec<usize> = (1..).map(|k| k * 1024).take_while(|&n| n < whole.len()).collect();
    assert!(cuts.len() >= 20, "a recording of {} bytes", whole.len());
    let mut partial = 0;
    for &n in &cuts {
        let f = dir.join(format!("cut-{n}.mcap"));
        std::fs::write(&f, &whole[..n]).unwrap();
        let (code, err, took) = replay(&f);
        assert_eq!(code, 2, "cut at {n}: {err}");
        assert!(err.contains(&format!("mwr: {} is not a readable recording", f.display())), "{err}");
        assert!(took < Duration::from_secs(2), "cut at {n}: {took:?}");
        let (code, err, took) = replay_with(&f, &["--partial"]);
        assert!(code == 0 || code == 2, "cut at {n} with --partial: exit {code}: {err}");
        assert!(took < Duration::from_secs(2), "cut at {n} with --partial: {took:?}");
        partial += usize::from(code == 0);
    }
    let d = Daemon::start(&data, &[]);
    let mut recovered = 0;
    for &n in &cuts {
        let name = format!("cut-{n}.mcap");
        let aside = std::fs::read(dir.join("damaged").join(&name));
        assert_eq!(aside.ok().as_deref(), Some(&whole[..n]), "{name} was not set aside as it was");
        if let Ok(bytes) = std::fs::read(dir.join(&name)) {
            assert!(bytes.ends_with(MAGIC), "{name}: what took its place is not complete");
            mcap::MessageStream::new(&bytes).unwrap().for_each(|m| drop(m.unwrap()));
            recovered += 1;
        }
    }
    assert!(recovered * 2 >= cuts.len(), "only {recovered} of {} cuts recovered", cuts.len());
    assert_eq!(d.get("/api/health").0, 200);
    eprintln!(
        "{} cuts of a {} B recording: replay refused all, --partial replayed {partial}; \
         the daemon set aside all and recovered {recovered}",
        cuts.len(),
        whole.len()
    );
}
