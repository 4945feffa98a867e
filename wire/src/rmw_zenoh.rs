//! How ROS 2's `rmw_zenoh` names and marks what it sends, so a ROS 2 machine sees our samples as
//! its own (rmw_zenoh's design document, `docs/design.md`): the data key of a topic or service, the
//! liveliness token of a node and of each of its publishers, subscribers and services, the QoS text
//! in those tokens, the 33-byte attachment on every sample and the 16-byte GID that names a sender.
//! Text and bytes only: the drone's ROS 2 face (`uav_protocol::ros2`) declares them on Zenoh.

use std::fmt;

use crate::type_hash;

/// Where rmw_zenoh's liveliness tokens live.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// What Humble's rmw_zenoh writes where later distributions write the type hash.
pub const HUMBLE_HASH: &str = "TypeHashNotSupported";

/// The ROS 2 distribution whose rmw_zenoh a face speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Distro {
    /// Humble: no type hashes in keys or tokens.
    Humble,
    /// Jazzy and later: REP-2011 `RIHS01_` hashes.
    Jazzy,
}

impl Distro {
    /// The hash slot of keys and tokens for `type_name` (`pkg/msg/Name` or `pkg/srv/Name`).
    pub fn hash_slot(self, type_name: &str) -> Result<String, crate::schema::SchemaError> {
        match self {
            Self::Humble => Ok(HUMBLE_HASH.to_string()),
            Self::Jazzy => type_hash::type_hash(type_name),
        }
    }
}

/// A fully qualified ROS 2 name (`/uav1/pose`) as a key's chunks: no leading or trailing slash.
fn key_name(fq_name: &str) -> &str {
    fq_name.trim_matches('/')
}

/// A name inside one liveliness chunk: every `/` becomes `%`, and the empty name is `%`.
pub fn mangle(name: &str) -> String {
    if name.is_empty() { "%".into() } else { name.replace('/', "%") }
}

/// The key samples of a topic (or requests of a service) travel on:
/// `<domain>/<name>/<dds type>/<hash slot>`, e.g. `0/uav1/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_10f3…`.
pub fn data_key(domain: u32, fq_name: &str, type_name: &str, hash_slot: &str) -> String {
    format!("{domain}/{}/{}/{hash_slot}", key_name(fq_name), type_hash::dds_type_name(type_name))
}

/// What a liveliness token announces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    /// A node.
    Node,
    /// A topic's publisher.
    Publisher,
    /// A topic's subscriber.
    Subscriber,
    /// A service's server.
    ServiceServer,
    /// A service's client.
    ServiceClient,
}

impl EntityKind {
    /// The token's two-letter code.
    pub fn code(self) -> &'static str {
        match self {
            Self::Node => "NN",
            Self::Publisher => "MP",
            Self::Subscriber => "MS",
            Self::ServiceServer => "SS",
            Self::ServiceClient => "SC",
        }
    }
}

/// A ROS 2 node as its tokens name it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeName {
    /// ROS domain id: the first chunk of every key.
    pub domain: u32,
    /// The Zenoh session id in hex, as the session reports it.
    pub zid: String,
    /// The node's number within the session.
    pub node_id: u64,
    /// Namespace, `/uav1` (`/` for none).
    pub namespace: String,
    /// Base name, `drone`.
    pub name: String,
}

impl NodeName {
    /// The node's own token: `@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<ns>/<name>`.
    pub fn token(&self) -> String {
        self.prefix(self.node_id, EntityKind::Node)
    }

    /// The token of entity `entity_id` of this node on `fq_name`, with its type and QoS.
    pub fn entity_token(
        &self,
        entity_id: u64,
        kind: EntityKind,
        fq_name: &str,
        type_name: &str,
        hash_slot: &str,
        qos: Qos,
    ) -> String {
        format!(
            "{}/{}/{}/{hash_slot}/{qos}",
            self.prefix(entity_id, kind),
            mangle(fq_name),
            type_hash::dds_type_name(type_name)
        )
    }

