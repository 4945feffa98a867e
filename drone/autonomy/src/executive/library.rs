//! The long-term memory: task descriptions read from a TOML file (`config/missions/*.toml`).
//!
//! A task is abstract (it lists `subtasks`) or concrete (it names a `behaviour`). A task with a
//! `param` is instantiated once per item of that parameter's source: `WP` (the exploration points,
//! known at the start) or `DMG` (inspection targets, allocated at run time as perception raises
//! them). Conditions are binary state variables `NAME.property`; inside an instance, a variable
//! named after the parameter is bound to the item (`WP.reached` in `flyto(WP[3])` is
//! `WP[3].reached`).

use std::collections::BTreeMap;

use serde::Deserialize;

/// The primitives of the behaviour-based system a concrete task can be bound to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Behaviour {
    /// Arm and climb to the mission height.
    Takeoff,
    /// Fly an obstacle-free path to the item's point, heading along the path.
    FlyTo,
    /// Turn a full circle in place, so the cameras see all around (markers beside the route).
    LookAround,
    /// Fly to the target's approach viewpoint and face the marker (the paper's first trajectory).
    Approach,
    /// Fly the square of four viewpoints with the heading locked on the marker, capturing at each
    /// (the second trajectory).
    InspectSquare,
    /// Hold where the drone is for a while.
    Hover,
    /// Land where the drone is.
    Land,
}

impl Behaviour {
    /// The name used in task files and in the executive state.
    pub fn name(self) -> &'static str {
        match self {
            Self::Takeoff => "takeoff",
            Self::FlyTo => "fly_to",
            Self::LookAround => "look_around",
            Self::Approach => "approach",
            Self::InspectSquare => "inspect_square",
            Self::Hover => "hover",
            Self::Land => "land",
        }
    }
}

/// Where the items of a parameter come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The world's exploration points, all allocated at the start.
    ExplorationPoints,
    /// Inspection targets, allocated when perception raises one.
    Targets,
}

/// The sources of a node's emphasis (attentional regulation): every weight multiplies one term,
/// and the emphasis is their sum.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EmphasisSpec {
    /// Constant part.
    pub base: f64,
    /// Weight of target proximity, `scale / (scale + distance)`: 1 at the target, 0.5 at `scale`.
    pub proximity: f64,
    /// Distance at which proximity counts half, m.
    pub proximity_scale_m: f64,
    /// Weight of progress: the fraction of the enclosing instance's subtasks accomplished (nearly
    /// accomplished activities win).
    pub progress: f64,
    /// Weight of battery depletion, `1 - charge` (a landing grows urgent as the battery drains).
    pub battery: f64,
    /// Weight of the item's priority (a damage class's importance, from the mission file).
    pub priority: f64,
}

impl Default for EmphasisSpec {
    fn default() -> Self {
        Self { base: 0.0, proximity: 0.0, proximity_scale_m: 5.0, progress: 0.0, battery: 0.0, priority: 0.0 }
    }
}

/// One task description.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Subtasks of an abstract task, by name.
    #[serde(default)]
    pub subtasks: Vec<String>,
    /// The primitive of a concrete task.
    pub behaviour: Option<Behaviour>,
    /// The parameter this task is instantiated over.
    pub param: Option<String>,
    /// Conditions that must hold for the node to be active.
    #[serde(default)]
    pub pre: Vec<String>,
    /// Conditions that hold once the node is accomplished: a concrete node's behaviour makes them
    /// true when it succeeds; an abstract node's are set when all its subtasks are done.
    #[serde(default)]
    pub post: Vec<String>,
    /// A running node of this task may be preempted by a more emphasised one.
    #[serde(default)]
    pub interruptible: bool,
    /// Emphasis; a task without one takes its nearest ancestor's (or zero).
    pub emphasis: Option<EmphasisSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    name: String,
    root: String,
    #[serde(default)]
    params: BTreeMap<String, Source>,
    /// A running node is preempted only by one more emphasised by this much.
    #[serde(default = "default_margin")]
    switch_margin: f64,
    /// Failed attempts of a concrete node before it fails for good.
    #[serde(default = "default_retries")]
    max_retries: u32,
    /// A failed node is tried again no sooner than this, s (the map grows meanwhile).
    #[serde(default = "default_retry_delay")]
    retry_delay_s: f64,
    task: BTreeMap<String, TaskSpec>,
    #[serde(default)]
    inspection: toml::Table,
    #[serde(default)]
    flight: toml::Table,
}

fn default_margin() -> f64 {
    0.1
}

fn default_retries() -> u32 {
    2
}

fn default_retry_delay() -> f64 {
    5.0
}

/// A bad task file: where and why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{origin}:{line}: {reason}")]
pub struct LibraryError {
    /// The file (or what the text came from).
    pub origin: String,
    /// 1-based line of the problem.
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

/// The long-term memory: every task description of a mission.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskLibrary {
    /// Mission name.
    pub name: String,
    /// The task allocated at the start.
    pub root: String,
    /// Parameters and where their items come from.
    pub params: BTreeMap<String, Source>,
    /// Preemption hysteresis on emphasis.
    pub switch_margin: f64,
    /// Failed attempts of a concrete node before it fails for good.
    pub max_retries: u32,
    /// A failed node is tried again no sooner than this, s.
    pub retry_delay_s: f64,
    /// The tasks by name.
    pub tasks: BTreeMap<String, TaskSpec>,
    /// The mission's `[inspection]` settings, for the host to read (standoff, square side...).
    pub inspection: toml::Table,
    /// The mission's `[flight]` settings, for the host to read (height, cruise speed...).
    pub flight: toml::Table,
}

