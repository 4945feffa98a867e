//! Pure algorithms of the inspection drone, with no I/O: no network, no async runtime, no MAVLink and
//! no viewer. Frames and the world model, the occupancy map, collision checking, RRT* and quintic
//! trajectories, marker detection and pose, inspection viewpoints and the executive core live here, so
//! the same code runs onboard and on the ground (offloaded planning) and is tested without processes.

pub mod aruco;
pub mod camera;
pub mod camera_mount;
pub mod executive;
pub mod fleet;
pub mod inspection;
pub mod map;
pub mod plan;
pub mod pose_buffer;
pub mod world;
pub mod worldgen;
