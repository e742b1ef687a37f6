//! The web UI in a real headless Chromium over WebDriver (the web UI
//! issue's *Done when*): draw a path by clicking the field, save it, start a
//! run, see the robot move, press E-STOP and see the run aborted, open the
//! history and see the metrics. Screenshots of the main views are written to
//! `target/e2e-artifacts/` (not committed).
//!
//! Needs Debian's `chromium` and `chromium-driver`; `tests/run.sh` installs
//! them. Paths can be overridden with `CHROMIUM` and `CHROMEDRIVER`.

use crate::support;

use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine;
use serde_json::{Value, json};
use support::{Daemon, request, temp_dir};

const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

pub(crate) struct Driver {
    child: Child,
    addr: String,
    session: String,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = request(&self.addr, "DELETE", &format!("/session/{}", self.session), None, &[]);
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn which(env: &str, default: &str) -> String {
    let p = std::env::var(env).unwrap_or_else(|_| default.to_string());
    assert!(
        std::path::Path::new(&p).exists(),
        "{p} not found: install Debian's chromium and chromium-driver (sh tests/run.sh does), or set {env}"
    );
    p
}

impl Driver {
    pub(crate) fn start(profile: &std::path::Path) -> Driver {
        let chromium = which("CHROMIUM", "/usr/bin/chromium");
        let chromedriver = which("CHROMEDRIVER", "/usr/bin/chromedriver");
        let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let child = Command::new(chromedriver)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start chromedriver");
        let addr = format!("127.0.0.1:{port}");
        let t = Instant::now();
        while request(&addr, "GET", "/status", None, &[]).is_err() {
            assert!(t.elapsed() < Duration::from_secs(20), "chromedriver did not come up");
            std::thread::sleep(Duration::from_millis(100));
        }
        let caps = json!({ "capabilities": { "alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": chromium,
                "args": ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                         "--disable-background-networking", "--disable-component-update", "--disable-sync",
                         "--disable-dev-shm-usage", "--window-size=1500,900",
                         format!("--user-data-dir={}", profile.display())]
            }
        }}});
        let mut d = Driver { child, addr, session: String::new() };
        let v = d.call("POST", "/session", Some(caps));
        d.session = v["sessionId"].as_str().expect("session id").to_string();
        d
    }

    pub(crate) fn call(&self, method: &str, path: &str, body: Option<Value>) -> Value {
        let body = body.map(|b| b.to_string());
        let (code, resp) =
            request(&self.addr, method, path, body.as_deref().map(str::as_bytes), &[]).unwrap();
        let v: Value = serde_json::from_slice(&resp).unwrap_or(Value::Null);
        assert!(code == 200, "WebDriver {method} {path}: {code} {v}");
        v["value"].clone()
    }

    pub(crate) fn s(&self, method: &str, path: &str, body: Option<Value>) -> Value {
        self.call(method, &format!("/session/{}{path}", self.session), body)
    }

    pub(crate) fn goto(&self, url: &str) {
        self.s("POST", "/url", Some(json!({ "url": url })));
    }

    /// Opens the daemon's UI and waits until its link is ready.
    pub(crate) fn open(&self, daemon: &Daemon) {
        self.goto(&format!("http://{}/", daemon.addr));
        self.wait_text("#link-state", Duration::from_secs(20), |s| s == "ready");
    }

    pub(crate) fn find(&self, css: &str) -> String {
        let v = self.s("POST", "/element", Some(json!({ "using": "css selector", "value": css })));
        v[ELEMENT].as_str().unwrap().to_string()
    }

    pub(crate) fn click(&self, css: &str) {
        let e = self.find(css);
        self.s("POST", &format!("/element/{e}/click"), Some(json!({})));
    }

    pub(crate) fn text(&self, css: &str) -> String {
        let e = self.find(css);
        self.s("GET", &format!("/element/{e}/text"), None).as_str().unwrap_or_default().to_string()
    }

    pub(crate) fn type_into(&self, css: &str, text: &str) {
        let e = self.find(css);
        self.s("POST", &format!("/element/{e}/clear"), Some(json!({})));
        self.s("POST", &format!("/element/{e}/value"), Some(json!({ "text": text })));
    }

    pub(crate) fn script(&self, js: &str) -> Value {
        self.s("POST", "/execute/sync", Some(json!({ "script": js, "args": [] })))
    }

    /// A left click at (dx, dy) CSS pixels from the element's centre.
    pub(crate) fn click_at(&self, css: &str, dx: i64, dy: i64) {
        let e = self.find(css);
        let actions = json!({ "actions": [{ "type": "pointer", "id": "mouse", "parameters": { "pointerType": "mouse" },
            "actions": [
                { "type": "pointerMove", "duration": 0, "origin": { ELEMENT: e }, "x": dx, "y": dy },
                { "type": "pointerDown", "button": 0 },
                { "type": "pointerUp", "button": 0 }
            ] }] });
        self.s("POST", "/actions", Some(actions));
    }

    /// A left-button drag from (x0, y0) to (x1, y1) CSS pixels from the
    /// element's centre, in small steps as a hand moves.
    pub(crate) fn drag(&self, css: &str, (x0, y0): (i64, i64), (x1, y1): (i64, i64)) {
        let e = self.find(css);
        let mut steps = vec![
            json!({ "type": "pointerMove", "duration": 0, "origin": { ELEMENT: &e }, "x": x0, "y": y0 }),
            json!({ "type": "pointerDown", "button": 0 }),
        ];
        for k in 1..=8 {
            let (x, y) = (x0 + (x1 - x0) * k / 8, y0 + (y1 - y0) * k / 8);
            steps.push(
                json!({ "type": "pointerMove", "duration": 20, "origin": { ELEMENT: &e }, "x": x, "y": y }),
            );
        }
        steps.push(json!({ "type": "pointerUp", "button": 0 }));
        let actions = json!({ "actions": [{ "type": "pointer", "id": "mouse",
            "parameters": { "pointerType": "mouse" }, "actions": steps }] });
        self.s("POST", "/actions", Some(actions));
    }

    pub(crate) fn wait_text(&self, css: &str, within: Duration, pred: impl Fn(&str) -> bool) -> String {
        let t = Instant::now();
        loop {
            let s = self.text(css);
            if pred(&s) {
                return s;
            }
            assert!(t.elapsed() < within, "{css}: text stayed {s:?}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Resizes the window to `w` × `h` CSS pixels of viewport.
    pub(crate) fn viewport(&self, w: i64, h: i64) {
        self.s("POST", "/window/rect", Some(json!({ "width": w, "height": h })));
        // Headless windows have no frame, but make sure of it.
        let got = self.script("return [window.innerWidth, window.innerHeight];");
        let (iw, ih) = (got[0].as_i64().unwrap(), got[1].as_i64().unwrap());
        if (iw, ih) != (w, h) {
            self.s("POST", "/window/rect", Some(json!({ "width": 2 * w - iw, "height": 2 * h - ih })));
        }
    }

    pub(crate) fn screenshot(&self, name: &str) -> PathBuf {
        let b64 = self.s("GET", "/screenshot", None);
        let png = base64::engine::general_purpose::STANDARD.decode(b64.as_str().unwrap()).unwrap();
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("../e2e-artifacts");
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, png).unwrap();
        p
    }
}

#[test]
fn draw_save_run_estop_and_review_in_a_real_browser() {
    let daemon = Daemon::start(&temp_dir("web"), &["--stale-ms", "250"]);
    let browser = Driver::start(&temp_dir("chromium"));
    browser.open(&daemon);

    // Draw a closed-ish pentagon by clicking the field, name it, save it.
    for (dx, dy) in [(-120, -120), (120, -120), (120, 120), (-120, 120), (-160, 0)] {
        browser.click_at("#field", dx, dy);
    }
    let info = browser.text("#path-info");
    assert!(info.starts_with("5 points"), "editor shows {info:?}");
    browser.type_into("#path-name", "e2e square");
    browser.click("#path-save");
    browser.wait_text("#paths-body", Duration::from_secs(5), |s| s.contains("e2e square"));
    let (_, paths) = daemon.get("/api/paths");
    let saved = paths["paths"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "e2e square")
        .expect("saved on the server");
    assert_eq!(saved["n_points"], 5);
    browser.screenshot("1-path-editor.png");

    // Start a run from the Run panel and see the robot move. The choices
    // come from the API, not from the page.
    browser.click("[data-tab=run]");
    let (_, opts) = daemon.get("/api/options");
    let offered =
        browser.script("return [...document.querySelectorAll('#cfg-controller option')].map(o => o.value);");
    let api_names: Vec<&serde_json::Value> =
        opts["controllers"].as_array().unwrap().iter().map(|c| &c["name"]).collect();
    assert_eq!(offered.as_array().unwrap().iter().collect::<Vec<_>>(), api_names);
    let before = browser.text("#pose");
    browser.click("#run-start");
    browser.wait_text("#run-state", Duration::from_secs(5), |s| s.contains("running"));
    let t = Instant::now();
    browser.wait_text("#pose", Duration::from_secs(10), |s| s != before && !s.is_empty());
    eprintln!(
        "pose changed {:.1} s after start: {before} → {}",
        t.elapsed().as_secs_f64(),
        browser.text("#pose")
    );
    // The page receives the live telemetry. How many messages a second it
    // draws depends on the host (the daemon drops what a slow page cannot
    // take), so the rate is printed, not asserted.
    let total = || browser.script("return Number(document.getElementById('perf').dataset.total || 0);");
    let before = total().as_f64().unwrap();
    std::thread::sleep(Duration::from_secs(4));
    let perf = browser.script(
        "const e = document.getElementById('perf'); return [Number(e.dataset.fps), Number(e.dataset.msgs)];",
    );
    let (fps, msgs) = (perf[0].as_f64().unwrap(), perf[1].as_f64().unwrap());
    let got = total().as_f64().unwrap() - before;
    eprintln!("page: {fps} frames/s while receiving {msgs} telemetry messages/s ({got} in 4 s)");
    assert!(got > 0.0, "the page received no telemetry while the run drove");
    browser.screenshot("2-run-live.png");

    // E-STOP, then the run shows aborted.
    browser.click("#estop");
    browser.wait_text("#run-live", Duration::from_secs(5), |s| s.contains("aborted"));
    let (_, runs) = daemon.get("/api/runs");
    let run = &runs["runs"][0];
    assert_eq!(run["state"], "aborted");
    assert!(run["reason"].as_str().unwrap().contains("e-stop"));
    browser.screenshot("3-estop.png");
    browser.click("#estop-clear");

    // History: the run with its metrics; replay it.
    browser.click("[data-tab=history]");
    let table = browser.wait_text("#runs-body", Duration::from_secs(5), |s| s.contains("aborted"));
    let iae = run["metrics"]["iae_mm_s"].as_f64().unwrap();
    assert!(iae > 0.0 && table.contains(&format!("{iae:.2}")), "history shows {table:?}, IAE {iae}");
    browser.click("#runs-body tr:first-child button");
    browser.wait_text("#replay-label", Duration::from_secs(5), |s| s.contains("replay run"));
    browser.screenshot("4-history-replay.png");

    // Calibration view with a calibration made on the lockstep twin.
    let out = std::env::temp_dir().join(format!("mwr-e2e-cal-{}.json", std::process::id()));
    let plots = std::env::temp_dir().join(format!("mwr-e2e-plots-{}", std::process::id()));
    let st = Command::new(env!("CARGO_BIN_EXE_mwr"))
        .args(["calibrate", "--sim", "--out", out.to_str().unwrap(), "--plots", plots.to_str().unwrap()])
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(st.success());
    let (code, v) = daemon.send("PUT", "/api/calibration", &std::fs::read_to_string(&out).unwrap());
    assert_eq!(code, 200, "{v}");
    browser.click("[data-tab=calibration]");
    browser.wait_text("#cals-body", Duration::from_secs(5), |s| s.contains("twin seed"));
    browser.click("#cals-body tr:first-child button");
    browser.wait_text("#cal-detail", Duration::from_secs(5), |s| s.contains("W2W3_B"));
    std::thread::sleep(Duration::from_millis(800));
    browser.screenshot("5-calibration.png");
    browser.wait_text("#cal-active", Duration::from_secs(5), |s| s.contains("twin seed"));

    // A name that is markup is shown as text, never run.
    let mut f: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let evil = r#"<img src=x onerror="window.__xss=1">"#;
    f["name"] = evil.into();
    let (code, v) = daemon.send("PUT", "/api/calibration", &f.to_string());
    assert_eq!(code, 200, "{v}");
    browser.click("[data-tab=path]");
    browser.click("[data-tab=calibration]");
    browser.wait_text("#cals-body", Duration::from_secs(5), |s| s.contains(evil));
    browser.click("#cals-body tr:first-child button");
    browser.wait_text("#cal-detail", Duration::from_secs(5), |s| s.contains(evil));
    browser.wait_text("#cal-active", Duration::from_secs(5), |s| s.contains(evil));
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(
        browser.script("return window.__xss === undefined && !document.querySelector('img[src=x]');"),
        json!(true)
    );
}

/// The Path tab's heading handle: drag it to turn the robot at a waypoint,
/// see the smooth curve, save, run, and read the heading reference live.
#[test]
fn a_heading_handle_turns_the_robot_at_its_waypoint_and_the_run_shows_it() {
    let daemon = Daemon::start(&temp_dir("web-heading"), &["--stale-ms", "250"]);
    let browser = Driver::start(&temp_dir("chromium-heading"));
    browser.open(&daemon);

    browser.click("#path-heading option[value=waypoints]");
    for (dx, dy) in [(-100, 60), (0, -60), (100, 60)] {
        browser.click_at("#field", dx, dy);
    }
    // Waypoint 2's handle starts 30 px above it (0°, facing +y); dragged to
    // its right, the robot is to face +x there: −90°.
    browser.drag("#field", (0, -90), (40, -60));
    browser.click("#path-smooth");
    browser.wait_text("#path-preview-note", Duration::from_secs(5), |s| s.starts_with("curve"));
    browser.screenshot("8-heading-handle.png");
    browser.type_into("#path-name", "e2e heading");
    browser.click("#path-save");
    browser.wait_text("#paths-body", Duration::from_secs(5), |s| s.contains("e2e heading"));
    let (_, paths) = daemon.get("/api/paths");
    let id =
        paths["paths"].as_array().unwrap().iter().find(|p| p["name"] == "e2e heading").unwrap()["id"].clone();
    let (_, path) = daemon.get(&format!("/api/paths/{id}"));
    assert_eq!(path["smooth"], true, "{path}");
    assert_eq!(path["heading"]["mode"], "waypoints", "{path}");
    let h = &path["heading"]["headings_deg"];
    assert!(h[0].is_null() && h[2].is_null(), "only waypoint 2 was given a heading: {h}");
    let turned = h[1].as_f64().expect("waypoint 2 has a heading");
    assert!((turned + 90.0).abs() <= 3.0, "dragged to the right of the waypoint: {turned}°");
    assert!(path["curve"].as_array().unwrap().len() > 3, "the stored path is a sampled curve");

    // Run it: the live view shows the heading reference the run follows.
    browser.click("[data-tab=run]");
    browser.click("#run-start");
    browser.wait_text("#run-state", Duration::from_secs(5), |s| s.contains("running"));
    let shown =
        browser.wait_text("#run-heading", Duration::from_secs(10), |s| s.starts_with("heading reference"));
    let deg: f64 = shown
        .trim_start_matches("heading reference ")
        .split('°')
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("not a heading: {shown:?}"));
    assert!((deg - turned).abs() < 0.05, "the live view shows {deg}°, the path says {turned}°");
    let (_, tick) = daemon.get("/api/status");
    assert_eq!(tick["run"]["state"], "running", "{tick}");
    browser.screenshot("9-heading-live.png");
    browser.click("#estop");
    browser.wait_text("#run-live", Duration::from_secs(5), |s| s.contains("aborted"));
}

