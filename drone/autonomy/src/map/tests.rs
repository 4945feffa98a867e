//! The update semantics against worked examples, deltas, the `.bt` and PCD round trips, queries.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn map(res: f64, max_range_m: f64) -> OccupancyMap {
    OccupancyMap::new(MapParams { resolution_m: res, max_range_m, ..MapParams::default() }).unwrap()
}

fn p(x: f32, y: f32, z: f32) -> Point3<f32> {
    Point3::new(x, y, z)
}

const HIT: f32 = 0.847_297_9; // logit(0.7)
const MISS: f32 = -0.405_465_1; // logit(0.4)
/// The fixed-point store rounds each constant to its nearest step (half a step off at most), so a
/// sum of two is within a step.
const STEP: f32 = 1.0 / LOG_ODDS_STEPS;

#[test]
fn a_single_ray_frees_its_path_and_hits_its_end() {
    let mut m = map(0.1, -1.0);
    let delta = m.insert_scan(&p(0.05, 0.05, 0.05), &[p(1.05, 0.05, 0.05)]);
    for x in 0..10 {
        assert_eq!(m.state(&[x, 0, 0]), Occupancy::Free, "voxel {x}");
        assert!((m.log_odds(&[x, 0, 0]) - MISS).abs() <= STEP / 2.0);
    }
    assert_eq!(m.state(&[10, 0, 0]), Occupancy::Occupied);
    assert!((m.log_odds(&[10, 0, 0]) - HIT).abs() <= STEP / 2.0);
    assert_eq!(m.state(&[11, 0, 0]), Occupancy::Unknown);
    assert_eq!(m.state(&[0, 1, 0]), Occupancy::Unknown);
    assert_eq!((delta.from_version, delta.to_version, delta.changes.len()), (0, 1, 11));
}

#[test]
fn repeated_hits_and_misses_stop_at_the_clamps() {
    let mut m = map(0.1, -1.0);
    let (origin, end) = (p(0.05, 0.05, 0.05), p(0.55, 0.05, 0.05));
    for _ in 0..20 {
        m.insert_scan(&origin, &[end]);
    }
    assert!((m.log_odds(&[5, 0, 0]) - logit(0.97)).abs() <= STEP / 2.0, "upper clamp");
    assert!((m.log_odds(&[2, 0, 0]) - logit(0.12)).abs() <= STEP / 2.0, "lower clamp");
    // From the upper clamp a free observation takes one miss off.
    m.insert_scan(&origin, &[p(1.05, 0.05, 0.05)]);
    assert!((m.log_odds(&[5, 0, 0]) - (logit(0.97) + MISS)).abs() <= STEP);
}

#[test]
fn an_occupied_voxel_needs_three_misses_to_turn_free() {
    let mut m = map(0.1, -1.0);
    let origin = p(0.05, 0.05, 0.05);
    m.insert_scan(&origin, &[p(0.55, 0.05, 0.05)]);
    let mut states = Vec::new();
    for _ in 0..3 {
        let delta = m.insert_scan(&origin, &[p(0.95, 0.05, 0.05)]);
        states.push((m.state(&[5, 0, 0]), delta.changes.iter().any(|(k, _)| *k == [5, 0, 0])));
    }
    // 0.847 - 0.405 = 0.442, then 0.036 (still >= 0: occupied), then -0.369: free.
    assert_eq!(states, [(Occupancy::Occupied, false), (Occupancy::Occupied, false), (Occupancy::Free, true)]);
}

#[test]
fn a_voxel_both_hit_and_crossed_in_one_scan_counts_as_a_hit_once() {
    let mut m = map(0.1, -1.0);
    let origin = p(0.05, 0.05, 0.05);
    // The second ray passes through the first ray's endpoint voxel, twice over.
    m.insert_scan(&origin, &[p(0.55, 0.05, 0.05), p(1.05, 0.05, 0.05), p(1.05, 0.06, 0.05)]);
    assert!((m.log_odds(&[5, 0, 0]) - HIT).abs() <= STEP / 2.0);
    assert!((m.log_odds(&[3, 0, 0]) - MISS).abs() <= STEP / 2.0, "once per scan, not once per ray");
}

