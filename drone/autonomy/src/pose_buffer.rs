//! The recent body poses, so a sensor reading is placed with the pose at its own stamp (images
//! arrive tens of milliseconds after the pose that was current when they were taken).

use std::collections::VecDeque;

use nalgebra::Isometry3;

/// Why no pose can be given for a stamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PoseLookupError {
    /// Nothing buffered yet.
    #[error("no pose received yet")]
    Empty,
    /// Older than the buffer (the reading waited too long).
    #[error("stamp is {by_ns} ns older than the oldest buffered pose")]
    TooOld {
        /// How much older.
        by_ns: i64,
    },
    /// Newer than the latest pose by more than the tolerance.
    #[error("stamp is {by_ns} ns newer than the latest pose")]
    TooNew {
        /// How much newer.
        by_ns: i64,
    },
}

/// A bounded, time-ordered buffer of poses.
#[derive(Debug, Clone)]
pub struct PoseBuffer {
    poses: VecDeque<(i64, Isometry3<f64>)>,
    capacity: usize,
    /// A stamp this far past the latest pose gets the latest pose (no extrapolation), ns.
    newer_tolerance_ns: i64,
}

impl PoseBuffer {
    /// A buffer of at most `capacity` poses; stamps up to `newer_tolerance_ns` past the latest get it.
    pub fn new(capacity: usize, newer_tolerance_ns: i64) -> Self {
        Self {
            poses: VecDeque::with_capacity(capacity.max(2)),
            capacity: capacity.max(2),
            newer_tolerance_ns,
        }
    }

    /// Adds a pose; one older than the latest is dropped (out of order), an equal stamp replaces it.
    pub fn push(&mut self, stamp_ns: i64, pose: Isometry3<f64>) {
        match self.poses.back() {
            Some(&(last, _)) if stamp_ns < last => return,
            Some(&(last, _)) if stamp_ns == last => {
                self.poses.pop_back();
            }
            _ => {}
        }
        if self.poses.len() == self.capacity {
            self.poses.pop_front();
        }
        self.poses.push_back((stamp_ns, pose));
    }

    /// The latest pose and its stamp.
    pub fn latest(&self) -> Option<(i64, Isometry3<f64>)> {
        self.poses.back().copied()
    }

    /// The pose at `stamp_ns`, interpolated (linear in position, slerp in rotation) between the two
    /// buffered poses around it.
    pub fn at(&self, stamp_ns: i64) -> Result<Isometry3<f64>, PoseLookupError> {
        let (&(first, first_pose), &(last, last_pose)) = (
            self.poses.front().ok_or(PoseLookupError::Empty)?,
            self.poses.back().ok_or(PoseLookupError::Empty)?,
        );
        if stamp_ns < first {
            return Err(PoseLookupError::TooOld { by_ns: first - stamp_ns });
        }
        if stamp_ns >= last {
            return if stamp_ns - last <= self.newer_tolerance_ns {
                Ok(last_pose)
            } else {
                Err(PoseLookupError::TooNew { by_ns: stamp_ns - last })
            };
        }
        if stamp_ns == first {
            return Ok(first_pose);
        }
        let after = self.poses.partition_point(|&(t, _)| t <= stamp_ns);
        let ((t0, a), (t1, b)) = (self.poses[after - 1], self.poses[after]);
        let s = (stamp_ns - t0) as f64 / (t1 - t0) as f64;
        Ok(a.lerp_slerp(&b, s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn pose(x: f64, yaw: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, 0.0, 1.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        )
    }

    #[test]
    fn interpolates_between_stamps_and_bounds_its_answers() {
        let mut b = PoseBuffer::new(3, 10);
        assert_eq!(b.at(0), Err(PoseLookupError::Empty));
        b.push(100, pose(0.0, 0.0));
        b.push(200, pose(1.0, 1.0));
        b.push(150, pose(9.0, 0.0)); // out of order: dropped
        let mid = b.at(150).unwrap();
        assert!((mid.translation.x - 0.5).abs() < 1e-12);
        assert!((mid.rotation.euler_angles().2 - 0.5).abs() < 1e-9);
        assert_eq!(b.at(205).unwrap(), pose(1.0, 1.0), "within the tolerance: the latest");
        assert_eq!(b.at(300), Err(PoseLookupError::TooNew { by_ns: 100 }));
        b.push(300, pose(2.0, 0.0));
        b.push(400, pose(3.0, 0.0)); // capacity 3: 100 goes
        assert_eq!(b.at(150), Err(PoseLookupError::TooOld { by_ns: 50 }));
        assert_eq!(b.latest().unwrap().0, 400);
    }
}
