//! Who may join a fleet's network.
//!
//! By default every process proves who it is with a certificate signed by the fleet's own
//! certificate authority, and talks only to peers that do the same: Zenoh's TLS transport with
//! mutual authentication. A process without the fleet's keys cannot connect, listen or be heard,
//! whatever network it is on. `--insecure` drops TLS for development, and only on loopback.
//!
//! A fleet's keys are files in one folder (`uav-ground keys init` writes them):
//! `ca.crt` (the authority, which every member trusts), `ca.key` (which signs new members: keep
//! it on the ground station, never on a drone), and `<name>.crt` with `<name>.key` for each member:
//! `ground` (the operator), `sim` (the simulator), `uav<id>` (a drone), or any other name given
//! (an observer). Private keys must be readable by their owner only (mode 0600), as ssh insists.

use std::path::{Path, PathBuf};

use crate::config::ConfigError;
use crate::keys::{self, KeySpec, Kind, Member};
use crate::rmw_zenoh::ADMIN_SPACE;

/// The fleet's certificate authority (trusted by every member).
pub const CA_CERT: &str = "ca.crt";
/// The authority's private key (signs new members; stays off the drones).
pub const CA_KEY: &str = "ca.key";

/// The ground station's member name (the operator).
pub const GROUND: &str = "ground";
/// The simulator's member name (it stands for the vehicles' own hardware).
pub const SIM: &str = "sim";

/// The certificate of member `name` in `dir`.
pub fn cert_file(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.crt"))
}

/// The private key of member `name` in `dir`.
pub fn key_file(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.key"))
}

/// The member name of drone `id`: its certificate's common name, which access control matches.
pub fn drone_identity(id: &str) -> String {
    format!("uav{id}")
}

/// True for a drone's member name (`uav<id>`).
pub fn is_drone_identity(name: &str) -> bool {
    name.strip_prefix("uav").is_some_and(|id| !id.is_empty())
}

/// The MAVLink 2 signing key of drone member `name` in `dir`: 64 hexadecimal digits, the key it
/// signs its autopilot link with and gives its autopilot (SETUP_SIGNING).
pub fn mavlink_key_file(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.mavlink"))
}

/// The MAVLink 2 signing key (64 hexadecimal digits) a drone member signs its autopilot link with:
/// `<identity>.mavlink` in its keys folder when secure (refused if others can read it), none when
/// insecure.
pub fn mavlink_key(transport: &Transport) -> Result<Option<String>, ConfigError> {
    let Transport::Secure { keys, identity } = transport else { return Ok(None) };
    let path = mavlink_key_file(keys, identity);
    let file = path.display().to_string();
    if !path.is_file() {
        return Err(ConfigError::Io {
            file,
            reason: format!(
                "no MAVLink signing key for `{identity}`: `uav-ground keys add {identity} --force --keys-dir {}` \
                 makes one (and renews its certificate), or set fc.signing_key, or pass --insecure",
                keys.display()
            ),
        });
    }
    private(&path, identity)?;
    let text = std::fs::read_to_string(&path).map_err(|e| ConfigError::Io { file, reason: e.to_string() })?;
    Ok(Some(text.trim().to_string()))
}

/// The transports that carry the fleet's mutual TLS: QUIC (TLS 1.3 inside, the default) and TLS
/// over TCP.
const SECURE_SCHEMES: [&str; 2] = ["quic", "tls"];

/// How a process meets its peers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Transport {
    /// Mutual TLS as member `identity` of the fleet whose keys are in `keys`.
    Secure {
        /// The fleet's keys folder.
        keys: PathBuf,
        /// This process's member name.
        identity: String,
    },
    /// Plain TCP and UDP on loopback: development only.
    Insecure,
}