    fn prefix(&self, entity_id: u64, kind: EntityKind) -> String {
        // The enclave (SROS 2) is empty, so mangled to `%`.
        let namespace = if self.namespace == "/" { "" } else { &self.namespace };
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{entity_id}/{}/%/{}/{}",
            self.domain,
            self.zid,
            self.node_id,
            kind.code(),
            mangle(namespace),
            mangle(&self.name)
        )
    }
}

/// The QoS of an entity, as far as this system uses it: history keep-last of `depth`, no deadline,
/// lifespan or liveliness lease.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Reliable (ROS 2's default) or best effort (sensor data).
    pub reliable: bool,
    /// Transient local (late joiners get the last samples) or volatile (the default).
    pub transient_local: bool,
    /// Keep-last depth.
    pub depth: u32,
}

impl Qos {
    /// ROS 2's default: reliable, volatile, keep last 10.
    pub const DEFAULT: Self = Self { reliable: true, transient_local: false, depth: 10 };
    /// ROS 2's sensor-data profile: best effort, volatile, keep last 5.
    pub const SENSOR_DATA: Self = Self { reliable: false, transient_local: false, depth: 5 };
}

impl fmt::Display for Qos {
    /// rmw_zenoh's text: `<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan
    /// s>,<ns>:<liveliness>,<lease s>,<ns>`, each policy left empty where it is the default (reliable,
    /// volatile, keep-last, infinite, automatic) and the depth always written: `::,10:,:,:,,`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let reliability = if self.reliable { "" } else { "2" };
        let durability = if self.transient_local { "1" } else { "" };
        write!(f, "{reliability}:{durability}:,{}:,:,:,,", self.depth)
    }
}

/// The sender's 16-byte id: XXH3-128 of its liveliness token, low half first, little-endian (rmw_zenoh's
/// `generate_gid`, so a peer recomputes it from the token it sees).
pub fn gid(token: &str) -> [u8; 16] {
    xxhash_rust::xxh3::xxh3_128(token.as_bytes()).to_le_bytes()
}

/// The attachment on every sample, request and reply: which sample of which sender, sent when.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// The sender's count of what it sent, from 1.
    pub sequence: i64,
    /// When it was sent, ns since the Unix epoch.
    pub source_timestamp_ns: i64,
    /// The sender's [`gid`].
    pub gid: [u8; 16],
}

/// Bytes that are not an [`Attachment`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("not an rmw_zenoh attachment: {0} bytes where 33 are i64 sequence, i64 timestamp, 0x10, 16-byte gid")]
pub struct AttachmentError(pub usize);

impl Attachment {
    /// Its size on the wire.
    pub const LEN: usize = 33;

    /// zenoh-ext's serialization of `(i64, i64, [u8; 16])`, which rmw_zenoh writes: both integers
    /// little-endian, then the array's length as a one-byte LEB128 (16) and its bytes.
    pub fn encode(&self) -> [u8; Self::LEN] {
        let mut out = [0u8; Self::LEN];
        out[..8].copy_from_slice(&self.sequence.to_le_bytes());
        out[8..16].copy_from_slice(&self.source_timestamp_ns.to_le_bytes());
        out[16] = 16;
        out[17..].copy_from_slice(&self.gid);
        out
    }

