//! What the drone and a ground station share to plan for it, with no flight-controller or viewer
//! crate behind it: the map on the wire ([`map_wire`]), a follower's copy of it ([`mirror`]), the
//! planner service both sides host ([`service`]), and the drone's `[offload]` policy that decides
//! which of them it asks ([`offload`]).

pub mod map_wire;
pub mod mirror;
pub mod offload;
pub mod service;