#[test]
fn rays_beyond_the_maximum_range_clear_up_to_it_without_a_hit() {
    let mut m = map(0.1, 0.5);
    m.insert_scan(&p(0.05, 0.05, 0.05), &[p(2.05, 0.05, 0.05)]);
    // Cleared to 0.55 (the truncated end's voxel, 5, is not included, as OctoMap).
    for x in 0..5 {
        assert_eq!(m.state(&[x, 0, 0]), Occupancy::Free);
    }
    assert_eq!(m.state(&[5, 0, 0]), Occupancy::Unknown);
    assert_eq!(m.state(&[20, 0, 0]), Occupancy::Unknown, "no hit");
    // Within range: a hit.
    m.insert_scan(&p(0.05, 0.05, 0.05), &[p(0.45, 0.05, 0.05)]);
    assert_eq!(m.state(&[4, 0, 0]), Occupancy::Occupied);
}

/// Random scans of a room-like set of points from moving origins.
fn random_scans(seed: u64, n: usize) -> Vec<(Point3<f32>, Vec<Point3<f32>>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let origin =
                p(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(0.5..1.5));
            let points = (0..300)
                .map(|_| {
                    let d = Vector3::new(
                        rng.random_range(-1.0f32..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-0.5..0.5),
                    );
                    let wall = 1.5 + rng.random_range(0.0..2.5);
                    origin + d.normalize() * wall
                })
                .collect();
            (origin, points)
        })
        .collect()
}

#[test]
fn deltas_replayed_in_order_reproduce_the_map() {
    let mut source = map(0.1, 3.0);
    let mut mirror = map(0.1, 3.0);
    let mut late = None;
    for (i, (origin, points)) in random_scans(7, 30).into_iter().enumerate() {
        let delta = source.insert_scan(&origin, &points);
        mirror.apply_delta(&delta).unwrap();
        if i == 10 {
            late = Some(source.snapshot());
        }
        assert_eq!(mirror.version(), source.version());
    }
    assert_eq!(mirror.checksum(), source.checksum());
    assert_eq!(mirror.counts(), source.counts());
    assert!(source.counts().1 > 100, "{:?}", source.counts());
    // A late joiner: the snapshot at scan 10, then only the later deltas.
    let mut joiner = map(0.1, 3.0);
    joiner.apply_delta(&late.unwrap()).unwrap();
    let mut again = map(0.1, 3.0);
    for (i, (origin, points)) in random_scans(7, 30).into_iter().enumerate() {
        let delta = again.insert_scan(&origin, &points);
        if i > 10 {
            joiner.apply_delta(&delta).unwrap();
        }
    }
    assert_eq!(joiner.checksum(), source.checksum());
}

#[test]
fn a_missed_delta_is_a_gap_and_a_duplicate_is_ignored() {
    let mut source = map(0.1, 3.0);
    let scans = random_scans(3, 3);
    let d1 = source.insert_scan(&scans[0].0, &scans[0].1);
    let _d2 = source.insert_scan(&scans[1].0, &scans[1].1);
    let d3 = source.insert_scan(&scans[2].0, &scans[2].1);
    let mut mirror = map(0.1, 3.0);
    mirror.apply_delta(&d1).unwrap();
    mirror.apply_delta(&d1).unwrap();
    assert!(matches!(mirror.apply_delta(&d3), Err(delta::DeltaError::Gap { have: 1, from: 2, to: 3 })));
    assert!(matches!(map(0.05, 3.0).apply_delta(&d1), Err(delta::DeltaError::Resolution { .. })));
}

