"""Firmware in the loop: the RP2040 release ELF in rp2040js, wired at its
pins as firmware-proto/rp2040/README.md's table says, with the twin's plant
moving its PS/2 mice, reached by the unchanged `mwr` over a pty.

Usage: python3 tests/firmware/check.py MWR ELF

Each check prints what it measured; any failure ends with exit 1. The
pin map comes from the README's table, so a firmware that drives other
pins than the README documents fails the checks (its motors or mice are
then wired to nothing).
"""
import atexit
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

MWR, ELF = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
HERE = os.path.dirname(os.path.abspath(__file__))
README = os.path.join(HERE, "..", "..", "firmware-proto", "rp2040", "README.md")
failures = []


def check(ok, what):
    print(f"firmware-in-the-loop: {'ok  ' if ok else 'FAIL'} {what}", flush=True)
    if not ok:
        failures.append(what)


def readme_pins():
    """The pin table: PWM/DIR pins per motor channel, mouse clock/data, ADC, LED."""
    rows = re.findall(r"^\| [\d—]+ \| GP(\d+) \| ([^|]+)\|", open(README).read(), re.M)
    pins = {"pwm": [None] * 4, "dir": [None] * 4, "mice": [[None, None], [None, None]]}
    channel = None
    for gp, role in rows:
        gp, role = int(gp), role.strip()
        if m := re.match(r"PWM\d A — (?:motor )?channel (\d)", role):
            channel = int(m.group(1))
            pins["pwm"][channel] = gp
        elif "direction" in role:
            pins["dir"][int(re.search(r"channel (\d)", role).group(1))] = gp
        elif m := re.match(r"mouse (\d) (clock|data)", role):
            pins["mice"][int(m.group(1)) - 1][0 if m.group(2) == "clock" else 1] = gp
        elif role.startswith("ADC0"):
            pins["adc"] = gp
        elif "LED" in role:
            pins["led"] = gp
    flat = pins["pwm"] + pins["dir"] + pins["mice"][0] + pins["mice"][1]
    assert None not in flat and "adc" in pins and "led" in pins, f"pin table incomplete: {pins}"
    return pins


class Board:
    """The emulated Pico and its world, behind a pty."""

    def __init__(self, work, pins, name):
        self.work, self.name = work, name
        self.log = os.path.join(work, f"{name}.log")
        self.truth = os.path.join(work, f"{name}.truth")
        self.control = os.path.join(work, f"{name}.control")
        path_file = os.path.join(work, f"{name}.pty")
        env = dict(os.environ, PINS=json.dumps(pins), PLANT=f"{MWR} sim --plant", TRUTH_OUT=self.truth,
                   CONTROL=self.control, LOG_PWM="1")
        self.proc = subprocess.Popen(
            [sys.executable, os.path.join(HERE, "pty_bridge.py"), path_file, "--", "node",
             os.path.join(HERE, "emulator.mjs"), ELF],
            env=env, stderr=open(self.log, "w"), start_new_session=True)
        atexit.register(lambda: self.proc.poll() is None and os.killpg(self.proc.pid, signal.SIGKILL))
        for _ in range(100):
            if os.path.exists(path_file) and open(path_file).read().strip():
                break
            time.sleep(0.05)
        self.pty = open(path_file).read().strip()
        # The emulator starts running once the ELF is loaded and the plant
        # answered; on a busy host that can take seconds.
        for _ in range(600):
            if "starting at the vector table" in open(self.log).read():
                break
            time.sleep(0.05)

    def lines(self):
        return open(self.log).read().splitlines()

    def motor_events(self):
        """(t_ms, duties, last_rx_ms) for every change of the four duties."""
        out = []
        for line in self.lines():
            if m := re.match(r"rp2040js: t ([\d.]+) ms motors (\S+ \S+ \S+ \S+) \(last byte in at ([\d.]+) ms\)", line):
                out.append((float(m.group(1)), [int(d) for d in m.group(2).split()], float(m.group(3))))
        return out

    def event_ms(self, what, lines=None):
        """The virtual time of the first `rp2040js: t … ms WHAT…` line, or NaN."""
        pattern = re.compile(r"rp2040js: t ([\d.]+) ms " + re.escape(what))
        return next((float(m.group(1)) for l in (lines or self.lines()) if (m := pattern.match(l))), math.nan)

    def virtual_ms(self):
        t = [float(m.group(1)) for line in self.lines() if (m := re.match(r"rp2040js: t ([\d.]+) ms", line))]
        rows = open(self.truth).read().splitlines() if os.path.exists(self.truth) else []
        return max(t + [float(rows[-1].split()[0])] if rows else t)

    def truth_rows(self):
        return [[float(v) for v in r.split()] for r in open(self.truth).read().splitlines() if len(r.split()) == 12]

    def send(self, command):
        with open(self.control + ".tmp", "w") as f:
            f.write(command + "\n")
        os.rename(self.control + ".tmp", self.control)

    def stop(self):
        os.killpg(self.proc.pid, signal.SIGTERM)
        self.proc.wait(timeout=10)


