//! Writes [`uav_fuzz::seeds`] into a campaign's corpus folders, `DIR/<target>/seed-<n>`.
//!   cargo run -p uav-fuzz --example seed_corpora -- DIR

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let Some(dir) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: seed_corpora DIR (the campaign's corpus folder)");
        return ExitCode::from(2);
    };
    for (n, (target, seed)) in uav_fuzz::seeds().into_iter().enumerate() {
        let folder = dir.join(target);
        let written = std::fs::create_dir_all(&folder)
            .and_then(|()| std::fs::write(folder.join(format!("seed-{n}")), seed));
        if let Err(e) = written {
            eprintln!("seed_corpora: {}: {e}", folder.display());
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}
