//! `mwr bench fleet`: N twin daemons as VDA 5050 vehicles on one Mosquitto
//! broker, each driving orders back and forth while a subscriber counts
//! what they publish. Figures, not verdicts: messages per second,
//! order-to-first-motion latency, state age, the broker's and the daemons'
//! CPU, and the daemons' 15 ms loop jitter beside a bare `timerfd` thread
//! in the same run (the machine's own floor).

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rumqttc::{AsyncClient, Event, MqttOptions, Packet, QoS};

use super::perf::timer_baseline;
use super::stats::percentile;
use crate::vda::clock::{iso8601, parse_iso8601, unix_now_s};

/// The manufacturer the bench's vehicles go by.
const MANUFACTURER: &str = "bench";
/// Each order's leg, m (back and forth along map x).
const LEG_M: f64 = 0.05;
/// Each order's speed, m/s.
const SPEED_M_S: f64 = 0.02;
/// Moved this far since the order was sent is motion, m.
const MOTION_M: f64 = 0.0003;

/// How to run it.
#[derive(Debug, Clone)]
pub struct FleetBench {
    /// The `mwr` binary the daemons run.
    pub mwr: PathBuf,
    /// The broker binary.
    pub mosquitto: PathBuf,
    /// How long each fleet is measured, s.
    pub duration_s: f64,
}

/// The figures of one fleet size.
#[derive(Debug, Clone, Default)]
pub struct FleetFigures {
    /// Daemons.
    pub daemons: usize,
    /// Messages the daemons published per second (as one subscriber received them).
    pub msgs_per_s: f64,
    /// Orders sent.
    pub orders: usize,
    /// Order sent → the first state that says `driving` (the run started), ms: p50, p99.
    pub order_to_driving_ms: (f64, f64),
    /// Order sent → the robot's first motion in its visualization, ms: p50, p99.
    pub order_to_motion_ms: (f64, f64),
    /// A state's age when it arrived (now − its header's timestamp), ms: p50, p99.
    pub state_age_ms: (f64, f64),
    /// The broker's CPU, % of one core.
    pub broker_cpu_pct: f64,
    /// The daemons' CPU, % of one core: mean, max.
    pub daemon_cpu_pct: (f64, f64),
    /// The daemons' loop jitter p99, ms: median, max over daemons.
    pub loop_jitter_p99_ms: (f64, f64),
    /// A bare `timerfd` thread's jitter p99 at 15 ms beside them, ms.
    pub bare_jitter_p99_ms: f64,
}

/// CPU time of a process so far, s (`utime + stime` of `/proc/PID/stat`).
fn cpu_s(pid: u32) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return 0.0 };
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    // After the name: state is field 0, utime 11, stime 12.
    (ticks(11) + ticks(12)) / 100.0
}

fn free_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// The children, stopped (SIGTERM, then killed) on drop.
struct Fleet {
    broker: Child,
    daemons: Vec<(String, Child, String)>,
    dir: PathBuf,
}

