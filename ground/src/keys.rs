//! The fleet's keys (`uav-ground keys`): a certificate authority of the fleet's own, and one
//! identity per member (the ground station, the simulator, each drone, any observer), each a
//! certificate the authority signed and its private key. `uav_protocol::security` says how the
//! processes use them; this module makes them, with rcgen (no hand-made X.509).
//!
//! Private keys are written with mode 0600 in a folder of mode 0700, never over an existing file,
//! and never printed.

use std::fmt::Write as _;
use std::io::Write as _;
use std::os::unix::fs::{DirBuilderExt as _, OpenOptionsExt as _};
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use uav_protocol::security::{
    CA_CERT, CA_KEY, GROUND, SIM, cert_file, drone_identity, is_drone_identity, key_file, mavlink_key_file,
};

/// How long the authority is valid, days.
const CA_VALID_DAYS: i64 = 3650;
/// How long a member's certificate is valid, days (`keys add --force` renews it).
const MEMBER_VALID_DAYS: i64 = 365;
/// The authority's common name.
const CA_NAME: &str = "uav-inspection fleet authority";

/// Why keys could not be made.
#[derive(Debug, thiserror::Error)]
pub enum KeysError {
    /// A file or folder could not be read or written.
    #[error("{path}: {reason}")]
    Io {
        /// The file or folder.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// rcgen refused.
    #[error("cannot make {what}: {reason}")]
    Certificate {
        /// What was being made.
        what: String,
        /// rcgen's reason.
        reason: String,
    },
    /// A member name that cannot be a file name and a certificate's common name.
    #[error("`{0}`: a member name is 1 to 64 letters, digits, `-` or `_`")]
    BadName(String),
}

/// A flight's members: the ground station, the simulator and drone `uav<id>` for each of `drone_ids`.
pub fn members<I: std::fmt::Display>(drone_ids: impl IntoIterator<Item = I>) -> Vec<String> {
    let drones = drone_ids.into_iter().map(|id| drone_identity(&id.to_string()));
    [GROUND.to_string(), SIM.to_string()].into_iter().chain(drones).collect()
}

/// Creates a new fleet in `dir`: its authority and the identities `members` (for example
/// `ground`, `sim`, `uav1`). Refuses a folder that already holds an authority. Returns the files
/// written.
pub fn init(dir: &Path, members: &[String]) -> Result<Vec<PathBuf>, KeysError> {
    for name in members {
        check_name(name)?;
    }
    if dir.join(CA_CERT).exists() || dir.join(CA_KEY).exists() {
        return Err(io(
            &dir.join(CA_KEY),
            "a fleet authority is already there; `keys add` adds members to it",
        ));
    }
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(|e| io(dir, &e.to_string()))?;
    let key = KeyPair::generate().map_err(|e| cert_error("the authority's key", &e))?;
    let mut params = CertificateParams::default();
    params.distinguished_name.push(DnType::CommonName, CA_NAME);
    params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    valid_for(&mut params, CA_VALID_DAYS);
    let cert = params.self_signed(&key).map_err(|e| cert_error("the authority", &e))?;
    let mut written = vec![
        write_new(&dir.join(CA_CERT), &cert.pem(), 0o644, false)?,
        write_new(&dir.join(CA_KEY), &key.serialize_pem(), 0o600, false)?,
    ];
    let issuer = Issuer::new(params, key);
    for name in members {
        written.extend(member(dir, &issuer, name, false)?);
    }
    Ok(written)
}

/// Adds member `name` to the fleet in `dir` (signed by its authority); `force` replaces an
/// existing identity of that name (a renewal, or a lost key). Returns the files written.
pub fn add(dir: &Path, name: &str, force: bool) -> Result<Vec<PathBuf>, KeysError> {
    check_name(name)?;
    let ca_key_path = dir.join(CA_KEY);
    let ca_key = read(&ca_key_path)?;
    let ca_key = KeyPair::from_pem(&ca_key).map_err(|e| cert_error("the authority's key", &e))?;
    let ca_cert = read(&dir.join(CA_CERT))?;
    let issuer = Issuer::from_ca_cert_pem(&ca_cert, ca_key).map_err(|e| cert_error("the authority", &e))?;
    member(dir, &issuer, name, force)
}

/// The fleet in `dir` with at least `members`: made if absent, completed if some are missing
/// (the demo's keys, kept across its runs).
pub fn ensure(dir: &Path, members: &[String]) -> Result<(), KeysError> {
    if !dir.join(CA_CERT).exists() {
        return init(dir, members).map(drop);
    }
    for name in members {
        let unsigned = is_drone_identity(name) && !mavlink_key_file(dir, name).exists();
        if !cert_file(dir, name).exists() || !key_file(dir, name).exists() || unsigned {
            add(dir, name, true)?;
        }
    }
    Ok(())
}

/// Makes and writes member `name`'s certificate and key.
fn member(
    dir: &Path,
    issuer: &Issuer<'_, KeyPair>,
    name: &str,
    force: bool,
) -> Result<Vec<PathBuf>, KeysError> {
    let what = format!("the identity `{name}`");
    let key = KeyPair::generate().map_err(|e| cert_error(&what, &e))?;
    // The name is also the subject alternative name, so a peer that verifies names can.
    let mut params = CertificateParams::new(vec![name.to_string()]).map_err(|e| cert_error(&what, &e))?;
    // Access control matches the common name.
    params.distinguished_name.push(DnType::CommonName, name);
    params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    // Every member both listens and connects (peer mode).
    params.extended_key_usages =
        vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
    params.use_authority_key_identifier_extension = true;
    valid_for(&mut params, MEMBER_VALID_DAYS);
    let cert = params.signed_by(&key, issuer).map_err(|e| cert_error(&what, &e))?;
    let mut written = vec![
        write_new(&cert_file(dir, name), &cert.pem(), 0o644, force)?,
        write_new(&key_file(dir, name), &key.serialize_pem(), 0o600, force)?,
    ];
    if is_drone_identity(name) {
        written.push(write_new(&mavlink_key_file(dir, name), &mavlink_key(), 0o600, force)?);
    }
    Ok(written)
}

/// A new MAVLink 2 signing key: 32 random bytes as 64 hexadecimal digits (the form PX4's and
/// MAVProxy's tools print). `rand`'s thread generator is a CSPRNG seeded by the OS.
fn mavlink_key() -> String {
    use rand::RngCore as _;
    let mut key = [0u8; 32];
    rand::rng().fill_bytes(&mut key);
    let mut hex = String::with_capacity(65);
    for b in key {
        let _ = write!(hex, "{b:02x}");
    }
    hex.push('\n');
    hex
}

fn valid_for(params: &mut CertificateParams, days: i64) {
    let now = time::OffsetDateTime::now_utc();
    // A day's slack for clocks that disagree a little.
    params.not_before = now - time::Duration::days(1);
    params.not_after = now + time::Duration::days(days);
}

fn check_name(name: &str) -> Result<(), KeysError> {
    let ok = (1..=64).contains(&name.len())
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        && name != "ca";
    if ok { Ok(()) } else { Err(KeysError::BadName(name.to_string())) }
}

/// Writes `text` to a new file of `mode` (or over an existing one when `force`).
fn write_new(path: &Path, text: &str, mode: u32, force: bool) -> Result<PathBuf, KeysError> {
    if force && path.exists() {
        std::fs::remove_file(path).map_err(|e| io(path, &e.to_string()))?;
    }
    let mut file = std::fs::OpenOptions::new().write(true).create_new(true).mode(mode).open(path).map_err(
        |e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => io(path, "already exists (--force replaces it)"),
            _ => io(path, &e.to_string()),
        },
    )?;
    file.write_all(text.as_bytes()).and_then(|()| file.sync_all()).map_err(|e| io(path, &e.to_string()))?;
    Ok(path.to_path_buf())
}