#[test]
fn a_bt_file_reads_back_identically() {
    let mut m = map(0.05, 3.0);
    for (origin, points) in random_scans(11, 10) {
        m.insert_scan(&origin, &points);
    }
    let mut bytes = Vec::new();
    bt::write(&m, &mut bytes).unwrap();
    let text_end = bytes.windows(5).position(|w| w == b"data\n").unwrap();
    let header = String::from_utf8_lossy(&bytes[..text_end]);
    assert!(
        header.starts_with("# Octomap OcTree binary file\n")
            && header.contains("id OcTree\n")
            && header.contains("res 0.05\n"),
        "{header}"
    );
    let back = bt::read(&mut bytes.as_slice(), m.params()).unwrap();
    assert_eq!(back.checksum(), m.checksum());
    assert_eq!(back.counts(), m.counts());
    // A full uniform 2 x 2 x 2 group is one pruned leaf, expanded again on reading.
    let mut cube = map(0.1, -1.0);
    for x in 0..2 {
        for y in 0..2 {
            for z in 0..2 {
                cube.set_state(&[x, y, z], Occupancy::Occupied);
            }
        }
    }
    let mut bytes = Vec::new();
    bt::write(&cube, &mut bytes).unwrap();
    let header = String::from_utf8_lossy(&bytes);
    assert!(header.contains("size 16\n"), "root + 14 inner + one leaf: {header}");
    let back = bt::read(&mut bytes.as_slice(), cube.params()).unwrap();
    assert_eq!(back.counts(), (0, 8));
}

#[test]
fn bad_bt_files_are_errors_not_panics() {
    let params = MapParams::default();
    for bad in [
        &b""[..],
        b"hello\n",
        b"# Octomap OcTree binary file\nid ColorOcTree\nsize 1\nres 0.1\ndata\n\0\0",
        b"# Octomap OcTree binary file\nid OcTree\nsize 3\nres 0.1\ndata\n\xff",
        b"# Octomap OcTree binary file\nid OcTree\nsize 1\nres abc\ndata\n",
        b"# Octomap OcTree binary file\nid OcTree\nsize 2\nres 0.1\ndata\n\x00\x00",
    ] {
        assert!(bt::read(&mut &bad[..], &params).is_err(), "{:?}", String::from_utf8_lossy(bad));
    }
}

#[test]
fn pcd_scans_round_trip_and_ascii_parses() {
    let scan = pcd::Scan {
        world_from_sensor: Isometry3::new(Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.0, 0.0, 0.5)),
        points: vec![p(1.0, 0.0, 0.0), p(0.0, 2.0, -1.5)],
        width: None,
    };
    let mut bytes = Vec::new();
    pcd::write(&scan, &mut bytes).unwrap();
    let back = pcd::read(&mut bytes.as_slice()).unwrap();
    assert_eq!(back.points, scan.points);
    assert_eq!(back.width, None);
    // Organized (an image 2 wide): the pixel without a reading stays, in its place.
    let nan = p(f32::NAN, f32::NAN, f32::NAN);
    let image = pcd::Scan {
        points: vec![p(1.0, 0.0, 0.0), nan, p(0.0, 2.0, -1.5), p(3.0, 0.0, 0.0)],
        width: Some(2),
        ..scan.clone()
    };
    let mut bytes = Vec::new();
    pcd::write(&image, &mut bytes).unwrap();
    assert!(String::from_utf8_lossy(&bytes).contains("WIDTH 2\nHEIGHT 2\n"));
    let back = pcd::read(&mut bytes.as_slice()).unwrap();
    assert_eq!(back.width, Some(2));
    assert_eq!(back.points.len(), 4);
    assert!(back.points[1].x.is_nan() && back.points[3] == image.points[3]);
    assert!(
        (back.world_from_sensor.translation.vector - scan.world_from_sensor.translation.vector).norm() < 1e-9
    );
    let ascii = "VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3 0\nnan nan nan 0\n";
    let s = pcd::read(&mut ascii.as_bytes()).unwrap();
    assert_eq!(s.points, vec![p(1.0, 2.0, 3.0)], "NaN points dropped");
    for bad in [
        "",
        "FIELDS x y\nSIZE 4 4\nTYPE F F\nPOINTS 1\nDATA ascii\n1 2\n",
        "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 3\nDATA ascii\n1 2 3\n",
        "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA binary_compressed\n",
    ] {
        assert!(pcd::read(&mut bad.as_bytes()).is_err(), "{bad:?}");
    }
}

