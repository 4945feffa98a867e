//! `uav-ground status`: every drone on the network, from liveliness, with its latest reports.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::time::Duration;

use serde::Serialize;
use uav_protocol::keys::{self, Id, Key};
use uav_protocol::msg::{ExecutiveState, FcState, Health, MissionStatus};
use uav_protocol::{Bus, BusError};

/// What the ground knows about one drone.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct DroneStatus {
    /// Drone id.
    pub id: String,
    /// Liveliness token present.
    pub alive: bool,
    /// The drone's PX4 link is up, if a flight-controller state was heard.
    pub fc_connected: Option<bool>,
    /// Round trip to the autopilot, ms.
    pub link_rtt_ms: Option<f32>,
    /// Flight mode, if a flight-controller state was heard.
    pub mode: Option<String>,
    /// Armed.
    pub armed: Option<bool>,
    /// Battery remaining, percent.
    pub battery_pct: Option<f32>,
    /// Mission phase.
    pub phase: Option<String>,
    /// Mission time, the drone's (`MissionStatus::elapsed_s`), s.
    pub mission_time_s: Option<f64>,
    /// Exploration points reached (named as in mission.json).
    pub exploration_points_reached: Option<u32>,
    /// Exploration points in the mission.
    pub exploration_points_total: Option<u32>,
    /// Inspection spots found.
    pub spots_found: Option<u32>,
    /// Of them, inspected.
    pub spots_inspected: Option<u32>,
    /// Process CPU, percent of one core.
    pub cpu_pct: Option<f32>,
    /// Resident memory, bytes.
    pub memory_rss_bytes: Option<u64>,
    /// Last error reported.
    pub last_error: Option<String>,
    /// Plans computed onboard and on the ground, and plans meant for the ground made onboard.
    pub plans: Option<PlanCounts>,
    /// The ground planner's last round trip as the drone measured it, ms.
    pub ground_rtt_ms: Option<f64>,
    /// The executive's running task (`approach(DMG[2])`), if one runs.
    pub task: Option<String>,
}

impl DroneStatus {
    /// `reached/total` exploration points, once a mission status was heard.
    pub fn exploration(&self) -> Option<String> {
        Some(format!("{}/{}", self.exploration_points_reached?, self.exploration_points_total?))
    }

    /// `inspected/found` spots, once a mission status was heard.
    pub fn spots(&self) -> Option<String> {
        Some(format!("{}/{}", self.spots_inspected?, self.spots_found?))
    }
}

/// Where a drone's plans were computed.
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq, Eq)]
pub struct PlanCounts {
    /// On the drone.
    pub onboard: u32,
    /// On a ground station.
    pub ground: u32,
    /// Meant for the ground, made onboard (the ground was late, gone, or its path refused).
    pub fallbacks: u32,
}

/// Listens for `listen` and returns every drone seen alive or reporting, sorted by id.
pub async fn collect(bus: &Bus, listen: Duration) -> Result<Vec<DroneStatus>, BusError> {
    let health = bus.subscriber(&Key::<Health>::all(&keys::HEALTH)).await?;
    let fc = bus.subscriber(&Key::<FcState>::all(&keys::FC_STATE)).await?;
    let mission = bus.subscriber(&Key::<MissionStatus>::all(&keys::MISSION_STATUS)).await?;
    let executive = bus.subscriber(&Key::<ExecutiveState>::all(&keys::EXECUTIVE)).await?;
    let mut drones: BTreeMap<Id, DroneStatus> = BTreeMap::new();
    let deadline = tokio::time::sleep(listen);
    tokio::pin!(deadline);
    loop {
        // A bad sample is logged and skipped; the subscription stays live for the rest of the window.
        tokio::select! {
            () = &mut deadline => break,
            r = health.recv_valid() => match r {
                Ok(r) => if let Some(d) = drone(&mut drones, &r.key) {
                    d.cpu_pct = Some(r.msg.cpu_process_pct);
                    d.memory_rss_bytes = Some(r.msg.memory_rss_bytes);
                },
                Err(e) => tracing::warn!("status: {e}"),
            },
            r = fc.recv_valid() => match r {
                Ok(r) => if let Some(d) = drone(&mut drones, &r.key) {
                    d.fc_connected = Some(r.msg.connected);
                    d.link_rtt_ms = r.msg.link_rtt_ms.is_finite().then_some(r.msg.link_rtt_ms);
                    d.mode = Some(format!("{:?}", r.msg.mode));
                    d.armed = Some(r.msg.armed);
                    d.battery_pct = r.msg.battery_remaining.is_finite().then_some(r.msg.battery_remaining * 100.0);
                },
                Err(e) => tracing::warn!("status: {e}"),
            },
            r = mission.recv_valid() => match r {
                Ok(r) => if let Some(d) = drone(&mut drones, &r.key) {
                    let m = r.msg;
                    d.phase = Some(format!("{:?}", m.phase));
                    d.mission_time_s = Some(m.elapsed_s);
                    d.exploration_points_reached = Some(m.exploration_points_reached);
                    d.exploration_points_total = Some(m.exploration_points_total);
                    d.spots_found = Some(m.spots_found);
                    d.spots_inspected = Some(m.spots_inspected);
                    d.last_error = (!m.last_error.is_empty()).then_some(m.last_error);
                    d.plans = Some(PlanCounts { onboard: m.plans_onboard, ground: m.plans_ground, fallbacks: m.plan_fallbacks });
                    d.ground_rtt_ms = m.ground_rtt_ms.is_finite().then_some(m.ground_rtt_ms);
                },
                Err(e) => tracing::warn!("status: {e}"),
            },
            r = executive.recv_valid() => match r {
                Ok(r) => if let Some(d) = drone(&mut drones, &r.key) {
                    d.task = r.msg.active().map(|n| n.name.clone());
                },
                Err(e) => tracing::warn!("status: {e}"),
            },
        }
    }
    for id in bus.alive(&Key::all(&keys::DRONE_ALIVE), Duration::from_millis(500)).await? {
        drones
            .entry(id.clone())
            .or_insert_with(|| DroneStatus { id: id.to_string(), ..DroneStatus::default() })
            .alive = true;
    }
    Ok(drones.into_values().collect())
}

