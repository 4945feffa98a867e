//! The inspection square as one trajectory: through its corners without stopping between them,
//! the heading locked on the marker, each corner reported as the setpoint passes it (the paper's
//! second trajectory). Where the way through is blocked or unseen, or the flight is held, it is
//! cut short where it is and the caller flies the corners left one by one.

use nalgebra::Point3;
use tokio::sync::mpsc::Sender;
use uav_autonomy::plan::trajectory::{Heading, Trajectory};
use uav_protocol::clock::{NS_PER_S, secs_to_ns};
use uav_protocol::msg::{Header, PlanReply, PlanStatus};

use super::{NavError, Navigator, point, setpoint_of, unseen_ahead};

/// A corner passed: its index in the corners flown, and when, ns.
pub type Passed = (usize, u64);

impl Navigator {
    /// Flies from where the drone is through `corners` in one trajectory with `heading`, sending
    /// each corner on `passed` (with room for them all) as the setpoint passes it (the last as it
    /// comes to rest there). Returns how many corners it passed: all, or fewer where it was cut short (the way through
    /// blocked or unseen in the map, a hold, a map that stopped following), stopped on the
    /// trajectory.
    pub async fn fly_through(
        &mut self,
        corners: &[Point3<f64>],
        heading: Heading,
        passed: &Sender<Passed>,
    ) -> Result<usize, NavError> {
        let pose = self.pose_now().await?;
        let (from, yaw) = self.last_setpoint.unwrap_or(pose);
        let mut path = vec![from];
        path.extend_from_slice(corners);
        let trajectory = Trajectory::through(&path, &self.limits(), heading, yaw);
        self.drain().await;
        if !self.free_between(&trajectory, 0.0, f64::INFINITY) {
            return Ok(0);
        }
        self.publish_plan(&self.reply_of(&path, &trajectory)).await;
        // Corner k is where segment k ends.
        let pass_s: Vec<f64> = trajectory
            .segments
            .iter()
            .scan(0.0, |t, s| {
                *t += s.duration_s;
                Some(*t)
            })
            .collect();
        let accel = self.limits().accel_m_s2;
        let period = secs_to_ns(1.0 / self.config.rate_hz);
        let t0 = self.clock.now_ns();
        let mut next = t0;
        let mut done = 0;
        while done < corners.len() {
            let t = (self.clock.now_ns() - t0) as f64 / NS_PER_S as f64;
            let Some(s) = trajectory.sample(t) else { break };
            if self.held(&s.position, s.yaw_rad).await? || self.map_waited(&s.position, s.yaw_rad).await? {
                break;
            }
            let blocked = self.drain().await && !self.ahead_is_free(&trajectory, t);
            if blocked
                || unseen_ahead(self.mirror.map(), &trajectory, t, accel, self.config.radius_m).is_some()
            {
                self.brake(&trajectory, t).await?;
                break;
            }
            self.send(setpoint_of(&s, self.clock.now_ns())).await?;
            while done < corners.len() && t >= pass_s[done] {
                // A channel with room for every corner; one whose receiver is gone (the caller
                // stopped listening) loses only the report.
                let _ = passed.try_send((done, self.clock.now_ns()));
                done += 1;
            }
            next += period;
            self.clock.sleep_until(next).await;
        }
        Ok(done)
    }

    /// The square as a plan, for the ground and the recording.
    fn reply_of(&self, path: &[Point3<f64>], trajectory: &Trajectory) -> PlanReply {
        PlanReply {
            header: Header::new(self.clock.now_ns(), "world"),
            request_id: 0,
            status: PlanStatus::Exact,
            path: path.iter().map(point).collect(),
            trajectory: uav_planning::service::segments_msg(trajectory),
            cost_m: path.windows(2).map(|w| (w[1] - w[0]).norm()).sum(),
            map_version: self.mirror.map().version(),
            planner_host: "square".into(),
            compute_time_ms: 0.0,
            iterations: 0,
        }
    }
}
