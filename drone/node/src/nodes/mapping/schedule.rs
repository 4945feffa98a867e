//! When the mapping node integrates a frame and when it publishes: its decisions as a state machine
//! on simulated time, apart from its I/O (`super::run` is the shell that subscribes, integrates on a
//! blocking thread and puts what this says is due).
//!
//! Publications come before integration. When frames keep integration always due (a saturated
//! CPU), a loop that integrated first held the deltas back for 11 s of a flight, and the navigator
//! flew on a map that had stopped following it (into the plant's low pipe rack).

use uav_autonomy::map::MapDelta;
use uav_protocol::StampNs;
use uav_protocol::clock::secs_to_ns;

use super::PendingDelta;
use crate::config_sensing::MappingConfig;

/// The publications due at one instant.
#[derive(Debug, Default)]
pub struct Due {
    /// The merged delta to publish, with the newest frame's stamp in it.
    pub delta: Option<(MapDelta, StampNs)>,
    /// The point cloud for viewers.
    pub cloud: bool,
}

/// The mapping node's timetable and the changes not yet published.
#[derive(Debug)]
pub struct Schedule {
    integrate_period_ns: StampNs,
    delta_period_ns: StampNs,
    cloud_period_ns: StampNs,
    next_integrate_ns: StampNs,
    next_delta_ns: StampNs,
    next_cloud_ns: StampNs,
    pending: PendingDelta,
    resolution_m: f64,
}

impl Schedule {
    /// The rates of `config`, starting at `now_ns`: a frame may integrate at once, the first cloud
    /// goes out now.
    pub fn new(config: &MappingConfig, now_ns: StampNs) -> Self {
        Self {
            integrate_period_ns: secs_to_ns(1.0 / config.integrate_rate_hz),
            delta_period_ns: secs_to_ns(1.0 / config.delta_rate_hz),
            cloud_period_ns: secs_to_ns(1.0 / config.cloud_rate_hz),
            next_integrate_ns: 0,
            next_delta_ns: 0,
            next_cloud_ns: now_ns,
            pending: PendingDelta::default(),
            resolution_m: config.map.resolution_m,
        }
    }

    /// When a publication is next due: the delta once a frame was integrated, and the cloud.
    pub fn publish_wake_ns(&self) -> StampNs {
        if self.pending.is_due() { self.next_delta_ns.min(self.next_cloud_ns) } else { self.next_cloud_ns }
    }

    /// When a waiting frame may next be integrated (after the publications due then).
    pub fn integrate_wake_ns(&self) -> StampNs {
        self.next_integrate_ns
    }

    /// The publications due at `now_ns`. A delta taken here is published: the next one is a
    /// period later.
    pub fn due(&mut self, now_ns: StampNs) -> Due {
        let mut due = Due::default();
        if now_ns >= self.next_delta_ns {
            due.delta = self.pending.take(self.resolution_m);
            if due.delta.is_some() {
                self.next_delta_ns = now_ns.saturating_add(self.delta_period_ns);
            }
        }
        if now_ns >= self.next_cloud_ns {
            due.cloud = true;
            self.next_cloud_ns = now_ns.saturating_add(self.cloud_period_ns);
        }
        due
    }

    /// A frame stamped `frame_ns`, integrated from `started_ns`, changed the map by `delta`. Only an
    /// integrated frame uses up the rate (a rejected one leaves the next frame due at once).
    pub fn integrated(&mut self, started_ns: StampNs, delta: MapDelta, frame_ns: StampNs) {
        self.next_integrate_ns = started_ns.saturating_add(self.integrate_period_ns);
        self.pending.merge(delta, frame_ns);
    }

