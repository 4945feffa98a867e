//! The onboard process: nodes that wire the autonomy library to Zenoh and to PX4 through `uav-fc`
//! (flight controller, mapping, perception, planner, executive, health). All run in one process by
//! default; `--nodes` selects a subset so they can be split across processes or machines.