#[test]
fn queries_answer_from_the_map() {
    let mut m = map(0.1, -1.0);
    // A wall of hits at x = 2.05 seen from the origin.
    let points: Vec<_> = (-10..=10)
        .flat_map(|y| (0..=10).map(move |z| p(2.05, y as f32 * 0.1 + 0.05, z as f32 * 0.1 + 0.05)))
        .collect();
    m.insert_scan(&p(0.05, 0.05, 0.55), &points);
    assert_eq!(m.state_at(&Point3::new(2.05, 0.05, 0.55)), Occupancy::Occupied);
    assert_eq!(m.state_at(&Point3::new(1.0, 0.05, 0.55)), Occupancy::Free);
    assert_eq!(m.state_at(&Point3::new(-3.0, 0.0, 0.0)), Occupancy::Unknown);
    let hit = m.cast_ray(&Point3::new(0.05, 0.05, 0.55), &Vector3::x(), 5.0).unwrap();
    assert_eq!(hit.key, [20, 0, 5]);
    assert!((hit.distance_m - 1.95).abs() < 1e-9, "{}", hit.distance_m);
    assert!(m.cast_ray(&Point3::new(0.05, 0.05, 0.55), &-Vector3::x(), 5.0).is_none());
    let c = m.clearance(&Point3::new(1.5, 0.05, 0.55), 1.0).unwrap();
    assert!((c - 0.5).abs() < 1e-9, "to the wall's face at x = 2.0: {c}");
    assert!(m.clearance(&Point3::new(0.5, 0.05, 0.55), 1.0).is_none());
    let inside = m.occupied_in_box(&Point3::new(2.0, 0.0, 0.0), &Point3::new(2.1, 0.3, 0.3));
    assert_eq!(inside.len(), 9);
    let (lo, hi) = m.known_bounds().unwrap();
    assert!(lo.x <= 0.0 && hi.x >= 2.1 && lo.y <= -0.95 && hi.y >= 1.05, "{lo} {hi}");
    let slice = m.slice(0.55).unwrap();
    assert_eq!(slice.cells.len(), slice.width * slice.height);
    let at = |x: f64, y: f64| {
        let (i, j) = (((x - slice.origin_m[0]) / 0.1) as usize, ((y - slice.origin_m[1]) / 0.1) as usize);
        slice.cells[j * slice.width + i]
    };
    assert_eq!(at(2.05, 0.05), 100);
    assert_eq!(at(1.05, 0.05), 0);
}

#[test]
fn bad_parameters_are_refused() {
    for bad in [
        MapParams { resolution_m: 0.0, ..MapParams::default() },
        MapParams { prob_hit: 0.4, ..MapParams::default() },
        MapParams { clamp_min: 0.6, ..MapParams::default() },
        MapParams { max_range_m: f64::NAN, ..MapParams::default() },
        // Past the fixed-point log-odds' span.
        MapParams { clamp_max: 0.999_999_99, ..MapParams::default() },
        MapParams { prob_hit: 0.999_999_99, ..MapParams::default() },
    ] {
        assert!(OccupancyMap::new(bad).is_err());
    }
}

