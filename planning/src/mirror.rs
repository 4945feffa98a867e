//! A follower's copy of a drone's map.

use std::sync::Arc;

use uav_autonomy::map::{MapParams, OccupancyMap};
use uav_protocol::keys::{self, Id};
use uav_protocol::node::QueryResult;
use uav_protocol::{Bus, Outbox, StampNs, msg};

use crate::map_wire::{MAX_VERSION_STEP, delta_from_msg, snapshot_from_msg};

/// Snapshot requests while out of step are at most this often apart, ns of the follower's clock.
const SNAPSHOT_RETRY_NS: u64 = 500_000_000;

/// How far ahead of the follower's clock a delta's stamp may be, ns: clocks of separate hosts
/// differ by a little; a delta from further in the future is refused, since followers take the
/// newest stamp as the map's age and one bogus stamp would make a stale map look fresh forever.
pub const FUTURE_TOLERANCE_NS: u64 = 5_000_000_000;

/// How long a follower waits for a snapshot.
pub const SNAPSHOT_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(1);

/// A follower's copy of the drone's map (the planner's, the navigator's, the ground's): deltas
/// applied in order, a snapshot fetched when one was missed or at the start. Shared copy-on-write
/// (`Arc`), so a plan can keep reading a version while the next delta is applied. A snapshot in
/// other voxels than the mirror's is followed in the drone's: a ground station needs no copy of
/// each drone's `[mapping]`.
pub struct MapMirror {
    map: Arc<OccupancyMap>,
    synced: bool,
    next_snapshot_ns: u64,
    stamp_ns: Option<StampNs>,
}

impl MapMirror {
    /// An empty mirror in the voxels of `params`, out of step until its first snapshot; `params`
    /// that are no map's (validated configurations never are) give the default voxels.
    pub fn new(params: MapParams) -> Self {
        let map = OccupancyMap::new(params).or_else(|_| OccupancyMap::new(MapParams::default()));
        Self {
            map: Arc::new(map.expect("the default parameters make a map")),
            synced: false,
            next_snapshot_ns: 0,
            stamp_ns: None,
        }
    }

    /// An empty mirror that takes its voxels from the drone's first snapshot.
    pub fn following() -> Self {
        Self::new(MapParams::default())
    }

    /// The map as it stands.
    pub fn map(&self) -> &Arc<OccupancyMap> {
        &self.map
    }

    /// The newest stamp of the deltas received (the depth frame they came from), ns; none yet
    /// before the first. A delta missed and then caught up with by a snapshot still counts.
    pub fn stamp_ns(&self) -> Option<StampNs> {
        self.stamp_ns
    }

    /// Applies a delta from the wire at `now_ns` of the follower's clock. One that does not
    /// follow, that the wire's bounds refuse, or stamped more than [`FUTURE_TOLERANCE_NS`] ahead
    /// puts the mirror out of step (the map unchanged until a snapshot). A delta far older than
    /// the mirror's version means the mirror's version is not the drone's (a bogus snapshot, a
    /// drone restarted): out of step too, rather than ignoring the drone from then on.
    pub fn apply(&mut self, m: &msg::MapDelta, now_ns: StampNs) {
        let stamp_ns = m.header.stamp.as_ns();
        if stamp_ns > now_ns.saturating_add(FUTURE_TOLERANCE_NS) {
            tracing::warn!("map mirror: refused a delta stamped {stamp_ns} ns, ahead of our {now_ns} ns");
            self.synced = false;
            return;
        }
        self.stamp_ns = Some(self.stamp_ns.map_or(stamp_ns, |s| s.max(stamp_ns)));
        if m.to_version.saturating_add(MAX_VERSION_STEP) < self.map.version() {
            if self.synced {
                tracing::info!(
                    "map mirror: a delta to version {} behind ours, {}; catching up",
                    m.to_version,
                    self.map.version()
                );
            }
            self.synced = false;
            return;
        }
        let applied = delta_from_msg(m)
            .and_then(|d| Arc::make_mut(&mut self.map).apply_delta(&d).map_err(|e| e.to_string()));
        if let Err(e) = applied {
            if self.synced {
                tracing::info!("map mirror: {e}; catching up from a snapshot");
            }
            self.synced = false;
        }
    }

    /// Out of step: fetches a snapshot from drone `id` (at most every half second); true if the
    /// map changed.
    pub async fn catch_up(&mut self, bus: &Bus, id: &Id, now_ns: StampNs) -> bool {
        if !self.snapshot_due(now_ns) {
            return false;
        }
        let snap = bus.query(&keys::map_snapshot(id), &msg::MapSnapshot::default(), SNAPSHOT_TIMEOUT).await;
        match snap {
            Ok(s) => self.take_snapshot(&s),
            Err(_) => false,
        }
    }

    /// True if the mirror is out of step and may ask for a snapshot now (at most every half
    /// second): the caller then sends the request, with [`SNAPSHOT_TIMEOUT`], and hands the reply
    /// to [`MapMirror::take_snapshot`]. [`MapMirror::catch_up`] and [`MapMirror::follow_in`] are
    /// built on it.
    pub fn snapshot_due(&mut self, now_ns: StampNs) -> bool {
        if self.synced || now_ns < self.next_snapshot_ns {
            return false;
        }
        self.next_snapshot_ns = now_ns.saturating_add(SNAPSHOT_RETRY_NS);
        true
    }

