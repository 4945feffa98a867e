//! The wire contract of the inspection system, and what every node needs to speak it.
//!
//! Messages ([`msg`]) are shaped like their ROS 2 counterparts and encoded as CDR behind ROS 2's
//! encapsulation header ([`codec`]), so recordings open in Foxglove and ROS 2 tools and payloads pass
//! through zenoh-bridge-ros2dds unchanged; [`schema`] holds their `.msg` definitions. [`keys`] is the one
//! home of every key expression, with each key's type, rate and QoS. [`bus`] is a typed layer over Zenoh.
//! Nodes are state machines ([`node`]) run either over Zenoh ([`host`]) or in deterministic lockstep
//! ([`lockstep`]), with time from a [`clock::Clock`]. [`config`] and [`cli`] are shared by every binary.

pub mod bus;
pub mod cli;
pub mod clock;
pub mod codec;
pub mod config;
pub mod context;
pub mod example;
pub mod host;
pub mod keys;
pub mod lockstep;
pub mod msg;
pub mod node;
pub mod proc_stats;
pub mod schema;
pub mod testing;

pub use bus::{Bus, BusError, Envelope};
pub use clock::{Clock, StampNs};
pub use context::NodeContext;
pub use keys::{Id, Key};
pub use msg::Message;
pub use node::{Input, Node, Outbox, Reply};
