//! Every run is recorded as MCAP: read back with the `mcap` crate's own
//! reader, replayed through the code exactly, and replayed with another
//! mouse spacing, which changes the heading the way the geometry says.

use crate::support;

use std::time::Duration;

use mwr::dash::replay::{read, replay};
use mwr::robot::RobotDescription;
use support::{Daemon, temp_dir};

/// Runs an 8 on the twin and returns its recording and the run's record
/// and telemetry rows (what the run itself recorded).
fn recorded_eight(d: &Daemon) -> (Vec<u8>, serde_json::Value, usize) {
    recorded(d, r#"{"name":"eight","preset":{"kind":"eight","size_mm":100}}"#)
}

/// Runs the path of `body` (a `POST /api/paths` body) on the twin, as
/// [`recorded_eight`] does.
fn recorded(d: &Daemon, body: &str) -> (Vec<u8>, serde_json::Value, usize) {
    let (code, p) = d.send("POST", "/api/paths", body);
    assert_eq!(code, 201, "{p}");
    let body = format!(r#"{{"path_id":{},"speed_mm_s":30}}"#, p["id"]);
    let (code, v) = d.send("POST", "/api/runs", &body);
    assert_eq!(code, 201, "{v}");
    let id = v["id"].as_i64().unwrap();
    let (code, early) = d.get(&format!("/api/runs/{id}/recording.mcap"));
    assert_eq!(code, 409, "a running run's recording is not ready: {early}");
    let r = d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(90), |r| r["state"] != "running");
    assert_eq!(r["state"], "completed", "{r}");
    let (code, bytes) = d.get_raw(&format!("/api/runs/{id}/recording.mcap"));
    assert_eq!(code, 200);
    let (_, rows) = d.get_raw(&format!("/api/runs/{id}/telemetry?format=ndjson"));
    let rows = String::from_utf8(rows).unwrap().lines().count();
    (bytes, r, rows)
}

#[test]
fn an_eight_is_recorded_and_replayed_exactly_and_another_spacing_scales_the_heading() {
    let d = Daemon::start(&temp_dir("recording"), &["--stale-ms", "250"]);
    let (bytes, run, rows) = recorded_eight(&d);
    let id = run["id"].as_i64().unwrap();

    // The mcap crate's reader: every topic, with its schema, read message by message.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished file has a summary");
    let schemas: std::collections::BTreeMap<String, String> = summary
        .channels
        .values()
        .map(|c| (c.topic.clone(), c.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default()))
        .collect();
    for (topic, schema) in [
        ("/mwr/pose", "foxglove.PoseInFrame"),
        ("/tf", "foxglove.FrameTransform"),
        ("/mwr/scene/robot", "foxglove.SceneUpdate"),
        ("/mwr/scene/path", "foxglove.SceneUpdate"),
        ("/mwr/scene/trail", "foxglove.SceneUpdate"),
        ("/mwr/scene/reference", "foxglove.SceneUpdate"),
        ("/mwr/tick", "mwr.Tick"),
        ("/mwr/status", "mwr.Status"),
        ("/mcu/sample", "mwr.SampleJson"),
        ("/mcu/command", "mwr.CommandJson"),
        ("/mwr/replay/start", "mwr.ReplayStart"),
        ("/mwr/replay/end", "mwr.RunEnd"),
    ] {
        assert_eq!(schemas.get(topic).map(String::as_str), Some(schema), "{topic} in {schemas:?}");
    }
    // Counted against what the run itself recorded, not the clock: one
    // tick of the run per telemetry row, and every sample of its sequence
    // but those it lost.
    let (mut run_ticks, mut seqs) = (0, Vec::new());
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = match m.channel.topic.as_str() {
            "/mwr/tick" | "/mcu/sample" => serde_json::from_slice(&m.data).unwrap(),
            _ => continue,
        };
        if m.channel.topic == "/mwr/tick" && v["run_id"] == id {
            run_ticks += 1;
        } else if m.channel.topic == "/mcu/sample" {
            seqs.push(v["seq"].as_u64().unwrap());
        }
    }
    assert_eq!(run_ticks, rows, "one recorded tick per telemetry row");
    let span = seqs.last().unwrap() - seqs[0] + 1;
    let lost = run["samples_lost"].as_u64().unwrap();
    assert_eq!(seqs.len() as u64 + lost, span, "{} samples, {lost} lost, a sequence of {span}", seqs.len());
    let names: Vec<_> = summary.attachment_indexes.iter().map(|a| a.name.clone()).collect();
    for a in ["robot.json", "calibration.json", "path.json", "heading.json", "run.json"] {
        assert!(names.iter().any(|n| n == a), "{a} attached: {names:?}");
    }
    assert!(summary.metadata_indexes.iter().any(|m| m.name == "mwr.run"));

    // Replayed through the same code: every pose reproduced.
    let rec = read(&bytes).unwrap();
    let exact = replay(&rec, None).unwrap();
    assert_eq!(exact.ticks, rows, "every tick of the run compared");
    assert!(exact.max_position_diff_mm <= 1e-9, "{} mm", exact.max_position_diff_mm);
    assert!(exact.max_heading_diff_deg <= 1e-9);
    // Driven again through the supervisor: the same commands, the same end.
    assert_eq!(exact.max_pwm_diff, 0, "the replayed run commands what the recorded one did");
    assert_eq!(exact.recorded_end.as_ref().unwrap().state.name(), "completed");
    assert_eq!(exact.same_end(), Some(true), "{:?} vs {:?}", exact.replayed_end, exact.recorded_end);

    // Twice the mouse spacing: every heading change dφ = (Δx₁ − Δx₂)/D
    // halves, so the heading's excursion from the start does too.
    let robot = rec.robot.clone().expect("the robot is attached");
    let wide = RobotDescription { mouse_spacing_mm: 2.0 * robot.mouse_spacing_mm, ..robot };
    let other = replay(&rec, Some(&wide)).unwrap();
    let h0 = rec.start.state.pose.heading_deg();
    let swing = exact.poses.iter().map(|p| (p.recorded[2] - h0).abs()).fold(0.0, f64::max);
    assert!(swing > 0.05, "the run must turn a little for the test to mean something: {swing}°");
    for p in &other.poses {
        let want = h0 + 0.5 * (p.recorded[2] - h0);
        assert!((p.replayed[2] - want).abs() < 1e-6, "at {} s: {} vs {want}", p.t_s, p.replayed[2]);
    }
    assert!(other.max_position_diff_mm > 0.0);
}

