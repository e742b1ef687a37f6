//! The vehicle task: orders and instant actions into the order machine,
//! its legs into runs (stored and started like a go-to), the runs' ends
//! back into it, and `state`, `visualization`, `connection` and the
//! `factsheet` out to the broker.

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rumqttc::{AsyncClient, QoS};
use serde::Serialize;
use tokio::sync::{mpsc, watch};

use super::link::{Inbound, connection_json};
use super::{Door, FleetConfig};
use crate::control::run::RunConfig;
use crate::daemon::api::Shared;
use crate::daemon::api::error::ApiResult;
use crate::geometry::{Pose, Vec2};
use crate::partial::Partial;
use crate::status::{LoopStatus, RunPhase};
use crate::supervisor::Command;
use crate::vda::legs::Leg;
use crate::vda::messages::{Header, InstantActions, Order, Stamped};
use crate::vda::order::{Effect, Vehicle};
use crate::vda::report::{self, RobotView};

/// The driver's state.
struct Driver {
    app: Shared,
    cfg: FleetConfig,
    client: AsyncClient,
    door: Arc<Door>,
    vehicle: Vehicle,
    header_ids: HashMap<&'static str, u32>,
    /// The run driving the current leg.
    leg_run: Option<i64>,
    /// The pose and when it was read, for the velocity.
    last_pose: (Pose, Instant),
    velocity: (Vec2, f64),
    /// What was last said of the e-stop, the faults and driving.
    said: (bool, Vec<String>, bool),
    /// A run stopped for a cancel or a pause, waiting for the robot to
    /// stand still: how it ended, and the pose and time stillness counts from.
    settling: Option<(Result<(), String>, Pose, Instant, Instant)>,
}

/// Standing still: moved less than this, mm, …
const STILL_MM: f64 = 0.1;
/// … over this long, s (the motors coast a few mm after a stop at speed).
const STILL_S: f64 = 0.3;
/// A stop is reported at the latest after this long, s.
const SETTLE_MAX_S: f64 = 5.0;

fn pose_of(s: &LoopStatus) -> Pose {
    let p = s.status.pose;
    Pose { pos: Vec2::new(p.x_mm, p.y_mm), heading_rad: p.heading_deg.to_radians() }
}

/// Runs the driver until `stop`; then says `OFFLINE` and disconnects.
pub async fn run(
    app: Shared,
    cfg: FleetConfig,
    client: AsyncClient,
    door: Arc<Door>,
    mut inbound: mpsc::Receiver<Inbound>,
    mut stop: watch::Receiver<bool>,
) {
    let mut status = app.robot_loop.watch();
    let now = pose_of(&status.borrow());
    let vehicle = Vehicle::new(cfg.frame.clone());
    door.update(|s| s.map_id = Some(cfg.frame.map_id.clone()));
    let mut d = Driver {
        app,
        client,
        door,
        vehicle,
        header_ids: HashMap::new(),
        leg_run: None,
        last_pose: (now, Instant::now()),
        velocity: (Vec2::ZERO, 0.0),
        said: (false, Vec::new(), false),
        settling: None,
        cfg,
    };
    let mut state_every = tokio::time::interval(Duration::from_secs_f64(d.cfg.state_interval_s));
    let mut vis_every = tokio::time::interval(Duration::from_secs_f64(d.cfg.visualization_interval_s));
    vis_every.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            msg = inbound.recv() => match msg {
                Some(Inbound::Connected) => {
                    d.publish_connection("ONLINE");
                    d.publish_factsheet();
                    d.publish_state();
                }
                Some(Inbound::Order(bytes)) => d.on_order(&bytes).await,
                Some(Inbound::InstantActions(bytes)) => d.on_instant(&bytes).await,
                None => break,
            },
            changed = status.changed() => {
                if changed.is_err() { break; }
                let s = status.borrow_and_update().clone();
                d.on_status(&s).await;
            }
            _ = state_every.tick() => d.publish_state(),
            _ = vis_every.tick() => d.publish_visualization(),
            _ = stop.changed() => break,
        }
    }
    d.publish_connection("OFFLINE");
    let _ = d.client.disconnect().await;
}

