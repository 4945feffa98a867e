//! The working memory: the tree of allocated task nodes, the state variables, and the choice of the
//! one concrete node that runs (attentional regulation).

use std::collections::BTreeSet;

use nalgebra::Point3;

use super::library::{Behaviour, EmphasisSpec, Source, TaskLibrary};

/// `P.all_done` holds while every allocated instance over the parameter P is accomplished or
/// failed (for a landing that must wait for the inspections still to come).
pub const ALL_DONE: &str = "all_done";

/// Index of a node in the working memory.
pub type NodeId = usize;

/// One item a parametric task is instantiated for: an exploration point or an inspection target.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    /// The parameter (`WP`, `DMG`).
    pub param: String,
    /// Its index: the exploration point's, or the marker id.
    pub index: u32,
    /// Where the activity happens (the point, the approach viewpoint), world frame, m.
    pub anchor: Point3<f64>,
    /// Importance (a damage class's priority), for the `priority` emphasis source.
    pub priority: f64,
}

impl Item {
    /// `WP[3]`.
    pub fn label(&self) -> String {
        format!("{}[{}]", self.param, self.index)
    }
}

/// Where a node stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeState {
    /// Its pre-conditions (or an ancestor's) do not hold yet.
    Waiting,
    /// Active, its behaviour could run (an abstract node: active, not accomplished).
    Enabled,
    /// Its behaviour is running.
    Running,
    /// Enabled but a more emphasised activity runs; it runs later.
    Postponed,
    /// Its post-conditions hold.
    Accomplished,
    /// Given up (after the retries), with the reason.
    Failed,
}

impl NodeState {
    /// Accomplished or failed: it will not run again.
    pub fn closed(self) -> bool {
        matches!(self, Self::Accomplished | Self::Failed)
    }
}

/// One allocated task.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskNode {
    /// Its index.
    pub id: NodeId,
    /// Parent, `None` for the root.
    pub parent: Option<NodeId>,
    /// The task description's name.
    pub task: String,
    /// Display name: `flyto(WP[3])`.
    pub name: String,
    /// Allocated children, in order.
    pub children: Vec<NodeId>,
    /// The item bound to it (inherited from the instance it belongs to).
    pub item: Option<usize>,
    /// The bound behaviour (concrete nodes).
    pub behaviour: Option<Behaviour>,
    /// Where it stands.
    pub state: NodeState,
    /// Its emphasis at the last step (concrete, not closed nodes).
    pub emphasis: f64,
    /// Why it waits, was postponed or failed.
    pub reason: String,
    attempts: u32,
    /// Not tried again before this mission time, s.
    retry_at_s: f64,
}

/// What the executive knows of the drone at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Context {
    /// Position, world frame, m.
    pub position: Point3<f64>,
    /// Battery charge, 0..=1.
    pub battery: f64,
    /// Mission time, s (failed nodes wait `retry_delay_s` before their next attempt).
    pub now_s: f64,
}

/// A behaviour to run for a node.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// The node.
    pub node: NodeId,
    /// Its behaviour.
    pub behaviour: Behaviour,
    /// Its item, if it has one.
    pub item: Option<Item>,
}

/// What the host should do after a step.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Go on with the running behaviour.
    Continue,
    /// Run this (stopping the running behaviour first, if any: it was preempted).
    Start(Assignment),
    /// Nothing can run now (why); hold.
    Idle(String),
    /// The root is accomplished.
    Done,
}

/// How a behaviour ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// It succeeded: its node's post-conditions now hold.
    Done,
    /// It failed, with the reason (retried up to the library's `max_retries`).
    Failed(String),
}

/// The executive: long-term memory, working memory and attentional regulation. Deterministic: the
/// same calls give the same decisions.
#[derive(Debug, Clone)]
pub struct Executive {
    library: TaskLibrary,
    nodes: Vec<TaskNode>,
    items: Vec<Item>,
    vars: BTreeSet<String>,
    running: Option<NodeId>,
    /// Mission time of the last step, s.
    now_s: f64,
}

impl Executive {
    /// Allocates the root of `library` with one item per exploration point.
    pub fn new(library: TaskLibrary, exploration_points: &[Point3<f64>]) -> Self {
        let wp =
            library.params.iter().find(|(_, s)| **s == Source::ExplorationPoints).map(|(p, _)| p.clone());
        let items = wp.map_or_else(Vec::new, |param| {
            (0..exploration_points.len())
                .map(|i| Item {
                    param: param.clone(),
                    index: i as u32,
                    anchor: exploration_points[i],
                    priority: 0.0,
                })
                .collect()
        });
        let root = library.root.clone();
        let mut exec =
            Self { library, nodes: Vec::new(), items, vars: BTreeSet::new(), running: None, now_s: 0.0 };
        exec.allocate(None, &root, None);
        exec
    }

