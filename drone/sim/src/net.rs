//! One PX4 MAVLink instance on UDP, as PX4 SITL runs it: bind a local port, send to
//! `127.0.0.1:<remote port>` from boot, and on the first packet from localhost (or from anywhere
//! after 3 s) lock the reply address to that packet's source for good (`mavlink_receiver.cpp`).

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};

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
}

/// A MAVLink instance: socket, partner, streams.
#[derive(Debug)]
pub struct UdpInstance {
    socket: UdpSocket,
    partner: Option<SocketAddr>,
    locked: bool,
    sequence: u8,
    /// Stream table of this instance.
    pub streams: StreamTable,
    /// Counters.
    pub stats: LinkStats,
}

impl UdpInstance {
    /// Binds `127.0.0.1:local_port` (0 = any free port) and sends to `remote` until a peer locks in;
    /// with no `remote` it stays silent until the first packet arrives.
    pub fn bind(local_port: u16, remote: Option<SocketAddr>, mode: LinkMode) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(("127.0.0.1", local_port))?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            partner: remote,
            locked: false,
            sequence: 0,
            streams: StreamTable::new(mode),
            stats: LinkStats::default(),
        })
    }

    /// The bound address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Everything that arrived since the last call (never blocks).
    pub fn receive(&mut self, now_ns: StampNs) -> Vec<(MavHeader, MavMessage)> {
        let mut frames = Vec::new();
        let mut buf = [0u8; 2048];
        // Bounded: at most this many datagrams per step, the rest waits for the next one.
        for _ in 0..256 {
            match self.socket.recv_from(&mut buf) {
                Ok((n, from)) => {
                    if !self.locked && (from.ip().is_loopback() || now_ns > 3 * NS_PER_S) {
                        self.partner = Some(from);
                        self.locked = true;
                    }
                    let decoded = wire::decode(&buf[..n]);
                    self.stats.rx_errors += u64::from(decoded.errors);
                    self.stats.rx_frames += decoded.frames.len() as u64;
                    frames.extend(decoded.frames);
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                // ICMP port-unreachable from an earlier send shows up here on some systems; it is not
                // an incoming frame.
                Err(_) => {}
            }
        }
        frames
    }

    /// Sends `msg` from `sysid`, compid 1 (the autopilot).
    pub fn send(&mut self, sysid: u8, msg: &MavMessage) {
        let Some(partner) = self.partner else { return };
        let header = MavHeader { system_id: u32::from(sysid), component_id: 1, sequence: self.sequence };
        self.sequence = self.sequence.wrapping_add(1);
        match self.socket.send_to(&wire::encode(header, msg), partner) {
            Ok(_) => self.stats.tx_frames += 1,
            Err(_) => self.stats.tx_errors += 1,
        }
    }
}
