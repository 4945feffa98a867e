//! The MAVLink connection by URL and the task that runs an [`FcClient`] on it.
//!
//! URLs as MAVSDK and PX4 users write them: `udpin://0.0.0.0:14540` (listen; pinned to the first
//! sender, [`udpin`]), `udpout://127.0.0.1:14580`, `tcp://127.0.0.1:5760`, `serial:///dev/ttyACM0:921600`;
//! and `memory://NAME`, a link a lockstep host registered in this process ([`memory`]).

pub mod memory;
pub mod udpin;

use std::sync::Arc;

use mavlink::dialects::common::MavMessage;
use mavlink::{AsyncMavConnection, MavHeader, SigningConfig};
use tokio::sync::{mpsc, oneshot, watch};
use uav_protocol::Clock;

use crate::client::{CommandId, CommandOutcome, FcClient, Telemetry};
use crate::params::ParamValue;
use mavlink::dialects::common::MavCmd;
use uav_protocol::msg::{Odometry, Setpoint};

/// Why a link could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The URL is not one of the supported forms.
    #[error(
        "bad MAVLink URL {0:?}: expected udpin://HOST:PORT, udpout://HOST:PORT, tcp://HOST:PORT, serial://DEVICE:BAUD or memory://NAME"
    )]
    BadUrl(String),
    /// The transport failed to open.
    #[error("cannot open MAVLink link {url}: {source}")]
    Open {
        /// The URL.
        url: String,
        /// OS error.
        source: std::io::Error,
    },
    /// The link task is gone (shut down).
    #[error("the MAVLink link task has stopped")]
    Closed,
}

/// Checks a link URL: one of the mavlink crate's (see [`to_mavlink_address`]) or `memory://NAME`.
pub fn check_url(url: &str) -> Result<(), LinkError> {
    match url.strip_prefix("memory://") {
        Some(name) if !name.is_empty() => Ok(()),
        Some(_) => Err(LinkError::BadUrl(url.to_string())),
        None => to_mavlink_address(url).map(|_| ()),
    }
}

/// The mavlink crate's address for one of our URLs.
pub fn to_mavlink_address(url: &str) -> Result<String, LinkError> {
    let bad = || LinkError::BadUrl(url.to_string());
    let (scheme, rest) = url.split_once("://").ok_or_else(bad)?;
    let (host, port) = rest.rsplit_once(':').ok_or_else(bad)?;
    if host.is_empty() || port.parse::<u32>().is_err() {
        return Err(bad());
    }
    let kind = match scheme {
        "udpin" => "udpin",
        "udpout" | "udp" => "udpout",
        "tcp" | "tcpout" => "tcpout",
        "tcpin" => "tcpin",
        "serial" => "serial",
        _ => return Err(bad()),
    };
    Ok(format!("{kind}:{host}:{port}"))
}

/// An open MAVLink link: a transport of the mavlink crate, or one in memory.
pub struct Connection(Transport);

enum Transport {
    Mavlink(Box<mavlink::AsyncConnection<MavMessage>>),
    Memory(memory::ClientEnd),
    UdpIn(Box<udpin::PinnedUdp>),
}

impl Connection {
    async fn recv(&self) -> Result<(MavHeader, MavMessage), mavlink::error::MessageReadError> {
        match &self.0 {
            Transport::Mavlink(c) => c.recv().await,
            Transport::Memory(c) => Ok(c.recv().await),
            Transport::UdpIn(c) => c.recv().await,
        }
    }

    async fn send(
        &self,
        header: &MavHeader,
        msg: &MavMessage,
    ) -> Result<usize, mavlink::error::MessageWriteError> {
        match &self.0 {
            Transport::Mavlink(c) => c.send(header, msg).await,
            Transport::Memory(c) => Ok(c.send(*header, msg)),
            Transport::UdpIn(c) => c.send(header, msg).await,
        }
    }

    /// The pinned listening link, if this is one (for its counters).
    pub fn udpin(&self) -> Option<&udpin::PinnedUdp> {
        match &self.0 {
            Transport::UdpIn(c) => Some(c),
            _ => None,
        }
    }
}