#[test]
fn one_ray_per_subvoxel_labels_like_every_ray_on_nearly_all_voxels() {
    // Depth-camera-like scans: a 160 x 120 grid of rays over 80 x 60 degrees onto a wall 3-4 m
    // away and the floor, from a few poses.
    let scan = |origin: Point3<f32>, yaw: f32| -> Vec<Point3<f32>> {
        let mut out = Vec::new();
        for v in 0..120 {
            for u in 0..160 {
                let (az, el) = (yaw + (u as f32 / 159.0 - 0.5) * 1.4, (v as f32 / 119.0 - 0.5) * 1.05);
                let d = Vector3::new(az.cos() * el.cos(), az.sin() * el.cos(), el.sin());
                let to_wall = (4.0 - origin.x) / d.x.max(1e-3);
                let to_floor = if d.z < 0.0 { -origin.z / d.z } else { f32::INFINITY };
                out.push(origin + d * to_wall.min(to_floor));
            }
        }
        out
    };
    let build = |every_ray, merge_run_voxels| {
        let mut m = OccupancyMap::new(MapParams {
            resolution_m: 0.1,
            max_range_m: 8.0,
            every_ray,
            merge_run_voxels,
            ..MapParams::default()
        })
        .unwrap();
        for (o, yaw) in [(p(0.03, 0.07, 1.21), 0.1), (p(0.5, -0.4, 1.5), -0.3), (p(0.9, 0.6, 0.8), 0.4)] {
            m.insert_scan(&o, &scan(o, yaw));
        }
        m
    };
    let exact = build(true, 0);
    for (merge, at_least) in [(0, 0.999), (16, 0.998)] {
        let fast = build(false, merge);
        let (mut known, mut alike) = (0, 0);
        for (key, state) in exact.known() {
            known += 1;
            alike += usize::from(fast.state(&key) == state);
        }
        assert!(known > 10_000, "{known}");
        assert!(alike as f64 / known as f64 >= at_least, "merge {merge}: {alike} of {known}");
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

    /// The readers' fuzz property (`uav_fuzz::read_bt`, `read_pcd`), sampled on every test run:
    /// arbitrary bytes and corrupted files are maps or errors, never panics.
    #[test]
    fn readers_never_panic(data in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600), at in 0usize..4096, byte in proptest::prelude::any::<u8>()) {
        let _ = bt::read(&mut data.as_slice(), &MapParams::default());
        let _ = pcd::read(&mut data.as_slice());
        let mut m = map(0.1, 3.0);
        let scans = random_scans(9, 2);
        for (origin, points) in &scans {
            m.insert_scan(origin, points);
        }
        let mut file = Vec::new();
        bt::write(&m, &mut file).unwrap();
        let i = at % file.len();
        file[i] = byte;
        if let Ok(back) = bt::read(&mut file.as_slice(), &MapParams::default()) {
            let mut again = Vec::new();
            bt::write(&back, &mut again).unwrap();
            proptest::prop_assert_eq!(bt::read(&mut again.as_slice(), &MapParams::default()).unwrap().checksum(), back.checksum());
        }
        let scan = pcd::Scan { world_from_sensor: Isometry3::identity(), points: scans[0].1.clone(), width: None };
        let mut file = Vec::new();
        pcd::write(&scan, &mut file).unwrap();
        let i = at % file.len();
        file[i] = byte;
        let _ = pcd::read(&mut file.as_slice());
    }
}

#[test]
fn every_block_counts_its_occupied_voxels() {
    let mut m = map(0.1, 3.0);
    let mut mirror = map(0.1, 3.0);
    for (origin, points) in random_scans(13, 15) {
        mirror.apply_delta(&m.insert_scan(&origin, &points)).unwrap();
    }
    let mut bytes = Vec::new();
    bt::write(&m, &mut bytes).unwrap();
    let read = bt::read(&mut bytes.as_slice(), m.params()).unwrap();
    for map in [&m, &mirror, &read] {
        for (_, block) in map.blocks.iter() {
            let n = block.log_odds.iter().filter(|&&lo| map.rule.classify(lo) == Occupancy::Occupied).count();
            assert_eq!(usize::from(block.occupied), n);
        }
    }
}

#[test]
fn an_image_whose_width_does_not_divide_its_points_is_inserted_as_points() {
    let origin = p(0.05, 0.05, 0.05);
    let points = [p(1.05, 0.05, 0.05), p(f32::NAN, f32::NAN, f32::NAN), p(2.05, 0.35, 0.05)];
    let mut scan = OccupancyMap::new(MapParams::default()).unwrap();
    scan.insert_scan(&origin, &points);
    for width in [0, 2, 4] {
        let mut image = OccupancyMap::new(MapParams::default()).unwrap();
        image.insert_image(&origin, &points, width);
        assert_eq!(image.checksum(), scan.checksum(), "width {width}");
    }
    // One column: every pixel is on the border, and its ray walks to the origin.
    let mut column = OccupancyMap::new(MapParams::default()).unwrap();
    column.insert_image(&origin, &points, 1);
    assert_eq!(column.state(&[1, 0, 0]), Occupancy::Free);
    assert_eq!(column.state(&[20, 3, 0]), Occupancy::Occupied);
}
