//! The broker link: one MQTT session with the standard's last will,
//! subscribed to the vehicle's `order` and `instantActions`, reconnecting
//! with backoff; what arrives goes to the driver.

use std::time::Duration;

use rumqttc::{AsyncClient, Event, EventLoop, LastWill, MqttOptions, Packet, QoS};
use tokio::sync::mpsc;

use super::{Broker, Door};
use crate::vda::Identity;
use crate::vda::messages::{Connection, Header, Stamped};

/// What the link hands the driver.
#[derive(Debug)]
pub enum Inbound {
    /// A session began (the first, or after a break): say `ONLINE`, and the state.
    Connected,
    /// An `order` message.
    Order(Vec<u8>),
    /// An `instantActions` message.
    InstantActions(Vec<u8>),
}

/// Largest message either way, bytes (an order of a few hundred nodes with NURBS edges).
const MAX_PACKET: usize = 1 << 20;
/// Messages the client queues while the broker is away.
const QUEUE: usize = 256;
/// Backoff between connection attempts, s: doubled from the first to the last.
const BACKOFF_S: (f64, f64) = (0.2, 5.0);
/// MQTT keep-alive: a daemon killed without a word is declared gone (its
/// last will published) within 1.5 of these.
pub const KEEP_ALIVE_S: u64 = 5;

/// A `connection` message, as the body of the last will or a publication.
pub fn connection_json(identity: &Identity, header_id: u32, state: &'static str) -> Vec<u8> {
    let header = Header::now(header_id, &identity.manufacturer, &identity.serial);
    serde_json::to_vec(&Stamped { header: &header, body: &Connection { connection_state: state } })
        .unwrap_or_default()
}

/// The client options: a client id of its own per process (two daemons
/// must never take over each other's session), the last will, no clean-up
/// of the queue between sessions.
pub fn options(broker: &Broker, identity: &Identity, client_id: String) -> MqttOptions {
    let mut o = MqttOptions::new(client_id, broker.host.clone(), broker.port);
    o.set_keep_alive(Duration::from_secs(KEEP_ALIVE_S));
    login(&mut o, broker);
    o.set_max_packet_size(MAX_PACKET, MAX_PACKET);
    o.set_last_will(LastWill::new(
        identity.topic("connection"),
        connection_json(identity, 0, "CONNECTIONBROKEN"),
        QoS::AtLeastOnce,
        true,
    ));
    o
}

/// The broker's user name and password, if the URL gave them.
fn login(o: &mut MqttOptions, broker: &Broker) {
    if let Some(c) = &broker.credentials {
        o.set_credentials(c.user.clone(), c.password.clone());
    }
}

/// A connected client and its event loop.
pub fn client(broker: &Broker, identity: &Identity) -> (AsyncClient, EventLoop) {
    let id = format!(
        "mwr-{}-{}-{}",
        identity.serial,
        std::process::id(),
        crate::vda::clock::unix_now_s() as u64 % 100_000
    );
    let (client, mut events) = AsyncClient::new(options(broker, identity, id), QUEUE);
    events.set_network_options(no_delay());
    (client, events)
}

/// Small messages go out at once: with Nagle's algorithm a state waits
/// for the broker's delayed ACK, 40 ms on Linux (measured by `mwr bench fleet`).
pub fn no_delay() -> rumqttc::NetworkOptions {
    let mut n = rumqttc::NetworkOptions::new();
    n.set_tcp_nodelay(true);
    n
}

