#!/usr/bin/env python3
"""Script a run on an mwr daemon: upload a path, start a run, follow its live
pose over the WebSocket, wait for the result, save the telemetry CSV and a plot.

Standard library only (Python 3.9+). Against the twin:

    cargo run --release &                 # the daemon on http://127.0.0.1:8080/
    python3 examples/python/mwr_client.py --preset eight --controller lag_plus

With a token (a daemon bound beyond loopback), pass --token or set MWR_TOKEN.
Writes run-N.csv (the telemetry), run-N-live.csv (the live poses as they
arrived) and run-N.svg (path and trail) into --out (default ./mwr-run).
Exits 0 when the run completed, 1 when it did not, 2 on a usage or HTTP error.

Or drive by hand (`--drive 0,80,0,2`: forward at 80 mm/s for 2 s, behind the
daemon's deadman) or to a pose (`--goto 100,50,90`); `Daemon.drive` and
`Daemon.goto` do the same from a script.
"""

import argparse
import base64
import csv
import json
import os
import socket
import struct
import sys
import time
import urllib.error
import urllib.parse
import urllib.request


def fail(why):
    """A usage, connection or HTTP error: exit 2 (the docstring's contract)."""
    print(f"mwr_client: {why}", file=sys.stderr)
    sys.exit(2)


class Daemon:
    """The REST side: JSON in, JSON out, errors with the daemon's words."""

    def __init__(self, url, token=None):
        self.url = url.rstrip("/")
        self.token = token

    def _request(self, method, path, body=None):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.url + path, data=data, method=method)
        if data is not None:
            # The daemon refuses bodies that do not say they are JSON (a web
            # page of another origin could otherwise drive the robot).
            req.add_header("Content-Type", "application/json")
        if self.token:
            req.add_header("Authorization", "Bearer " + self.token)
        try:
            with urllib.request.urlopen(req, timeout=10) as r:
                return r.read()
        except urllib.error.HTTPError as e:
            try:
                why = json.loads(e.read()).get("error", "")
            except ValueError:
                why = ""
            fail(f"{method} {path}: HTTP {e.code} {why}")
        except OSError as e:
            fail(f"{method} {self.url}{path}: {e}")

    def get(self, path):
        return json.loads(self._request("GET", path))

    def post(self, path, body):
        return json.loads(self._request("POST", path, body))

    def text(self, path):
        return self._request("GET", path).decode()

    def drive(self, vx, vy, omega, seconds, every_s=0.1, lease_ms=250):
        """Drive by hand for `seconds`: vx mm/s to the robot's right, vy
        forward, omega degrees/s counter-clockwise. The command is sent again
        every `every_s`; each holds for `lease_ms`, so if this process stops
        (killed, suspended, the network gone) the robot stops within the
        lease — the deadman. Ends with a zero command: stopped at once."""
        cmd = {"vx_mm_s": vx, "vy_mm_s": vy, "omega_deg_s": omega, "lease_ms": lease_ms}
        end = time.monotonic() + seconds
        try:
            while time.monotonic() < end:
                self.post("/api/teleop", cmd)
                time.sleep(min(every_s, max(0.0, end - time.monotonic())))
        finally:
            self.post("/api/teleop", {"vx_mm_s": 0, "vy_mm_s": 0, "omega_deg_s": 0})

    def goto(self, x, y, heading=None, timeout_s=300.0, **config):
        """Drive to (x, y) mm facing `heading` degrees (None: keep the
        heading) as a run, with any run config fields (controller, speed_mm_s,
        …); returns the run's record once it has ended."""
        body = {"x_mm": x, "y_mm": y, **config}
        if heading is not None:
            body["heading_deg"] = heading
        run_id = self.post("/api/goto", body)["id"]
        deadline = time.monotonic() + timeout_s
        while True:
            record = self.get(f"/api/runs/{run_id}")
            if record["state"] != "running" or time.monotonic() > deadline:
                return record
            time.sleep(0.2)


