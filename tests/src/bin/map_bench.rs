//! `map-bench`: our occupancy map against OctoMap on the identical scans, in one run.
//!
//! Renders depth frames of the plant along its exploration route (the simulator's D435-like
//! camera), writes them as PCD scans, inserts them into our map (the same path as `uav-drone map
//! build`: PCD read, placed by VIEWPOINT) and, given the OctoMap reference (`scripts/octomap-ref.sh`),
//! runs OctoMap on the same files. Prints insertion throughput, per-frame time, memory and lookups
//! for both, and the share of voxels both classify alike (OctoMap reads our `.bt` with its own
//! reader to compare). With `--callgrind`, both insertions also run under valgrind's callgrind for
//! instructions per point, a figure that does not move with machine load.
//!
//! Usage: `cargo run --release -p uav-e2e --bin map-bench -- [--frames 200] [--res 0.1]...
//! [--max-range 8] [--merge-run 7] [--octomap BIN] [--callgrind] [--dir out/map-bench]` (or `scripts/map-bench.sh`).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, bail};
use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use uav_autonomy::map::{MapParams, OccupancyMap, bt, pcd};
use uav_protocol::clock::Stopwatch;

/// A scan placed in the world: the sensor origin and the points.
/// A scan's origin and points in the world, and its image width (the scans are organized).
type WorldScan = (Point3<f32>, Vec<Point3<f32>>, Option<usize>);

fn insert(map: &mut OccupancyMap, (origin, points, width): &WorldScan) {
    match width {
        Some(width) => map.insert_image(origin, points, *width),
        None => map.insert_scan(origin, points),
    };
}

const USAGE: &str = "usage: map-bench [--frames 200] [--res 0.1]... [--max-range 8] [--merge-run 7] \
                     [--octomap BIN] [--callgrind] [--dir out/map-bench]";

struct Args {
    frames: usize,
    resolutions: Vec<f64>,
    octomap: Option<PathBuf>,
    callgrind: bool,
    /// Rays longer than this insert no hit, m (both maps).
    max_range_m: f64,
    /// `MapParams::image_merge_run_voxels` (the scans are images).
    merge_run_voxels: u32,
    dir: PathBuf,
    /// Internal: only insert every this many-th frame (the callgrind run, on the files OctoMap is
    /// given).
    insert_only: Option<usize>,
}

fn args() -> anyhow::Result<Args> {
    let mut a = Args {
        frames: 200,
        resolutions: Vec::new(),
        octomap: None,
        callgrind: false,
        max_range_m: 8.0,
        merge_run_voxels: MapParams::default().image_merge_run_voxels,
        dir: "out/map-bench".into(),
        insert_only: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        let mut value = || it.next().with_context(|| format!("{arg} needs a value"));
        match arg.as_str() {
            "--frames" => a.frames = value()?.parse().context("--frames")?,
            "--res" => a.resolutions.push(value()?.parse().context("--res")?),
            "--octomap" => a.octomap = Some(value()?.into()),
            "--max-range" => a.max_range_m = value()?.parse().context("--max-range")?,
            "--merge-run" => a.merge_run_voxels = value()?.parse().context("--merge-run")?,
            "--dir" => a.dir = value()?.into(),
            "--callgrind" => a.callgrind = true,
            "--insert-only" => a.insert_only = Some(value()?.parse().context("--insert-only")?),
            other => return Err(uav_e2e::bench_args::not_a_flag(other, USAGE)),
        }
    }
    if a.resolutions.is_empty() {
        a.resolutions = vec![0.1, 0.05];
    }
    Ok(a)
}

fn scan_files(dir: &Path, frames: usize) -> anyhow::Result<Vec<PathBuf>> {
    // Organized scans (`images-`): the `scans-` of earlier versions dropped the pixels without
    // a reading.
    let scans_dir = dir.join(format!("images-{frames}"));
    let files: Vec<PathBuf> = (0..frames).map(|i| scans_dir.join(format!("{i:04}.pcd"))).collect();
    if files.iter().all(|f| f.exists()) {
        return Ok(files);
    }
    std::fs::create_dir_all(&scans_dir)?;
    eprintln!("rendering {frames} depth frames of the plant...");
    for (scan, path) in uav_e2e::plant_scans::scans(frames, 1).iter().zip(&files) {
        pcd::write(scan, &mut BufWriter::new(File::create(path)?))?;
    }
    Ok(files)
}

