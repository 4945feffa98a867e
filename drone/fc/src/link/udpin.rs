//! `udpin://`: listen for the autopilot, and once it has spoken, talk to it alone.
//!
//! The mavlink crate's listening socket replies to whoever sent last, so one stray datagram on the
//! port redirected the drone's commands and setpoints to the stranger. Here the first sender is
//! the peer for the link's life (PX4 keeps its port while it runs): datagrams from anyone else are
//! dropped and counted, and nothing is sent before the peer is known. Signing, when on, is checked
//! per frame as PX4 does (unsigned and forged frames dropped).

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

use mavlink::MavHeader;
use mavlink::SigningData;
use mavlink::dialects::common::MavMessage;
use mavlink::error::{MessageReadError, MessageWriteError};
use tokio::net::UdpSocket;

use crate::wire;

/// A MAVLink datagram is at most 280 bytes; PX4 packs several frames into one up to the MTU.
const DATAGRAM: usize = 2048;

/// A listening link pinned to its first peer.
pub struct PinnedUdp {
    socket: UdpSocket,
    peer: Mutex<Option<SocketAddr>>,
    signing: Option<SigningData>,
    frames: tokio::sync::Mutex<VecDeque<(MavHeader, MavMessage)>>,
    strays: AtomicU64,
    rejected: AtomicU64,
}

impl PinnedUdp {
    /// Listens on `address` (`HOST:PORT`), signing every frame with `key` when given.
    pub async fn bind(address: &str, key: Option<[u8; 32]>) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(address).await?;
        let signing = key.map(wire::signing);
        Ok(Self {
            socket,
            peer: Mutex::new(None),
            signing,
            frames: tokio::sync::Mutex::new(VecDeque::new()),
            strays: AtomicU64::new(0),
            rejected: AtomicU64::new(0),
        })
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// The autopilot's address, once it has spoken.
    pub fn peer(&self) -> Option<SocketAddr> {
        *self.peer.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Datagrams dropped because they came from another address than the peer.
    pub fn strays(&self) -> u64 {
        self.strays.load(Ordering::Relaxed)
    }

    /// Frames from the peer dropped unparsed: a bad checksum, or unsigned or forged under signing.
    pub fn rejected(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
    }

    /// The next frame from the peer.
    pub async fn recv(&self) -> Result<(MavHeader, MavMessage), MessageReadError> {
        let mut frames = self.frames.lock().await;
        let mut buf = [0u8; DATAGRAM];
        loop {
            if let Some(frame) = frames.pop_front() {
                return Ok(frame);
            }
            let (n, from) = self.socket.recv_from(&mut buf).await.map_err(MessageReadError::Io)?;
            let pinned = {
                let mut peer = self.peer.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                match *peer {
                    None => {
                        tracing::info!("MAVLink: the autopilot is at {from}; the link is pinned to it");
                        *peer = Some(from);
                        true
                    }
                    Some(p) => p == from,
                }
            };
            if !pinned {
                if self.strays.fetch_add(1, Ordering::Relaxed) == 0 {
                    tracing::warn!(
                        "MAVLink: a datagram from {from}, not the autopilot: dropped (and counted)"
                    );
                }
                continue;
            }
            let decoded = wire::decode_signed(&buf[..n], self.signing.as_ref());
            if decoded.rejected > 0 && self.rejected.load(Ordering::Relaxed) == 0 {
                // Expected at first: an autopilot without a key sends unsigned until it takes ours.
                tracing::info!(
                    "MAVLink: the autopilot's frames are unsigned or signed with another key: dropped \
                     (and counted) until it takes ours (SETUP_SIGNING)"
                );
            }
            if decoded.frames.is_empty() {
                self.rejected.fetch_add(1, Ordering::Relaxed);
            }
            frames.extend(decoded.frames);
        }
    }

    /// Sends one frame to the peer; nothing (0 bytes) before the peer is known.
    pub async fn send(&self, header: &MavHeader, msg: &MavMessage) -> Result<usize, MessageWriteError> {
        let Some(peer) = self.peer() else { return Ok(0) };
        let bytes = wire::encode_signed(*header, msg, self.signing.as_ref());
        self.socket.send_to(&bytes, peer).await.map_err(MessageWriteError::Io)
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use mavlink::dialects::common::HEARTBEAT_DATA;

    use super::*;

    fn heartbeat(system_id: u8) -> (MavHeader, MavMessage) {
        let system_id = system_id.into();
        (MavHeader { system_id, ..MavHeader::default() }, MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
    }

    async fn within<T>(f: impl Future<Output = T>) -> T {
        tokio::time::timeout(Duration::from_secs(5), f).await.expect("within 5 s")
    }

    #[tokio::test]
    async fn the_first_sender_is_the_peer_and_a_stranger_is_dropped_and_counted() {
        let link = PinnedUdp::bind("127.0.0.1:0", None).await.unwrap();
        let at = link.local_addr().unwrap();
        assert_eq!(link.send(&heartbeat(9).0, &heartbeat(9).1).await.unwrap(), 0, "nobody to send to yet");
        let px4 = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let stranger = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let (h, m) = heartbeat(1);
        px4.send_to(&wire::encode(h, &m), at).await.unwrap();
        assert_eq!(within(link.recv()).await.unwrap().0.system_id, 1);
        assert_eq!(link.peer(), Some(px4.local_addr().unwrap()));
        // A stranger's frames are not the autopilot's, and do not redirect the replies.
        let (h, m) = heartbeat(66);
        stranger.send_to(&wire::encode(h, &m), at).await.unwrap();
        let (h, m) = heartbeat(1);
        px4.send_to(&wire::encode(h, &m), at).await.unwrap();
        assert_eq!(within(link.recv()).await.unwrap().0.system_id, 1, "the stranger's frame skipped");
        assert_eq!((link.strays(), link.peer()), (1, Some(px4.local_addr().unwrap())));
        let (h, m) = heartbeat(255);
        assert!(link.send(&h, &m).await.unwrap() > 0);
        let mut buf = [0u8; DATAGRAM];
        let (n, from) = within(px4.recv_from(&mut buf)).await.unwrap();
        assert_eq!((from, wire::decode(&buf[..n]).frames[0].0.system_id), (at, 255));
        let nothing = tokio::time::timeout(Duration::from_millis(200), stranger.recv_from(&mut buf)).await;
        assert!(nothing.is_err(), "the stranger got a reply");
    }

    #[tokio::test]
    async fn under_signing_unsigned_and_forged_frames_are_dropped() {
        let key = [7u8; 32];
        let link = PinnedUdp::bind("127.0.0.1:0", Some(key)).await.unwrap();
        let at = link.local_addr().unwrap();
        let px4 = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let (h, m) = heartbeat(1);
        px4.send_to(&wire::encode(h, &m), at).await.unwrap();
        let forged = wire::signing([8u8; 32]);
        px4.send_to(&wire::encode_signed(heartbeat(2).0, &heartbeat(2).1, Some(&forged)), at).await.unwrap();
        let ours = wire::signing(key);
        px4.send_to(&wire::encode_signed(heartbeat(3).0, &heartbeat(3).1, Some(&ours)), at).await.unwrap();
        assert_eq!(within(link.recv()).await.unwrap().0.system_id, 3, "only the signed frame");
        assert_eq!(link.rejected(), 2);
    }
}
