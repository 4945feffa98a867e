//! Per-link stream tables at PX4's default rates (`mavlink_main.cpp configure_streams_to_default`),
//! changed by SET_MESSAGE_INTERVAL.

use uav_protocol::StampNs;
use uav_protocol::clock::NS_PER_S;

/// Message ids of the streams the simulator produces.
pub mod id {
    #![allow(missing_docs)]
    pub const HEARTBEAT: u32 = 0;
    pub const SYS_STATUS: u32 = 1;
    pub const GPS_RAW_INT: u32 = 24;
    pub const ATTITUDE: u32 = 30;
    pub const ATTITUDE_QUATERNION: u32 = 31;
    pub const LOCAL_POSITION_NED: u32 = 32;
    pub const GLOBAL_POSITION_INT: u32 = 33;
    pub const GPS_GLOBAL_ORIGIN: u32 = 49;
    pub const POSITION_TARGET_LOCAL_NED: u32 = 85;
    pub const TIMESYNC: u32 = 111;
    pub const ALTITUDE: u32 = 141;
    pub const BATTERY_STATUS: u32 = 147;
    pub const AUTOPILOT_VERSION: u32 = 148;
    pub const HOME_POSITION: u32 = 242;
    pub const EXTENDED_SYS_STATE: u32 = 245;
    pub const ODOMETRY: u32 = 331;
}

/// PX4's MAVLink instance modes that matter here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkMode {
    /// `-m onboard`, the API/offboard link (to 14540 + i).
    Onboard,
    /// `normal`, the GCS link (to 14550) with the SITL script's extra 50 Hz streams.
    Normal,
}

#[derive(Debug, Clone)]
struct Stream {
    id: u32,
    default_hz: f64,
    interval_ns: Option<u64>,
    next_ns: StampNs,
}

/// The streams of one link.
#[derive(Debug, Clone)]
pub struct StreamTable {
    streams: Vec<Stream>,
}

/// (id, onboard Hz, normal Hz); 0 = not streamed on that link. "Unlimited" streams (GPS_RAW_INT
/// on onboard) run at the 10 Hz of the simulated GPS.
const DEFAULT_RATES: [(u32, f64, f64); 14] = [
    (id::HEARTBEAT, 1.0, 1.0),
    (id::SYS_STATUS, 5.0, 1.0),
    (id::EXTENDED_SYS_STATE, 5.0, 1.0),
    (id::LOCAL_POSITION_NED, 30.0, 50.0),
    (id::ODOMETRY, 30.0, 0.0),
    (id::ATTITUDE, 100.0, 50.0),
    (id::ATTITUDE_QUATERNION, 50.0, 50.0),
    (id::ALTITUDE, 10.0, 1.0),
    (id::GLOBAL_POSITION_INT, 50.0, 50.0),
    (id::GPS_RAW_INT, 10.0, 5.0),
    (id::HOME_POSITION, 0.5, 0.5),
    (id::BATTERY_STATUS, 0.5, 0.5),
    (id::TIMESYNC, 10.0, 0.0),
    (id::POSITION_TARGET_LOCAL_NED, 10.0, 50.0),
];

/// Messages a SET_MESSAGE_INTERVAL may enable although they are not streamed by default.
const STREAMABLE_EXTRA: [u32; 1] = [id::GPS_GLOBAL_ORIGIN];

fn interval_of(hz: f64) -> Option<u64> {
    (hz > 0.0).then(|| (NS_PER_S as f64 / hz) as u64)
}

impl StreamTable {
    /// PX4's defaults for a link in `mode`.
    pub fn new(mode: LinkMode) -> Self {
        let mut streams: Vec<Stream> = DEFAULT_RATES
            .iter()
            .map(|&(id, onboard, normal)| {
                let hz = if mode == LinkMode::Onboard { onboard } else { normal };
                Stream { id, default_hz: hz, interval_ns: interval_of(hz), next_ns: 0 }
            })
            .collect();
        streams.extend(STREAMABLE_EXTRA.iter().map(|&id| Stream {
            id,
            default_hz: 1.0,
            interval_ns: interval_of(1.0),
            next_ns: 0,
        }));
        Self { streams }
    }

    /// SET_MESSAGE_INTERVAL: `interval_us` > 0 sets it, 0 restores the default, -1 disables. False if
    /// this autopilot cannot stream that message.
    pub fn set_interval(&mut self, id: u32, interval_us: f32) -> bool {
        let Some(s) = self.streams.iter_mut().find(|s| s.id == id) else { return false };
        if id == id::HEARTBEAT {
            // "HEARTBEAT is constant rate stream, rate never adjusted".
            return true;
        }
        s.interval_ns = if interval_us < -0.5 {
            None
        } else if interval_us < 0.5 {
            interval_of(s.default_hz)
        } else if interval_us.is_finite() {
            Some((f64::from(interval_us) * 1e3).max(1e6) as u64)
        } else {
            return false;
        };
        true
    }

    /// MESSAGE_INTERVAL's value: µs, -1 if disabled, 0 if unknown.
    pub fn interval_us(&self, id: u32) -> i32 {
        match self.streams.iter().find(|s| s.id == id) {
            Some(Stream { interval_ns: Some(ns), .. }) => (*ns / 1000) as i32,
            Some(_) => -1,
            None => 0,
        }
    }

    /// Ids due at `now_ns`, each scheduled for its next period.
    pub fn due(&mut self, now_ns: StampNs) -> Vec<u32> {
        let mut ids = Vec::new();
        for s in &mut self.streams {
            let Some(interval) = s.interval_ns else { continue };
            if now_ns >= s.next_ns {
                ids.push(s.id);
                // Keep the phase; after a stall, skip the missed periods instead of bursting.
                s.next_ns = (s.next_ns + interval).max(now_ns + interval / 2);
            }
        }
        ids
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_rates_and_interval_changes() {
        let mut t = StreamTable::new(LinkMode::Onboard);
        assert_eq!(t.interval_us(id::ATTITUDE), 10_000);
        assert_eq!(t.interval_us(id::ODOMETRY), 33_333);
        let mut n = 0;
        for k in 0..1000u64 {
            n += t.due(k * 1_000_000).iter().filter(|&&i| i == id::LOCAL_POSITION_NED).count();
        }
        assert!((29..=31).contains(&n), "30 Hz over 1 s: {n}");
        assert!(t.set_interval(id::ODOMETRY, 20_000.0));
        assert_eq!(t.interval_us(id::ODOMETRY), 20_000);
        assert!(t.set_interval(id::ODOMETRY, -1.0));
        assert_eq!(t.interval_us(id::ODOMETRY), -1);
        assert!(t.set_interval(id::ODOMETRY, 0.0));
        assert_eq!(t.interval_us(id::ODOMETRY), 33_333);
        assert!(!t.set_interval(9999, 1000.0));
        let normal = StreamTable::new(LinkMode::Normal);
        assert_eq!(normal.interval_us(id::ODOMETRY), -1, "not on the GCS link");
    }
}