    /// The library it runs.
    pub fn library(&self) -> &TaskLibrary {
        &self.library
    }

    /// The working memory, in allocation order (the root first).
    pub fn nodes(&self) -> &[TaskNode] {
        &self.nodes
    }

    /// The node running now.
    pub fn running(&self) -> Option<NodeId> {
        self.running
    }

    /// The item with `param` and `index`.
    pub fn item(&self, param: &str, index: u32) -> Option<&Item> {
        self.items.iter().find(|i| i.param == param && i.index == index)
    }

    /// The item bound to `node`.
    pub fn item_of(&self, node: NodeId) -> Option<&Item> {
        self.nodes.get(node).and_then(|n| n.item).map(|i| &self.items[i])
    }

    /// True if the state variable holds.
    pub fn holds(&self, var: &str) -> bool {
        self.vars.contains(var)
    }

    /// Sets a state variable from outside (a perceptual behaviour, an operator).
    pub fn set(&mut self, var: &str) {
        self.vars.insert(var.to_string());
    }

    fn allocate(&mut self, parent: Option<NodeId>, task: &str, item: Option<usize>) -> NodeId {
        let id = self.nodes.len();
        let spec = self.library.tasks[task].clone();
        let name = match item {
            Some(i) => format!("{task}({})", self.items[i].label()),
            _ => task.to_string(),
        };
        self.nodes.push(TaskNode {
            id,
            parent,
            task: task.to_string(),
            name,
            children: Vec::new(),
            item,
            behaviour: spec.behaviour,
            state: NodeState::Waiting,
            emphasis: 0.0,
            reason: String::new(),
            attempts: 0,
            retry_at_s: f64::NEG_INFINITY,
        });
        if let Some(p) = parent {
            self.nodes[p].children.push(id);
        }
        let bound = item.map(|i| self.items[i].param.clone());
        for sub in &spec.subtasks {
            match &self.library.tasks[sub].param {
                // A subtask over another parameter: one instance per item known now.
                Some(param) if Some(param) != bound.as_ref() => {
                    let mine: Vec<usize> =
                        (0..self.items.len()).filter(|&i| &self.items[i].param == param).collect();
                    for i in mine {
                        self.allocate(Some(id), sub, Some(i));
                    }
                }
                _ => {
                    self.allocate(Some(id), sub, item);
                }
            }
        }
        id
    }

    /// A new item (an inspection target): allocates its instances under every open node whose task
    /// lists a subtask over its parameter, and returns the first. An item seen before only has its
    /// anchor and priority updated (a spot is inspected once): `None`.
    pub fn add_item(&mut self, item: Item) -> Option<NodeId> {
        if let Some(known) = self.items.iter_mut().find(|i| i.param == item.param && i.index == item.index) {
            *known = item;
            return None;
        }
        let param = item.param.clone();
        self.items.push(item);
        let index = self.items.len() - 1;
        let mut first = None;
        for parent in 0..self.nodes.len() {
            if self.nodes[parent].state.closed() {
                continue;
            }
            let subs = self.library.tasks[&self.nodes[parent].task].subtasks.clone();
            for sub in subs {
                if self.library.tasks[&sub].param.as_ref() == Some(&param) {
                    let id = self.allocate(Some(parent), &sub, Some(index));
                    first.get_or_insert(id);
                }
            }
        }
        first
    }

    /// `WP.reached` bound to `node`'s item: `WP[3].reached`.
    fn bind(&self, node: NodeId, condition: &str) -> String {
        if let Some(item) = self.item_of(node)
            && let Some((name, property)) = condition.split_once('.')
            && name == item.param
            && property != ALL_DONE
        {
            return format!("{}.{property}", item.label());
        }
        condition.to_string()
    }

    fn spec(&self, node: NodeId) -> &super::library::TaskSpec {
        &self.library.tasks[&self.nodes[node].task]
    }

    /// The first of `node`'s pre-conditions that does not hold.
    fn unmet_pre(&self, node: NodeId) -> Option<String> {
        self.spec(node).pre.iter().map(|c| self.bind(node, c)).find(|v| !self.vars.contains(v))
    }

    fn post_holds(&self, node: NodeId) -> bool {
        let post = &self.spec(node).post;
        !post.is_empty() && post.iter().all(|c| self.vars.contains(&self.bind(node, c)))
    }