/// Opens `url`, optionally signing every frame with a 32-byte key (MAVLink 2 signing; not on
/// in-memory links, which never leave the process).
pub async fn open(url: &str, signing_key: Option<[u8; 32]>) -> Result<Arc<Connection>, LinkError> {
    if let Some(name) = url.strip_prefix("memory://") {
        let end = memory::open(name).ok_or_else(|| LinkError::Open {
            url: url.to_string(),
            source: std::io::Error::other("no in-memory link of that name is registered"),
        })?;
        return Ok(Arc::new(Connection(Transport::Memory(end))));
    }
    let address = to_mavlink_address(url)?;
    if let Some(listen) = address.strip_prefix("udpin:") {
        let link = udpin::PinnedUdp::bind(listen, signing_key)
            .await
            .map_err(|source| LinkError::Open { url: url.to_string(), source })?;
        return Ok(Arc::new(Connection(Transport::UdpIn(Box::new(link)))));
    }
    let mut conn = mavlink::connect_async::<MavMessage>(&address)
        .await
        .map_err(|source| LinkError::Open { url: url.to_string(), source })?;
    conn.set_protocol_version(mavlink::MavlinkVersion::V2);
    if let Some(key) = signing_key {
        // Link id 0; incoming unsigned frames are rejected, as PX4 does once signing is on.
        conn.setup_signing(Some(SigningConfig::new(key, 0, true, false)));
    }
    Ok(Arc::new(Connection(Transport::Mavlink(Box::new(conn)))))
}

enum Request {
    Command { command: MavCmd, params: [f32; 7], reply: oneshot::Sender<CommandOutcome> },
    Setpoint(Option<Setpoint>),
    Vision(Box<Odometry>),
    Param { name: String, value: ParamValue, reply: oneshot::Sender<CommandOutcome> },
}

/// A handle on a running link: commands, setpoints and the latest telemetry.
#[derive(Clone)]
pub struct Fc {
    requests: mpsc::Sender<Request>,
    telemetry: watch::Receiver<Telemetry>,
    clock: Clock,
}

impl std::fmt::Debug for Fc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fc").finish_non_exhaustive()
    }
}

/// Longest sleep of the link task, ns: it wakes when the client has something due, and at least this
/// often to notice a lost link.
const POLL_NS: u64 = 10_000_000;

/// Starts the task that runs `client` on `conn` with `clock`; it ends when every [`Fc`] handle is
/// dropped or the connection fails for good.
pub fn spawn(conn: Arc<Connection>, client: FcClient, clock: Clock) -> (Fc, tokio::task::JoinHandle<()>) {
    let (req_tx, req_rx) = mpsc::channel(64);
    let (tel_tx, tel_rx) = watch::channel(client.telemetry().clone());
    let task = tokio::spawn(run(conn, client, clock.clone(), req_rx, tel_tx));
    (Fc { requests: req_tx, telemetry: tel_rx, clock }, task)
}