fn load(files: &[PathBuf]) -> anyhow::Result<Vec<WorldScan>> {
    files
        .iter()
        .map(|f| {
            let scan =
                pcd::read(&mut BufReader::new(File::open(f)?)).with_context(|| f.display().to_string())?;
            let (origin, points) = scan.in_world();
            Ok((origin, points, scan.width))
        })
        .collect()
}

fn params(a: &Args, res: f64) -> MapParams {
    MapParams {
        resolution_m: res,
        max_range_m: a.max_range_m,
        every_ray: std::env::var_os("MAP_BENCH_EVERY_RAY").is_some(),
        image_merge_run_voxels: a.merge_run_voxels,
        ..MapParams::default()
    }
}

fn key_values(text: &str) -> BTreeMap<String, String> {
    text.lines()
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect()
}

/// Runs `cmd` under callgrind and returns the instructions it collected.
fn callgrind(cmd: &Command, extra: &[&str]) -> anyhow::Result<u64> {
    let program = cmd.get_program().to_owned();
    let args: Vec<_> = cmd.get_args().map(std::ffi::OsStr::to_owned).collect();
    let out = Command::new("valgrind")
        .arg("--tool=callgrind")
        .arg("--callgrind-out-file=/dev/null")
        .args(extra)
        .arg(program)
        .args(args)
        .output()
        .context("valgrind (install it: apt-get install valgrind)")?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    let collected = stderr
        .lines()
        .find_map(|l| l.split("Collected :").nth(1))
        .and_then(|v| v.trim().parse().ok())
        .with_context(|| format!("no callgrind total in: {stderr}"))?;
    Ok(collected)
}

