//! Integration tests of uav-protocol: the typed bus over real Zenoh sessions and both node hosts.
#![allow(clippy::unwrap_used)] // Test code: a failed unwrap is a failed test.

use uav_protocol::keys::{Kind, Member};

mod bus;
mod hosts;
mod ros2;

/// Every await in these tests is bounded by this.
pub const TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Every key is in ARCHITECTURE.md's key table, with who sends on it as the access control has it.
#[test]
fn architecture_md_lists_every_key() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../ARCHITECTURE.md")).unwrap();
    for spec in uav_protocol::keys::TABLE {
        let shown = spec
            .pattern()
            .replacen("uav/*", "uav/<id>", 1)
            .replacen("ground/*", "ground/<gid>", 1)
            .replacen("sim/truth/*", "sim/truth/<id>", 1);
        let row = format!("| `{shown}` |");
        let line = text.lines().find(|line| line.starts_with(&row));
        let line = line.unwrap_or_else(|| panic!("ARCHITECTURE.md's key table has no row for `{shown}`"));
        let sender = member(spec.sender);
        let sent_by = match spec.kind {
            Kind::Service => format!("| {sender}, asked by {} |", member(spec.asker)),
            Kind::Topic | Kind::Liveliness => format!("| {sender} |"),
        };
        assert!(line.ends_with(&sent_by), "ARCHITECTURE.md says `{line}`, the key table `{sent_by}`");
    }
}

/// How ARCHITECTURE.md names a member.
fn member(member: Member) -> &'static str {
    match member {
        Member::Anyone => "anyone",
        Member::Drone => "drone",
        Member::Operator => "operator",
        Member::Sim => "sim",
    }
}