fn entry(drones: &mut BTreeMap<Id, DroneStatus>, id: Id) -> &mut DroneStatus {
    let text = id.to_string();
    drones.entry(id).or_insert_with(|| DroneStatus { id: text, ..DroneStatus::default() })
}

/// The status of the drone whose key this is, created on first sight; `None` for non-drone keys.
fn drone<'a>(drones: &'a mut BTreeMap<Id, DroneStatus>, key: &str) -> Option<&'a mut DroneStatus> {
    let (Some(id), _) = keys::parse(key)? else { return None };
    Some(entry(drones, id))
}

fn or_dash<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or_else(|| "-".to_string(), |v| v.to_string())
}

/// A fixed-width table for terminals.
pub fn render_table(drones: &[DroneStatus]) -> String {
    let mut out = format!(
        "{:<8} {:<6} {:<9} {:<10} {:<6} {:<8} {:<11} {:<9} {:<9} {:<7} {:<9} {:<10} {}\n",
        "ID",
        "ALIVE",
        "PX4",
        "MODE",
        "ARMED",
        "BATTERY",
        "PHASE",
        "EXPLORED",
        "SPOTS",
        "CPU%",
        "RSS",
        "PLANS",
        "LAST ERROR"
    );
    for d in drones {
        let _ = writeln!(
            out,
            "{:<8} {:<6} {:<9} {:<10} {:<6} {:<8} {:<11} {:<9} {:<9} {:<7} {:<9} {:<10} {}",
            d.id,
            if d.alive { "yes" } else { "no" },
            match (d.fc_connected, d.link_rtt_ms) {
                (Some(true), Some(ms)) => format!("{ms:.1}ms"),
                (Some(true), None) => "up".into(),
                (Some(false), _) => "LOST".into(),
                (None, _) => "-".into(),
            },
            or_dash(d.mode.as_deref()),
            or_dash(d.armed.map(|a| if a { "yes" } else { "no" })),
            or_dash(d.battery_pct.map(|b| format!("{b:.0}%"))),
            or_dash(d.phase.as_deref()),
            or_dash(d.exploration()),
            or_dash(d.spots()),
            or_dash(d.cpu_pct.map(|c| format!("{c:.1}"))),
            or_dash(d.memory_rss_bytes.map(|m| format!("{:.1}MB", m as f64 / 1e6))),
            or_dash(d.plans.map(|p| format!("{}+{}g", p.onboard, p.ground))),
            or_dash(d.last_error.as_deref()),
        );
    }
    if drones.is_empty() {
        out.push_str("(no drone on the network)\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_shows_the_px4_link() {
        let up = DroneStatus {
            id: "1".into(),
            alive: true,
            fc_connected: Some(true),
            link_rtt_ms: Some(0.42),
            plans: Some(PlanCounts { onboard: 3, ground: 5, fallbacks: 1 }),
            ..DroneStatus::default()
        };
        let lost = DroneStatus { id: "2".into(), fc_connected: Some(false), ..DroneStatus::default() };
        let table = render_table(&[up, lost]);
        let lines: Vec<&str> = table.lines().collect();
        assert!(lines[0].contains("PX4"));
        assert!(lines[1].contains("0.4ms"), "{table}");
        assert!(lines[0].contains("PLANS") && lines[1].contains("3+5g"), "{table}");
        assert!(lines[2].contains("LOST"), "{table}");
        assert!(render_table(&[]).contains("no drone"));
    }
}