fn main() -> anyhow::Result<()> {
    let a = args()?;
    let files = scan_files(&a.dir, a.frames)?;
    let files: Vec<PathBuf> = files.into_iter().step_by(a.insert_only.unwrap_or(1).max(1)).collect();
    let scans = load(&files)?;
    // Pixels without a reading are no points (OctoMap's reader skips them too).
    let points: usize = scans.iter().map(|s| s.1.iter().filter(|p| !p.x.is_nan()).count()).sum();
    if a.insert_only.is_some() {
        for &res in &a.resolutions {
            let mut map = OccupancyMap::new(params(&a, res))?;
            for scan in &scans {
                insert(&mut map, scan);
            }
            println!("points={points} known={}", map.counts().0 + map.counts().1);
        }
        return Ok(());
    }
    println!("{} frames of 424x240 depth, {points} points, max range {} m", scans.len(), a.max_range_m);
    for &res in &a.resolutions {
        let mut map = OccupancyMap::new(params(&a, res))?;
        let mut frame_ms = Vec::with_capacity(scans.len());
        let start = Stopwatch::start();
        for scan in &scans {
            let t = Stopwatch::start();
            insert(&mut map, scan);
            frame_ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let secs = start.elapsed().as_secs_f64();
        frame_ms.sort_by(f64::total_cmp);
        let (lo, hi) = map.known_bounds().context("empty map")?;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let probes: Vec<Point3<f64>> = (0..1_000_000)
            .map(|_| {
                Point3::new(
                    rng.random_range(lo.x..hi.x),
                    rng.random_range(lo.y..hi.y),
                    rng.random_range(lo.z..hi.z),
                )
            })
            .collect();
        let t = Stopwatch::start();
        let occupied =
            probes.iter().filter(|p| map.state_at(p) == uav_autonomy::map::Occupancy::Occupied).count();
        let lookups_per_s = probes.len() as f64 / t.elapsed().as_secs_f64();
        let bt_path = a.dir.join(format!("ours-{res}.bt"));
        bt::write(&map, &mut BufWriter::new(File::create(&bt_path)?))?;
        let (free, occ) = map.counts();
        println!("\n== resolution {res} m");
        println!(
            "ours:    {:>6.2} M points/s, frame mean {:.2} ms (p50 {:.2}, max {:.2}), memory {:.1} MB, {:.1} M lookups/s, {free} free + {occ} occupied voxels ({occupied} occupied probes)",
            points as f64 / secs / 1e6,
            frame_ms.iter().sum::<f64>() / frame_ms.len() as f64,
            frame_ms[frame_ms.len() / 2],
            frame_ms[frame_ms.len() - 1],
            map.memory_bytes() as f64 / 1e6,
            lookups_per_s / 1e6,
        );
        let Some(octomap) = &a.octomap else { continue };
        let out = Command::new(octomap)
            .args(["--res", &res.to_string(), "--max-range", &a.max_range_m.to_string(), "--ours"])
            .arg(&bt_path)
            .args(&files)
            .output()
            .context("running the OctoMap reference")?;
        if !out.status.success() {
            bail!("octomap_ref failed: {}", String::from_utf8_lossy(&out.stderr));
        }
        let kv = key_values(&String::from_utf8_lossy(&out.stdout));
        let num = |k: &str| kv.get(k).and_then(|v| v.parse::<f64>().ok()).unwrap_or(f64::NAN);
        println!(
            "octomap: {:>6.2} M points/s, frame mean {:.2} ms, memory {:.1} MB, {:.1} M lookups/s",
            num("octomap_points_per_s") / 1e6,
            num("octomap_insert_s") * 1e3 / scans.len() as f64,
            num("octomap_memory_bytes") / 1e6,
            num("octomap_lookups_per_s") / 1e6,
        );
        println!(
            "ratio:   {:.1}x OctoMap's insertion throughput, {:.2}x its memory, {:.1}x its lookups",
            points as f64 / secs / num("octomap_points_per_s"),
            map.memory_bytes() as f64 / num("octomap_memory_bytes"),
            lookups_per_s / num("octomap_lookups_per_s"),
        );
        println!(
            "labels:  {:.4}% of {} voxels alike (OctoMap read our .bt: {} nodes); {} only in OctoMap, {} only in ours, {} flipped",
            num("agreement") * 100.0,
            kv.get("voxels_known_to_either").map_or("?", String::as_str),
            kv.get("ours_nodes").map_or("?", String::as_str),
            kv.get("voxels_only_octomap").map_or("?", String::as_str),
            kv.get("voxels_only_ours").map_or("?", String::as_str),
            kv.get("voxels_flipped").map_or("?", String::as_str),
        );
        if a.callgrind {
            // 20 frames spread over the route: valgrind is slow, and the route's start alone is
            // not typical of it.
            let stride = (scans.len() / 20).max(1);
            let cg_files: Vec<&PathBuf> = files.iter().step_by(stride).collect();
            let cg_frames = cg_files.len();
            let cg_points: usize = scans.iter().step_by(stride).map(|s| s.1.len()).sum();
            let mut ours = Command::new(std::env::current_exe()?);
            ours.args([
                "--insert-only",
                &stride.to_string(),
                "--frames",
                &a.frames.to_string(),
                "--res",
                &res.to_string(),
                "--max-range",
                &a.max_range_m.to_string(),
                "--merge-run",
                &a.merge_run_voxels.to_string(),
                "--dir",
            ])
            .arg(&a.dir);
            let ours_ir = callgrind(
                &ours,
                &["--collect-atstart=no", "--toggle-collect=uav_autonomy::map::OccupancyMap::insert_image"],
            )?;
            let mut theirs = Command::new(octomap);
            theirs
                .args([
                    "--res",
                    &res.to_string(),
                    "--max-range",
                    &a.max_range_m.to_string(),
                    "--lookups",
                    "0",
                ])
                .args(cg_files);
            let theirs_ir = callgrind(&theirs, &["--instr-atstart=no"])?;
            println!(
                "callgrind ({cg_frames} frames): ours {:.0} instructions/point, OctoMap {:.0}: {:.1}x fewer",
                ours_ir as f64 / cg_points as f64,
                theirs_ir as f64 / cg_points as f64,
                theirs_ir as f64 / ours_ir as f64,
            );
        }
    }
    Ok(())
}
