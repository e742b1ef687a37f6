// The fleet check (tests/fleet.sh): five twin daemons as VDA 5050 vehicles
// on a real Mosquitto, driven by vda-5050-lib's MasterController (code we
// did not write), every message they publish validated against the
// standard's own JSON schemas (vda-5050-cli, version 2.0).
//
// Usage: node tests/fleet.cjs MWR_BINARY SCHEMA_DIR
"use strict";
const { spawn } = require("child_process");
const fs = require("fs");
const net = require("net");
const os = require("os");
const path = require("path");
const mqtt = require("mqtt");
const Ajv = require("ajv");
const addFormats = require("ajv-formats");
const { MasterController } = require("vda-5050-lib");

const [mwrBin, schemaDir] = process.argv.slice(2);
const MANUFACTURER = "mwr-test";
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), "mwr-fleet-"));
const children = [];
let failures = 0;

function fail(what) {
    failures += 1;
    console.log(`fleet: FAIL: ${what}`);
}
function ok(what) {
    console.log(`fleet: ${what}`);
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
async function until(what, cond, timeoutMs) {
    const t0 = Date.now();
    while (Date.now() - t0 < timeoutMs) {
        const v = await cond();
        if (v) return v;
        await sleep(100);
    }
    throw new Error(`timed out after ${timeoutMs} ms waiting for ${what}`);
}
function freePort() {
    return new Promise((resolve) => {
        const s = net.createServer().listen(0, "127.0.0.1", () => {
            const p = s.address().port;
            s.close(() => resolve(p));
        });
    });
}

// ---- the broker ------------------------------------------------------------
let brokerPort, broker;
function startBroker() {
    const conf = path.join(tmp, "mosquitto.conf");
    fs.writeFileSync(conf, `listener ${brokerPort} 127.0.0.1\nallow_anonymous true\nset_tcp_nodelay true\n`);
    broker = spawn("mosquitto", ["-c", conf], { stdio: ["ignore", "ignore", "pipe"] });
    children.push(broker);
    return until("the broker to listen", () => new Promise((r) => {
        const c = net.connect(brokerPort, "127.0.0.1", () => { c.destroy(); r(true); });
        c.on("error", () => r(false));
    }), 10000);
}

// ---- every message mwr publishes, validated --------------------------------
const ajv = new Ajv({ strict: false, allErrors: true });
addFormats(ajv);
for (const f of fs.readdirSync(schemaDir)) ajv.addSchema(JSON.parse(fs.readFileSync(path.join(schemaDir, f))));
const validators = {};
for (const t of ["connection", "state", "visualization", "factsheet"]) {
    validators[t] = ajv.getSchema(`http://vda-5050-schema.org/v2.0/${t}.schema.json`);
}
const counts = { connection: 0, state: 0, visualization: 0, factsheet: 0 };
let invalid = 0;
const seen = []; // [serial, subtopic, message]
let recorder;
function startRecorder(url) {
    recorder = mqtt.connect(url, { reconnectPeriod: 200, clientId: `recorder-${process.pid}` });
    recorder.on("connect", () => recorder.subscribe(`uagv/v2/${MANUFACTURER}/#`, { qos: 1 }));
    recorder.on("message", (topic, payload) => {
        const [, , , serial, sub] = topic.split("/");
        if (sub === "order" || sub === "instantActions") return; // master control's
        const v = validators[sub];
        let msg;
        try {
            msg = JSON.parse(payload.toString());
        } catch (e) {
            invalid += 1;
            fail(`${topic}: not JSON: ${e}`);
            return;
        }
        if (!v) {
            invalid += 1;
            fail(`${topic}: mwr published on a topic the standard does not have`);
            return;
        }
        counts[sub] += 1;
        if (!v(msg)) {
            invalid += 1;
            if (invalid <= 5) fail(`${topic} does not validate: ${ajv.errorsText(v.errors)}\n${payload.toString().slice(0, 600)}`);
        }
        seen.push([serial, sub, msg]);
    });
    return until("the recorder to connect", () => recorder.connected, 10000);
}

// ---- the daemons --------------------------------------------------------------
const daemons = {};
function startDaemon(serial) {
    const data = path.join(tmp, serial);
    fs.mkdirSync(data);
    const args = ["serve", "--bind", "127.0.0.1:0", "--no-foxglove", "--data", data, "--stale-ms", "250",
        "--mqtt", `mqtt://127.0.0.1:${brokerPort}`, "--vda-manufacturer", MANUFACTURER, "--vda-serial", serial];
    const child = spawn(mwrBin, args, { stdio: ["ignore", "pipe", fs.openSync(path.join(data, "stderr"), "w")] });
    children.push(child);
    return new Promise((resolve, reject) => {
        let out = "";
        child.stdout.on("data", (b) => {
            out += b.toString();
            const m = out.match(/mwr listening on (http:\/\/[^/\s]+)\//);
            if (m && !daemons[serial]) {
                daemons[serial] = { serial, http: m[1], child, data };
                resolve(daemons[serial]);
            }
        });
        child.on("exit", (code) => {
            if (!daemons[serial]) reject(new Error(`${serial} exited (${code}): ${fs.readFileSync(path.join(data, "stderr"))}`));
        });
    });
}
async function api(d, method, p, body) {
    const r = await fetch(d.http + p, {
        method,
        headers: body ? { "content-type": "application/json" } : {},
        body: body ? JSON.stringify(body) : undefined,
    });
    return { status: r.status, body: await r.json().catch(() => null) };
}
const truth = async (d) => (await api(d, "GET", "/api/sim/truth")).body.pose;
// mwr's world is the map in mm, heading 0 facing +y (the default --vda-start): theta = heading + 90°.
const mapTheta = (headingDeg) => ((((headingDeg + 90) % 360) + 540) % 360) - 180;
const angleDiff = (a, b) => Math.abs(((((a - b) % 360) + 540) % 360) - 180);

// ---- orders -------------------------------------------------------------------
const node = (id, seq, x, y, extra = {}) => ({ nodeId: id, sequenceId: seq, released: true,
    nodePosition: { x, y, mapId: "map", ...extra }, actions: [] });
const edge = (id, seq, from, to, extra = {}) => ({ edgeId: id, sequenceId: seq, released: true,
    startNodeId: from, endNodeId: to, actions: [], ...extra });
let orderNo = 0;
function line(points, maxSpeed, extra = {}) {
    orderNo += 1;
    const nodes = points.map(([x, y, theta], i) => node(`n${i}`, 2 * i, x, y, theta === undefined ? {} : { theta }));
    const edges = points.slice(1).map((_, i) => edge(`e${i + 1}`, 2 * i + 1, `n${i}`, `n${i + 1}`, { maxSpeed, ...extra }));
    return { orderId: `order-${orderNo}`, orderUpdateId: 0, nodes, edges };
}
let mc;
function assign(serial, order) {
    const traversed = [];
    return new Promise((resolve, reject) => {
        mc.assignOrder({ manufacturer: MANUFACTURER, serialNumber: serial }, order, {
            onOrderProcessed: (error, byCancelation, active, ctx) => resolve({ error, byCancelation, traversed, state: ctx.state }),
            onNodeTraversed: (n) => traversed.push(n.nodeId),
        }).catch(reject);
    });
}
function instant(serial, actionType) {
    const actionId = `${actionType}-${serial}-${Date.now()}`;
    return new Promise((resolve, reject) => {
        mc.initiateInstantActions({ manufacturer: MANUFACTURER, serialNumber: serial },
            // vda-5050-lib 1.4.0 names the array `instantActions` (version 1.1's name; 2.0.0 says `actions`).
            { instantActions: [{ actionType, actionId, blockingType: "HARD", actionParameters: [] }] }, {
                onActionStateChanged: (s, err, a, agv, state) => {
                    if (s.actionStatus === "FINISHED" || s.actionStatus === "FAILED") resolve({ status: s.actionStatus, state });
                },
                onActionError: (err) => resolve({ status: "ERROR", err }),
            }).catch(reject);
    });
}
function checkTraversal(serial, order, r) {
    const want = order.nodes.map((n) => n.nodeId).join(",");
    if (r.traversed.join(",") !== want) fail(`${serial}: nodes traversed ${r.traversed.join(",")}, expected ${want}`);
}
async function moved(d, fromPose, mm) {
    return until(`${d.serial} to move ${mm} mm`, async () => {
        const p = await truth(d);
        return Math.hypot(p.x_mm - fromPose.x_mm, p.y_mm - fromPose.y_mm) >= mm && p;
    }, 60000);
}
async function standsStill(d) {
    const a = await truth(d);
    await sleep(1000);
    const b = await truth(d);
    return Math.hypot(b.x_mm - a.x_mm, b.y_mm - a.y_mm);
}

// A NURBS (de Boor on homogeneous points), evaluated here independently of mwr.
function nurbsAt(degree, knots, cps, u) {
    const n = cps.length;
    let k = degree;
    while (k + 1 < n && knots[k + 1] <= u) k += 1;
    const d = [];
    for (let j = 0; j <= degree; j++) {
        const c = cps[j + k - degree], w = c.weight ?? 1;
        d.push([c.x * w, c.y * w, w]);
    }
    for (let r = 1; r <= degree; r++) {
        for (let j = degree; j >= r; j--) {
            const i = j + k - degree, den = knots[i + degree + 1 - r] - knots[i];
            const a = den > 0 ? (u - knots[i]) / den : 0;
            for (let c = 0; c < 3; c++) d[j][c] = (1 - a) * d[j - 1][c] + a * d[j][c];
        }
    }
    return [d[degree][0] / d[degree][2], d[degree][1] / d[degree][2]];
}

async function nurbsOrder(d) {
    const trajectory = { degree: 3, knotVector: [0, 0, 0, 0, 0.5, 1, 1, 1, 1], controlPoints: [
        { x: 0, y: 0 }, { x: 0, y: 0.08 }, { x: 0.08, y: 0.12, weight: 1.5 }, { x: 0.16, y: 0.12 }, { x: 0.2, y: 0.2 }] };
    const order = line([[0, 0], [0.2, 0.2]], 0.02, { orientationType: "TANGENTIAL", orientation: 0, trajectory });
    const curve = [];
    for (let i = 0; i <= 20000; i++) curve.push(nurbsAt(3, trajectory.knotVector, trajectory.controlPoints, i / 20000));
    let worst = 0, samples = 0, done = false;
    const watch = (async () => {
        while (!done) {
            const p = await truth(d);
            const [x, y] = [p.x_mm / 1000, p.y_mm / 1000];
            const dist = Math.min(...curve.map(([cx, cy]) => Math.hypot(cx - x, cy - y))) * 1000;
            worst = Math.max(worst, dist);
            samples += 1;
            await sleep(100);
        }
    })();
    const r = await assign(d.serial, order);
    done = true;
    await watch;
    checkTraversal(d.serial, order, r);
    if (r.error) fail(`${d.serial}: the NURBS order ended with ${JSON.stringify(r.error)}`);
    if (worst > 5) fail(`${d.serial}: the true pose was ${worst.toFixed(2)} mm from the NURBS curve (limit 5)`);
    ok(`${d.serial}: NURBS edge, TANGENTIAL, lag_plus: true pose within ${worst.toFixed(2)} mm of the curve (${samples} samples; limit 5)`);
}

async function globalOrder(d) {
    const order = line([[0, 0, Math.PI / 2], [0.1, 0, 0], [0.1, 0.1, Math.PI]], 0.02, { orientationType: "GLOBAL" });
    const errors = [];
    const r = await new Promise((resolve, reject) => {
        const traversed = [];
        mc.assignOrder({ manufacturer: MANUFACTURER, serialNumber: d.serial }, order, {
            onOrderProcessed: (error) => resolve({ error, traversed }),
            onNodeTraversed: (n) => {
                traversed.push(n.nodeId);
                truth(d).then((p) => errors.push([n.nodeId, angleDiff(mapTheta(p.heading_deg), (n.nodePosition.theta * 180) / Math.PI)]));
            },
        }).catch(reject);
    });
    await sleep(300);
    checkTraversal(d.serial, order, r);
    if (r.error) fail(`${d.serial}: the GLOBAL order ended with ${JSON.stringify(r.error)}`);
    const worst = Math.max(...errors.slice(1).map(([, e]) => e));
    if (!(worst <= 3)) fail(`${d.serial}: a node's true heading was ${worst.toFixed(2)}° from its theta (limit 3): ${JSON.stringify(errors)}`);
    ok(`${d.serial}: GLOBAL node thetas: true heading at each node within ${worst.toFixed(2)}° (${errors.slice(1).map(([n, e]) => `${n} ${e.toFixed(2)}°`).join(", ")}; limit 3)`);
}

async function cancelledOrder(d) {
    const order = line([[0, 0], [0, 0.3]], 0.02);
    const start = await truth(d);
    const processed = assign(d.serial, order);
    await moved(d, start, 30);
    const c = await instant(d.serial, "cancelOrder");
    const r = await processed;
    const drift = await standsStill(d);
    const p = await truth(d);
    const left = 300 - p.y_mm;
    if (c.status !== "FINISHED") fail(`${d.serial}: cancelOrder ended ${c.status}`);
    if (!r.byCancelation) fail(`${d.serial}: the order was not reported processed by cancelation`);
    if (drift > 0.5 || left < 100) fail(`${d.serial}: after the cancel the robot moved ${drift.toFixed(2)} mm in 1 s, ${left.toFixed(0)} mm before the end`);
    ok(`${d.serial}: cancelled mid-edge at y ${p.y_mm.toFixed(1)} mm (${left.toFixed(0)} mm before the node); it stood still (${drift.toFixed(2)} mm in 1 s)`);
}

async function pausedOrder(d) {
    const order = line([[0, 0], [0.12, 0]], 0.02);
    const start = await truth(d);
    const processed = assign(d.serial, order);
    await moved(d, start, 30);
    const p = await instant(d.serial, "startPause");
    const drift = await standsStill(d);
    const paused = p.state && p.state.paused;
    const at = await truth(d);
    await sleep(1000);
    const s = await instant(d.serial, "stopPause");
    const r = await processed;
    const end = await truth(d);
    checkTraversal(d.serial, order, r);
    if (p.status !== "FINISHED" || s.status !== "FINISHED") fail(`${d.serial}: startPause ${p.status}, stopPause ${s.status}`);
    if (!paused) fail(`${d.serial}: the state after startPause did not say paused`);
    if (drift > 0.5) fail(`${d.serial}: paused, the robot moved ${drift.toFixed(2)} mm in 1 s`);
    const miss = Math.hypot(end.x_mm - 120, end.y_mm);
    if (r.error || miss > 5) fail(`${d.serial}: after the pause the order ended ${JSON.stringify(r.error)}, ${miss.toFixed(1)} mm from the node`);
    ok(`${d.serial}: paused at x ${at.x_mm.toFixed(1)} mm (moved ${drift.toFixed(2)} mm in 1 s), resumed, completed ${miss.toFixed(1)} mm from the node`);
}

async function restInterplay(d) {
    // A fleet order while a REST go-to drives is rejected, naming it.
    const g = await api(d, "POST", "/api/goto", { x_mm: 0, y_mm: 30 });
    if (g.status !== 201) fail(`${d.serial}: POST /api/goto answered ${g.status}`);
    const rejected = await assign(d.serial, line([[0, 0], [0.05, 0]], 0.02));
    if (!rejected.error || rejected.error.errorType !== "orderError" || !/REST/.test(rejected.error.errorDescription)) {
        fail(`${d.serial}: an order during a REST run was not rejected as such: ${JSON.stringify(rejected.error)}`);
    } else ok(`${d.serial}: an order during a REST go-to: ${rejected.error.errorType}: ${rejected.error.errorDescription}`);
    await until("the go-to to end", async () => (await api(d, "GET", `/api/runs/${g.body.id}`)).body.state !== "running", 60000);
    // A REST run during a fleet order gets 409, naming the order.
    const order = line([[0, 0.03], [0.1, 0.03]], 0.02);
    const processed = assign(d.serial, order);
    await until("the order to drive", async () => (await api(d, "GET", "/api/fleet")).body.order_id === order.orderId, 10000);
    const refused = await api(d, "POST", "/api/goto", { x_mm: 0, y_mm: 0 });
    if (refused.status !== 409 || !refused.body.error.includes(order.orderId)) fail(`${d.serial}: POST /api/goto during an order: ${refused.status} ${JSON.stringify(refused.body)}`);
    else ok(`${d.serial}: a REST go-to during the order: 409 ${refused.body.error}`);
    const r = await processed;
    checkTraversal(d.serial, order, r);
    // An e-stop is reported in the state, and cleared.
    await api(d, "POST", "/api/estop");
    await until("a state with the e-stop", () => seen.some(([s, t, m]) => s === d.serial && t === "state" && m.safetyState.eStop === "REMOTE"), 5000);
    await api(d, "POST", "/api/estop/clear", {});
    ok(`${d.serial}: the e-stop showed in the state as eStop REMOTE`);
}

async function updatedOrder(d) {
    // A base of one edge and a horizon; while the robot drives it, an update
    // (same orderId, orderUpdateId 1, from the base's last node) releases the
    // rest and extends it.
    const p = (await api(d, "GET", "/api/status")).body.pose;
    const [x, y] = [p.x_mm / 1000, p.y_mm / 1000];
    const order = line([[x, y], [x, y + 0.04], [x, y + 0.08]], 0.02);
    order.nodes[2].released = false;
    order.edges[1].released = false;
    const traversed = [];
    mc.assignOrder({ manufacturer: MANUFACTURER, serialNumber: d.serial }, order, {
        onOrderProcessed: () => {},
        onNodeTraversed: (n) => traversed.push(n.nodeId),
    });
    await moved(d, await truth(d), 10);
    const update = { orderId: order.orderId, orderUpdateId: 1,
        nodes: [order.nodes[1], { ...order.nodes[2], released: true }, node("n3", 6, x, y + 0.12)],
        edges: [{ ...order.edges[1], released: true }, edge("e3", 5, "n2", "n3", { maxSpeed: 0.02 })] };
    const r = await assign(d.serial, update);
    const all = traversed.concat(r.traversed).join(",");
    const end = await truth(d);
    const miss = Math.hypot(end.x_mm - x * 1000, end.y_mm - (y + 0.12) * 1000);
    if (all !== "n0,n1,n2,n3" || r.error || miss > 5) fail(`${d.serial}: the updated order traversed ${all}, ended ${JSON.stringify(r.error)} ${miss.toFixed(1)} mm from n3`);
    else ok(`${d.serial}: an update sent while driving the base extended it: nodes ${all}, ended ${miss.toFixed(1)} mm from n3`);
}

async function brokerRestart() {
    const orders = {};
    const processed = [];
    for (const d of Object.values(daemons)) {
        const p = (await api(d, "GET", "/api/status")).body.pose;
        const [x, y] = [p.x_mm / 1000, p.y_mm / 1000];
        orders[d.serial] = line([[x, y], [x - 0.1, y]], 0.015);
        processed.push(assign(d.serial, orders[d.serial]).then((r) => [d.serial, r]));
    }
    await sleep(2500);
    broker.kill("SIGTERM");
    await new Promise((r) => broker.on("exit", r));
    await sleep(1500);
    await startBroker();
    const results = await Promise.all(processed);
    for (const [serial, r] of results) {
        checkTraversal(serial, orders[serial], r);
        if (r.error || r.byCancelation) fail(`${serial}: the order across the broker restart ended ${JSON.stringify(r.error)}`);
    }
    for (const d of Object.values(daemons)) {
        const f = (await api(d, "GET", "/api/fleet")).body;
        const online = seen.filter(([s, t, m]) => s === d.serial && t === "connection" && m.connectionState === "ONLINE");
        if (f.connects < 2 || f.state !== "online" || online.length < 2) fail(`${d.serial}: after the restart: ${JSON.stringify(f)}, ${online.length} ONLINE seen`);
    }
    ok(`broker restarted mid-order: all ${results.length} daemons reconnected (ONLINE again, connects 2), all ${results.length} orders completed with their nodes in order`);
}

async function main() {
    brokerPort = await freePort();
    await startBroker();
    const url = `mqtt://127.0.0.1:${brokerPort}`;
    await startRecorder(url);
    const serials = ["r1", "r2", "r3", "r4", "r5"];
    await Promise.all(serials.map(startDaemon));
    // The NURBS vehicle drives with lag_plus.
    const cfg = await api(daemons.r1, "PUT", "/api/config", { controller: "lag_plus" });
    if (cfg.status !== 200) fail(`PUT /api/config: ${cfg.status}`);
    // A second daemon under a taken identity refuses to start, naming the first.
    const dup = spawn(mwrBin, ["serve", "--bind", "127.0.0.1:0", "--no-foxglove", "--data", path.join(tmp, "dup"),
        "--mqtt", url, "--vda-manufacturer", MANUFACTURER, "--vda-serial", "r1"], { stdio: ["ignore", "pipe", "pipe"] });
    let dupErr = "";
    dup.stderr.on("data", (b) => (dupErr += b));
    const dupCode = await new Promise((r) => dup.on("exit", r));
    if (dupCode === 0 || !dupErr.includes(`uagv/v2/${MANUFACTURER}/r1 is already ONLINE`)) fail(`a duplicate identity: exit ${dupCode}: ${dupErr}`);
    else ok(`a second daemon as r1 refused to start: ${dupErr.trim().split("\n").pop()}`);

    mc = new MasterController({ interfaceName: "uagv", transport: { brokerUrl: url, reconnectPeriod: 300 }, vdaVersion: "2.0.0" }, {});
    await mc.start();
    const t0 = Date.now();
    await Promise.all([nurbsOrder(daemons.r1).then(() => updatedOrder(daemons.r1)), globalOrder(daemons.r2), cancelledOrder(daemons.r3),
        pausedOrder(daemons.r4), restInterplay(daemons.r5)]);
    ok(`five orders at once through one broker: ${((Date.now() - t0) / 1000).toFixed(1)} s`);
    await brokerRestart();

    // kill -9: the broker delivers the last will.
    const victim = daemons.r3;
    victim.child.kill("SIGKILL");
    await until("r3's last will", () => seen.some(([s, t, m]) => s === "r3" && t === "connection" && m.connectionState === "CONNECTIONBROKEN"), 20000);
    ok("kill -9 of r3: the broker delivered its last will, connectionState CONNECTIONBROKEN");
    for (const s of ["r1", "r2", "r4", "r5"]) daemons[s].child.kill("SIGTERM");
    await until("OFFLINE from the four stopped gracefully", () => ["r1", "r2", "r4", "r5"].every((s) =>
        seen.some(([x, t, m]) => x === s && t === "connection" && m.connectionState === "OFFLINE")), 15000);
    ok("SIGTERM of the other four: each said OFFLINE before it disconnected");
    await mc.stop();
    await sleep(300);
    const total = Object.values(counts).reduce((a, b) => a + b, 0);
    const byTopic = Object.entries(counts).map(([t, n]) => `${t} ${n}`).join(", ");
    if (counts.state === 0 || counts.factsheet === 0) fail("no state or factsheet was seen");
    console.log(`fleet: ${total} messages mwr published validated against the VDA 5050 2.0 schemas of vda-5050-cli (${byTopic}): ${invalid} errors`);
    if (invalid > 0) fail(`${invalid} messages did not validate`);
}

main()
    .catch((e) => fail(e.stack || String(e)))
    .finally(() => {
        for (const c of children) if (c.exitCode === null) c.kill("SIGKILL");
        if (recorder) recorder.end(true);
        fs.rmSync(tmp, { recursive: true, force: true });
        if (failures > 0) console.log(`fleet: ${failures} failures`);
        process.exit(failures > 0 ? 1 : 0);
    });