impl Driver {
    fn status(&self) -> Arc<LoopStatus> {
        self.app.robot_loop.status()
    }

    fn view(&self) -> RobotView {
        let s = self.status();
        RobotView {
            pose: pose_of(&s),
            velocity_mm_s: self.velocity.0,
            omega_rad_s: self.velocity.1,
            driving: s.status.run.state == RunPhase::Running,
            battery_mv: s.status.link.battery_mv.map(f64::from),
            estop: s.status.estop,
            faults: s.status.faults.clone(),
        }
    }

    /// Publishes `body` under a fresh header on `sub`.
    fn publish(&mut self, sub: &'static str, body: &impl Serialize, qos: QoS, retain: bool) {
        let id = self.header_ids.entry(sub).or_insert(0);
        let header = Header::now(*id, &self.cfg.identity.manufacturer, &self.cfg.identity.serial);
        *id = id.wrapping_add(1);
        let bytes = serde_json::to_vec(&Stamped { header: &header, body }).unwrap_or_default();
        self.send(sub, bytes, qos, retain);
    }

    fn send(&self, sub: &str, bytes: Vec<u8>, qos: QoS, retain: bool) {
        let ok = self.client.try_publish(self.cfg.identity.topic(sub), qos, retain, bytes).is_ok();
        self.door.update(|s| if ok { s.messages_out += 1 } else { s.messages_dropped += 1 });
    }

    fn publish_connection(&mut self, state: &'static str) {
        let id = self.header_ids.entry("connection").or_insert(0);
        let bytes = connection_json(&self.cfg.identity, *id, state);
        *id += 1;
        self.send("connection", bytes, QoS::AtLeastOnce, true);
    }

    fn publish_state(&mut self) {
        let body = report::state(&self.vehicle, &self.view(), self.cfg.battery);
        self.publish("state", &body, QoS::AtMostOnce, false);
    }

    fn publish_visualization(&mut self) {
        let s = self.status();
        let (pose, now) = (pose_of(&s), Instant::now());
        let dt = now.duration_since(self.last_pose.1).as_secs_f64();
        if dt > 0.005 {
            let (p0, _) = self.last_pose;
            let omega = crate::geometry::wrap_rad_pi(pose.heading_rad - p0.heading_rad) / dt;
            self.velocity = ((pose.pos - p0.pos).scale(1.0 / dt), omega);
            self.last_pose = (pose, now);
        }
        let body = report::visualization(&self.vehicle, &self.view());
        self.publish("visualization", &body, QoS::AtMostOnce, false);
    }

    fn publish_factsheet(&mut self) {
        let robot = self.status().robot.clone();
        let body = report::factsheet(&robot, self.cfg.state_interval_s, self.cfg.visualization_interval_s);
        self.publish("factsheet", &body, QoS::AtMostOnce, true);
    }

    /// Why no new run may start now, in words (another job, the e-stop, a fault).
    async fn busy(&self) -> Option<String> {
        match self.app.robot_loop.command(Command::MayStartRun).await {
            Ok(Ok(())) => None,
            Ok(Err(refused)) => {
                let s = self.status();
                Some(match s.status.run.id.filter(|_| s.status.run.state == RunPhase::Running) {
                    Some(id) => format!("{refused} (run {id}, started over REST, is driving)"),
                    None => refused.to_string(),
                })
            }
            Err(_) => Some("the daemon is shutting down".into()),
        }
    }

    async fn on_order(&mut self, bytes: &[u8]) {
        let effects = match serde_json::from_slice::<Order>(bytes) {
            Ok(o) => {
                let busy = if self.vehicle.driving_order().is_some() { None } else { self.busy().await };
                self.vehicle.order(o, pose_of(&self.status()), busy)
            }
            Err(e) => {
                self.vehicle.malformed("order", format!("the order cannot be read: {e}"));
                Vec::new()
            }
        };
        self.apply(effects).await;
    }