/// The Robot tab on a twin whose mouse 2 is mounted turned 90°: the user
/// starts the motion test, turns the robot (the twin's "simulate" button),
/// reads the finding and the diff, applies it; the page then describes the
/// corrected robot.
/// The Run tab's *tune* button: the search runs for the form's controller,
/// its progress and then the twin's prediction per path appear, and the
/// tuned gains (used when done) are the form's and `/api/config`'s.
#[test]
fn the_tune_button_tunes_the_chosen_controller_and_the_form_takes_the_gains() {
    let daemon = Daemon::start(&temp_dir("web-tune"), &["--stale-ms", "250"]);
    let browser = Driver::start(&temp_dir("chromium-tune"));
    browser.open(&daemon);
    browser.click("[data-tab=run]");
    browser.script("document.getElementById('cfg-controller').value = 'lag';");
    browser.click("#tune-start");
    let status =
        browser.wait_text("#tune-status", Duration::from_secs(120), |s| s.contains("tune of lag done"));
    assert!(status.contains("embedded twin"), "{status}");
    browser.screenshot("10-tune.png");
    let rows = browser
        .script("return [...document.querySelectorAll('#tune-body tr')].map(r => r.cells[0].textContent);");
    assert_eq!(rows, json!(["eight", "infinity", "line_22.5", "line_84.375"]));
    let (_, job) = daemon.get("/api/tune");
    assert_eq!(job["job"]["applied"], true, "{job}");
    let tuned = job["job"]["result"]["config"]["pos_kp"].as_f64().unwrap();
    let (_, config) = daemon.get("/api/config");
    assert_eq!(config["pos_kp"].as_f64(), Some(tuned), "{config}");
    let t = Instant::now();
    while browser.script("return Number(document.getElementById('cfg-poskp').value);").as_f64() != Some(tuned)
    {
        assert!(t.elapsed() < Duration::from_secs(5), "the form did not take the tuned PosKp {tuned}");
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(browser.text("#tune-gains").contains("pos_kp 2.00 →"), "{}", browser.text("#tune-gains"));
}

#[test]
fn the_robot_tab_finds_a_turned_mouse_and_applies_the_fix() {
    let data = temp_dir("web-doctor");
    let truth = data.join("truth.toml");
    std::fs::write(&truth, "[mice.mouse2]\nrotation_deg = 90.0\n").unwrap();
    // …and mouse 2 counts 5 % long: only the measured push can tell.
    let plant = data.join("plant.json");
    std::fs::write(&plant, r#"{"mice": {"scale_error": [0.002, 0.05]}}"#).unwrap();
    let daemon = Daemon::start(
        &data,
        &[
            "--stale-ms",
            "250",
            "--twin-robot",
            truth.to_str().unwrap(),
            "--twin-config",
            plant.to_str().unwrap(),
        ],
    );
    let browser = Driver::start(&temp_dir("chromium-doctor"));
    browser.open(&daemon);
    browser.click("[data-tab=robot]");
    browser.wait_text("#robot-desc", Duration::from_secs(5), |s| s.contains("mouse 2 (ahead) 0°"));
    browser.wait_text("#robot-firmware", Duration::from_secs(5), |s| s.contains('.'));
    // The page asks before anything moves.
    browser.script("window.__asked = 0; window.confirm = () => { window.__asked++; return true; };");
    browser.click("#doctor-start");
    assert_eq!(browser.script("return window.__asked;"), json!(1));
    browser.wait_text("#doctor-state", Duration::from_secs(5), |s| s.starts_with("test "));
    browser.screenshot("6-doctor-motion.png");
    browser.wait_text("#doctor-state", Duration::from_secs(30), |s| s.contains("hand turn"));
    browser.click("#doctor-simulate");
    browser.wait_text("#doctor-state", Duration::from_secs(15), |s| s.contains("measured push"));
    browser.click("#doctor-simulate-push");
    let findings =
        browser.wait_text("#doctor-findings", Duration::from_secs(15), |s| s.contains("mouse 2 is turned"));
    assert!(findings.contains("+90°"), "{findings}");
    assert!(findings.contains("mouse 2 counts +5."), "{findings}");
    let diff = browser.text("#doctor-diff");
    assert!(diff.contains("[mice.mouse2]") && diff.contains("+rotation_deg = 90.0"), "{diff}");
    // 1 / 1.05 = 0.952, within 1 % of the truth.
    let scale: f64 =
        diff.split("+counts_scale = ").nth(1).and_then(|s| s.lines().next()).unwrap().parse().unwrap();
    assert!((scale * 1.05 - 1.0).abs() < 0.01, "{diff}");
    browser.screenshot("7-doctor-findings.png");
    browser.click("#doctor-apply");
    browser.wait_text("#robot-desc", Duration::from_secs(5), |s| s.contains("mouse 2 (ahead) 90°"));
    let written = std::fs::read_to_string(data.join("robot.toml")).expect("robot.toml written");
    assert!(written.contains("rotation_deg = 90.0") && written.contains("counts_scale = 0.95"), "{written}");
}

/// Every tab at 1400 × 900 and at 800 × 900, with a run in the history and
/// a live run on the charts: screenshots of each in
/// `target/e2e-artifacts/`, no horizontal scrollbar at 800 px, E-STOP in
/// view; *generate* saves the preset once (*save* adds nothing).
#[test]
fn every_tab_fits_from_800_px_and_generate_saves_once() {
    let daemon = Daemon::start(&temp_dir("web-tabs"), &["--stale-ms", "250"]);
    let browser = Driver::start(&temp_dir("chromium-tabs"));
    browser.viewport(1400, 900);
    browser.open(&daemon);

    let paths = || daemon.get("/api/paths").1["paths"].as_array().unwrap().len();
    let before = paths();
    browser.script("const k = document.getElementById('preset-kind'); k.value = 'eight'; k.dispatchEvent(new Event('change'));");
    browser.click("#preset-make");
    browser.wait_text("#path-info", Duration::from_secs(5), |s| s.contains("saved as #"));
    browser.click("#path-save");
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(paths(), before + 1, "generate + save made {} paths", paths() - before);

    // A finished run for the history, then a live one for the charts.
    browser.click("[data-tab=run]");
    browser.click("#run-start");
    browser.wait_text("#run-state", Duration::from_secs(5), |s| s.contains("running"));
    std::thread::sleep(Duration::from_secs(2));
    browser.click("#estop");
    browser.wait_text("#run-live", Duration::from_secs(5), |s| s.contains("aborted"));
    browser.click("#estop-clear");
    browser.wait_text("#faults", Duration::from_secs(5), |s| !s.contains("e-stop"));
    std::thread::sleep(Duration::from_millis(600));
    browser.click("#run-start");
    browser.wait_text("#run-state", Duration::from_secs(5), |s| s.contains("running"));
    std::thread::sleep(Duration::from_secs(3));

    for (w, h) in [(1400, 900), (800, 900)] {
        browser.viewport(w, h);
        for tab in ["path", "run", "drive", "history", "calibration", "robot"] {
            browser.click(&format!("[data-tab={tab}]"));
            std::thread::sleep(Duration::from_millis(700));
            let shot = browser.screenshot(&format!("tab-{tab}-{w}.png"));
            let fit = browser.script(
                "const d = document.documentElement, e = document.getElementById('estop').getBoundingClientRect(); \
                 const a = document.querySelector('aside'); \
                 return [d.scrollWidth, d.clientWidth, e.right, e.bottom, e.height, a.scrollWidth, a.clientWidth];",
            );
            let (scroll, client) = (fit[0].as_i64().unwrap(), fit[1].as_i64().unwrap());
            eprintln!("{tab} at {w} px: page {scroll} px wide in a {client} px window ({})", shot.display());
            if w == 800 {
                assert!(scroll <= client, "{tab} at {w} px scrolls sideways: {scroll} > {client}");
            }
            let (inner, panel) = (fit[5].as_i64().unwrap(), fit[6].as_i64().unwrap());
            assert!(inner <= panel, "{tab} at {w} px: the panel scrolls sideways ({inner} > {panel})");
            let (right, bottom, height) =
                (fit[2].as_f64().unwrap(), fit[3].as_f64().unwrap(), fit[4].as_f64().unwrap());
            assert!(right <= w as f64 && bottom <= 120.0, "E-STOP out of view on {tab} at {w} px: {fit}");
            assert!(height < 60.0, "E-STOP wraps on {tab} at {w} px: {height} px tall");
        }
    }
    // Every tab was shown: the history holds the aborted run with its start time.
    browser.click("[data-tab=history]");
    let table = browser.wait_text("#runs-body", Duration::from_secs(5), |s| s.contains("aborted"));
    assert!(table.contains(':'), "no start time in the history: {table}");
    browser.click("#estop");
}