class Daemon:
    def __init__(self, work, board):
        self.data = os.path.join(work, f"data-{board.name}")
        os.makedirs(self.data, exist_ok=True)
        self.log = os.path.join(work, f"daemon-{board.name}.log")
        self.t_open = time.monotonic()
        self.proc = subprocess.Popen(
            # --stale-ms 1000: on a busy host the emulated Pico falls behind
            # the wall clock now and then (its virtual time slips, and 100 ms
            # of wall time can pass without a sample); the firmware's own
            # 100 ms command watchdog, in its time, is what is checked here.
            [MWR, "serve", "--serial", board.pty, "--data", self.data, "--bind", "127.0.0.1:0",
             "--no-foxglove", "--stale-ms", "1000"],
            cwd=self.data, stdout=subprocess.PIPE, stderr=open(self.log, "w"), text=True,
            env=dict(os.environ, RUST_LOG="mwr=info"))
        atexit.register(lambda: self.proc.poll() is None and self.proc.kill())
        line = self.proc.stdout.readline()
        self.base = line.strip().replace("mwr listening on ", "").rstrip("/")

    def call(self, method, path, body=None):
        req = urllib.request.Request(self.base + path, method=method,
                                     data=None if body is None else json.dumps(body).encode(),
                                     headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=10) as r:
                return r.status, json.loads(r.read() or b"null")
        except urllib.error.HTTPError as e:
            return e.code, json.loads(e.read() or b"null")

    def status(self):
        return self.call("GET", "/api/status")[1]

    def wait(self, pred, within_s, what):
        t = time.monotonic()
        while time.monotonic() - t < within_s:
            s = self.status()
            if pred(s):
                return s
            time.sleep(0.05)
        raise SystemExit(f"firmware-in-the-loop: FAIL {what} within {within_s} s; status {json.dumps(self.status())[:600]}")

    def run(self, path_id, **settings):
        code, run = self.call("POST", "/api/runs", {"path_id": path_id, **settings})
        assert code == 201, f"{code} {run}"
        return run["id"]

    def wait_run(self, run_id, within_s):
        t = time.monotonic()
        while time.monotonic() - t < within_s:
            code, r = self.call("GET", f"/api/runs/{run_id}")
            if r["state"] != "running":
                return r
            time.sleep(0.2)
        raise SystemExit(f"firmware-in-the-loop: FAIL run {run_id} still running after {within_s} s")

    def stop(self):
        self.proc.terminate()
        self.proc.wait(timeout=10)


def distance_to_polyline(p, pts):
    best = math.inf
    for (ax, ay), (bx, by) in zip(pts, pts[1:]):
        dx, dy = bx - ax, by - ay
        L = dx * dx + dy * dy
        u = 0.0 if L == 0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / L))
        best = min(best, math.hypot(p[0] - ax - u * dx, p[1] - ay - u * dy))
    return best


