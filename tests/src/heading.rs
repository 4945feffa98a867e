//! Does the drone face where it flies? Judged on the simulator's truth: while the executive runs
//! a transit (a `fly_to` or an `approach`) and the vehicle's true horizontal speed is above
//! [`MOVING_M_S`], the angle between its true heading and its true direction of travel.

use tokio::sync::watch;
use uav_protocol::msg::{ExecutiveState, PoseStamped};
use uav_protocol::{Bus, Id, keys};

/// Moving, m/s (the threshold).
pub const MOVING_M_S: f64 = 0.1;
/// The direction of travel comes from true positions at least this far apart in time, s.
const SPAN_S: f64 = 0.1;

/// What the watcher found.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HeadingReport {
    /// Time in transit moving, s.
    pub moving_s: f64,
    /// Of it, time more than 15 deg off the direction of travel, s.
    pub off_15_s: f64,
    /// The worst angle, deg, and when, s.
    pub worst_deg: f64,
    /// When the worst angle was, s.
    pub worst_at_s: f64,
}

fn in_transit(task: &str) -> bool {
    task.starts_with("fly") || task.starts_with("approach")
}

/// Subscribes now and returns the watching task (aborted at the run's end) and its report so far.
pub async fn start(
    bus: &Bus,
    id: &Id,
) -> anyhow::Result<(tokio::task::JoinHandle<()>, watch::Receiver<HeadingReport>)> {
    let truth = bus.subscriber::<PoseStamped>(&keys::truth_pose(id)).await?;
    let executive = bus.subscriber::<ExecutiveState>(&keys::executive(id)).await?;
    let (tx, rx) = watch::channel(HeadingReport::default());
    let task = tokio::spawn(async move {
        let mut report = HeadingReport::default();
        let mut transit = false;
        let mut last: Option<(f64, f64, f64)> = None;
        loop {
            tokio::select! {
                biased;
                e = executive.recv_valid() => {
                    let Ok(e) = e else { break };
                    transit = e.msg.active().is_some_and(|n| in_transit(&n.name));
                }
                p = truth.recv_valid() => {
                    let Ok(p) = p else { break };
                    let p = p.msg;
                    let t = p.header.stamp.as_ns() as f64 * 1e-9;
                    let (x, y) = (p.pose.position.x, p.pose.position.y);
                    let Some((t0, x0, y0)) = last else {
                        last = Some((t, x, y));
                        continue;
                    };
                    if t - t0 < SPAN_S {
                        continue;
                    }
                    last = Some((t, x, y));
                    let (dt, dx, dy) = (t - t0, x - x0, y - y0);
                    if !transit || dx.hypot(dy) / dt <= MOVING_M_S {
                        continue;
                    }
                    let yaw = p.pose.orientation.to_unit().map_or(0.0, |q| q.euler_angles().2);
                    let off = uav_fc::frames::wrap_pi(dy.atan2(dx) - yaw).abs().to_degrees();
                    report.moving_s += dt;
                    if off > 15.0 {
                        report.off_15_s += dt;
                    }
                    if off > report.worst_deg {
                        (report.worst_deg, report.worst_at_s) = (off, t);
                    }
                    tx.send_replace(report);
                }
            }
        }
    });
    Ok((task, rx))
}
