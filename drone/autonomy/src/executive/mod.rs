//! The executive (the paper's section III-E): a long-term memory of task descriptions
//! ([`library::TaskLibrary`], read from `config/missions/*.toml`), a working memory holding the tree
//! of allocated task nodes ([`memory::Executive`]), and the binding of concrete nodes to the
//! primitives of the behaviour-based system ([`library::Behaviour`]), which the host runs.
//!
//! A concrete node runs only if its pre-conditions hold and every ancestor is active and not
//! accomplished; a node is accomplished when its post-conditions hold. Attentional regulation:
//! among the concrete nodes that could run, the most emphasised runs and the others are postponed,
//! not lost; a running node gives way only if its task is interruptible and another is more
//! emphasised by the library's `switch_margin` (hysteresis, so two nearly equal activities do not
//! alternate). Emphasis is a weighted sum of sources named in the task file: target proximity (as in
//! the paper), progress, battery depletion and the item's priority.
//!
//! Pure and deterministic: no clock, no I/O; the host calls [`memory::Executive::step`] with the
//! drone's context and reports each behaviour's [`memory::Outcome`].

pub mod library;
pub mod memory;
pub mod mission;
#[cfg(test)]
mod tests;

pub use library::{Behaviour, TaskLibrary};
pub use memory::{Assignment, Context, Decision, Executive, Item, NodeState, Outcome};
pub use mission::{Corners, DEFAULT_MISSION, Mission, MissionError, StatedSides};
