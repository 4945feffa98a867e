//! The runtime every node needs to speak the wire contract.
//!
//! The contract itself (messages, codec, `.msg` schema, keys) is the `uav-wire` crate, re-exported
//! here as [`msg`], [`codec`], [`schema`] and [`keys`] so a node needs one import path. [`bus`] is a
//! typed layer over Zenoh.
//! Nodes are state machines ([`node`]) run either over Zenoh ([`host`]) or in deterministic lockstep
//! ([`lockstep`]), with time from a [`clock::Clock`]. [`config`] and [`cli`] are shared by every binary. [`ros2`] shows
//! a process to ROS 2 as rmw_zenoh does.

pub mod bus;
pub mod cli;
pub mod clock;
pub mod config;
pub mod context;
pub mod example;
pub mod host;
pub mod lockstep;
pub mod node;
pub mod proc_stats;
pub mod ros2;
pub mod security;
pub mod testing;

pub use uav_wire::{codec, frames, keys, msg, rmw_zenoh, ros_views, schema, type_hash};

pub use bus::{Bus, BusError, Envelope};
pub use clock::{Clock, StampNs};
pub use context::NodeContext;
pub use keys::{Id, Key};
pub use msg::Message;
pub use node::{Answer, Computed, Input, Node, Outbox, Reply, RequestId};
