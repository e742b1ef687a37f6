//! The Drive tab in a real headless Chromium: keys, a synthetic gamepad,
//! right-click *go here*, and a tab closed mid-drive — each judged from the
//! ticks the daemon recorded and the twin's true pose.

use crate::support;
use crate::web_ui::Driver;

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use support::ticks::{TICK_S, Ticks, deadman};
use support::{Daemon, temp_dir};

fn truth(d: &Daemon) -> (f64, f64, f64) {
    let (_, v) = d.get("/api/sim/truth");
    let p = &v["pose"];
    (p["x_mm"].as_f64().unwrap(), p["y_mm"].as_f64().unwrap(), p["heading_deg"].as_f64().unwrap())
}

fn key(b: &Driver, kind: &str, value: &str) {
    let actions = json!({ "actions": [{ "type": "key", "id": "keyboard", "actions": [{ "type": kind, "value": value }] }] });
    b.s("POST", "/actions", Some(actions));
}

/// The latest tick the test has seen, s (the daemon's clock).
fn now_s(t: &Ticks) -> f64 {
    t.all().last().map_or(0.0, |s| s.t_s)
}

/// The first tick from `after_s` on with the motors at 0, s after it.
fn stopped_after(t: &Ticks, after_s: f64) -> f64 {
    let s = t.wait(Duration::from_secs(5), |s| s.t_s >= after_s && !s.moving);
    s.t_s - after_s
}

fn open_drive(b: &Driver, d: &Daemon) {
    b.open(d);
    b.click("button[data-tab=drive]");
}

fn heading_off(a: f64, b: f64) -> f64 {
    (a - b + 540.0).rem_euclid(360.0) - 180.0
}