/// A smooth path facing along itself: its recording carries where the
/// robot faces (`heading.json`), so the replay drives the same run.
#[test]
fn a_turning_path_is_replayed_exactly_with_its_heading() {
    let d = Daemon::start(&temp_dir("recording-turn"), &["--stale-ms", "250"]);
    let body =
        r#"{"name":"turn","points":[[0,0],[0,60],[60,90]],"smooth":true,"heading":{"mode":"tangent"}}"#;
    let (bytes, _, rows) = recorded(&d, body);
    let rec = read(&bytes).unwrap();
    let path = rec.path.as_ref().expect("the path is attached");
    assert!(path.heading().steers(), "heading.json read back: {:?}", path.heading());
    let exact = replay(&rec, None).unwrap();
    assert_eq!(exact.ticks, rows);
    assert_eq!(exact.max_pwm_diff, 0, "the replayed run commands what the recorded one did");
    assert_eq!(exact.same_end(), Some(true), "{:?} vs {:?}", exact.replayed_end, exact.recorded_end);
    let swing = exact.poses.iter().map(|p| p.recorded[2].abs()).fold(0.0, f64::max);
    assert!(swing > 30.0, "the run turned the robot: {swing}°");
}

#[test]
fn foxglove_stays_on_loopback_and_can_be_turned_off() {
    // The protocol has no way to carry the token: a non-loopback address is
    // refused, with or without one, naming the way out.
    for extra in [
        &["--foxglove", "0.0.0.0:0"][..],
        &["--bind", "0.0.0.0:0", "--token", "t0k", "--foxglove", "0.0.0.0:0"],
    ] {
        let err = Daemon::try_start(&temp_dir("fx-refused"), extra).err().expect("must refuse to start");
        assert!(err.contains("cannot carry") && err.contains("--no-foxglove"), "{err}");
    }
    let d = Daemon::start(&temp_dir("fx-off"), &["--no-foxglove"]);
    assert!(d.get("/api/status").1["foxglove_url"].is_null());
    let d = Daemon::start(&temp_dir("fx-on"), &[]);
    let url = d.get("/api/status").1["foxglove_url"].as_str().unwrap().to_string();
    assert!(url.starts_with("ws://127.0.0.1:"), "{url}");
}

