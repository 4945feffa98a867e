//! `uav-drone map build|info`: the occupancy map offline, from PCD scans to an OctoMap `.bt`.

use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use uav_autonomy::map::{MapParams, OccupancyMap, bt, pcd};

/// Builds a map from `scans` (inserted in order) and writes it to `out` as `.bt`. Returns the map.
pub fn build(params: MapParams, scans: &[PathBuf], out: &Path) -> anyhow::Result<OccupancyMap> {
    let mut map = OccupancyMap::new(params)?;
    if scans.is_empty() {
        anyhow::bail!("no scans given: pass one or more .pcd files");
    }
    for path in scans {
        let file = File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
        let scan = pcd::read(&mut BufReader::new(file)).with_context(|| format!("{}", path.display()))?;
        scan.insert_into(&mut map);
    }
    let file = File::create(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut w = BufWriter::new(file);
    bt::write(&map, &mut w)
        .and_then(|()| w.flush())
        .with_context(|| format!("{}: cannot write", out.display()))?;
    Ok(map)
}

/// Reads a `.bt` file.
pub fn read(path: &Path) -> anyhow::Result<OccupancyMap> {
    let file = File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    bt::read(&mut BufReader::new(file), &MapParams::default()).with_context(|| format!("{}", path.display()))
}

/// The summary `map info` prints.
pub fn info(map: &OccupancyMap) -> String {
    let (free, occupied) = map.counts();
    let voxel_m3 = map.resolution_m().powi(3);
    let s = format!(
        "resolution: {} m\nknown voxels: {} ({free} free, {occupied} occupied)\nfree volume: {:.3} m3\noccupied volume: {:.3} m3\n",
        map.resolution_m(),
        free + occupied,
        free as f64 * voxel_m3,
        occupied as f64 * voxel_m3,
    );
    let bounds = match map.known_bounds() {
        Some((lo, hi)) => format!(
            "bounds: [{:.2}, {:.2}, {:.2}] .. [{:.2}, {:.2}, {:.2}] m\n",
            lo.x, lo.y, lo.z, hi.x, hi.y, hi.z
        ),
        None => "bounds: none (empty map)\n".to_string(),
    };
    s + &bounds
}
