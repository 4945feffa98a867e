//! What every binary shares: the common clap arguments, logging, and the shutdown signal.

use std::path::PathBuf;

use tokio::sync::watch;

use crate::config::{self, ConfigError};
use crate::keys::Id;
use crate::security::Transport;

/// Arguments every binary accepts.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// TOML configuration file; the documented built-in defaults apply without it.
    #[arg(long, value_name = "FILE", global = true)]
    pub config: Option<PathBuf>,
    /// Zenoh JSON5 configuration; default: peer mode listening on loopback, no router needed.
    #[arg(long, value_name = "FILE", global = true)]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT", global = true)]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT", global = true)]
    pub listen: Vec<String>,
    /// This process's id in the key space: the drone id (`uav/<id>/...`) or the ground id.
    #[arg(long, value_name = "ID", default_value = "1", global = true)]
    pub id: Id,
    /// The fleet's keys folder (`uav-ground keys init`); default `$UAV_KEYS`, else
    /// `~/.config/uav-inspection/keys`.
    #[arg(long, value_name = "DIR", env = "UAV_KEYS", global = true)]
    pub keys_dir: Option<PathBuf>,
    /// The member of the fleet this process is (its certificate in --keys-dir); default: `ground` for
    /// the ground station, `sim` for the simulator, `uav<id>` for a drone.
    #[arg(long, value_name = "NAME", global = true)]
    pub identity: Option<String>,
    /// Plain TCP instead of mutual TLS, on loopback only: for development, never for a flight.
    #[arg(long, global = true)]
    pub insecure: bool,
}

impl CommonArgs {
    /// The Zenoh configuration these arguments describe, for a process that is fleet member
    /// `member` unless `--identity` says otherwise.
    pub fn zenoh_config(&self, member: &str) -> Result<zenoh::Config, ConfigError> {
        config::zenoh_config(
            self.zenoh_config.as_deref(),
            &self.connect,
            &self.listen,
            &self.transport(member),
        )
    }

    /// How this process meets its peers: mutual TLS as `member` (or `--identity`), or `--insecure`.
    pub fn transport(&self, member: &str) -> Transport {
        if self.insecure {
            return Transport::Insecure;
        }
        Transport::Secure {
            keys: self.keys_dir(),
            identity: self.identity.clone().unwrap_or_else(|| member.to_string()),
        }
    }

    /// The fleet's keys folder: --keys-dir, `$UAV_KEYS`, else `~/.config/uav-inspection/keys`.
    pub fn keys_dir(&self) -> PathBuf {
        self.keys_dir.clone().unwrap_or_else(default_keys_dir)
    }
}

/// Where the fleet's keys are when neither `--keys-dir` nor `$UAV_KEYS` says.
fn default_keys_dir() -> PathBuf {
    let config_home = std::env::var_os("XDG_CONFIG_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")))
        .unwrap_or_else(|| PathBuf::from("."));
    config_home.join("uav-inspection").join("keys")
}

/// Logs to stderr, filtered by `RUST_LOG` (default `info`, with Zenoh's chatter at `warn`), in
/// colour only on a terminal and without `NO_COLOR` (a log file or a pipe gets plain text).
pub fn init_logging() {
    use std::io::IsTerminal as _;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        // The fleet's links skip name verification on purpose (`security::apply`): not worth a
        // warning on every connection.
        .unwrap_or_else(|_| {
            tracing_subscriber::EnvFilter::new(
                "info,zenoh=warn,zenoh_transport=warn,zenoh_link_commons=error,zenoh_link_tls=error",
            )
        });
    let colour = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(colour)
        .try_init();
}

/// A receiver that turns true on Ctrl-C or SIGTERM.
pub fn shutdown_signal() -> watch::Receiver<bool> {
    let (tx, rx) = watch::channel(false);
    tokio::spawn(async move {
        wait_for_signal().await;
        tracing::info!("shutting down");
        let _ = tx.send(true);
    });
    rx
}

async fn wait_for_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// Maps a binary's outcome to its exit code, printing the error chain once, prefixed by the program.
pub fn exit_code(program: &str, result: anyhow::Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{program}: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// A number of seconds, for clap's `value_parser`: finite and not negative (a negative duration is
/// a usage error, never a panic).
pub fn seconds(s: &str) -> Result<f64, String> {
    finite_where(s, |v| v >= 0.0, "a finite number of seconds, 0 or more")
}

/// A finite number above zero (a speed-up, a period), for clap's `value_parser`.
pub fn positive(s: &str) -> Result<f64, String> {
    finite_where(s, |v| v > 0.0, "a finite number above 0")
}

/// `s` as a finite number that passes `ok`; else the error says it expected `what`.
fn finite_where(s: &str, ok: impl Fn(f64) -> bool, what: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && ok(v) => Ok(v),
        Ok(_) => Err(format!("{s}: expected {what}")),
        Err(e) => Err(format!("{s}: {e}")),
    }
}

/// `N` comma-separated finite numbers (`X,Y`, `XMIN,YMIN,XMAX,YMAX`), for clap's `value_parser`;
/// `shape` names them in the error (for example "XMIN,YMIN,XMAX,YMAX").
pub fn parse_numbers<const N: usize>(s: &str, shape: &str) -> Result<[f64; N], String> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{s}: {e}"))?;
    match <[f64; N]>::try_from(parts) {
        Ok(a) if a.iter().all(|c| c.is_finite()) => Ok(a),
        _ => Err(format!("{s}: expected {shape} ({N} finite numbers, metres)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::duration_s;

    #[test]
    fn a_negative_or_endless_duration_is_a_usage_error_not_a_panic() {
        assert_eq!(seconds("2.5"), Ok(2.5));
        assert_eq!(seconds("0"), Ok(0.0));
        for bad in ["-1", "NaN", "inf", "soon"] {
            assert!(seconds(bad).is_err(), "{bad}");
        }
        assert!(positive("0").is_err() && positive("-3").is_err() && positive("1e400").is_err());
        assert_eq!(positive("5"), Ok(5.0));
        // What reaches a Duration anyway saturates instead of panicking.
        assert_eq!(duration_s(-1.0), std::time::Duration::ZERO);
        assert_eq!(duration_s(f64::NAN), std::time::Duration::ZERO);
        assert_eq!(duration_s(1e300), std::time::Duration::MAX);
        assert_eq!(duration_s(1.5), std::time::Duration::from_millis(1500));
    }
}