    async fn on_instant(&mut self, bytes: &[u8]) {
        let effects = match serde_json::from_slice::<InstantActions>(bytes) {
            Ok(a) => self.vehicle.instant(a, pose_of(&self.status())),
            Err(e) => {
                self.vehicle.malformed("instantActions", format!("the instant actions cannot be read: {e}"));
                Vec::new()
            }
        };
        self.apply(effects).await;
    }

    /// Watches the leg's run for its end, and the e-stop and faults for a change.
    async fn on_status(&mut self, s: &LoopStatus) {
        if let Some(id) = self.leg_run
            && s.status.run.id == Some(id)
            && s.status.run.state != RunPhase::Running
        {
            self.leg_run = None;
            let ended = match s.status.run.state {
                RunPhase::Completed => Ok(()),
                other => {
                    Err(s.status.run.reason.clone().unwrap_or_else(|| format!("the run ended {other:?}")))
                }
            };
            if self.vehicle.stopping() {
                let now = Instant::now();
                self.settling = Some((ended, pose_of(s), now, now));
            } else {
                let effects = self.vehicle.leg_ended(ended, pose_of(s));
                self.apply(effects).await;
            }
            return;
        }
        if let Some((_, at, still_since, since)) = &mut self.settling {
            let pose = pose_of(s);
            if (pose.pos - at.pos).norm() > STILL_MM {
                (*at, *still_since) = (pose, Instant::now());
            }
            let still = still_since.elapsed().as_secs_f64() >= STILL_S;
            if still || since.elapsed().as_secs_f64() >= SETTLE_MAX_S {
                let (ended, _, _, _) = self.settling.take().expect("settling");
                let effects = self.vehicle.leg_ended(ended, pose);
                self.apply(effects).await;
            }
            return;
        }
        let (estop, driving) = (s.status.estop, s.status.run.state == RunPhase::Running);
        if (estop, driving) != (self.said.0, self.said.2) || s.status.faults != self.said.1 {
            self.said = (estop, s.status.faults.clone(), driving);
            self.publish_state();
        }
    }

    /// Carries out what the order machine decided, then says the state.
    async fn apply(&mut self, mut effects: Vec<Effect>) {
        while !effects.is_empty() {
            let mut next = Vec::new();
            for e in effects {
                match e {
                    Effect::Drive(leg) => match start_leg(&self.app, &leg, pose_of(&self.status())).await {
                        Ok(id) => self.leg_run = Some(id),
                        Err(e) => next.extend(self.vehicle.leg_ended(Err(e.1), pose_of(&self.status()))),
                    },
                    Effect::Stop(why) => {
                        if let Some(id) = self.leg_run {
                            tracing::info!(run = id, "VDA 5050: {why}");
                            let _ = self.app.robot_loop.command(Command::StopRun(id)).await;
                        }
                    }
                    Effect::Factsheet => self.publish_factsheet(),
                }
            }
            effects = next;
        }
        let order = self.vehicle.driving_order().map(str::to_string);
        let map_id = self.vehicle.frame.map_id.clone();
        self.door.update(|s| {
            s.order_id = order;
            s.map_id = Some(map_id);
        });
        self.publish_state();
    }
}

/// Stores a leg's path and starts its run (as a go-to is): the edge's
/// `maxSpeed` as the speed (within the robot's limit), the node's
/// deviations as the arrival.
async fn start_leg(app: &Shared, leg: &Leg, now: Pose) -> ApiResult<i64> {
    let (points, shape) = leg.route(now);
    let path_id =
        crate::daemon::api::paths::store_route(app, leg.name.clone(), &points, &shape, "vda5050").await?;
    let leg = leg.clone();
    crate::daemon::api::runs::start_run(app, path_id, Partial::default(), move |d| RunConfig {
        speed_mm_s: leg.max_speed_mm_s.unwrap_or(d.speed_mm_s),
        tolerance_mm: leg.tolerance_mm.unwrap_or(d.tolerance_mm),
        heading_tolerance_deg: leg.heading_tolerance_deg.or(d.heading_tolerance_deg),
        ..d
    })
    .await
}