class WebSocket:
    """A minimal RFC 6455 client for the daemon's text messages: enough to
    follow the live stream without a third-party package."""

    def __init__(self, url, token=None):
        u = urllib.parse.urlparse(url)
        path = "/api/ws" + ("?token=" + urllib.parse.quote(token, safe="") if token else "")
        self.sock = socket.create_connection((u.hostname, u.port or 80), timeout=5)
        key = base64.b64encode(os.urandom(16)).decode()
        host = f"{u.hostname}:{u.port or 80}"
        self.sock.sendall(
            (
                f"GET {path} HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                fail("WebSocket: the daemon closed the connection during the handshake")
            head += chunk
        status, _, self.buf = head.partition(b"\r\n\r\n")
        if b" 101 " not in status.split(b"\r\n", 1)[0]:
            fail("WebSocket: " + status.split(b"\r\n", 1)[0].decode(errors="replace"))

    def _read(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise EOFError("WebSocket closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def _send(self, opcode, payload=b""):
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(bytes([0x80 | opcode, 0x80 | len(payload)]) + mask + masked)

    def recv(self):
        """The next text message (control frames are handled here)."""
        while True:
            b0, b1 = self._read(2)
            opcode, n = b0 & 0x0F, b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            payload = self._read(n)
            if opcode == 0x1:
                return payload.decode()
            if opcode == 0x9:  # ping
                self._send(0xA, payload)
            elif opcode == 0x8:
                raise EOFError("WebSocket closed by the daemon")

    def close(self):
        try:
            self._send(0x8)
        finally:
            self.sock.close()


def svg_plot(path_pts, trail, title):
    """The path and the robot's trail, equal axes, as an SVG document."""
    pts = path_pts + trail
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    span = max(x1 - x0, y1 - y0, 1.0) * 1.1
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    size = 600

    def px(p):
        return (size / 2 + (p[0] - cx) / span * size, size / 2 - (p[1] - cy) / span * size)

    def polyline(points, colour, dash=""):
        d = " ".join(f"{x:.1f},{y:.1f}" for x, y in map(px, points))
        return f'<polyline points="{d}" fill="none" stroke="{colour}" stroke-width="2" {dash}/>'

    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size + 30}">'
        f'<rect width="100%" height="100%" fill="white"/>'
        f'<text x="10" y="{size + 20}" font-family="sans-serif" font-size="14">{title}</text>'
        + polyline(path_pts, "#888", 'stroke-dasharray="6 4"')
        + polyline(trail, "#1f77b4")
        + "</svg>"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--token", default=os.environ.get("MWR_TOKEN"))
    ap.add_argument("--preset", default="eight", choices=["eight", "infinity", "line", "circle"])
    ap.add_argument("--size-mm", type=float, default=200.0)
    ap.add_argument("--controller", default="lag_plus", choices=["lag", "ik", "lag_plus"])
    ap.add_argument("--speed-mm-s", type=float, default=20.0)
    ap.add_argument("--out", default="mwr-run")
    ap.add_argument("--timeout-s", type=float, default=300.0)
    ap.add_argument("--drive", metavar="VX,VY,OMEGA,SECONDS",
                    help="drive by hand instead of a run: mm/s right, mm/s forward, degrees/s, for seconds")
    ap.add_argument("--goto", metavar="X,Y[,HEADING]", help="drive to a pose instead of a run: mm, mm, degrees")
    a = ap.parse_args()

    d = Daemon(a.url, a.token)
    status = d.get("/api/status")
    if status["link"]["state"] != "ready":
        print(f"the robot is not ready: link {status['link']['state']}", file=sys.stderr)
        return 2
    if a.drive:
        try:
            vx, vy, omega, seconds = (float(v) for v in a.drive.split(","))
        except ValueError:
            fail(f"--drive {a.drive}: four numbers, VX,VY,OMEGA,SECONDS")
        d.drive(vx, vy, omega, seconds)
        p = d.get("/api/status")["pose"]
        print(f"drove {seconds:g} s; pose x {p['x_mm']:.1f} mm, y {p['y_mm']:.1f} mm, heading {p['heading_deg']:.1f}°")
        return 0
    if a.goto:
        try:
            xyh = [float(v) for v in a.goto.split(",")]
            assert len(xyh) in (2, 3)
        except (ValueError, AssertionError):
            fail(f"--goto {a.goto}: X,Y or X,Y,HEADING")
        r = d.goto(*xyh, controller=a.controller, timeout_s=a.timeout_s)
        p = d.get("/api/status")["pose"]
        print(f"go-to run {r['id']}: {r['state']}; pose x {p['x_mm']:.1f} mm, y {p['y_mm']:.1f} mm, "
              f"heading {p['heading_deg']:.1f}°")
        return 0 if r["state"] == "completed" else 1
    preset = {
        "eight": {"kind": "eight", "size_mm": a.size_mm},
        "infinity": {"kind": "infinity", "size_mm": a.size_mm},
        "line": {"kind": "line", "alpha0_deg": 0.0, "length_mm": a.size_mm},
        "circle": {"kind": "circle", "radius_mm": a.size_mm / 2},
    }[a.preset]
    path = d.post("/api/paths", {"name": f"script {a.preset}", "preset": preset})
    ws = WebSocket(a.url, a.token)  # subscribe before the run starts: no pose is missed
    run = d.post(
        "/api/runs", {"path_id": path["id"], "controller": a.controller, "speed_mm_s": a.speed_mm_s}
    )
    run_id = run["id"]
    print(f"path {path['id']} ({path['length_mm']:.0f} mm), run {run_id} with {a.controller}")

    live = []
    deadline = time.monotonic() + a.timeout_s
    last_print = 0.0
    record = None
    ws.sock.settimeout(1.0)
    while time.monotonic() < deadline:
        try:
            m = json.loads(ws.recv())
        except (socket.timeout, TimeoutError):
            m = None
        except EOFError:
            ws = WebSocket(a.url, a.token)  # a slow client is cut off; reconnect
            ws.sock.settimeout(1.0)
            continue
        # One message per control tick: the fields of a telemetry row.
        if m and m.get("run_id") == run_id:
            live.append((m["run_t_s"], m["x_mm"], m["y_mm"], m["error_mm"]))
            if m["run_t_s"] - last_print >= 5.0:
                last_print = m["run_t_s"]
                print(f"  t {m['run_t_s']:6.1f} s  x {m['x_mm']:8.1f}  y {m['y_mm']:8.1f} mm  error {m['error_mm']:.2f} mm")
        elif m is None or m.get("run_id") is None:
            record = d.get(f"/api/runs/{run_id}")
            if record["state"] != "running":
                break
    ws.close()
    if record is None or record["state"] == "running":
        record = d.get(f"/api/runs/{run_id}")

    os.makedirs(a.out, exist_ok=True)
    telemetry = d.text(f"/api/runs/{run_id}/telemetry?format=csv")
    csv_path = os.path.join(a.out, f"run-{run_id}.csv")
    with open(csv_path, "w") as f:
        f.write(telemetry)
    rows = list(csv.DictReader(telemetry.splitlines()))
    trail = [(float(r["x_mm"]), float(r["y_mm"])) for r in rows]
    pts = [tuple(p) for p in d.get(f"/api/paths/{path['id']}")["points"]]
    m = record["metrics"]
    title = (
        f"run {run_id} {a.controller} {record['state']}: IAE {m['iae_mm_s']:.2f} mm·s, "
        f"max {m['max_error_mm']:.2f} mm"
    )
    svg_path = os.path.join(a.out, f"run-{run_id}.svg")
    with open(svg_path, "w") as f:
        f.write(svg_plot(pts, trail or pts[:1], title))

    live_path = os.path.join(a.out, f"run-{run_id}-live.csv")
    with open(live_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "x_mm", "y_mm", "error_mm"])
        w.writerows(live)
    # The daemon drops live messages for a client that falls behind (it
    # never slows the robot), so the live poses are some of the run's
    # ticks — each one exactly the pose of a row of its telemetry.
    ticks = {float(r["run_t_s"]) for r in rows}
    matched = sum(1 for t in live if t[0] in ticks)
    final = m.get("final_error_mm")
    print(
        f"run {run_id}: {record['state']}"
        + (f" ({record['reason']})" if record.get("reason") else "")
        + f", IAE {m['iae_mm_s']:.2f} mm·s, max {m['max_error_mm']:.2f} mm"
        + (f", ended {final:.2f} mm from the end" if final is not None else "")
        + f", {m['duration_s']:.1f} s"
    )
    print(f"live: {len(live)} pose messages, {matched} of them ticks of the run's {len(rows)}")
    print(f"telemetry: {csv_path} ({len(rows)} rows)")
    print(f"plot: {svg_path}")
    return 0 if record["state"] == "completed" else 1


if __name__ == "__main__":
    sys.exit(main())