/// 1-based line of the first occurrence of `needle` in `text` (1 if absent).
fn line_of(text: &str, needle: &str) -> usize {
    text.find(needle).map_or(1, |at| text[..at].matches('\n').count() + 1)
}

impl TaskLibrary {
    /// Parses and checks a task file; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, LibraryError> {
        let fail = |line, reason: String| LibraryError { origin: origin.to_string(), line, reason };
        let file: File = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(1, |s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            fail(line, e.message().to_string())
        })?;
        let library = Self {
            name: file.name,
            root: file.root,
            params: file.params,
            switch_margin: file.switch_margin,
            max_retries: file.max_retries,
            retry_delay_s: file.retry_delay_s,
            tasks: file.task,
            inspection: file.inspection,
            flight: file.flight,
        };
        library.check().map_err(|(needle, reason)| fail(line_of(text, &needle), reason))?;
        Ok(library)
    }

    /// Every reference resolves, every task is abstract or concrete, and the tree has no cycle.
    fn check(&self) -> Result<(), (String, String)> {
        if !self.tasks.contains_key(&self.root) {
            return Err(("root".into(), format!("the root task `{}` is not defined", self.root)));
        }
        for (name, task) in &self.tasks {
            let at = format!("[task.{name}]");
            match (task.subtasks.is_empty(), task.behaviour) {
                (true, None) => {
                    return Err((at, format!("task `{name}` has neither subtasks nor a behaviour")));
                }
                (false, Some(_)) => {
                    return Err((at, format!("task `{name}` has both subtasks and a behaviour: pick one")));
                }
                _ => {}
            }
            for sub in &task.subtasks {
                if !self.tasks.contains_key(sub) {
                    return Err((at, format!("task `{name}` lists the unknown subtask `{sub}`")));
                }
            }
            if let Some(param) = &task.param
                && !self.params.contains_key(param)
            {
                return Err((
                    at,
                    format!("task `{name}` has the parameter `{param}`, not declared in [params]"),
                ));
            }
            for condition in task.pre.iter().chain(&task.post) {
                let parts: Vec<&str> = condition.split('.').collect();
                if parts.len() != 2 || parts.iter().any(|p| p.is_empty() || !p.chars().all(valid_char)) {
                    return Err((
                        at,
                        format!("task `{name}`: condition `{condition}` is not of the form NAME.property"),
                    ));
                }
            }
            if let Some(e) = task.emphasis
                && (e.proximity_scale_m.is_nan() || e.proximity_scale_m <= 0.0)
            {
                return Err((at, format!("task `{name}`: proximity_scale_m must be positive")));
            }
        }
        if self.switch_margin.is_nan() || self.switch_margin < 0.0 {
            return Err(("switch_margin".into(), "switch_margin must be zero or more".into()));
        }
        if !(0.0..=3600.0).contains(&self.retry_delay_s) {
            return Err(("retry_delay_s".into(), "retry_delay_s must be within 0..=3600".into()));
        }
        // No task may contain itself, and the tree it expands to is bounded.
        let mut sizes = BTreeMap::new();
        let (instances, depth) = self.expanded(&self.root, &mut Vec::new(), &mut sizes)?;
        if instances > MAX_INSTANCES || depth > MAX_DEPTH {
            return Err((
                format!("[task.{}]", self.root),
                format!(
                    "the mission expands to {instances} task instances, {depth} deep: at most {MAX_INSTANCES} and {MAX_DEPTH} (do tasks list each other more than once?)"
                ),
            ));
        }
        Ok(())
    }

    /// The size of the tree `name` expands to (instances, depth, saturating), each task's
    /// computed once: a walk of the expanded tree itself would take 2^40 steps for 40 tasks that
    /// each list the next twice. `path` is the walk's current branch, for the cycle it finds.
    fn expanded<'a>(
        &'a self,
        name: &'a str,
        path: &mut Vec<&'a str>,
        sizes: &mut BTreeMap<&'a str, (u64, usize)>,
    ) -> Result<(u64, usize), (String, String)> {
        if let Some(&size) = sizes.get(name) {
            return Ok(size);
        }
        if path.contains(&name) {
            return Err((
                format!("[task.{name}]"),
                format!("task `{name}` contains itself: {} > {name}", path.join(" > ")),
            ));
        }
        path.push(name);
        let (mut instances, mut depth) = (1u64, 1usize);
        for sub in &self.tasks[name].subtasks {
            let (n, d) = self.expanded(sub, path, sizes)?;
            instances = instances.saturating_add(n);
            depth = depth.max(d.saturating_add(1));
        }
        path.pop();
        sizes.insert(name, (instances, depth));
        Ok((instances, depth))
    }
}

/// Most task instances a mission may expand to (each a node of the executive's tree).
pub const MAX_INSTANCES: u64 = 10_000;
/// Deepest a mission's task tree may be.
pub const MAX_DEPTH: usize = 32;

fn valid_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}