    /// For a [`uav_protocol::Node`]: applies the delta and, out of step, queues
    /// drone `id`'s snapshot request with `token`; the reply goes to [`MapMirror::on_snapshot`].
    pub fn follow_in(&mut self, m: &msg::MapDelta, id: &Id, now_ns: StampNs, token: u64, out: &mut Outbox) {
        self.apply(m, now_ns);
        if self.snapshot_due(now_ns) {
            let timeout_ns = u64::try_from(SNAPSHOT_TIMEOUT.as_nanos()).unwrap_or(u64::MAX);
            out.query(&keys::map_snapshot(id), &msg::MapSnapshot::default(), token, timeout_ns);
        }
    }

    /// Takes the reply to the request [`MapMirror::follow_in`] queued; true if the map changed.
    pub fn on_snapshot(&mut self, reply: QueryResult) -> bool {
        match reply.map_err(|e| e.to_string()).and_then(|e| e.decode().map_err(|e| e.to_string())) {
            Ok(snapshot) => self.take_snapshot(&snapshot),
            Err(e) => {
                tracing::debug!("map mirror: no snapshot: {e}");
                false
            }
        }
    }

    /// Takes a snapshot from the drone; true if the map changed (a snapshot the wire's bounds
    /// refuse leaves it as it was).
    pub fn take_snapshot(&mut self, snapshot: &msg::MapSnapshot) -> bool {
        let Ok(d) = snapshot_from_msg(snapshot) else { return false };
        if (d.resolution_m - self.map.resolution_m()).abs() > 1e-9 {
            let params = MapParams { resolution_m: d.resolution_m, ..self.map.params().clone() };
            match OccupancyMap::new(params) {
                Ok(map) => self.map = Arc::new(map),
                Err(e) => {
                    tracing::warn!("map mirror: a snapshot with {} m voxels: {e}", d.resolution_m);
                    return false;
                }
            }
        }
        self.synced = Arc::make_mut(&mut self.map).apply_delta(&d).is_ok();
        self.synced
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;
    use uav_autonomy::map::Occupancy;

    use super::*;
    use crate::map_wire::{delta_to_msg, snapshot_to_msg};

    #[test]
    fn a_delta_from_the_future_is_refused_and_does_not_date_the_map() {
        let mut drone = OccupancyMap::new(MapParams::default()).unwrap();
        let mut mirror = MapMirror::new(MapParams::default());
        assert!(mirror.take_snapshot(&snapshot_to_msg(&drone.snapshot(), 0)));
        let delta = drone.insert_scan(&Point3::new(0.1, 0.1, 1.0), &[Point3::new(3.0, 0.1, 1.0)]);
        let now_ns = 10_000_000_000;
        mirror.apply(&delta_to_msg(&delta, now_ns + FUTURE_TOLERANCE_NS + 1), now_ns);
        assert_eq!((mirror.stamp_ns(), mirror.map().version()), (None, 0), "refused");
        assert!(mirror.snapshot_due(now_ns), "out of step: asks for a snapshot");
        // The same delta stamped within the tolerance is taken, and dates the map.
        mirror.apply(&delta_to_msg(&delta, now_ns + FUTURE_TOLERANCE_NS), now_ns);
        assert_eq!(mirror.stamp_ns(), Some(now_ns + FUTURE_TOLERANCE_NS));
        assert_eq!(mirror.map().version(), drone.version());
    }

    #[tokio::test]
    async fn a_follower_takes_the_voxels_of_the_drones_snapshot() {
        // The drone maps in 0.2 m voxels; the follower starts in the default 0.1 m ones.
        let mut drone = OccupancyMap::new(MapParams { resolution_m: 0.2, ..MapParams::default() }).unwrap();
        drone.insert_scan(&Point3::new(0.1, 0.1, 1.0), &[Point3::new(3.0, 0.1, 1.0)]);
        let bus = Bus::in_memory();
        let id = Id::new("7").unwrap();
        let snapshots = bus.queryable(&keys::map_snapshot(&id)).await.unwrap();
        let reply = snapshot_to_msg(&drone.snapshot(), 0);
        let serving = tokio::spawn(async move {
            let (_, request) = snapshots.recv().await.unwrap();
            request.reply(&reply).await.unwrap();
        });
        let mut mirror = MapMirror::following();
        assert!((mirror.map().resolution_m() - 0.1).abs() < 1e-9);
        assert!(mirror.catch_up(&bus, &id, 0).await, "caught up");
        serving.await.unwrap();
        assert!((mirror.map().resolution_m() - 0.2).abs() < 1e-9);
        assert_eq!(mirror.map().version(), drone.version());
        let wall = Point3::new(3.0, 0.1, 1.0);
        assert_eq!(mirror.map().state_at(&wall), Occupancy::Occupied);
        assert_eq!(mirror.map().state_at(&wall), drone.state_at(&wall));
    }
}
