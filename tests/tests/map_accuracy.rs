//! The occupancy map against the simulator's ground truth after the plant route: the surfaces the
//! camera saw are occupied, and the free space it saw is not. The map's range is 5 m, where the
//! D435-like depth noise (0.002 z^2) stays under 5 cm.

use std::collections::HashSet;

use uav_autonomy::map::{MapParams, Occupancy, OccupancyMap, VoxelKey};
use uav_e2e::plant_scans::{plant, scans, scans_with, surface_distance};
use uav_sim::camera::DepthModel;

#[test]
fn the_plant_route_maps_seen_surfaces_occupied_and_free_space_free() {
    let world = plant();
    let (res, range_m) = (0.1, 5.0);
    let mut map =
        OccupancyMap::new(MapParams { resolution_m: res, max_range_m: range_m, ..MapParams::default() })
            .unwrap();
    for scan in scans(100, 3) {
        scan.insert_into(&mut map);
    }
    // The camera's observed surface: the voxels its noise-free depth lands in along the same route,
    // within the map's range. Being known is not enough: a tank top above the 1.5 m camera, or a
    // face turned away from the route, is never seen, yet rays passing beside it make the voxels
    // over its outer sliver known and free (counting every known voxel within res/2 of a box
    // surface, such faces pulled the figure down to 92%).
    let mut seen: HashSet<VoxelKey> = HashSet::new();
    for scan in scans_with(100, 3, &DepthModel { noise_per_m: 0.0, ..DepthModel::default() }) {
        let (origin, points) = scan.in_world();
        let in_range = points.iter().filter(|p| f64::from((*p - origin).norm()) <= range_m);
        seen.extend(in_range.filter_map(|p| map.grid().key(p)));
    }
    let (mut boxes, mut boxes_occupied, mut hall, mut hall_occupied) = (0u64, 0u64, 0u64, 0u64);
    for key in &seen {
        let c = map.grid().centre(key);
        let occupied = u64::from(map.state(key) == Occupancy::Occupied);
        // A seen voxel holds a surface point, so its centre is within res * sqrt(3) / 2 of one.
        let to_box = world.boxes.iter().map(|b| b.signed_distance(&c).abs()).fold(f64::INFINITY, f64::min);
        if to_box <= res * 3f64.sqrt() / 2.0 {
            boxes += 1;
            boxes_occupied += occupied;
        } else {
            hall += 1;
            hall_occupied += occupied;
        }
    }
    let (mut far, mut far_occupied) = (0u64, 0u64);
    // Depth noise grows as 0.002 z^2: up to 0.05 m at the 5 m range; "far" leaves a 0.15 m margin.
    let far_m = res * 3f64.sqrt() / 2.0 + 0.15;
    for (key, state) in map.known() {
        if surface_distance(&world, &map.grid().centre(&key)) > far_m {
            far += 1;
            far_occupied += u64::from(state == Occupancy::Occupied);
        }
    }
    let box_seen = boxes_occupied as f64 / boxes as f64;
    let hall_seen = hall_occupied as f64 / hall as f64;
    let wrong = far_occupied as f64 / far as f64;
    eprintln!(
        "seen box-surface voxels: {boxes}, occupied {:.2}%; seen floor and hall walls: {hall}, occupied {:.2}%; \
         free space: {far}, occupied {:.3}%",
        box_seen * 100.0,
        hall_seen * 100.0,
        wrong * 100.0
    );
    assert!(boxes > 5_000 && hall > 5_000 && far > 100_000, "{boxes} box, {hall} hall, {far} free voxels");
    assert!(box_seen >= 0.95, "{:.2}% of the seen box-surface voxels occupied", box_seen * 100.0);
    assert!(hall_seen >= 0.95, "{:.2}% of the seen hall-surface voxels occupied", hall_seen * 100.0);
    assert!(wrong < 0.005, "{:.3}% of known free space occupied", wrong * 100.0);
}

/// The guard of organized scans (`OccupancyMap::insert_image`): the rays beside silhouettes, holes
/// and the image's border walk on until their neighbours surround them, so on the same short run
/// the map loses fewer of the voxels that walking every ray to the origin frees.
#[test]
fn image_scans_lose_fewer_voxels_than_the_same_points_unorganized() {
    // The same run for both.
    let run = MapParams::default().image_merge_run_voxels;
    let params = MapParams { merge_run_voxels: run, image_merge_run_voxels: run, ..MapParams::default() };
    let full = MapParams { merge_run_voxels: 0, ..params.clone() };
    let (mut exact, mut image, mut unorganized) = (
        OccupancyMap::new(full).unwrap(),
        OccupancyMap::new(params.clone()).unwrap(),
        OccupancyMap::new(params).unwrap(),
    );
    for scan in scans(40, 5) {
        let (origin, points) = scan.in_world();
        exact.insert_scan(&origin, &points);
        image.insert_image(&origin, &points, scan.width.expect("rendered scans are images"));
        let valid: Vec<_> = points.iter().copied().filter(|p| !p.x.is_nan()).collect();
        unorganized.insert_scan(&origin, &valid);
    }
    let lost = |map: &OccupancyMap| exact.known().filter(|(k, _)| map.state(k) == Occupancy::Unknown).count();
    let (lost_image, lost_unorganized) = (lost(&image), lost(&unorganized));
    let known = exact.known().count();
    eprintln!("of {known} voxels: {lost_image} lost as images, {lost_unorganized} unorganized");
    assert!(known > 100_000, "{known}");
    assert!(lost_image * 4 < lost_unorganized, "{lost_image} lost as images, {lost_unorganized} unorganized");
}
