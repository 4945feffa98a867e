//! A mission file as the drone runs it and the ground reports it: the executive's task library plus
//! the file's `[inspection]` and `[flight]` settings. A `start` with no file runs the built-in one
//! (`config/missions/explore_inspect.toml`).

use std::collections::BTreeMap;

use super::TaskLibrary;
use super::library::LibraryError;
use crate::inspection::viewpoints::ViewpointParams;
use serde::Deserialize;

/// The mission `start` runs when it is sent no file.
pub const DEFAULT_MISSION: &str = include_str!("../../../../config/missions/explore_inspect.toml");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Inspection {
    standoff_m: f64,
    square_side_m: f64,
    min_standoff_m: f64,
    min_square_side_m: f64,
    settle_s: f64,
    max_elevation_deg: f64,
    priority: BTreeMap<String, f64>,
    marker_side_m: Option<f64>,
    marker_sides_m: BTreeMap<String, f64>,
    corners: Corners,
}

impl Default for Inspection {
    fn default() -> Self {
        // The viewpoint defaults have one home: `ViewpointParams`.
        let v = ViewpointParams::default();
        Self {
            standoff_m: v.standoff_m,
            square_side_m: v.square_side_m,
            min_standoff_m: v.min_standoff_m,
            min_square_side_m: v.min_square_side_m,
            settle_s: 1.0,
            max_elevation_deg: v.max_elevation_deg,
            priority: BTreeMap::new(),
            marker_side_m: None,
            marker_sides_m: BTreeMap::new(),
            corners: Corners::Pass,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct Flight {
    height_m: f64,
    cruise_m_s: f64,
    land_battery: f64,
    idle_limit_s: f64,
    look_heights_m: Vec<f64>,
}

impl Default for Flight {
    fn default() -> Self {
        Self {
            height_m: 1.5,
            cruise_m_s: 0.5,
            land_battery: 0.15,
            idle_limit_s: 60.0,
            look_heights_m: vec![0.0],
        }
    }
}

/// A checked mission.
#[derive(Debug, Clone)]
pub struct Mission {
    /// The executive's long-term memory.
    pub library: TaskLibrary,
    /// Where the inspection viewpoints go (eqs. 3-4).
    pub viewpoints: ViewpointParams,
    /// Hold this long at a viewpoint before the capture, s (at the square's corners only when
    /// they are `Corners::Stop`).
    pub settle_s: f64,
    /// How the square takes its corners.
    pub corners: Corners,
    /// Priority of each marker id (the `priority` emphasis source); 0 if absent.
    pub priority: BTreeMap<u32, f64>,
    /// The printed marker sides the operator states.
    pub marker_sides: StatedSides,
    /// Take-off height, m.
    pub height_m: f64,
    /// Cruise speed, m/s.
    pub cruise_m_s: f64,
    /// Below this charge (0..1) the mission ends with a landing.
    pub land_battery: f64,
    /// With nothing to run for this long the mission fails, s.
    pub idle_limit_s: f64,
    /// The look-around turns a full circle at each of these heights relative to the point, m.
    pub look_heights_m: Vec<f64>,
}

/// How the inspection square takes its corners.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Corners {
    /// One trajectory through the four corners, a capture at each as the drone passes it.
    Pass,
    /// A leg to each corner, stopping and settling (`settle_s`) there for the capture.
    Stop,
}

/// Printed marker sides the operator states in the mission file (`[inspection] marker_side_m`
/// for every marker, `[inspection.marker_sides_m]` per id): perception places a stated marker by
/// its stated side and measures the others with the depth camera.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StatedSides {
    /// The side of every marker not listed by id, m.
    pub all_m: Option<f64>,
    /// Sides by marker id, m.
    pub by_id_m: BTreeMap<u32, f64>,
}

impl StatedSides {
    /// The stated side of marker `id`, if the mission states one, m.
    pub fn of(&self, id: u32) -> Option<f64> {
        self.by_id_m.get(&id).copied().or(self.all_m)
    }
}

/// Why a mission file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MissionError {
    /// The task file: its TOML, its tasks or its sections' fields.
    #[error(transparent)]
    Library(#[from] LibraryError),
    /// A setting out of its range or malformed.
    #[error("{origin}: {reason}")]
    Setting {
        /// The file (or what the text came from).
        origin: String,
        /// The setting, as `section.key` (`inspection.standoff_m`).
        key: String,
        /// What is wrong, naming the setting.
        reason: String,
    },
}

fn range(origin: &str, key: &str, v: f64, lo: f64, hi: f64) -> Result<f64, MissionError> {
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(setting(origin, key, format!("{key} = {v} is outside {lo}..={hi}")))
    }
}

fn setting(origin: &str, key: &str, reason: String) -> MissionError {
    MissionError::Setting { origin: origin.to_string(), key: key.to_string(), reason }
}

