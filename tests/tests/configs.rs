//! Every file in `config/` parses and validates with the type its binary uses.

use std::path::Path;

use uav_autonomy::world::World;
use uav_protocol::config::{load_validated, source_config_dir, zenoh_config};

fn check(path: &Path) -> Result<(), String> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
    let ext = path.extension().and_then(|x| x.to_str()).unwrap_or_default();
    let parent = path.parent().and_then(|p| p.file_name()).and_then(|n| n.to_str()).unwrap_or_default();
    let e = |e: &dyn std::fmt::Display| e.to_string();
    match (parent, name) {
        (_, "drone.toml") => {
            load_validated::<uav_drone::config::RawDroneConfig>(Some(path)).map(drop).map_err(|x| e(&x))
        }
        (_, "sim.toml") => {
            load_validated::<uav_sim::config::RawSimConfig>(Some(path)).map(drop).map_err(|x| e(&x))
        }
        (_, "ground.toml") => {
            load_validated::<uav_ground::config::RawGroundConfig>(Some(path)).map(drop).map_err(|x| e(&x))
        }
        ("worlds", _) if ext == "json" => World::load(path).map(drop).map_err(|x| e(&x)),
        ("faults", _) if ext == "toml" => {
            load_validated::<uav_sim::faults::RawFaults>(Some(path)).map(drop).map_err(|x| e(&x))
        }
        ("missions", _) if ext == "toml" => {
            let text = std::fs::read_to_string(path).map_err(|x| e(&x))?;
            uav_autonomy::executive::Mission::parse(&text, &path.display().to_string())
                .map(drop)
                .map_err(|e| e.to_string())
        }
        ("zenoh", _) if ext == "json5" => {
            zenoh_config(Some(path), &[], &[], &uav_protocol::security::Transport::Insecure)
                .map(drop)
                .map_err(|x| e(&x))
        }
        ("foxglove", "layout.json") => foxglove_layout(path),
        _ => Err(format!("no parser knows {}: add one here", path.display())),
    }
}

/// A Foxglove layout: JSON with its panels' configs and a panel tree that places exactly those
/// (which topics they name is checked against a recording in tests/conformance/test_foxglove.py).
fn foxglove_layout(path: &Path) -> Result<(), String> {
    fn leaves(node: &serde_json::Value, out: &mut Vec<String>) -> Result<(), String> {
        match node {
            serde_json::Value::String(id) => out.push(id.clone()),
            serde_json::Value::Object(split) => {
                for side in ["first", "second"] {
                    leaves(split.get(side).ok_or(format!("a split without `{side}`"))?, out)?;
                }
            }
            other => return Err(format!("a layout node that is neither a panel id nor a split: {other}")),
        }
        Ok(())
    }
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let layout: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let configured = layout["configById"].as_object().ok_or("no `configById`")?;
    let mut placed = Vec::new();
    leaves(&layout["layout"], &mut placed)?;
    placed.sort();
    let mut ids: Vec<String> = configured.keys().cloned().collect();
    ids.sort();
    if placed != ids {
        return Err(format!("panels placed {placed:?}, configured {ids:?}"));
    }
    Ok(())
}

#[test]
fn every_file_in_config_parses() {
    let root = source_config_dir().unwrap();
    let mut stack = vec![root];
    let mut checked = 0;
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                check(&path).unwrap_or_else(|err| panic!("{}: {err}", path.display()));
                checked += 1;
            }
        }
    }
    assert!(checked >= 12, "only {checked} files found");
}

#[test]
fn shipped_worlds_match_the_shared_scenarios() {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/worlds");
    if !shared.is_dir() {
        eprintln!("skipped: ../shared/worlds is not beside the clone");
        return;
    }
    for name in ["plant_20x10.json", "arena_5x5.json"] {
        let ours = World::load(&source_config_dir().unwrap().join("worlds").join(name)).unwrap();
        let theirs = World::load(&shared.join(name)).unwrap();
        assert_eq!(ours, theirs, "{name} differs from the shared scenario");
    }
}
