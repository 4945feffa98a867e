//! Configuration loading in two stages: TOML into raw serde structs (`deny_unknown_fields`), then
//! validation into typed configs. Every error names the file, the key and the reason.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

use crate::security::Transport;

/// Zenoh configuration every binary uses unless told otherwise.
pub const DEFAULT_ZENOH_JSON5: &str = include_str!("../../config/zenoh/default.json5");

/// Zenoh configuration of a closed flight on one machine: loopback, no multicast scouting, so
/// only processes given each other's endpoint meet (`config/zenoh/loopback.json5`).
pub const LOOPBACK_ZENOH_JSON5: &str = include_str!("../../config/zenoh/loopback.json5");

/// A configuration that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read: {reason}")]
    Io {
        /// File.
        file: String,
        /// OS error.
        reason: String,
    },
    /// The file is not valid TOML/JSON5 or does not match the schema (unknown key, wrong type).
    #[error("{file}: {reason}")]
    Parse {
        /// File.
        file: String,
        /// Parser message, with line and key.
        reason: String,
    },
    /// A value is out of range or inconsistent.
    #[error("{file}: `{key}`: {reason}")]
    Invalid {
        /// File.
        file: String,
        /// Dotted key path.
        key: String,
        /// What is wrong and what is allowed.
        reason: String,
    },
}

impl ConfigError {
    /// An out-of-range or inconsistent value.
    pub fn invalid(file: &str, key: &str, reason: impl Into<String>) -> Self {
        Self::Invalid { file: file.to_string(), key: key.to_string(), reason: reason.into() }
    }
}

/// Reads and parses a TOML file into `T`.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| ConfigError::Io { file: file.clone(), reason: e.to_string() })?;
    parse_toml(&text, &file)
}

/// Parses TOML text into `T`; `origin` names the source in errors.
pub fn parse_toml<T: DeserializeOwned>(text: &str, origin: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        file: origin.to_string(),
        reason: e.to_string().trim_end().to_string(),
    })
}

/// Checks `min <= value <= max`.
pub fn check_range(file: &str, key: &str, value: f64, min: f64, max: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && (min..=max).contains(&value) {
        Ok(value)
    } else {
        Err(ConfigError::invalid(file, key, format!("{value} is outside the allowed range {min}..={max}")))
    }
}

/// A typed configuration produced from its raw form.
pub trait Validate {
    /// The checked configuration.
    type Output;
    /// Checks ranges and consistency; `file` names the source in errors.
    fn validate(self, file: &str) -> Result<Self::Output, ConfigError>;
}

/// Loads `path` (or `T::default()` when `None`) and validates it.
pub fn load_validated<T>(path: Option<&Path>) -> Result<T::Output, ConfigError>
where
    T: Validate + DeserializeOwned + Default,
{
    match path {
        Some(p) => load_toml::<T>(p)?.validate(&p.display().to_string()),
        None => T::default().validate("<built-in defaults>"),
    }
}

/// Builds the Zenoh configuration: the file given (or the embedded default), then `connect` and
/// `listen` endpoints from the command line replacing the file's, then the transport's security
/// (`crate::security::apply`).
pub fn zenoh_config(
    file: Option<&Path>,
    connect: &[String],
    listen: &[String],
    transport: &Transport,
) -> Result<zenoh::Config, ConfigError> {
    let (text, origin) = match file {
        Some(p) => (
            std::fs::read_to_string(p)
                .map_err(|e| ConfigError::Io { file: p.display().to_string(), reason: e.to_string() })?,
            p.display().to_string(),
        ),
        None => (DEFAULT_ZENOH_JSON5.to_string(), "<embedded zenoh default>".to_string()),
    };
    zenoh_config_from(&text, &origin, connect, listen, transport)
}