    /// Marks what is accomplished until nothing changes: a node whose post-conditions hold, an
    /// abstract node whose subtasks are all closed (its post-conditions are then set); then
    /// `P.all_done` for every parameter P.
    fn settle(&mut self) {
        self.settle_nodes();
        let params: Vec<String> = self.library.params.keys().cloned().collect();
        for param in params {
            let var = format!("{param}.{ALL_DONE}");
            if self.instances(&param).iter().all(|(n, _)| n.state.closed()) {
                self.vars.insert(var);
            } else {
                self.vars.remove(&var);
            }
        }
        self.settle_nodes();
    }

    fn settle_nodes(&mut self) {
        loop {
            let mut changed = false;
            for id in (0..self.nodes.len()).rev() {
                if self.nodes[id].state.closed() {
                    continue;
                }
                let abstract_done = self.nodes[id].behaviour.is_none()
                    && self.nodes[id].children.iter().all(|&c| self.nodes[c].state.closed());
                if abstract_done {
                    for c in self.spec(id).post.clone() {
                        let v = self.bind(id, &c);
                        self.vars.insert(v);
                    }
                }
                if abstract_done || self.post_holds(id) {
                    self.nodes[id].state = NodeState::Accomplished;
                    self.nodes[id].reason.clear();
                    changed = true;
                }
            }
            if !changed {
                return;
            }
        }
    }

    /// Why `node` cannot be active (itself or an ancestor), or `None` if it is.
    fn inactive_reason(&self, node: NodeId) -> Option<String> {
        let mut at = Some(node);
        while let Some(id) = at {
            let n = &self.nodes[id];
            if id != node && n.state.closed() {
                return Some(format!("{} is closed", n.name));
            }
            if let Some(v) = self.unmet_pre(id) {
                return Some(if id == node {
                    format!("waiting for {v}")
                } else {
                    format!("{} waits for {v}", n.name)
                });
            }
            at = n.parent;
        }
        None
    }

    /// The emphasis spec of `node`: its own or its nearest ancestor's.
    fn emphasis_spec(&self, node: NodeId) -> EmphasisSpec {
        let mut at = Some(node);
        while let Some(id) = at {
            if let Some(e) = self.spec(id).emphasis {
                return e;
            }
            at = self.nodes[id].parent;
        }
        EmphasisSpec::default()
    }

    /// The instance `node` belongs to: the highest ancestor bound to the same item.
    fn instance_root(&self, node: NodeId) -> NodeId {
        let mut at = node;
        while let Some(p) = self.nodes[at].parent {
            if self.nodes[p].item != self.nodes[node].item || self.nodes[node].item.is_none() {
                break;
            }
            at = p;
        }
        at
    }

    /// Emphasis of `node` in `ctx`: the sum of the weighted sources.
    pub fn emphasis(&self, node: NodeId, ctx: &Context) -> f64 {
        let e = self.emphasis_spec(node);
        let mut value = e.base + e.battery * (1.0 - ctx.battery.clamp(0.0, 1.0));
        if let Some(item) = self.item_of(node) {
            let d = (item.anchor - ctx.position).norm();
            value +=
                e.proximity * e.proximity_scale_m / (e.proximity_scale_m + d) + e.priority * item.priority;
        }
        let root = self.instance_root(node);
        let children = &self.nodes[root].children;
        if !children.is_empty() {
            let done = children.iter().filter(|&&c| self.nodes[c].state == NodeState::Accomplished).count();
            value += e.progress * done as f64 / children.len() as f64;
        }
        value
    }

