//! Integration tests of uav-protocol: the typed bus over real Zenoh sessions and both node hosts.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

mod bus;
mod hosts;
mod ros2;

/// Every await in these tests is bounded by this.
pub const TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

#[test]
fn architecture_md_lists_every_key() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../ARCHITECTURE.md")).unwrap();
    for spec in uav_protocol::keys::TABLE {
        let shown = spec
            .pattern()
            .replacen("uav/*", "uav/<id>", 1)
            .replacen("ground/*", "ground/<gid>", 1)
            .replacen("sim/truth/*", "sim/truth/<id>", 1);
        assert!(text.contains(&format!("`{shown}`")), "ARCHITECTURE.md does not list `{shown}`");
    }
}