    /// The inverse of [`Attachment::encode`].
    pub fn decode(bytes: &[u8]) -> Result<Self, AttachmentError> {
        let bad = || AttachmentError(bytes.len());
        let bytes: &[u8; Self::LEN] = bytes.try_into().map_err(|_| bad())?;
        if bytes[16] != 16 {
            return Err(bad());
        }
        let i64_at = |at: usize| i64::from_le_bytes(bytes[at..at + 8].try_into().unwrap_or_default());
        let mut gid = [0u8; 16];
        gid.copy_from_slice(&bytes[17..]);
        Ok(Self { sequence: i64_at(0), source_timestamp_ns: i64_at(8), gid })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// rmw_zenoh's design document, verbatim: a listener's node and subscription tokens, and
    /// talker's data key.
    const ZID: &str = "aac3178e146ba6f1fc6e6a4085e77f21";
    const STRING_HASH: &str = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";

    fn listener() -> NodeName {
        NodeName { domain: 0, zid: ZID.into(), node_id: 0, namespace: "/".into(), name: "listener".into() }
    }

    #[test]
    fn keys_and_tokens_are_the_design_documents() {
        assert_eq!(
            data_key(0, "/chatter", "std_msgs/msg/String", STRING_HASH),
            format!("0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}")
        );
        assert_eq!(listener().token(), format!("@ros2_lv/0/{ZID}/0/0/NN/%/%/listener"));
        let sub = listener().entity_token(
            10,
            EntityKind::Subscriber,
            "/chatter",
            "std_msgs/msg/String",
            STRING_HASH,
            Qos::DEFAULT,
        );
        assert_eq!(
            sub,
            format!(
                "@ros2_lv/0/{ZID}/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/{STRING_HASH}/::,10:,:,:,,"
            )
        );
    }

    #[test]
    fn a_namespace_and_a_service_mangle_into_one_chunk_each() {
        let node = NodeName { namespace: "/uav1".into(), name: "drone".into(), ..listener() };
        assert_eq!(node.token(), format!("@ros2_lv/0/{ZID}/0/0/NN/%/%uav1/drone"));
        let server = node.entity_token(
            3,
            EntityKind::ServiceServer,
            "/uav1/hold",
            "std_srvs/srv/Trigger",
            "H",
            Qos::DEFAULT,
        );
        assert_eq!(
            server,
            format!(
                "@ros2_lv/0/{ZID}/0/3/SS/%/%uav1/drone/%uav1%hold/std_srvs::srv::dds_::Trigger_/H/::,10:,:,:,,"
            )
        );
        assert_eq!(
            data_key(7, "/uav1/hold/", "std_srvs/srv/Trigger", "H"),
            "7/uav1/hold/std_srvs::srv::dds_::Trigger_/H"
        );
    }

    #[test]
    fn qos_writes_only_what_differs_from_the_default() {
        assert_eq!(Qos::DEFAULT.to_string(), "::,10:,:,:,,");
        assert_eq!(Qos::SENSOR_DATA.to_string(), "2::,5:,:,:,,");
        assert_eq!(Qos { transient_local: true, depth: 1, ..Qos::DEFAULT }.to_string(), ":1:,1:,:,:,,");
    }

    #[test]
    fn the_attachment_is_33_bytes_and_round_trips() {
        let a = Attachment { sequence: 7, source_timestamp_ns: 0x0102_0304_0506_0708, gid: [0xab; 16] };
        let bytes = a.encode();
        assert_eq!(&bytes[..8], &7i64.to_le_bytes());
        assert_eq!(&bytes[8..16], &0x0102_0304_0506_0708i64.to_le_bytes());
        assert_eq!(bytes[16], 0x10);
        assert_eq!(Attachment::decode(&bytes), Ok(a));
        assert_eq!(Attachment::decode(&bytes[..32]), Err(AttachmentError(32)));
        let mut wrong = bytes;
        wrong[16] = 15;
        assert!(Attachment::decode(&wrong).is_err());
    }

    #[test]
    fn the_gid_is_the_tokens_xxh3_128_low_half_first() {
        let token = listener().token();
        let h = xxhash_rust::xxh3::xxh3_128(token.as_bytes());
        let gid = gid(&token);
        assert_eq!(u64::from_le_bytes(gid[..8].try_into().unwrap()), h as u64);
        assert_eq!(u64::from_le_bytes(gid[8..].try_into().unwrap()), (h >> 64) as u64);
        assert_ne!(gid, super::gid("@ros2_lv/0/x/0/0/NN/%/%/talker"));
    }

    #[test]
    fn humble_writes_no_hash() {
        assert_eq!(Distro::Humble.hash_slot("geometry_msgs/msg/PoseStamped").unwrap(), HUMBLE_HASH);
        assert!(
            Distro::Jazzy.hash_slot("geometry_msgs/msg/PoseStamped").unwrap().starts_with("RIHS01_10f3786d")
        );
    }
}
