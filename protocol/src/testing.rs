//! Helpers for tests that need real Zenoh sessions on loopback: no multicast, OS-chosen ports.

use std::time::Duration;

use crate::bus::{Bus, BusError};
use crate::config::ConfigError;
use crate::security::Transport;

/// An endpoint on a free loopback port (the port is probed, then released for Zenoh to bind).
pub fn free_tcp_endpoint() -> std::io::Result<String> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(format!("tcp/127.0.0.1:{}", listener.local_addr()?.port()))
}

/// A free loopback UDP port (probed, then released), for MAVLink links between processes.
pub fn free_udp_port() -> std::io::Result<u16> {
    Ok(std::net::UdpSocket::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// A loopback-only Zenoh configuration over plain TCP (`--insecure`), listening on `listen` (none:
/// not listening) and connecting to `connect`.
pub fn loopback_config(listen: &[String], connect: &[String]) -> Result<zenoh::Config, ConfigError> {
    loopback_config_as(listen, connect, &Transport::Insecure)
}

/// A loopback-only Zenoh configuration speaking `transport`.
pub fn loopback_config_as(
    listen: &[String],
    connect: &[String],
    transport: &Transport,
) -> Result<zenoh::Config, ConfigError> {
    let origin = "config/zenoh/loopback.json5";
    let mut config = crate::config::zenoh_config_from(
        crate::config::LOOPBACK_ZENOH_JSON5,
        origin,
        connect,
        listen,
        transport,
    )?;
    if listen.is_empty() {
        // The file listens by default; a session given no listen endpoint must not.
        config
            .insert_json5("listen/endpoints", "[]")
            .map_err(|e| ConfigError::invalid(origin, "listen", e.to_string()))?;
    }
    Ok(config)
}

/// Two sessions connected to each other on loopback, ready when this returns.
pub async fn loopback_pair() -> Result<(Bus, Bus, String), BusError> {
    let endpoint = free_tcp_endpoint().map_err(|e| BusError::Closed(e.to_string()))?;
    let config_a =
        loopback_config(std::slice::from_ref(&endpoint), &[]).map_err(|e| BusError::Closed(e.to_string()))?;
    let a = Bus::open(config_a).await?;
    let b = Bus::open(
        loopback_config(&[], std::slice::from_ref(&endpoint)).map_err(|e| BusError::Closed(e.to_string()))?,
    )
    .await?;
    // Give the transport a moment to come up so the first publication is not lost.
    tokio::time::sleep(Duration::from_millis(200)).await;
    Ok((a, b, endpoint))
}