impl Mission {
    /// Parses a mission file's text; `origin` names it in errors.
    ///
    /// ```
    /// use uav_autonomy::executive::{DEFAULT_MISSION, Mission, MissionError};
    ///
    /// let mission = Mission::parse(DEFAULT_MISSION, "built-in").unwrap();
    /// assert_eq!((mission.viewpoints.standoff_m, mission.height_m), (2.0, 1.5));
    /// let far = DEFAULT_MISSION.replace("standoff_m = 2.0", "standoff_m = 40.0");
    /// let e = Mission::parse(&far, "far.toml").unwrap_err();
    /// assert!(matches!(&e, MissionError::Setting { key, .. } if key == "inspection.standoff_m"));
    /// assert_eq!(e.to_string(), "far.toml: inspection.standoff_m = 40 is outside 0.3..=10");
    /// ```
    pub fn parse(text: &str, origin: &str) -> Result<Self, MissionError> {
        let library = TaskLibrary::parse(text, origin)?;
        let section = |name: &str, e: toml::de::Error| setting(origin, name, format!("[{name}]: {e}"));
        let inspection: Inspection =
            library.inspection.clone().try_into().map_err(|e| section("inspection", e))?;
        let flight: Flight = library.flight.clone().try_into().map_err(|e| section("flight", e))?;
        let check = |key: &str, v, lo, hi| range(origin, key, v, lo, hi);
        let standoff_m = check("inspection.standoff_m", inspection.standoff_m, 0.3, 10.0)?;
        let square_side_m = check("inspection.square_side_m", inspection.square_side_m, 0.1, 5.0)?;
        let viewpoints = ViewpointParams {
            standoff_m,
            square_side_m,
            min_standoff_m: check("inspection.min_standoff_m", inspection.min_standoff_m, 0.3, standoff_m)?,
            min_square_side_m: check(
                "inspection.min_square_side_m",
                inspection.min_square_side_m,
                0.0,
                square_side_m,
            )?,
            max_elevation_deg: check(
                "inspection.max_elevation_deg",
                inspection.max_elevation_deg,
                1.0,
                89.0,
            )?,
            ..ViewpointParams::default()
        };
        let mut priority = BTreeMap::new();
        for (id, p) in inspection.priority {
            let key = "inspection.priority";
            let id: u32 = id
                .parse()
                .map_err(|_| setting(origin, key, format!("[{key}]: `{id}` is not a marker id")))?;
            if !p.is_finite() {
                return Err(setting(origin, key, format!("[{key}]: {id} = {p} is not finite")));
            }
            priority.insert(id, p);
        }
        let (lo, hi) = crate::inspection::size::STATED_SIDE_RANGE_M;
        let all_m = match inspection.marker_side_m {
            Some(side) => Some(check("inspection.marker_side_m", side, lo, hi)?),
            None => None,
        };
        let mut by_id_m = BTreeMap::new();
        for (id, side) in inspection.marker_sides_m {
            let key = "inspection.marker_sides_m";
            let n: u32 = id
                .parse()
                .map_err(|_| setting(origin, key, format!("[{key}]: `{id}` is not a marker id")))?;
            by_id_m.insert(n, check(&format!("inspection.marker_sides_m.{id}"), side, lo, hi)?);
        }
        Ok(Self {
            library,
            viewpoints,
            settle_s: check("inspection.settle_s", inspection.settle_s, 0.0, 10.0)?,
            corners: inspection.corners,
            priority,
            marker_sides: StatedSides { all_m, by_id_m },
            height_m: check("flight.height_m", flight.height_m, 0.3, 20.0)?,
            cruise_m_s: check("flight.cruise_m_s", flight.cruise_m_s, 0.05, 5.0)?,
            land_battery: check("flight.land_battery", flight.land_battery, 0.0, 0.9)?,
            idle_limit_s: check("flight.idle_limit_s", flight.idle_limit_s, 1.0, 3600.0)?,
            look_heights_m: match flight.look_heights_m.len() {
                1..=5 => flight
                    .look_heights_m
                    .iter()
                    .map(|&h| check("flight.look_heights_m", h, -5.0, 5.0))
                    .collect::<Result<_, _>>()?,
                n => {
                    let key = "flight.look_heights_m";
                    return Err(setting(origin, key, format!("{key} has {n} heights: give 1 to 5")));
                }
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_mission_is_the_papers() {
        let m = Mission::parse(DEFAULT_MISSION, "built-in").unwrap();
        assert_eq!((m.viewpoints.standoff_m, m.viewpoints.square_side_m), (2.0, 1.0));
        assert_eq!((m.height_m, m.cruise_m_s), (1.5, 0.5));
    }

    #[test]
    fn bad_settings_are_named() {
        let base = DEFAULT_MISSION.replace("standoff_m = 2.0", "standoff_m = 40.0");
        assert_ne!(base, DEFAULT_MISSION);
        let e = Mission::parse(&base, "m.toml").unwrap_err();
        assert!(matches!(&e, MissionError::Setting { key, .. } if key == "inspection.standoff_m"), "{e:?}");
        let e = e.to_string();
        assert!(e.contains("inspection.standoff_m = 40"), "{e}");
        let typo = DEFAULT_MISSION.replace("cruise_m_s = 0.5", "cruise = 0.5");
        assert_ne!(typo, DEFAULT_MISSION);
        let e = Mission::parse(&typo, "m.toml").unwrap_err().to_string();
        assert!(e.contains("[flight]") && e.contains("cruise"), "{e}");
    }

    #[test]
    fn marker_sides_are_stated_for_all_and_by_id() {
        let m = Mission::parse(DEFAULT_MISSION, "built-in").unwrap();
        assert_eq!(m.marker_sides, StatedSides::default(), "the built-in mission measures every marker");
        let stated = DEFAULT_MISSION.replace(
            "[inspection]",
            "[inspection.marker_sides_m]\n\"7\" = 0.15\n\n[inspection]\nmarker_side_m = 0.1",
        );
        let m = Mission::parse(&stated, "m.toml").unwrap();
        assert_eq!((m.marker_sides.of(7), m.marker_sides.of(1)), (Some(0.15), Some(0.1)));
        let typo = stated.replace("marker_side_m = 0.1", "marker_side_m = 10.5");
        let e = Mission::parse(&typo, "m.toml").unwrap_err().to_string();
        assert!(e.contains("inspection.marker_side_m = 10.5"), "{e}");
        let bad_id = stated.replace("\"7\" = 0.15", "\"seven\" = 0.15");
        let e = Mission::parse(&bad_id, "m.toml").unwrap_err().to_string();
        assert!(e.contains("`seven` is not a marker id"), "{e}");
    }
}