/// A run the daemon stopped for a fault: the replay's own judgement of the
/// recorded samples (and their host times) finds the same fault.
#[test]
fn the_replay_finds_the_fault_the_daemon_stopped_for() {
    let d = Daemon::start(&temp_dir("recording-faults"), &["--stale-ms", "250"]);
    for (fault, words) in [
        (r#"{"kind":"mouse_lifted","mouse":1,"duration_s":1}"#, "disagree"),
        (r#"{"kind":"link_cut","duration_s":2}"#, "stale"),
    ] {
        d.wait_for("/api/status", Duration::from_secs(10), |s| {
            s["link"]["state"] == "ready" && s["faults"].as_array().is_some_and(|f| f.is_empty())
        });
        // Forward (toward +y): a lifted mouse shows along the mice's common axis.
        let path = d.line(270.0, 300.0);
        let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
        assert_eq!(code, 201, "{v}");
        let id = v["id"].as_i64().unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        let (code, v) = d.send("POST", "/api/sim/faults", fault);
        assert_eq!(code, 200, "{v}");
        let r = d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(20), |r| r["state"] != "running");
        assert_eq!(r["state"], "aborted", "{r}");
        assert!(r["reason"].as_str().unwrap().contains(words), "{r}");
        let (code, bytes) = d.get_raw(&format!("/api/runs/{id}/recording.mcap"));
        assert_eq!(code, 200);
        let report = replay(&read(&bytes).unwrap(), None).unwrap();
        let found =
            report.replayed_end.unwrap_or_else(|| panic!("the replay of run {id} did not stop ({words})"));
        assert_eq!(found.state.name(), "aborted", "{found:?} vs {r}");
        assert!(found.reason.as_deref().is_some_and(|w| w.contains(words)), "{found:?} vs {r}");
        assert!(report.max_position_diff_mm <= 1e-9);
        assert_eq!(report.max_pwm_diff, 0);
        assert_eq!(report.recorded_end.unwrap().reason.as_deref(), r["reason"].as_str());
        // Let the injected fault pass before the next run.
        std::thread::sleep(Duration::from_millis(2500));
    }
}

/// Runs the supervisor's motion checks stopped on a twin built unlike its
/// description: the replay, driving the run again through the supervisor,
/// stops it at the same sample for the same reason, with the same
/// commands on the way.
#[test]
fn the_replay_stops_where_the_supervisor_stopped_the_run() {
    for (name, truth, alpha0_deg, words) in [
        // Each sensor's x axis reversed: the mice see the robot go the other way.
        (
            "mirrored",
            "[mice.mouse1]\nmirror_x = true\n[mice.mouse2]\nmirror_x = true\n",
            0.0,
            "does not move as commanded",
        ),
        // Both turned 90°: motion shows at right angles, so feedback circles off the path.
        (
            "rotated",
            "[mice.mouse1]\nrotation_deg = 90\n[mice.mouse2]\nrotation_deg = 90\n",
            90.0,
            "diverging",
        ),
    ] {
        let data = temp_dir(&format!("replay-{name}"));
        let file = data.join("truth.toml");
        std::fs::write(&file, truth).unwrap();
        let d = Daemon::start(&data, &["--stale-ms", "250", "--twin-robot", file.to_str().unwrap()]);
        let path = d.line(alpha0_deg, 200.0);
        let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path},"speed_mm_s":35}}"#));
        assert_eq!(code, 201, "{v}");
        let id = v["id"].as_i64().unwrap();
        let r = d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(40), |r| r["state"] != "running");
        let reason = r["reason"].as_str().unwrap_or_default();
        assert!(r["state"] != "completed" && reason.contains(words), "{name}: {r}");
        let (code, bytes) = d.get_raw(&format!("/api/runs/{id}/recording.mcap"));
        assert_eq!(code, 200);
        let report = replay(&read(&bytes).unwrap(), None).unwrap();
        let end = report.replayed_end.clone().unwrap_or_else(|| panic!("{name}: the replay did not stop"));
        assert_eq!(end.state.name(), r["state"].as_str().unwrap(), "{name}: {end:?} vs {r}");
        assert_eq!(end.reason.as_deref(), Some(reason), "{name}: the same words, figures included");
        assert_eq!(report.same_end(), Some(true));
        assert!(report.max_position_diff_mm <= 1e-9, "{name}: {} mm", report.max_position_diff_mm);
        assert_eq!(report.max_pwm_diff, 0, "{name}");
        assert!(report.ticks > 20, "{name}: {} ticks", report.ticks);
    }
}

/// A recording whose log times run backwards (hand-edited, or from a host
/// whose clock jumped): `mwr replay --to-foxglove` at 1000× still ends,
/// and says once that the times run backwards.
#[test]
fn a_replay_to_foxglove_ends_when_the_log_times_run_backwards() {
    let d = Daemon::start(&temp_dir("replay-backwards"), &["--stale-ms", "250"]);
    let (bytes, _, _) =
        recorded(&d, r#"{"name":"line","preset":{"kind":"line","alpha0_deg":0,"length_mm":60}}"#);
    // Every tick after the 20th is stamped a second before the first.
    let first = mcap::MessageStream::new(&bytes).unwrap().next().unwrap().unwrap().log_time;
    let mut out = mcap::Writer::with_options(
        std::io::Cursor::new(Vec::new()),
        mcap::WriteOptions::new().compression(None),
    )
    .unwrap();
    // The attachments and metadata (the robot, the run), as they were.
    for rec in mcap::read::LinearReader::new(&bytes).unwrap().map(Result::unwrap) {
        match rec {
            mcap::records::Record::Attachment { header, data, .. } => out
                .attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })
                .unwrap(),
            mcap::records::Record::Metadata(m) => out.write_metadata(&m).unwrap(),
            _ => {}
        }
    }
    let mut ticks = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let mut m = m.unwrap();
        if m.channel.topic == "/mwr/tick" {
            ticks += 1;
            if ticks > 20 {
                m.log_time = first.saturating_sub(1_000_000_000);
            }
        }
        out.write(&m).unwrap();
    }
    out.finish().unwrap();
    let edited = out.into_inner().into_inner();
    let file = temp_dir("replay-backwards-file").join("backwards.mcap");
    std::fs::write(&file, edited).unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_mwr"))
        .args(["replay", file.to_str().unwrap(), "--to-foxglove", "127.0.0.1:0", "--speed", "1000"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if t.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(
        status.is_some_and(|s| s.success()),
        "the replay of {ticks} ticks did not end within 30 s: {err}"
    );
    assert_eq!(err.matches("run backwards").count(), 1, "said once: {err}");
}
