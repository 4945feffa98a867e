//! Helpers for tests that need real Zenoh sessions on loopback: no multicast, OS-chosen ports.

use std::time::Duration;

use crate::bus::{Bus, BusError};
use crate::config::ConfigError;

/// An endpoint on a free loopback port (the port is probed, then released for Zenoh to bind).
pub fn free_tcp_endpoint() -> std::io::Result<String> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0")?;
    Ok(format!("tcp/127.0.0.1:{}", listener.local_addr()?.port()))
}

/// A free loopback UDP port (probed, then released), for MAVLink links between processes.
pub fn free_udp_port() -> std::io::Result<u16> {
    Ok(std::net::UdpSocket::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// A loopback-only Zenoh configuration listening on `listen` and connecting to `connect`.
pub fn loopback_config(listen: &[String], connect: &[String]) -> Result<zenoh::Config, ConfigError> {
    let loopback_json5 = crate::config::LOOPBACK_ZENOH_JSON5;
    let mut config = zenoh::Config::from_json5(loopback_json5).map_err(|e| ConfigError::Parse {
        file: "config/zenoh/loopback.json5".into(),
        reason: e.to_string(),
    })?;
    let set = |config: &mut zenoh::Config, key: &str, v: &[String]| {
        config
            .insert_json5(key, &serde_json::to_string(v).unwrap_or_default())
            .map_err(|e| ConfigError::invalid("config/zenoh/loopback.json5", key, e.to_string()))
    };
    set(&mut config, "listen/endpoints", listen)?;
    set(&mut config, "connect/endpoints", connect)?;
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