async fn run(
    conn: Arc<Connection>,
    mut client: FcClient,
    clock: Clock,
    mut requests: mpsc::Receiver<Request>,
    telemetry: watch::Sender<Telemetry>,
) {
    let (frame_tx, mut frames) = mpsc::channel::<(MavHeader, MavMessage)>(1024);
    // Aborted when this task ends, whichever way it ends (an aborted `run` included).
    let _reader = AbortOnDrop({
        let conn = conn.clone();
        tokio::spawn(async move {
            loop {
                match conn.recv().await {
                    Ok(frame) => {
                        if frame_tx.send(frame).await.is_err() {
                            break;
                        }
                    }
                    // A closed stream (TCP peer gone) ends the reader; the client keeps running and
                    // reports the link lost on the heartbeat timeout.
                    Err(mavlink::error::MessageReadError::Io(e))
                        if e.kind() == std::io::ErrorKind::UnexpectedEof =>
                    {
                        tracing::warn!("MAVLink connection closed");
                        break;
                    }
                    // A device error (serial unplugged) would repeat at once: back off instead of
                    // spinning.
                    Err(mavlink::error::MessageReadError::Io(e)) => {
                        tracing::warn!("MAVLink read error: {e}");
                        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                    }
                    Err(e) => tracing::debug!("MAVLink parse error: {e}"),
                }
            }
        })
    });
    let mut reader_open = true;
    let mut waiting: Vec<(CommandId, oneshot::Sender<CommandOutcome>)> = Vec::new();
    let mut next_poll = clock.now_ns();
    loop {
        tokio::select! {
            biased;
            frame = frames.recv(), if reader_open => match frame {
                Some((header, msg)) => client.on_message(clock.now_ns(), &header, &msg),
                // The reader stopped; polling goes on, so the loss is reported and commands fail
                // with a timeout instead of the link task vanishing.
                None => reader_open = false,
            },
            request = requests.recv() => {
                match request {
                    Some(Request::Command { command, params, reply }) => {
                        waiting.push((client.command(command, params), reply));
                    }
                    Some(Request::Setpoint(sp)) => client.set_setpoint(sp.as_ref(), clock.now_ns()),
                    Some(Request::Vision(odom)) => client.send_vision(&odom),
                    Some(Request::Param { name, value, reply }) => {
                        waiting.push((client.set_param(&name, value), reply));
                    }
                    None => break,
                }
                // Send at once rather than at the next poll: a new setpoint or command should not wait.
                next_poll = clock.now_ns();
            }
            () = clock.sleep_until(next_poll) => {}
        }
        let now = clock.now_ns();
        if now >= next_poll {
            for msg in client.poll(now) {
                let header = client.header();
                if let Err(e) = conn.send(&header, &msg).await {
                    tracing::debug!("MAVLink send failed: {e}");
                }
            }
        }
        // Whatever happened (a frame may have queued a timesync answer), sleep until the next due.
        next_poll = client.next_due_ns().clamp(now + 1, now + POLL_NS);
        for (id, outcome) in client.take_outcomes() {
            if let Some(i) = waiting.iter().position(|(w, _)| *w == id) {
                let (_, reply) = waiting.swap_remove(i);
                let _ = reply.send(outcome);
            }
        }
        telemetry.send_if_modified(|t| {
            let new = client.telemetry();
            let changed = t.position != new.position
                || t.attitude != new.attitude
                || t.connected != new.connected
                || t.armed != new.armed
                || t.mode != new.mode
                || t.landed_state != new.landed_state
                || t.status_text != new.status_text
                || t.failsafe != new.failsafe;
            // Always keep the copy current (readers poll counters such as `last_message_ns`), but wake
            // subscribers only for what they act on.
            *t = new.clone();
            changed
        });
    }
}

/// Aborts a task when dropped.
struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

impl Fc {
    /// Sends a command and waits for its outcome (acked, refused or timed out after the retries).
    pub async fn command(&self, command: MavCmd, params: [f32; 7]) -> Result<CommandOutcome, LinkError> {
        let (reply, rx) = oneshot::channel();
        self.requests
            .send(Request::Command { command, params, reply })
            .await
            .map_err(|_| LinkError::Closed)?;
        rx.await.map_err(|_| LinkError::Closed)
    }

    /// Streams `setpoint` (world frame) from now on; `None` stops the stream.
    pub async fn set_setpoint(&self, setpoint: Option<Setpoint>) -> Result<(), LinkError> {
        self.requests.send(Request::Setpoint(setpoint)).await.map_err(|_| LinkError::Closed)
    }

    /// Sets a PX4 parameter and waits until PX4 echoes it.
    pub async fn set_param(&self, name: &str, value: ParamValue) -> Result<CommandOutcome, LinkError> {
        let (reply, rx) = oneshot::channel();
        let name = name.to_string();
        self.requests.send(Request::Param { name, value, reply }).await.map_err(|_| LinkError::Closed)?;
        rx.await.map_err(|_| LinkError::Closed)
    }

    /// Forwards a VIO odometry sample to PX4's EKF (see [`FcClient::send_vision`]).
    pub async fn send_vision(&self, odom: Odometry) -> Result<(), LinkError> {
        self.requests.send(Request::Vision(Box::new(odom))).await.map_err(|_| LinkError::Closed)
    }

    /// The latest telemetry.
    pub fn telemetry(&self) -> Telemetry {
        self.telemetry.borrow().clone()
    }

    /// A receiver that changes whenever the telemetry does.
    pub fn subscribe(&self) -> watch::Receiver<Telemetry> {
        self.telemetry.clone()
    }

    /// The link's clock.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }
}