/// Runs the link until `stop`: polls the session, subscribes on every
/// connection, hands what arrives to `to_driver`, and keeps `door` told.
pub async fn run(
    client: AsyncClient,
    mut events: EventLoop,
    identity: Identity,
    door: std::sync::Arc<Door>,
    to_driver: mpsc::Sender<Inbound>,
    mut stop: tokio::sync::watch::Receiver<bool>,
) {
    let (order, instant) = (identity.topic("order"), identity.topic("instantActions"));
    let mut backoff = BACKOFF_S.0;
    loop {
        let ev = tokio::select! {
            ev = events.poll() => ev,
            _ = stop.changed() => return,
        };
        match ev {
            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                backoff = BACKOFF_S.0;
                let _ = client.try_subscribe(order.clone(), QoS::AtMostOnce);
                let _ = client.try_subscribe(instant.clone(), QoS::AtMostOnce);
                door.update(|s| {
                    s.state = "online";
                    s.connects += 1;
                });
                tracing::info!(broker = %door.status().broker.unwrap_or_default(), topic = %identity.shown(), "VDA 5050: connected");
                let _ = to_driver.send(Inbound::Connected).await;
            }
            Ok(Event::Incoming(Packet::Publish(p))) => {
                door.update(|s| s.messages_in += 1);
                let msg = if p.topic == order {
                    Inbound::Order(p.payload.to_vec())
                } else if p.topic == instant {
                    Inbound::InstantActions(p.payload.to_vec())
                } else {
                    continue;
                };
                let _ = to_driver.send(msg).await;
            }
            Ok(Event::Outgoing(rumqttc::Outgoing::Disconnect)) => return,
            Ok(_) => {}
            Err(e) => {
                let was_online = door.status().state == "online";
                door.update(|s| {
                    s.state = if s.connects == 0 { "connecting" } else { "offline" };
                    s.last_error = Some(e.to_string());
                });
                if was_online {
                    tracing::warn!(error = %e, "VDA 5050: the broker link broke; reconnecting");
                }
                tokio::select! {
                    _ = tokio::time::sleep(Duration::from_secs_f64(backoff)) => {}
                    _ = stop.changed() => return,
                }
                backoff = (backoff * 2.0).min(BACKOFF_S.1);
            }
        }
    }
}

/// Why this identity may not be used: another vehicle is `ONLINE` under
/// it on the broker (its retained `connection` says so). Checked once at
/// start, before the daemon listens; a broker that cannot be reached then
/// is no refusal (the link keeps trying).
pub async fn identity_taken(broker: &Broker, identity: &Identity) -> Result<Option<String>, String> {
    let id = format!("mwr-check-{}-{}", identity.serial, std::process::id());
    let mut o = MqttOptions::new(id, broker.host.clone(), broker.port);
    o.set_max_packet_size(MAX_PACKET, MAX_PACKET);
    login(&mut o, broker);
    let (client, mut events) = AsyncClient::new(o, 10);
    let topic = identity.topic("connection");
    let look = async {
        let mut subscribed_at = None;
        loop {
            let wait = match subscribed_at {
                Some(t) => Duration::from_millis(500).saturating_sub(tokio::time::Instant::now() - t),
                None => Duration::from_secs(3),
            };
            let ev = match tokio::time::timeout(wait, events.poll()).await {
                Err(_) => return Ok(None),
                Ok(Err(e)) => return Err(e.to_string()),
                Ok(Ok(ev)) => ev,
            };
            match ev {
                Event::Incoming(Packet::ConnAck(_)) => {
                    let _ = client.try_subscribe(topic.clone(), QoS::AtLeastOnce);
                }
                Event::Incoming(Packet::SubAck(_)) => subscribed_at = Some(tokio::time::Instant::now()),
                Event::Incoming(Packet::Publish(p)) if p.topic == topic => {
                    let v: serde_json::Value = serde_json::from_slice(&p.payload).unwrap_or_default();
                    if v["connectionState"] == "ONLINE" {
                        return Ok(Some(format!(
                            "{} is already ONLINE on {broker} (since {}): another mwr (or vehicle) drives under this \
                             identity; give this one another --vda-serial",
                            identity.shown(),
                            v["timestamp"].as_str().unwrap_or("?")
                        )));
                    }
                    return Ok(None);
                }
                _ => {}
            }
        }
    };
    let r = tokio::time::timeout(Duration::from_secs(4), look).await.unwrap_or(Ok(None));
    let _ = client.try_disconnect();
    // Let the disconnect go out.
    let _ = tokio::time::timeout(Duration::from_millis(200), async { while events.poll().await.is_ok() {} })
        .await;
    r
}