impl Drop for Fleet {
    fn drop(&mut self) {
        for (_, c, _) in &mut self.daemons {
            // SIGTERM, so each says OFFLINE and stops its robot as a user's would.
            let _ = Command::new("kill").arg("-TERM").arg(c.id().to_string()).status();
        }
        for (_, c, _) in &mut self.daemons {
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(5) && matches!(c.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
        let _ = self.broker.kill();
        let _ = self.broker.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn start(b: &FleetBench, n: usize, port: u16) -> anyhow::Result<Fleet> {
    let dir = std::env::temp_dir().join(format!("mwr-bench-fleet-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let conf = dir.join("mosquitto.conf");
    // No Nagle on the broker's side either: a fleet's small messages go out at once.
    std::fs::write(
        &conf,
        format!("listener {port} 127.0.0.1\nallow_anonymous true\nset_tcp_nodelay true\n"),
    )?;
    let broker = Command::new(&b.mosquitto)
        .arg("-c")
        .arg(&conf)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()?;
    let t0 = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        anyhow::ensure!(t0.elapsed() < Duration::from_secs(10), "the broker did not listen on {port}");
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut fleet = Fleet { broker, daemons: Vec::new(), dir: dir.clone() };
    for i in 1..=n {
        let serial = format!("b{i}");
        let data = dir.join(&serial);
        let mut child = Command::new(&b.mwr)
            .args([
                "serve",
                "--bind",
                "127.0.0.1:0",
                "--no-foxglove",
                "--mqtt",
                &format!("mqtt://127.0.0.1:{port}"),
            ])
            .args(["--vda-manufacturer", MANUFACTURER, "--vda-serial", &serial, "--data"])
            .arg(&data)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()?;
        let out = child.stdout.take().expect("piped");
        let mut addr = String::new();
        for line in BufReader::new(out).lines() {
            let line = line?;
            if let Some(a) = line.strip_prefix("mwr listening on http://") {
                addr = a.trim_end_matches('/').to_string();
                break;
            }
        }
        anyhow::ensure!(!addr.is_empty(), "daemon {serial} did not start");
        fleet.daemons.push((serial, child, addr));
    }
    Ok(fleet)
}

/// What the subscriber saw.
#[derive(Default)]
struct Seen {
    messages: u64,
    state_age_ms: Vec<f64>,
    /// serial → its last position (m) and last node.
    position: HashMap<String, (f64, f64)>,
    last_node: HashMap<String, String>,
    /// serial → (order sent at, position then) awaiting first motion.
    waiting: HashMap<String, (Instant, (f64, f64))>,
    motion_ms: Vec<f64>,
    /// serial → order sent at, awaiting a state that says `driving`.
    accepting: HashMap<String, Instant>,
    driving_ms: Vec<f64>,
}

fn on_message(seen: &Mutex<Seen>, topic: &str, payload: &[u8]) {
    let Ok(v) = serde_json::from_slice::<serde_json::Value>(payload) else { return };
    let mut s = seen.lock().expect("not poisoned");
    s.messages += 1;
    let serial = topic.split('/').nth(3).unwrap_or("").to_string();
    match topic.rsplit('/').next() {
        Some("state") => {
            if let Some(ts) = v["timestamp"].as_str().and_then(parse_iso8601) {
                s.state_age_ms.push((unix_now_s() - ts) * 1e3);
            }
            if v["driving"] == true
                && let Some(t) = s.accepting.remove(&serial)
            {
                s.driving_ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
            let done = v["nodeStates"].as_array().is_some_and(Vec::is_empty);
            if done && let Some(n) = v["lastNodeId"].as_str() {
                s.last_node.insert(serial, n.to_string());
            }
        }
        Some("visualization") => {
            let p = (
                v["agvPosition"]["x"].as_f64().unwrap_or(0.0),
                v["agvPosition"]["y"].as_f64().unwrap_or(0.0),
            );
            if let Some((t, from)) = s.waiting.get(&serial).copied()
                && ((p.0 - from.0).powi(2) + (p.1 - from.1).powi(2)).sqrt() > MOTION_M
            {
                s.motion_ms.push(t.elapsed().as_secs_f64() * 1e3);
                s.waiting.remove(&serial);
            }
            s.position.insert(serial, p);
        }
        _ => {}
    }
}

fn order_json(serial: &str, k: usize, from: (f64, f64), to: (f64, f64)) -> Vec<u8> {
    let node = |id: &str, seq: u32, p: (f64, f64)| {
        serde_json::json!({"nodeId": id, "sequenceId": seq, "released": true,
            "nodePosition": {"x": p.0, "y": p.1, "mapId": "map", "allowedDeviationXy": 0.05}, "actions": []})
    };
    serde_json::to_vec(&serde_json::json!({
        "headerId": k, "timestamp": iso8601(unix_now_s()), "version": crate::vda::VERSION,
        "manufacturer": MANUFACTURER, "serialNumber": serial, "orderId": format!("bench-{serial}-{k}"), "orderUpdateId": 0,
        "nodes": [node("a", 0, from), node("b", 2, to)],
        "edges": [{"edgeId": "ab", "sequenceId": 1, "released": true, "startNodeId": "a", "endNodeId": "b",
            "maxSpeed": SPEED_M_S, "actions": []}]
    }))
    .unwrap_or_default()
}

/// One fleet of `n` daemons, measured for the configured duration.
pub fn run_size(b: &FleetBench, n: usize) -> anyhow::Result<FleetFigures> {
    let port = free_port()?;
    let fleet = start(b, n, port)?;
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
    rt.block_on(measure(b, &fleet, port))
}

async fn measure(b: &FleetBench, fleet: &Fleet, port: u16) -> anyhow::Result<FleetFigures> {
    let n = fleet.daemons.len();
    let seen = Arc::new(Mutex::new(Seen::default()));
    let mut o = MqttOptions::new(format!("mwr-bench-{}", std::process::id()), "127.0.0.1", port);
    o.set_max_packet_size(1 << 20, 1 << 20);
    let (client, mut events) = AsyncClient::new(o, 1024);
    events.set_network_options(crate::daemon::fleet::link::no_delay());
    client.subscribe(format!("uagv/v2/{MANUFACTURER}/+/+"), QoS::AtMostOnce).await?;
    let poller = tokio::spawn({
        let seen = seen.clone();
        async move {
            while let Ok(ev) = events.poll().await {
                if let Event::Incoming(Packet::Publish(p)) = ev {
                    on_message(&seen, &p.topic, &p.payload);
                }
            }
        }
    });
    // Every vehicle is visible before the clock starts.
    let t0 = Instant::now();
    while seen.lock().expect("lock").position.len() < n {
        anyhow::ensure!(t0.elapsed() < Duration::from_secs(30), "not every daemon reached the broker");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let pids: Vec<u32> = fleet.daemons.iter().map(|(_, c, _)| c.id()).collect();
    let cpu0: Vec<f64> = pids.iter().map(|&p| cpu_s(p)).collect();
    let broker0 = cpu_s(fleet.broker.id());
    {
        let mut s = seen.lock().expect("lock");
        (s.messages, s.state_age_ms) = (0, Vec::new());
    }
    let duration = Duration::from_secs_f64(b.duration_s);
    let bare = std::thread::spawn(move || timer_baseline(Duration::from_millis(15), duration));
    let start = Instant::now();
    let orders = drive_orders(&client, fleet, &seen, duration).await?;
    let wall = start.elapsed().as_secs_f64();
    let daemon_cpu: Vec<f64> =
        pids.iter().zip(&cpu0).map(|(&p, c0)| 100.0 * (cpu_s(p) - c0) / wall).collect();
    let broker_cpu = 100.0 * (cpu_s(fleet.broker.id()) - broker0) / wall;
    let (bare, _) = tokio::task::spawn_blocking(move || bare.join())
        .await?
        .map_err(|_| anyhow::anyhow!("the bare timer thread panicked"))?;
    let mut jitter = Vec::new();
    for (_, _, addr) in &fleet.daemons {
        let status: serde_json::Value = crate::bench::perf::agent()
            .get(&format!("http://{addr}/api/status"))
            .call()?
            .body_mut()
            .read_json()?;
        jitter.push(status["loop"]["jitter_ms"]["p99"].as_f64().unwrap_or(f64::NAN));
    }
    poller.abort();
    let s = seen.lock().expect("lock");
    let mut motion = s.motion_ms.clone();
    let mut driving = s.driving_ms.clone();
    let mut ages = s.state_age_ms.clone();
    jitter.sort_by(f64::total_cmp);
    Ok(FleetFigures {
        daemons: n,
        msgs_per_s: s.messages as f64 / wall,
        orders,
        order_to_driving_ms: (percentile(&mut driving, 50.0), percentile(&mut driving, 99.0)),
        order_to_motion_ms: (percentile(&mut motion, 50.0), percentile(&mut motion, 99.0)),
        state_age_ms: (percentile(&mut ages, 50.0), percentile(&mut ages, 99.0)),
        broker_cpu_pct: broker_cpu,
        daemon_cpu_pct: (
            daemon_cpu.iter().sum::<f64>() / n as f64,
            daemon_cpu.iter().copied().fold(0.0, f64::max),
        ),
        loop_jitter_p99_ms: (jitter[jitter.len() / 2], jitter[jitter.len() - 1]),
        bare_jitter_p99_ms: bare.p99_jitter,
    })
}

/// Sends each vehicle its next order as soon as its last one has ended,
/// back and forth along map x, until `duration` has passed; the orders sent.
async fn drive_orders(
    client: &AsyncClient,
    fleet: &Fleet,
    seen: &Mutex<Seen>,
    duration: Duration,
) -> anyhow::Result<usize> {
    let start = Instant::now();
    let mut sent: HashMap<String, (usize, String)> = HashMap::new();
    let mut orders = 0;
    while start.elapsed() < duration {
        for (serial, _, _) in &fleet.daemons {
            // The next order for this vehicle, if its last one has ended (the lock released before sending).
            let next = {
                let mut s = seen.lock().expect("lock");
                let idle = match sent.get(serial) {
                    None => true,
                    Some((_, end)) => s.last_node.get(serial) == Some(end) && !s.waiting.contains_key(serial),
                };
                let from = s.position.get(serial).copied().filter(|_| idle);
                from.map(|from| {
                    let k = sent.get(serial).map_or(0, |(k, _)| k + 1);
                    let dx = if k.is_multiple_of(2) { LEG_M } else { -LEG_M };
                    s.waiting.insert(serial.clone(), (Instant::now(), from));
                    s.accepting.insert(serial.clone(), Instant::now());
                    s.last_node.remove(serial);
                    (k, from, (from.0 + dx, from.1))
                })
            };
            let Some((k, from, to)) = next else { continue };
            client
                .publish(
                    format!("uagv/v2/{MANUFACTURER}/{serial}/order"),
                    QoS::AtMostOnce,
                    false,
                    order_json(serial, k, from, to),
                )
                .await?;
            sent.insert(serial.clone(), (k, "b".into()));
            orders += 1;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    Ok(orders)
}

/// Where the broker binary is: `mosquitto` on the PATH or in /usr/sbin.
pub fn find_mosquitto() -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain([PathBuf::from("/usr/sbin")])
        .map(|d| d.join("mosquitto"))
        .find(|p| Path::new(p).is_file())
}
