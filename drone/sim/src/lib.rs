//! The drone's body in software: a PX4-like MAVLink endpoint (ports, heartbeat modes, acks, offboard
//! rules and failsafes as PX4 SITL), multirotor dynamics, RGB and depth cameras rendered from the world
//! file, an estimate that drifts like a VIO-fed EKF, fault injection and simulated time. Ground truth goes
//! on `sim/truth/**` for tests only.