    /// Evaluates the working memory and decides what runs.
    ///
    /// The built-in mission with two exploration points starts with the take-off:
    ///
    /// ```
    /// use nalgebra::Point3;
    /// use uav_autonomy::executive::{Behaviour, Context, DEFAULT_MISSION, Decision, Executive, Mission};
    ///
    /// let mission = Mission::parse(DEFAULT_MISSION, "built-in").unwrap();
    /// let points = [Point3::new(1.0, 1.0, 1.5), Point3::new(4.0, 4.0, 1.5)];
    /// let mut exec = Executive::new(mission.library, &points);
    /// let ctx = Context { position: Point3::new(1.0, 1.0, 0.0), battery: 1.0, now_s: 0.0 };
    /// let Decision::Start(first) = exec.step(&ctx) else { panic!("something runs") };
    /// assert_eq!(first.behaviour, Behaviour::Takeoff);
    /// assert_eq!(exec.step(&ctx), Decision::Continue, "until it ends");
    /// ```
    pub fn step(&mut self, ctx: &Context) -> Decision {
        self.now_s = ctx.now_s;
        self.settle();
        if self.nodes[0].state.closed() {
            self.running = None;
            return Decision::Done;
        }
        let mut candidates: Vec<(NodeId, f64)> = Vec::new();
        for id in 0..self.nodes.len() {
            if self.nodes[id].state.closed() {
                continue;
            }
            match self.inactive_reason(id) {
                Some(reason) => {
                    self.nodes[id].state = NodeState::Waiting;
                    self.nodes[id].reason = reason;
                }
                None if self.nodes[id].behaviour.is_none() => {
                    self.nodes[id].state = NodeState::Enabled;
                    self.nodes[id].reason.clear();
                }
                None if ctx.now_s < self.nodes[id].retry_at_s => {
                    self.nodes[id].state = NodeState::Postponed;
                    self.nodes[id].emphasis = 0.0;
                    let wait = self.nodes[id].retry_at_s - ctx.now_s;
                    let last =
                        self.nodes[id].reason.split(" (retry in").next().unwrap_or_default().to_string();
                    self.nodes[id].reason = format!("{last} (retry in {wait:.0} s)");
                }
                None => {
                    let e = self.emphasis(id, ctx);
                    self.nodes[id].emphasis = e;
                    candidates.push((id, e));
                }
            }
        }
        // The most emphasised; ties go to the earliest allocated.
        let best = candidates.iter().copied().fold(None, |best: Option<(NodeId, f64)>, c| match best {
            Some(b) if b.1 >= c.1 => Some(b),
            _ => Some(c),
        });
        let Some((best, best_e)) = best else {
            self.running = None;
            let why = self.nodes.iter().find(|n| n.state == NodeState::Waiting && n.behaviour.is_some());
            return Decision::Idle(
                why.map_or_else(|| "nothing to do".into(), |n| format!("{}: {}", n.name, n.reason)),
            );
        };
        let current = self.running.filter(|r| candidates.iter().any(|c| c.0 == *r));
        let chosen = match current {
            Some(r) => {
                let keep = !self.spec(r).interruptible
                    || best_e <= self.nodes[r].emphasis + self.library.switch_margin;
                if keep { r } else { best }
            }
            None => best,
        };
        let chosen_e = self.nodes[chosen].emphasis;
        for &(id, e) in &candidates {
            if id == chosen {
                self.nodes[id].state = NodeState::Running;
                self.nodes[id].reason.clear();
            } else {
                self.nodes[id].state = NodeState::Postponed;
                self.nodes[id].reason =
                    format!("postponed: {} runs (emphasis {chosen_e:.2} vs {e:.2})", self.nodes[chosen].name);
            }
        }
        if current == Some(chosen) {
            return Decision::Continue;
        }
        self.running = Some(chosen);
        Decision::Start(Assignment {
            node: chosen,
            behaviour: self.nodes[chosen].behaviour.unwrap_or(Behaviour::Hover),
            item: self.item_of(chosen).cloned(),
        })
    }

    /// The behaviour of `node` ended.
    pub fn finish(&mut self, node: NodeId, outcome: Outcome) {
        if self.running == Some(node) {
            self.running = None;
        }
        let Some(n) = self.nodes.get(node) else { return };
        if n.state.closed() {
            return;
        }
        match outcome {
            Outcome::Done => {
                for c in self.spec(node).post.clone() {
                    let v = self.bind(node, &c);
                    self.vars.insert(v);
                }
                self.nodes[node].state = NodeState::Accomplished;
                self.nodes[node].reason.clear();
                self.settle();
            }
            Outcome::Failed(reason) => {
                self.nodes[node].attempts += 1;
                let attempts = self.nodes[node].attempts;
                if attempts > self.library.max_retries {
                    let root = self.instance_root(node);
                    let reason = format!("{}: {reason} (after {attempts} attempts)", self.nodes[node].name);
                    self.fail_subtree(root, &reason);
                    self.settle();
                } else {
                    self.nodes[node].state = NodeState::Postponed;
                    self.nodes[node].reason = format!("attempt {attempts} failed: {reason}");
                    self.nodes[node].retry_at_s = self.now_s + self.library.retry_delay_s;
                }
            }
        }
    }

    fn fail_subtree(&mut self, node: NodeId, reason: &str) {
        if !self.nodes[node].state.closed() {
            self.nodes[node].state = NodeState::Failed;
            self.nodes[node].reason = reason.to_string();
        }
        for c in self.nodes[node].children.clone() {
            self.fail_subtree(c, reason);
        }
    }

    /// The instance nodes of `param` (one per item), with their item.
    pub fn instances(&self, param: &str) -> Vec<(&TaskNode, &Item)> {
        self.nodes
            .iter()
            .filter(|n| n.item.is_some() && self.instance_root(n.id) == n.id)
            .filter_map(|n| self.item_of(n.id).filter(|i| i.param == param).map(|i| (n, i)))
            .collect()
    }
}