#[test]
fn drive_by_keys_and_gamepad_go_here_and_close_the_tab_in_a_real_browser() {
    let d = Daemon::start(&temp_dir("web-drive"), &[]);
    let ticks = Ticks::start(&d);
    let b = Driver::start(&temp_dir("chromium-drive"));
    open_drive(&b, &d);

    // Hold W for 1 s: the twin moves forward; let go: the wheels stop.
    let (x0, y0, _) = truth(&d);
    key(&b, "keyDown", "w");
    std::thread::sleep(Duration::from_millis(1000));
    let released = now_s(&ticks);
    key(&b, "keyUp", "w");
    let after = stopped_after(&ticks, released);
    std::thread::sleep(Duration::from_millis(500));
    let (x1, y1, _) = truth(&d);
    eprintln!(
        "W for 1 s: true pose moved ({:.1}, {:.1}) mm; wheels at 0 {:.0} ms after the release",
        x1 - x0,
        y1 - y0,
        after * 1e3
    );
    assert!(
        y1 - y0 > 10.0 && (x1 - x0).abs() < (y1 - y0) / 4.0,
        "forward: ({:.1}, {:.1}) mm",
        x1 - x0,
        y1 - y0
    );
    assert!(after <= 0.3, "the wheels stopped {:.0} ms after the key was released", after * 1e3);
    b.wait_text("#drive-state", Duration::from_secs(2), |s| s.starts_with("stopped"));

    // A synthetic gamepad: A held, the left stick forward; then A let go.
    b.script(
        "window.__pad = { id: 'synthetic pad', index: 0, connected: true, mapping: 'standard', timestamp: 0, \
           axes: [0, -0.8, 0, 0], buttons: Array.from({ length: 17 }, (_, i) => ({ pressed: i === 0, touched: i === 0, value: i === 0 ? 1 : 0 })) }; \
         navigator.getGamepads = () => [window.__pad];",
    );
    let (x0, y0, _) = truth(&d);
    let first = ticks.wait(Duration::from_secs(5), |s| s.t_s > released + 0.5 && s.moving);
    b.wait_text("#drive-state", Duration::from_secs(2), |s| s == "driving (gamepad)");
    ticks.wait(Duration::from_secs(5), |s| s.moving && s.t_s > first.t_s + 1.0);
    b.screenshot("drive.png");
    let let_go = now_s(&ticks);
    b.script("window.__pad.buttons[0] = { pressed: false, touched: false, value: 0 };");
    let after = stopped_after(&ticks, let_go);
    std::thread::sleep(Duration::from_millis(300));
    let (x1, y1, _) = truth(&d);
    eprintln!(
        "gamepad: moved ({:.1}, {:.1}) mm; wheels at 0 {:.0} ms after the deadman button was let go",
        x1 - x0,
        y1 - y0,
        after * 1e3
    );
    assert!(y1 - y0 > 10.0, "the gamepad drove forward: ({:.1}, {:.1}) mm", x1 - x0, y1 - y0);
    assert!(after <= 0.3, "stopped {:.0} ms after the deadman", after * 1e3);
    b.script("navigator.getGamepads = () => [];");

    // Right-click the field 90 px right of the robot, dragging right: go
    // there facing world +x (heading -90°).
    let e = b.find("#field");
    let field = json!({ "element-6066-11e4-a52e-4f735466cecf": e });
    b.script("document.getElementById('follow').click();"); // the view stays put while the robot moves
    let steps = json!({ "actions": [{ "type": "pointer", "id": "mouse", "parameters": { "pointerType": "mouse" }, "actions": [
        { "type": "pointerMove", "duration": 0, "origin": field, "x": 90, "y": 0 },
        { "type": "pointerDown", "button": 2 },
        { "type": "pointerMove", "duration": 50, "origin": field, "x": 110, "y": 0 },
        { "type": "pointerMove", "duration": 50, "origin": field, "x": 140, "y": 0 },
        { "type": "pointerUp", "button": 2 } ] }] });
    b.s("POST", "/actions", Some(steps));
    let text = b.wait_text("#drive-goto", Duration::from_secs(5), |s| s.contains(": run "));
    let run: i64 = text.rsplit("run ").next().unwrap().trim().parse().unwrap();
    let r = d.wait_for(&format!("/api/runs/{run}"), Duration::from_secs(120), |r| r["state"] != "running");
    assert_eq!(r["state"], "completed", "{r}");
    let (_, p) = d.get(&format!("/api/paths/{}", r["path_id"]));
    let end = p["points"].as_array().unwrap().last().unwrap().clone();
    let (tx, ty) = (end[0].as_f64().unwrap(), end[1].as_f64().unwrap());
    let th = p["heading"]["headings_deg"].as_array().unwrap().last().unwrap().as_f64().unwrap();
    assert_eq!(th, -90.0, "{text}: the drag set the heading along +x");
    let (x, y, h) = truth(&d);
    let (e_mm, e_deg) = ((x - tx).hypot(y - ty), heading_off(h, th).abs());
    eprintln!("{text}: the true pose ended {e_mm:.2} mm and {e_deg:.2}° from the target");
    assert!(e_mm <= 3.0 && e_deg <= 1.0, "go here: {e_mm:.2} mm, {e_deg:.2}° off");

    // A second tab drives, and is closed with W held: the daemon stops the
    // wheels (the socket closes; the lease would in any case).
    let first_tab = b.s("GET", "/window", None);
    let tab = b.s("POST", "/window/new", Some(json!({ "type": "tab" })));
    b.s("POST", "/window", Some(json!({ "handle": tab["handle"] })));
    open_drive(&b, &d);
    key(&b, "keyDown", "w");
    let start = ticks.wait(Duration::from_secs(5), |s| s.moving && s.t_s > now_s(&ticks) - 0.1);
    ticks.wait(Duration::from_secs(5), |s| s.moving && s.t_s > start.t_s + 0.5);
    let closed = now_s(&ticks);
    b.s("DELETE", "/window", None);
    let t = Instant::now();
    let after = stopped_after(&ticks, closed);
    std::thread::sleep(Duration::from_millis(600));
    let (_, lease_after) = deadman(&ticks.all());
    eprintln!(
        "tab closed mid-drive: wheels at 0 {:.0} ms after (the lease + one tick is {:.0} ms); the first tick after the last lease {:.1} ms after it",
        after * 1e3,
        (0.25 + TICK_S) * 1e3,
        lease_after * 1e3
    );
    assert!(after <= 0.25 + TICK_S, "stopped {:.0} ms after the tab closed", after * 1e3);
    assert!(t.elapsed() < Duration::from_secs(5));
    b.s("POST", "/window", Some(json!({ "handle": first_tab })));
    let _: Value = b.script("return 1;");
}
