//! One PX4 MAVLink instance, as PX4 SITL runs it on UDP: bind a local port, send to
//! `127.0.0.1:<remote port>` from boot, and on the first packet from localhost (or from anywhere
//! after 3 s) lock the reply address to that packet's source for good (`mavlink_receiver.cpp`).
//! The same instance can run in memory instead, its datagrams queued by a lockstep host
//! ([`crate::lockstep`]), so a whole flight runs deterministically and without sleeping.

use std::collections::VecDeque;
use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use mavlink::MavHeader;
use mavlink::dialects::common::MavMessage;
use uav_fc::wire;
use uav_protocol::StampNs;
use uav_protocol::clock::NS_PER_S;

use crate::px4::streams::{LinkMode, StreamTable};

/// Link counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames received.
    pub rx_frames: u64,
    /// Frames that failed to parse.
    pub rx_errors: u64,
    /// Frames sent.
    pub tx_frames: u64,
    /// Sends the OS refused.
    pub tx_errors: u64,
    /// Frames dropped by an injected loss fault, both ways.
    pub dropped: u64,
    /// Well-formed frames dropped under signing: unsigned, forged or replayed.
    pub rx_rejected: u64,
}

/// An injected link fault: frames lost or delayed, both ways, until a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impairment {
    /// End of the fault, ns.
    pub until_ns: StampNs,
    /// Probability that a frame is lost.
    pub loss_probability: f64,
    /// Added one-way latency, ns.
    pub latency_ns: u64,
}

/// Where an instance's datagrams go.
#[derive(Debug)]
enum Transport {
    Udp {
        socket: UdpSocket,
        partner: Option<SocketAddr>,
        locked: bool,
    },
    /// In-process, queued by a lockstep host.
    Memory {
        inbox: VecDeque<Vec<u8>>,
        outbox: Vec<Vec<u8>>,
    },
}

/// A MAVLink instance: transport, streams, faults, signing.
#[derive(Debug)]
pub struct Instance {
    transport: Transport,
    sequence: u8,
    /// Stream table of this instance.
    pub streams: StreamTable,
    /// Counters.
    pub stats: LinkStats,
    /// The active link fault.
    pub impairment: Option<Impairment>,
    rng: ChaCha8Rng,
    delayed_in: VecDeque<(StampNs, MavHeader, MavMessage)>,
    delayed_out: VecDeque<(StampNs, Vec<u8>)>,
    signing: Option<Signing>,
}

/// The link's signing state (the key stays out of logs).
struct Signing {
    data: mavlink::SigningData,
    key: [u8; 32],
}

impl std::fmt::Debug for Signing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Signing(on)")
    }
}