    /// What was integrated and not yet published, for the last delta before the node stops.
    pub fn rest(&mut self) -> Option<(MapDelta, StampNs)> {
        self.pending.take(self.resolution_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use uav_autonomy::map::{MapParams, Occupancy};
    use uav_protocol::clock::NS_PER_S;

    const MS: StampNs = NS_PER_S / 1_000;

    fn config(integrate_rate_hz: f64, delta_rate_hz: f64) -> MappingConfig {
        MappingConfig {
            map: MapParams::default(),
            depth: uav_autonomy::map::depth::DepthFilter::default(),
            integrate_rate_hz,
            queue_frames: 2,
            delta_rate_hz,
            cloud_rate_hz: 1.0,
        }
    }

    fn delta(to_version: u64) -> MapDelta {
        MapDelta {
            from_version: to_version - 1,
            to_version,
            resolution_m: 0.1,
            changes: vec![([0, 0, to_version as i32], Occupancy::Occupied)],
        }
    }

    /// Steps `schedule` as the node's shell does, publications first, over `span_ns` with a
    /// frame always waiting, each integration taking `integrate_ns` of the node's time: the
    /// instants deltas went out.
    fn flood(schedule: &mut Schedule, span_ns: StampNs, integrate_ns: StampNs) -> Vec<StampNs> {
        let (mut now, mut version, mut published) = (0, 0, Vec::new());
        while now < span_ns {
            if now >= schedule.publish_wake_ns() && schedule.due(now).delta.is_some() {
                published.push(now);
            }
            if now >= schedule.integrate_wake_ns() {
                version += 1;
                schedule.integrated(now, delta(version), now);
                now += integrate_ns;
            } else {
                now = schedule.publish_wake_ns().min(schedule.integrate_wake_ns()).max(now);
            }
        }
        published
    }

    #[test]
    fn deltas_keep_their_rate_while_frames_flood_in() {
        // Frames always waiting, integration uncapped (1 kHz) and slower than that (30 ms a
        // frame): integration is due at every step, and still the deltas go out at 5 Hz.
        let mut schedule = Schedule::new(&config(1_000.0, 5.0), 0);
        let published = flood(&mut schedule, 4 * NS_PER_S, 30 * MS);
        assert!(published.len() >= 19, "{} deltas in 4 s: {published:?}", published.len());
        let gaps: Vec<StampNs> = published.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(gaps.iter().all(|&g| g <= 200 * MS + 30 * MS), "late by more than one integration: {gaps:?}");
    }

    #[test]
    fn integration_keeps_its_cap_and_a_rejected_frame_does_not_use_it() {
        let mut schedule = Schedule::new(&config(10.0, 5.0), 0);
        assert_eq!(schedule.integrate_wake_ns(), 0, "a first frame at once");
        schedule.integrated(0, delta(1), 0);
        assert_eq!(schedule.integrate_wake_ns(), 100 * MS, "10 Hz: not again within 100 ms");
        // A frame at 100 ms not integrated (rejected): the next one is still due at once.
        assert_eq!(schedule.integrate_wake_ns(), 100 * MS);
        schedule.integrated(150 * MS, delta(2), 150 * MS);
        assert_eq!(schedule.integrate_wake_ns(), 250 * MS, "the rate counts from the integrated one");
    }

    #[test]
    fn a_delta_goes_out_only_after_a_frame_and_the_rest_before_stopping() {
        let mut schedule = Schedule::new(&config(10.0, 5.0), 0);
        let first = schedule.due(0);
        assert!(
            first.delta.is_none() && first.cloud,
            "nothing integrated, nothing to say; the cloud at once"
        );
        assert_eq!(schedule.publish_wake_ns(), NS_PER_S, "then only the cloud, at 1 Hz");
        schedule.integrated(0, delta(1), 7);
        assert_eq!(schedule.publish_wake_ns(), 0, "a delta is due at once");
        let (d, stamp) = schedule.due(0).delta.unwrap();
        assert_eq!((d.to_version, stamp), (1, 7));
        schedule.integrated(10 * MS, delta(2), 9);
        assert!(schedule.due(100 * MS).delta.is_none(), "5 Hz: not before 200 ms");
        assert_eq!(schedule.rest().map(|(d, s)| (d.to_version, s)), Some((2, 9)), "the rest, on stopping");
        assert!(schedule.rest().is_none());
    }
}
