//! The software version that recordings and reports carry: the crate's version and, in a git
//! checkout, the commit (`git describe --always --tags`). Rebuilt when the checkout moves to
//! another commit.
use std::path::Path;
use std::process::Command;

fn main() {
    let version = env!("CARGO_PKG_VERSION");
    let commit = Command::new("git")
        .args(["describe", "--always", "--tags"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty());
    let text = commit.map_or_else(|| version.to_string(), |c| format!("{version} ({c})"));
    println!("cargo:rustc-env=UAV_SOFTWARE_VERSION={text}");
    println!("cargo:rerun-if-changed=build.rs");
    // Only paths that exist: a missing one would rerun this script on every build.
    for watched in ["../.git/HEAD", "../.git/refs/heads", "../.git/packed-refs"] {
        if Path::new(watched).exists() {
            println!("cargo:rerun-if-changed={watched}");
        }
    }
}