impl Instance {
    /// Binds `127.0.0.1:local_port` (0 = any free port) and sends to `remote` until a peer locks in;
    /// with no `remote` it stays silent until the first packet arrives.
    pub fn bind(local_port: u16, remote: Option<SocketAddr>, mode: LinkMode) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(("127.0.0.1", local_port))?;
        socket.set_nonblocking(true)?;
        Ok(Self::with(Transport::Udp { socket, partner: remote, locked: false }, mode, u64::from(local_port)))
    }

    /// An in-memory instance (see [`Instance::push_incoming`] and [`Instance::take_outgoing`]).
    pub fn memory(mode: LinkMode, seed: u64) -> Self {
        Self::with(Transport::Memory { inbox: VecDeque::new(), outbox: Vec::new() }, mode, seed)
    }

    fn with(transport: Transport, mode: LinkMode, seed: u64) -> Self {
        Self {
            transport,
            sequence: 0,
            streams: StreamTable::new(mode),
            stats: LinkStats::default(),
            impairment: None,
            // Loss draws are reproducible: the port (or the host's seed) seeds them.
            rng: ChaCha8Rng::seed_from_u64(seed),
            delayed_in: VecDeque::new(),
            delayed_out: VecDeque::new(),
            signing: None,
        }
    }

    /// Queues a datagram from the client (in-memory instances only; UDP ones read their socket).
    pub fn push_incoming(&mut self, datagram: Vec<u8>) {
        if let Transport::Memory { inbox, .. } = &mut self.transport {
            inbox.push_back(datagram);
        }
    }

    /// The datagrams sent since the last call (in-memory instances only).
    pub fn take_outgoing(&mut self) -> Vec<Vec<u8>> {
        match &mut self.transport {
            Transport::Memory { outbox, .. } => std::mem::take(outbox),
            Transport::Udp { .. } => Vec::new(),
        }
    }

    /// Signs what is sent and drops unsigned frames from now on.
    pub fn set_signing_key(&mut self, key: [u8; 32]) {
        self.signing = Some(Signing { data: wire::signing(key), key });
    }

    /// Back to unsigned: everything sent plain, everything received accepted.
    pub fn clear_signing(&mut self) {
        self.signing = None;
    }

    /// The key the link signs with, if signing is on.
    pub fn signing_key(&self) -> Option<[u8; 32]> {
        self.signing.as_ref().map(|s| s.key)
    }

    /// The bound address (UDP instances only).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        match &self.transport {
            Transport::Udp { socket, .. } => socket.local_addr(),
            Transport::Memory { .. } => {
                Err(std::io::Error::other("an in-memory MAVLink instance has no address"))
            }
        }
    }

    /// The next datagram that arrived, if any (never blocks).
    fn next_datagram(&mut self, now_ns: StampNs, buf: &mut [u8]) -> Option<Vec<u8>> {
        match &mut self.transport {
            Transport::Memory { inbox, .. } => inbox.pop_front(),
            Transport::Udp { socket, partner, locked } => loop {
                match socket.recv_from(buf) {
                    Ok((n, from)) => {
                        if !*locked && (from.ip().is_loopback() || now_ns > 3 * NS_PER_S) {
                            *partner = Some(from);
                            *locked = true;
                        }
                        return Some(buf[..n].to_vec());
                    }
                    Err(e) if e.kind() == ErrorKind::WouldBlock => return None,
                    // ICMP port-unreachable from an earlier send shows up here on some systems; it
                    // is not an incoming frame.
                    Err(_) => {}
                }
            },
        }
    }

    /// Everything that arrived since the last call (never blocks).
    pub fn receive(&mut self, now_ns: StampNs) -> Vec<(MavHeader, MavMessage)> {
        let mut frames = Vec::new();
        let mut buf = [0u8; 2048];
        // Bounded: at most this many datagrams per step, the rest waits for the next one.
        for _ in 0..256 {
            let Some(datagram) = self.next_datagram(now_ns, &mut buf) else { break };
            let decoded = wire::decode_signed(&datagram, self.signing.as_ref().map(|s| &s.data));
            self.stats.rx_errors += u64::from(decoded.errors);
            if decoded.rejected > 0 && self.stats.rx_rejected == 0 {
                tracing::warn!("MAVLink: unsigned or forged frame(s) dropped (and counted), as PX4 does");
            }
            self.stats.rx_rejected += u64::from(decoded.rejected);
            if decoded.errors > 0 {
                tracing::debug!("{} malformed MAVLink frame(s)", decoded.errors);
            }
            self.stats.rx_frames += decoded.frames.len() as u64;
            for (header, msg) in decoded.frames {
                match self.fate(now_ns) {
                    Fate::Lost => self.stats.dropped += 1,
                    Fate::Delayed(release) => self.delayed_in.push_back((release, header, msg)),
                    Fate::Now => frames.push((header, msg)),
                }
            }
        }
        while self.delayed_in.front().is_some_and(|(t, _, _)| *t <= now_ns) {
            if let Some((_, header, msg)) = self.delayed_in.pop_front() {
                frames.push((header, msg));
            }
        }
        frames
    }

    fn fate(&mut self, now_ns: StampNs) -> Fate {
        match self.impairment {
            Some(i) if now_ns < i.until_ns => {
                if i.loss_probability > 0.0 && self.rng.random::<f64>() < i.loss_probability {
                    Fate::Lost
                } else if i.latency_ns > 0 {
                    Fate::Delayed(now_ns + i.latency_ns)
                } else {
                    Fate::Now
                }
            }
            _ => Fate::Now,
        }
    }

    /// Sends the delayed frames whose time has come.
    pub fn flush(&mut self, now_ns: StampNs) {
        while self.delayed_out.front().is_some_and(|(t, _)| *t <= now_ns) {
            if let Some((_, bytes)) = self.delayed_out.pop_front() {
                self.transmit(bytes);
            }
        }
    }

    fn transmit(&mut self, bytes: Vec<u8>) {
        match &mut self.transport {
            Transport::Udp { socket, partner: Some(partner), .. } => match socket.send_to(&bytes, *partner) {
                Ok(_) => self.stats.tx_frames += 1,
                Err(_) => self.stats.tx_errors += 1,
            },
            Transport::Udp { partner: None, .. } => {}
            Transport::Memory { outbox, .. } => {
                outbox.push(bytes);
                self.stats.tx_frames += 1;
            }
        }
    }

    fn has_partner(&self) -> bool {
        !matches!(self.transport, Transport::Udp { partner: None, .. })
    }

    /// Sends `msg` from `sysid`, compid 1 (the autopilot), subject to the active fault.
    pub fn send(&mut self, now_ns: StampNs, sysid: u8, msg: &MavMessage) {
        if !self.has_partner() {
            return;
        }
        let header = MavHeader { system_id: u32::from(sysid), component_id: 1, sequence: self.sequence };
        self.sequence = self.sequence.wrapping_add(1);
        let bytes = wire::encode_signed(header, msg, self.signing.as_ref().map(|s| &s.data));
        match self.fate(now_ns) {
            Fate::Lost => self.stats.dropped += 1,
            Fate::Delayed(release) => self.delayed_out.push_back((release, bytes)),
            Fate::Now => self.transmit(bytes),
        }
    }
}

enum Fate {
    Lost,
    Delayed(StampNs),
    Now,
}