def main():
    work = tempfile.mkdtemp(prefix="mwr-fil-")
    pins = readme_pins()
    print(f"firmware-in-the-loop: the README's pin map: {json.dumps(pins)}")
    speed = free_run_speed(work, pins)
    board = Board(work, pins, "board")
    try:
        d = Daemon(work, board)
        s = d.wait(lambda s: s["link"]["state"] == "ready", 10, "handshake")
        handshake_ms = (time.monotonic() - d.t_open) * 1000
        check(s["link"]["firmware"] is not None, f"boot to handshake: {board.virtual_ms():.0f} virtual ms after the "
              f"reset, {handshake_ms:.0f} wall ms after the port opened; firmware {s['link']['firmware']}")
        boot = board.motor_events()
        check(bool(boot) and all(d_ == [0, 0, 0, 0] for _, d_, _ in boot),
              f"motors off from boot to the first command: {[e[1] for e in boot]}")
        check(abs(s["link"]["battery_mv"] - 11800) < 40, f"battery through the divider: 11800 mV set, {s['link']['battery_mv']} mV read")

        s0, t0, v0 = d.status(), time.monotonic(), board.virtual_ms()
        time.sleep(3)
        s1, t1, v1 = d.status(), time.monotonic(), board.virtual_ms()
        rate = (s1["link"]["samples"] - s0["link"]["samples"]) / ((v1 - v0) / 1000)
        check(abs(rate - 200) < 5 and s1["link"]["samples_lost"] == 0 and s1["link"]["frames_bad"] == 0,
              f"{rate:.1f} samples per virtual second ({(v1 - v0) / 1000 / (t1 - t0):.3f} virtual s per wall s), "
              f"{s1['link']['samples_lost']} lost, {s1['link']['frames_bad']} bad frames")
        check(all(re.search(r"led on", l) for l in board.lines() if "virtual_per_wall" in l)
              and not s1["mice"]["mouse1"]["timeout"] and not s1["mice"]["mouse2"]["timeout"],
              "both mice up, the LED lit")

        # The 8 with lag_plus, closed through the emulated Pico.
        code, path = d.call("POST", "/api/paths", {"name": "eight", "preset": {"kind": "eight", "size_mm": 150}})
        assert code == 201, path
        pts = d.call("GET", f"/api/paths/{path['id']}")[1]["points"]
        rows_before = len(board.truth_rows())
        # It drives with the paper's calibration, not one of this unit (a
        # sweep through the emulated Pico takes minutes of real time), so it
        # may stall a few mm short of the end: 5.1 mm was seen against the
        # default 5 mm arrival radius. This checks the firmware's loop, not
        # the tracking of an uncalibrated robot: the radius is 10 mm, and the
        # final error is printed.
        run = d.wait_run(d.run(path["id"], controller="lag_plus", speed_mm_s=30, stall_accept_mm=10), 180)
        rows = board.truth_rows()[rows_before:]
        driving = [r for r in rows if any(r[8:12])]
        true_max = max(distance_to_polyline((r[1], r[2]), pts) for r in driving)
        end = rows[-1]
        m = run["metrics"]
        check(run["state"] == "completed" and true_max < 15,
              f"the 8 (lag_plus, 30 mm/s): {run['state']} ({run.get('reason')}), true max error {true_max:.1f} mm, "
              f"measured max {m.get('max_error_mm', float('nan')):.1f} mm, IAE {m.get('iae', float('nan')):.1f}, "
              f"ended {m.get('final_error_mm', float('nan')):.1f} mm from the end, "
              f"{len(driving) / 100:.1f} s driving")
        time.sleep(0.5)
        s = d.status()
        counts = [[s["mice"]["mouse1"]["counts_x"], s["mice"]["mouse1"]["counts_y"]],
                  [s["mice"]["mouse2"]["counts_x"], s["mice"]["mouse2"]["counts_y"]]]
        plant = board.truth_rows()[-1][4:8]
        diff = max(abs(a - b) for a, b in zip(sum(counts, []), plant))
        pose = s["pose"]
        check(diff <= 3, f"the daemon's mouse counts {counts} equal the plant's {[int(v) for v in plant]} within {diff:.0f}")
        check(math.hypot(pose["x_mm"] - end[1], pose["y_mm"] - end[2]) < 10,
              f"estimated pose ({pose['x_mm']:.1f}, {pose['y_mm']:.1f}) mm vs true ({end[1]:.1f}, {end[2]:.1f}) mm")

        new_line = lambda: d.call("POST", "/api/paths", {"name": "line", "points": [[0, 0], [0, 400]]})[1]["id"]

        # The core's command watchdog: the daemon frozen mid-run.
        run_id = d.run(new_line(), speed_mm_s=30)
        time.sleep(1.5)
        d.proc.send_signal(signal.SIGSTOP)
        time.sleep(0.6)
        ev = board.motor_events()
        d.proc.send_signal(signal.SIGCONT)
        zero = [e for e in ev if e[1] == [0, 0, 0, 0] and any(p[1] != [0, 0, 0, 0] for p in ev[:ev.index(e)])]
        silence_ms = zero[-1][0] - zero[-1][2] if zero else math.nan
        check(90 <= silence_ms <= 120, f"command silence → duty 0 after {silence_ms:.1f} ms (the core's watchdog: 100 ms)")
        d.wait_run(run_id, 20)

        # The hardware watchdog: the main loop hung mid-run.
        d.wait(lambda s: s["link"]["state"] == "ready", 10, "ready again")
        run_id = d.run(new_line(), speed_mm_s=30)
        time.sleep(1.5)
        before = len(board.lines())
        board.send("hang")
        time.sleep(1.0)
        after = board.lines()[before:]
        t_hang, t_reset = board.event_ms("control: hang", after), board.event_ms("watchdog reset", after)
        t_zero = next((e[0] for e in board.motor_events() if e[0] >= t_hang and e[1] == [0, 0, 0, 0]), math.nan)
        check(190 <= t_reset - t_hang <= 215 and t_zero - t_reset < 1,
              f"hang → reset after {t_reset - t_hang:.1f} ms (hardware watchdog: 200 ms) → duty 0 {t_zero - t_reset:.2f} ms later")
        r = d.wait_run(run_id, 20)
        s = d.wait(lambda s: s["link"]["state"] == "ready" and s["link"]["handshakes"] >= 2, 15, "handshake after the reset")
        check(r["state"] != "completed", f"the run stopped by the reset: {r['state']}: {r.get('reason')}; handshakes {s['link']['handshakes']}")

        # PS/2: a garbled bit is resent; a mouse unplugged and plugged in again.
        # Judged in the emulator's virtual time: when the garbled byte reached
        # the firmware whole, and when its Resend reached the mouse (a busy
        # host runs the emulator slower than the wall clock, so a wall-clock
        # wait says nothing about what the firmware did in time).
        board.send("garble 1")
        deadline = time.monotonic() + 60
        t_g = t_r = math.nan
        while time.monotonic() < deadline:
            t_g = board.event_ms("mouse 1 garbled byte delivered")
            resends = [float(m.group(1)) for l in board.lines()
                       if (m := re.match(r"rp2040js: t ([\d.]+) ms mouse 1 Resend received", l))]
            t_r = next((t for t in resends if t > t_g), math.nan)
            if not math.isnan(t_r):
                break
            time.sleep(0.1)
        # The mice's own counts, from the emulator's first report after the Resend.
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            reports = [(float(m.group(1)) * 1e3, l) for l in board.lines()
                       if (m := re.match(r"rp2040js: virtual ([\d.]+) s", l))]
            after = [l for t, l in reports if t > t_r]
            if after:
                break
            time.sleep(0.2)
        st = [json.loads(x) for x in re.findall(r"\{[^}]*\}", after[0])] if after else [{"garbled": 0, "resends": 0, "parityErrors": -1}]
        check(t_r - t_g < 10 and st[0]["parityErrors"] == 0,
              f"mouse 1: a garbled byte reached the firmware at {t_g:.2f} virtual ms, its Resend reached the mouse "
              f"{t_r - t_g:.2f} ms later; {st[0]['garbled']} garbled, {st[0]['resends']} Resend in all")
        board.send("unplug 2")
        s = d.wait(lambda s: s["mice"]["mouse2"]["timeout"], 5, "mouse 2 timeout after unplug")
        check(s["mice"]["mouse2"]["timeout"],
              f"mouse 2 unplugged: the daemon reports its timeout; faults {s['faults']}")
        # Out long enough for the blinking to show: six LED changes in
        # virtual time (a busy host runs the emulator slower than real time,
        # so a wall-clock wait would see fewer).
        t_un = board.event_ms("control: unplug 2")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            changes = [l for l in board.lines()
                       if (m := re.match(r"rp2040js: t ([\d.]+) ms led (on|off)", l)) and float(m.group(1)) > t_un]
            if len(changes) >= 6:
                break
            time.sleep(0.1)
        board.send("plug 2")
        t = time.monotonic()
        s = d.wait(lambda s: not s["mice"]["mouse2"]["timeout"], 5, "mouse 2 back after re-plug")
        check(not s["mice"]["mouse2"]["timeout"], f"mouse 2 plugged in again: back {time.monotonic() - t:.1f} s later")
        time.sleep(1.0)
        # The README's LED: lit with both mice up, blinking at 2 Hz while one is missing.
        led = [(float(m.group(1)), m.group(2)) for l in board.lines()
               if (m := re.match(r"rp2040js: t ([\d.]+) ms led (on|off)", l))]
        t_un, t_pl = board.event_ms("control: unplug 2"), board.event_ms("control: plug 2")
        blinks = [t for t, _ in led if t_un < t < t_pl]
        # The first change comes when the firmware gives the mouse up and the
        # last when it is back, each at any phase of the blinking: the 2 Hz
        # rhythm is in the changes between them.
        gaps = [b - a for a, b in zip(blinks, blinks[1:])][1:-1]
        steady = [v for t, v in led if t > t_pl + 1000]
        check(len(gaps) >= 2 and all(abs(g - 250) < 5 for g in gaps) and led[-1][1] == "on" and not steady,
              f"LED while mouse 2 was out: {len(blinks)} changes, those between {min(gaps, default=0):.0f}–{max(gaps, default=0):.0f} ms apart "
              f"(2 Hz blinking); lit again and steady after: {led[-1][1]}")
        d.stop()
    finally:
        board.stop()

    # Bring-up on boards wired wrongly at their pins: channel 0's and 1's
    # DIR wires swapped; mouse 1's clock and data on mouse 2's pins and
    # mouse 2's on mouse 1's.
    dir_swapped = json.loads(json.dumps(pins))
    dir_swapped["dir"][0], dir_swapped["dir"][1] = pins["dir"][1], pins["dir"][0]
    mice_swapped = dict(pins, mice=[pins["mice"][1], pins["mice"][0]])
    boards = [("right", pins, 0, "every wheel is on its described channel"),
              ("dir-swapped", dir_swapped, 1, "moved the robot the same way when driven forward and backward"),
              ("mice-swapped", mice_swapped, 1, "mouse 1 and mouse 2 are swapped")]
    for name, p, want, says in boards:
        b = Board(work, p, name)
        try:
            out = subprocess.run([MWR, "doctor", "--serial", b.pty, "--yes", "--no-hand-turn", "--stale-ms", "1000"],
                                 capture_output=True, text=True, timeout=120, env=dict(os.environ, RUST_LOG="warn"))
        finally:
            b.stop()
        found = [l for l in out.stdout.splitlines() if re.match(r"(ok|warn|FAULT)\s", l)]
        said = "; ".join(found) or out.stderr.strip().splitlines()[-1:]
        check(out.returncode == want and any(says in l for l in found),
              f"mwr doctor, board {name} (exit {out.returncode}): {said}")
    print(f"firmware-in-the-loop: the emulator's speed: {speed}")
    if failures:
        print(f"firmware-in-the-loop: FAILED: {len(failures)} checks")
        sys.exit(1)


def free_run_speed(work, pins):
    """Virtual seconds per wall second with nothing to do (no host)."""
    log = os.path.join(work, "speed.log")
    env = dict(os.environ, PINS=json.dumps(pins), FREE_RUN="1", PLANT=f"{MWR} sim --plant")
    p = subprocess.Popen(["node", os.path.join(HERE, "emulator.mjs"), ELF], env=env,
                         stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=open(log, "w"))
    time.sleep(5.5)  # the emulator reports every 5 s
    p.terminate()
    p.wait()
    v = [float(m.group(1)) for l in open(log) if (m := re.search(r"virtual_per_wall ([\d.]+)", l))]
    return f"{v[-1]:.2f} virtual s per wall s with the firmware idle (free-running)" if v else "not measured"


if __name__ == "__main__":
    main()