/// [`zenoh_config`] from JSON5 `text`; `origin` names it in errors.
pub fn zenoh_config_from(
    text: &str,
    origin: &str,
    connect: &[String],
    listen: &[String],
    transport: &Transport,
) -> Result<zenoh::Config, ConfigError> {
    let mut config = zenoh::Config::from_json5(text)
        .map_err(|e| ConfigError::Parse { file: origin.to_string(), reason: e.to_string() })?;
    let mut set = |key: &str, endpoints: &[String]| -> Result<(), ConfigError> {
        if endpoints.is_empty() {
            return Ok(());
        }
        let json = serde_json::to_string(endpoints).unwrap_or_default();
        config
            .insert_json5(key, &json)
            .map_err(|e| ConfigError::invalid(origin, key, format!("{e} (endpoints {json})")))
    };
    set("connect/endpoints", connect)?;
    set("listen/endpoints", listen)?;
    limit_messages(&mut config, origin)?;
    crate::security::apply(&mut config, transport, origin)?;
    Ok(config)
}

/// Zenoh reassembles a message of up to 1 GiB from a peer before anyone can judge it: unless the
/// file chose a limit of its own, cap it at the largest message a key carries
/// (`keys::MAX_BYTES`, plus room for Zenoh's own headers).
fn limit_messages(config: &mut zenoh::Config, origin: &str) -> Result<(), ConfigError> {
    const KEY: &str = "transport/link/rx/max_message_size";
    const ZENOH_DEFAULT: usize = 1 << 30;
    let chosen = config.get_json(KEY).ok().and_then(|json| json.parse::<usize>().ok());
    if chosen.is_some_and(|bytes| bytes != ZENOH_DEFAULT) {
        return Ok(());
    }
    let limit = crate::keys::MAX_BYTES + (1 << 20);
    config.insert_json5(KEY, &limit.to_string()).map_err(|e| ConfigError::invalid(origin, KEY, e.to_string()))
}

/// The project's `config/` folder when running from the source tree (tests, demo), if found.
pub fn source_config_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).parent()?.join("config");
    dir.is_dir().then_some(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Raw {
        rate_hz: f64,
    }

    #[test]
    fn unknown_keys_are_named() {
        let err = parse_toml::<Raw>("rate_hz = 1.0\nrate = 2\n", "x.toml").unwrap_err().to_string();
        assert!(err.contains("x.toml") && err.contains("rate"), "{err}");
    }

    #[test]
    fn ranges_name_key_and_limits() {
        let err = check_range("d.toml", "camera.rate_hz", 500.0, 1.0, 120.0).unwrap_err().to_string();
        assert_eq!(err, "d.toml: `camera.rate_hz`: 500 is outside the allowed range 1..=120");
        assert!(check_range("d", "k", f64::NAN, 0.0, 1.0).is_err());
    }

    #[test]
    fn embedded_zenoh_config_parses_and_takes_endpoints() {
        let insecure = &Transport::Insecure;
        zenoh_config(None, &["tcp/127.0.0.1:7447".into()], &["tls/127.0.0.1:0".into()], insecure).unwrap();
        let err = zenoh_config(None, &["not an endpoint".into()], &[], insecure).unwrap_err();
        assert!(err.to_string().contains("connect/endpoints"), "{err}");
    }

    #[test]
    fn peers_messages_are_capped_at_the_largest_key_unless_the_file_says_otherwise() {
        let key = "transport/link/rx/max_message_size";
        let config = zenoh_config(None, &[], &[], &Transport::Insecure).unwrap();
        assert_eq!(config.get_json(key).unwrap(), (crate::keys::MAX_BYTES + (1 << 20)).to_string());
        let text = r#"{ listen: { endpoints: ["tcp/127.0.0.1:0"] },
                        transport: { link: { rx: { max_message_size: 4096 } } } }"#;
        let config = zenoh_config_from(text, "f.json5", &[], &[], &Transport::Insecure).unwrap();
        assert_eq!(config.get_json(key).unwrap(), "4096");
    }

    #[test]
    fn every_zenoh_file_parses() {
        let dir = source_config_dir().unwrap().join("zenoh");
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            zenoh_config(Some(&path), &[], &[], &Transport::Insecure).unwrap_or_else(|e| panic!("{e}"));
        }
    }
}