fn read(path: &Path) -> Result<String, KeysError> {
    std::fs::read_to_string(path).map_err(|e| {
        let hint =
            if e.kind() == std::io::ErrorKind::NotFound { " (`uav-ground keys init` makes it)" } else { "" };
        io(path, &format!("{e}{hint}"))
    })
}

fn io(path: &Path, reason: &str) -> KeysError {
    KeysError::Io { path: path.display().to_string(), reason: reason.to_string() }
}

fn cert_error(what: &str, e: &rcgen::Error) -> KeysError {
    KeysError::Certificate { what: what.to_string(), reason: e.to_string() }
}

#[cfg(test)]
mod tests {
    use std::os::unix::fs::PermissionsExt as _;

    use super::*;

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("uav-keys-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn mode(path: &Path) -> u32 {
        std::fs::metadata(path).unwrap().permissions().mode() & 0o777
    }

    #[test]
    fn a_fleet_is_made_with_private_keys_its_owner_alone_reads() {
        let dir = temp("init");
        let written = init(&dir, &["ground".into(), "uav1".into()]).unwrap();
        assert_eq!(written.len(), 7, "{written:?}");
        assert_eq!(mode(&dir), 0o700);
        for key in [CA_KEY, "ground.key", "uav1.key"] {
            assert_eq!(mode(&dir.join(key)), 0o600, "{key}");
            assert!(std::fs::read_to_string(dir.join(key)).unwrap().contains("PRIVATE KEY"));
        }
        // A drone also gets its autopilot link's signing key; the ground does not.
        let signing = std::fs::read_to_string(dir.join("uav1.mavlink")).unwrap();
        assert_eq!(mode(&dir.join("uav1.mavlink")), 0o600);
        assert!(signing.trim().len() == 64 && signing.trim().chars().all(|c| c.is_ascii_hexdigit()));
        assert!(!dir.join("ground.mavlink").exists());
        // A drone folder made before signing keys existed is completed.
        std::fs::remove_file(dir.join("uav1.mavlink")).unwrap();
        ensure(&dir, &["uav1".into()]).unwrap();
        assert_ne!(std::fs::read_to_string(dir.join("uav1.mavlink")).unwrap(), signing, "a new key");
        // A second init would orphan every member's certificate: refused.
        assert!(init(&dir, &[]).unwrap_err().to_string().contains("already there"));
        // Members are added later, signed by the same authority; an existing one is kept unless
        // forced.
        add(&dir, "uav2", false).unwrap();
        assert!(add(&dir, "uav2", false).unwrap_err().to_string().contains("--force"));
        add(&dir, "uav2", true).unwrap();
        assert!(add(&dir, "../x", false).is_err() && add(&dir, "ca", false).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn adding_to_a_folder_without_an_authority_says_how_to_make_one() {
        let err = add(&temp("none"), "uav1", false).unwrap_err().to_string();
        assert!(err.contains("ca.key") && err.contains("keys init"), "{err}");
    }
}