/// Makes `config` speak `transport`. Secure: every endpoint must be `tls/`, and the identity's
/// certificate and key, and the fleet's authority, are set for both listening and connecting.
/// Insecure: `tls/` endpoints become `tcp/` on the same address, and every endpoint must be on
/// loopback. `origin` names the configuration in errors.
pub fn apply(config: &mut zenoh::Config, transport: &Transport, origin: &str) -> Result<(), ConfigError> {
    let Transport::Secure { keys, identity } = transport else {
        return endpoints(config, transport, origin);
    };
    let ca = readable(&keys.join(CA_CERT), identity)?;
    let cert = readable(&cert_file(keys, identity), identity)?;
    let key = private(&key_file(keys, identity), identity)?;
    let tls = serde_json::json!({
        "root_ca_certificate": ca,
        "listen_certificate": cert,
        "listen_private_key": key,
        "connect_certificate": cert,
        "connect_private_key": key,
        "enable_mtls": true,
        // Members are found by address (scouting, a given endpoint), not by name; who a peer is
        // is its certificate, signed by the fleet's authority and checked both ways.
        "verify_name_on_connect": false,
    });
    config
        .insert_json5("transport/link/tls", &tls.to_string())
        .map_err(|e| ConfigError::invalid(origin, "transport/link/tls", e.to_string()))?;
    let acl = access_control(&known_drones(keys, identity));
    config
        .insert_json5("access_control", &acl.to_string())
        .map_err(|e| ConfigError::invalid(origin, "access_control", e.to_string()))?;
    endpoints(config, transport, origin)
}

/// Every listen and connect endpoint of `config` as `transport` speaks it.
fn endpoints(config: &mut zenoh::Config, transport: &Transport, origin: &str) -> Result<(), ConfigError> {
    for key in ["listen/endpoints", "connect/endpoints"] {
        let json = config.get_json(key).map_err(|e| ConfigError::invalid(origin, key, e.to_string()))?;
        let mut endpoints: serde_json::Value =
            serde_json::from_str(&json).map_err(|e| ConfigError::invalid(origin, key, e.to_string()))?;
        for_each_string(&mut endpoints, &mut |endpoint| {
            *endpoint =
                endpoint_for(endpoint, transport).map_err(|why| ConfigError::invalid(origin, key, why))?;
            Ok(())
        })?;
        config
            .insert_json5(key, &endpoints.to_string())
            .map_err(|e| ConfigError::invalid(origin, key, e.to_string()))?;
    }
    Ok(())
}

