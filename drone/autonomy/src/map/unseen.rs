//! The planner's view of a map: a seen surface has a back the camera has not seen.

use super::{Occupancy, OccupancyMap, VoxelKey};

impl OccupancyMap {
    /// A copy in which every unknown voxel sharing a face with an occupied one is occupied: the
    /// unseen side of a seen surface is taken to be solid one voxel deep, where an open-minded
    /// planner (unknown space free) would otherwise graze it. In the plant, a 0.3 m wall seen from
    /// its west side was 0.15 m thinner in the map than in the world (its east half unseen, the
    /// face's own voxel cleared by rays along it), and a path 0.45 m from the map's wall came
    /// 0.35 m from the real one. The copy is for planning only: it is no source of deltas.
    #[must_use]
    pub fn with_unseen_backs(&self) -> Self {
        let mut backs: Vec<VoxelKey> = Vec::new();
        for (key, state) in self.known() {
            if state != Occupancy::Occupied {
                continue;
            }
            for axis in 0..3 {
                for sign in [-1, 1] {
                    let mut beside = key;
                    let Some(k) = key[axis].checked_add(sign) else { continue };
                    beside[axis] = k;
                    if self.state(&beside) == Occupancy::Unknown {
                        backs.push(beside);
                    }
                }
            }
        }
        let mut solid = self.clone();
        for key in &backs {
            solid.set_state(key, Occupancy::Occupied);
        }
        solid
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Point3;

    use crate::map::{MapParams, Occupancy, OccupancyMap};

    #[test]
    fn the_unseen_back_of_a_seen_face_is_solid_and_nothing_else_changes() {
        let mut map = OccupancyMap::new(MapParams::default()).unwrap();
        // Rays along +x onto a face at x = 2.05 (inside the voxel from 2.0 to 2.1).
        for i in 0..10 {
            for k in 0..10 {
                let (y, z) = (0.05 + 0.1 * f64::from(i), 1.05 + 0.1 * f64::from(k));
                map.insert_scan(
                    &Point3::new(0.05, y as f32, z as f32),
                    &[Point3::new(2.05, y as f32, z as f32)],
                );
            }
        }
        let solid = map.with_unseen_backs();
        let at = |m: &OccupancyMap, x: f64| m.state_at(&Point3::new(x, 0.55, 1.55));
        assert_eq!((at(&map, 2.05), at(&map, 2.15)), (Occupancy::Occupied, Occupancy::Unknown));
        assert_eq!(at(&solid, 2.15), Occupancy::Occupied, "the voxel behind the face");
        assert_eq!(at(&solid, 2.25), Occupancy::Unknown, "one voxel deep only");
        assert_eq!(at(&solid, 1.95), Occupancy::Free, "seen space stays free");
        // Beside the patch's rim too, and every known voxel keeps its state.
        assert_eq!(solid.state_at(&Point3::new(2.05, 1.05, 1.55)), Occupancy::Occupied);
        for (key, state) in map.known() {
            assert_eq!(solid.state(&key), state, "{key:?}");
        }
        let (free, occupied) = (map.counts(), solid.counts());
        assert_eq!(free.0, occupied.0);
        // 100 face voxels: 100 behind, 40 around the rim.
        assert_eq!(occupied.1 - free.1, 140);
    }
}
