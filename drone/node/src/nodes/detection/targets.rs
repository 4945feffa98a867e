//! Which fused markers the detection node publishes as inspection targets, and when again: its
//! decisions apart from its I/O, so they can be stepped in a test without images.
//!
//! A marker goes out once the perception says it may be a target (its id read consistently, its
//! place not another id's), and again only when its estimate moved or its stated side became (or
//! stopped being) disputed. An id conflict is reported once, not at every image.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::Isometry3;

/// A target estimate moved this far is published again, m and degrees.
const REPUBLISH_M: f64 = 0.02;
const REPUBLISH_DEG: f64 = 1.0;

/// What to do with one fused marker.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Publish it as a target (new, moved, or its dispute changed).
    Publish,
    /// Already out as it is.
    Unchanged,
    /// Not a target yet (too few sightings read).
    NotYet,
    /// Its place is another id's.
    Conflict {
        /// Which id wins the place, and why.
        reason: String,
        /// Not reported before: report it.
        first: bool,
    },
}

/// The targets out, with the estimate and dispute each was last published with, and the conflicts
/// reported.
#[derive(Debug, Default)]
pub struct TargetBook {
    published: BTreeMap<u32, (Isometry3<f64>, bool)>,
    conflicts: BTreeSet<String>,
}

impl TargetBook {
    /// The targets out and where each was published, for the perception's conflict check.
    pub fn published(&self) -> impl Iterator<Item = (u32, &Isometry3<f64>)> {
        self.published.iter().map(|(&id, (pose, _))| (id, pose))
    }

    /// Decides on `marker`, fused at `estimate`, given the perception's `may_target` answer and
    /// whether its side is `disputed`; a published one is recorded as out.
    pub fn decide(
        &mut self,
        marker: u32,
        estimate: &Isometry3<f64>,
        may_target: Result<bool, String>,
        disputed: bool,
    ) -> Verdict {
        match may_target {
            Err(reason) => {
                let first = self.conflicts.insert(reason.clone());
                return Verdict::Conflict { reason, first };
            }
            Ok(false) => return Verdict::NotYet,
            Ok(true) => {}
        }
        let same = |(pose, d): &(Isometry3<f64>, bool)| !moved(pose, estimate) && *d == disputed;
        if self.published.get(&marker).is_some_and(same) {
            return Verdict::Unchanged;
        }
        self.published.insert(marker, (*estimate, disputed));
        Verdict::Publish
    }

    /// Forgets everything (the sightings it rested on were dropped).
    pub fn clear(&mut self) {
        self.published.clear();
        self.conflicts.clear();
    }
}

fn moved(old: &Isometry3<f64>, new: &Isometry3<f64>) -> bool {
    (old.translation.vector - new.translation.vector).norm() > REPUBLISH_M
        || old.rotation.angle_to(&new.rotation).to_degrees() > REPUBLISH_DEG
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn at(x: f64, yaw_deg: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(x, 2.0, 1.5),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians()),
        )
    }

    #[test]
    fn a_target_goes_out_once_then_again_only_when_it_moved_or_its_dispute_changed() {
        let mut book = TargetBook::default();
        assert_eq!(book.decide(7, &at(1.0, 0.0), Ok(false), false), Verdict::NotYet);
        assert_eq!(book.published().count(), 0);
        assert_eq!(book.decide(7, &at(1.0, 0.0), Ok(true), false), Verdict::Publish);
        assert_eq!(book.decide(7, &at(1.01, 0.5), Ok(true), false), Verdict::Unchanged, "settling");
        assert_eq!(book.decide(7, &at(1.05, 0.0), Ok(true), false), Verdict::Publish, "moved 5 cm");
        assert_eq!(book.decide(7, &at(1.05, 2.0), Ok(true), false), Verdict::Publish, "turned 2 deg");
        assert_eq!(book.decide(7, &at(1.05, 2.0), Ok(true), true), Verdict::Publish, "disputed now");
        assert_eq!(book.decide(7, &at(1.05, 2.0), Ok(true), true), Verdict::Unchanged);
        let out: Vec<(u32, Isometry3<f64>)> = book.published().map(|(id, p)| (id, *p)).collect();
        assert_eq!(out, vec![(7, at(1.05, 2.0))]);
    }

    #[test]
    fn a_conflict_is_reported_once_and_never_published() {
        let mut book = TargetBook::default();
        let conflict = || Err("marker 7, already a target, is at the place of marker 9".to_string());
        let first = book.decide(9, &at(1.0, 0.0), conflict(), false);
        assert!(matches!(first, Verdict::Conflict { first: true, .. }), "{first:?}");
        let again = book.decide(9, &at(1.0, 0.0), conflict(), false);
        assert!(matches!(again, Verdict::Conflict { first: false, .. }), "{again:?}");
        assert_eq!(book.published().count(), 0);
        // Once the sightings are dropped (new stated sides), it is news again.
        book.clear();
        assert!(matches!(
            book.decide(9, &at(1.0, 0.0), conflict(), false),
            Verdict::Conflict { first: true, .. }
        ));
    }
}