/// What reaches a member from its peers (Zenoh's access control, enforced by every member on what
/// comes in), generated from the key table's `sender` and `asker` columns: every member may watch
/// (subscribe, query, see who is alive) and ask; only the operator (`ground`) calls the services
/// the table gives to the operator (and the ROS 2 services under `<domain>/uav<id>/`), answers the
/// ones it serves, holds a liveliness token or puts anything; only the simulator feeds the keys it
/// sends; drone `uav<id>` alone speaks for `uav/<id>/` and its ROS 2 face.
/// `drones` are the drone members known (this process's own identity, the fleet's folder).
fn access_control(drones: &[String]) -> serde_json::Value {
    let watch =
        ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query", "declare_queryable"];
    let rule = |id: &str, permission: &str, flows: &[&str], messages: &[&str], keys: &[String]| {
        serde_json::json!({
            "id": id, "permission": permission, "flows": flows, "messages": messages, "key_exprs": keys,
        })
    };
    let speak = ["put", "delete", "query", "reply", "liveliness_token"];
    let all = ["**".to_string()];
    let mut commands = patterns(|spec| spec.kind == Kind::Service && spec.asker == Member::Operator);
    commands.push(ROS2_SERVICES.into());
    let plans = patterns(|spec| spec.kind == Kind::Service && spec.sender == Member::Operator);
    let senses = patterns(|spec| spec.kind == Kind::Topic && spec.sender == Member::Sim);
    let mut rules = vec![
        rule("watch", "allow", &["ingress", "egress"], &watch, &all),
        rule("send", "allow", &["egress"], &speak, &all),
        rule("ask", "allow", &["ingress"], &["query", "reply"], &all),
        rule("no_commands", "deny", &["ingress"], &["query"], &commands),
        rule("no_plans", "deny", &["ingress"], &["reply"], &plans),
        rule("ros_graph", "allow", &["ingress"], &["liveliness_token"], &[format!("{ADMIN_SPACE}/**")]),
        rule("operate", "allow", &["ingress"], &speak, &all),
        rule("sense", "allow", &["ingress"], &["put"], &senses),
    ];
    let mut subjects = vec![
        serde_json::json!({ "id": "member", "link_protocols": ["quic", "tls"] }),
        serde_json::json!({ "id": "operator", "cert_common_names": [GROUND] }),
        serde_json::json!({ "id": "sim", "cert_common_names": [SIM] }),
    ];
    let mut policies = vec![
        serde_json::json!({ "rules": ["watch", "send", "ask", "no_commands", "no_plans", "ros_graph"], "subjects": ["member"] }),
        serde_json::json!({ "rules": ["operate"], "subjects": ["operator"] }),
        serde_json::json!({ "rules": ["sense"], "subjects": ["sim"] }),
    ];
    for name in drones {
        let Some(id) = name.strip_prefix("uav") else { continue };
        // Its keys, and its ROS 2 face's (`<domain>/uav<id>/...`).
        let own = [format!("uav/{id}/**"), format!("*/{name}/**")];
        let fly = format!("fly_{id}");
        rules.push(rule(&fly, "allow", &["ingress"], &["put", "delete", "liveliness_token"], &own));
        subjects.push(serde_json::json!({ "id": name, "cert_common_names": [name] }));
        policies.push(serde_json::json!({ "rules": [fly], "subjects": [name] }));
    }
    serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The ROS 2 services of every drone's face (`<domain>/uav<id>/drone/<service>`): operator commands.
const ROS2_SERVICES: &str = "*/uav$*/**";

/// The key expressions, over every owner, of the key table's rows that `pick` selects.
fn patterns(pick: impl Fn(&KeySpec) -> bool) -> Vec<String> {
    keys::TABLE.iter().filter(|spec| pick(spec)).map(|spec| spec.pattern()).collect()
}

/// The drone members known to member `identity` of the fleet in `keys`: itself if it is one, and
/// every `uav<id>.crt` in the folder (a drone's folder holds its own; the ground's, the fleet's).
fn known_drones(keys: &Path, identity: &str) -> Vec<String> {
    let mut drones: Vec<String> = std::fs::read_dir(keys)
        .into_iter()
        .flatten()
        .filter_map(|entry| {
            let name = entry.ok()?.file_name().into_string().ok()?;
            Some(name.strip_suffix(".crt")?.to_string())
        })
        .chain(std::iter::once(identity.to_string()))
        .filter(|name| is_drone_identity(name))
        .collect();
    drones.sort();
    drones.dedup();
    drones
}

/// `endpoint` as `transport` speaks it, or why it cannot.
fn endpoint_for(endpoint: &str, transport: &Transport) -> Result<String, String> {
    let (scheme, address) =
        endpoint.split_once('/').ok_or_else(|| format!("`{endpoint}` is not an endpoint"))?;
    match transport {
        Transport::Secure { .. } if SECURE_SCHEMES.contains(&scheme) => Ok(endpoint.to_string()),
        Transport::Secure { .. } => Err(format!(
            "`{endpoint}`: the secure default speaks only tls/ (tls/{address}); pass --insecure for plain \
             {scheme}/ on loopback during development"
        )),
        Transport::Insecure => {
            let host = host_of(address);
            if !is_loopback(host) {
                return Err(format!(
                    "`{endpoint}`: --insecure is for loopback only ({host} is not); drop --insecure and use \
                     the fleet's keys (uav-ground keys init)"
                ));
            }
            Ok(if SECURE_SCHEMES.contains(&scheme) { format!("tcp/{address}") } else { endpoint.to_string() })
        }
    }
}

/// The host of `address` (`host:port`, `[v6]:port`, with optional `?config` or `#metadata`).
fn host_of(address: &str) -> &str {
    let address = address.split(['?', '#']).next().unwrap_or(address);
    if let Some(v6) = address.strip_prefix('[') {
        return v6.split(']').next().unwrap_or(v6);
    }
    address.rsplit_once(':').map_or(address, |(host, _)| host)
}

fn is_loopback(host: &str) -> bool {
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// Applies `f` to every string in `value` (endpoints are a list, or a list per mode).
fn for_each_string(
    value: &mut serde_json::Value,
    f: &mut impl FnMut(&mut String) -> Result<(), ConfigError>,
) -> Result<(), ConfigError> {
    match value {
        serde_json::Value::String(s) => f(s),
        serde_json::Value::Array(items) => items.iter_mut().try_for_each(|v| for_each_string(v, f)),
        serde_json::Value::Object(modes) => modes.values_mut().try_for_each(|v| for_each_string(v, f)),
        _ => Ok(()),
    }
}

/// `path` as a string, if the file is there; else how to make it.
fn readable(path: &Path, identity: &str) -> Result<String, ConfigError> {
    if !path.is_file() {
        return Err(missing(path, identity));
    }
    Ok(path.display().to_string())
}

/// A private key's path, if it is there and only its owner can read it.
fn private(path: &Path, identity: &str) -> Result<String, ConfigError> {
    use std::os::unix::fs::PermissionsExt as _;
    let meta = std::fs::metadata(path).map_err(|_| missing(path, identity))?;
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(ConfigError::Io {
            file: path.display().to_string(),
            reason: format!("a private key readable by others (mode {mode:o}): `chmod 600` it"),
        });
    }
    Ok(path.display().to_string())
}

fn missing(path: &Path, identity: &str) -> ConfigError {
    let dir = path.parent().unwrap_or(Path::new("."));
    ConfigError::Io {
        file: path.display().to_string(),
        reason: format!(
            "no such file: create the fleet's keys with `uav-ground keys init --out {}` and this member's \
             with `uav-ground keys add {identity} --keys-dir {}`, or pass --insecure for development on loopback",
            dir.display(),
            dir.display()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insecure_is_loopback_tcp_only() {
        let t = Transport::Insecure;
        assert_eq!(endpoint_for("tls/127.0.0.1:7447", &t).unwrap(), "tcp/127.0.0.1:7447");
        assert_eq!(endpoint_for("tcp/[::1]:0", &t).unwrap(), "tcp/[::1]:0");
        assert_eq!(endpoint_for("udp/localhost:7447#iface=lo", &t).unwrap(), "udp/localhost:7447#iface=lo");
        let err = endpoint_for("tcp/0.0.0.0:7447", &t).unwrap_err();
        assert!(err.contains("loopback only") && err.contains("0.0.0.0"), "{err}");
        assert!(endpoint_for("tls/192.168.1.4:7447", &t).is_err());
    }

    #[test]
    fn secure_refuses_plain_endpoints_and_says_why() {
        let t = Transport::Secure { keys: "k".into(), identity: "ground".into() };
        assert_eq!(endpoint_for("tls/10.0.0.2:7447", &t).unwrap(), "tls/10.0.0.2:7447");
        let err = endpoint_for("tcp/10.0.0.2:7447", &t).unwrap_err();
        assert!(err.contains("tls/10.0.0.2:7447") && err.contains("--insecure"), "{err}");
    }

    #[test]
    fn missing_keys_say_how_to_make_them() {
        let t = Transport::Secure { keys: "/nonexistent/keys".into(), identity: "uav1".into() };
        let err = apply(&mut zenoh::Config::default(), &t, "test").unwrap_err().to_string();
        assert!(err.contains("/nonexistent/keys/ca.crt") && err.contains("keys init"), "{err}");
    }

    #[test]
    fn the_access_control_parses_and_names_each_drone() {
        let acl = access_control(&["uav1".into(), "uav7".into()]);
        let mut config = zenoh::Config::default();
        config.insert_json5("access_control", &acl.to_string()).unwrap();
        let text = acl.to_string();
        assert!(
            text.contains("uav/7/**") && text.contains("*/uav7/**") && text.contains("\"deny\""),
            "{text}"
        );
    }

    /// The keys of rule `id` in `acl`.
    fn rule_keys(acl: &serde_json::Value, id: &str) -> Vec<String> {
        let rules = acl["rules"].as_array().unwrap();
        let rule = rules.iter().find(|rule| rule["id"] == id).unwrap();
        rule["key_exprs"].as_array().unwrap().iter().map(|key| key.as_str().unwrap().to_string()).collect()
    }

    #[test]
    fn the_access_control_follows_the_key_table() {
        let acl = access_control(&[]);
        // Only the operator calls the mission and flight commands, and the ROS 2 services.
        assert_eq!(rule_keys(&acl, "no_commands"), ["uav/*/fc/cmd", "uav/*/cmd", ROS2_SERVICES]);
        // Only the operator answers the ground planner's requests.
        assert_eq!(rule_keys(&acl, "no_plans"), ["uav/*/plan/ground"]);
        // The simulator feeds the cameras, the clock and the truth, and nothing else.
        assert_eq!(
            rule_keys(&acl, "sense"),
            [
                "uav/*/sensor/rgb",
                "uav/*/sensor/rgb/info",
                "uav/*/sensor/depth",
                "uav/*/sensor/depth/info",
                "sim/clock",
                "sim/truth/*/pose",
                "sim/truth/*/collision",
                "sim/truth/*/markers",
            ]
        );
        assert_eq!(rule_keys(&acl, "ros_graph"), ["@ros2_lv/**"]);
    }

    #[test]
    fn a_drone_reads_its_mavlink_key_and_a_missing_one_says_how_to_make_it() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = std::env::temp_dir().join(format!("uav-mavlink-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let secure = Transport::Secure { keys: dir.clone(), identity: "uav3".into() };
        let err = mavlink_key(&secure).unwrap_err().to_string();
        assert!(err.contains("uav3.mavlink") && err.contains("keys add uav3 --force"), "{err}");
        let path = mavlink_key_file(&dir, "uav3");
        std::fs::write(&path, format!("{}\n", "ab".repeat(32))).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        assert!(mavlink_key(&secure).unwrap_err().to_string().contains("chmod 600"));
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(mavlink_key(&secure).unwrap(), Some("ab".repeat(32)));
        assert_eq!(mavlink_key(&Transport::Insecure).unwrap(), None);
        assert!(is_drone_identity("uav12") && !is_drone_identity("uav") && !is_drone_identity("ground"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_key_others_can_read_is_refused() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = std::env::temp_dir().join(format!("uav-security-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for f in [CA_CERT, "ground.crt", "ground.key"] {
            std::fs::write(dir.join(f), "x").unwrap();
        }
        std::fs::set_permissions(dir.join("ground.key"), std::fs::Permissions::from_mode(0o644)).unwrap();
        let t = Transport::Secure { keys: dir.clone(), identity: "ground".into() };
        let mut config =
            zenoh::Config::from_json5(r#"{ listen: { endpoints: ["tls/127.0.0.1:0"] } }"#).unwrap();
        let err = apply(&mut config, &t, "test").unwrap_err().to_string();
        assert!(err.contains("mode 644") && err.contains("chmod 600"), "{err}");
        std::fs::set_permissions(dir.join("ground.key"), std::fs::Permissions::from_mode(0o600)).unwrap();
        apply(&mut config, &t, "test").unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
