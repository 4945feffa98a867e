//! The wire contract of the inspection system: what travels between processes, and nothing that
//! moves it.
//!
//! Messages ([`msg`]) are shaped like their ROS 2 counterparts and encoded as CDR behind ROS 2's
//! encapsulation header ([`codec`]), so recordings open in Foxglove and ROS 2 tools and payloads pass
//! through zenoh-bridge-ros2dds unchanged; [`schema`] holds their `.msg` definitions, [`type_hash`]
//! their ROS 2 type hashes (REP-2011), [`rmw_zenoh`] the names and bytes ROS 2's Zenoh
//! middleware gives them. [`keys`] is the one home of every key expression, with each
//! key's type, rate and QoS.
//!
//! A crate that only reads or writes messages (a decoder's fuzz target, a recording tool) depends on
//! this crate alone: no Zenoh, no async runtime, no CLI. The runtime that puts these on the network
//! (bus, clocks, node hosts, configuration) is `uav-protocol`, which re-exports this crate's modules.

pub mod codec;
pub mod frames;
pub mod keys;
pub mod msg;
pub mod rmw_zenoh;
pub mod ros_views;
pub mod schema;
pub mod type_hash;

pub use keys::{Id, Key};
pub use msg::Message;
