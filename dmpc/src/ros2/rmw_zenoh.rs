//! rmw_zenoh's conventions, the wire of ROS 2's official zenoh middleware (Tier 1 since
//! Jazzy): the key expression of a topic's data, the liveliness tokens through which
//! `ros2 node list` and `ros2 topic list` see nodes and endpoints, and the attachment
//! every sample carries. The authority is ros2/rmw_zenoh: `docs/design.md` and
//! `rmw_zenoh_cpp/src/detail/{liveliness_utils,attachment_helpers}.cpp` (docs/DECISIONS.md,
//! "ROS 2 over rmw_zenoh").
//!
//! ```text
//! data:        <domain_id>/<topic without its leading '/'>/<dds type name>/<type hash>
//!              0/husky/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_9c45…8d2a
//! node:        @ros2_lv/<domain_id>/<zid>/<node id>/<node id>/NN/<enclave>/<namespace>/<node>
//! endpoint:    @ros2_lv/<domain_id>/<zid>/<node id>/<entity id>/MP|MS/<enclave>/<namespace>/<node>/
//!              <topic, '/' → '%'>/<dds type name>/<type hash>/<qos>
//! attachment:  sequence number i64 LE | source timestamp i64 LE (ns since the Unix epoch) |
//!              16 (the GID's length, one byte) | source GID, 16 bytes          = 33 bytes
//! ```
//!
//! The attachment is what zenoh-ext's serializer writes for rmw_zenoh's
//! `(int64, int64, std::array<uint8_t, 16>)`; rmw_zenoh's subscriptions drop a sample
//! without one. The namespace and enclave of dmpc's nodes are `/`, mangled to `%`; the
//! QoS part is rmw_zenoh's encoding of the default profile (reliable, volatile, keep last
//! 10), `::,:,:,:,,` (every field at its default is left empty).

use sha2::{Digest, Sha256};

use super::types::MessageDef;

/// The admin space of rmw_zenoh's liveliness tokens.
pub const ADMIN_SPACE: &str = "@ros2_lv";
/// rmw_zenoh's QoS part of a token for the default profile.
pub const DEFAULT_QOS: &str = "::,:,:,:,,";
/// The size of an attachment, bytes.
pub const ATTACHMENT_LEN: usize = 33;

/// `/` → `%` (rmw_zenoh's `mangle_name`, so a name is one chunk of a key expression).
#[must_use]
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// The key expression of a topic's data. `topic` is fully qualified (`/a/b`).
///
/// ```
/// use dmpc::ros2::{rmw_zenoh::topic_key, types::TWIST_MSG};
/// assert_eq!(
///     topic_key(0, "/husky/cmd_vel", &TWIST_MSG),
///     "0/husky/cmd_vel/geometry_msgs::msg::dds_::Twist_/\
///      RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
/// );
/// ```
#[must_use]
pub fn topic_key(domain_id: u32, topic: &str, ty: &MessageDef) -> String {
    format!(
        "{domain_id}/{}/{}/{}",
        topic.trim_matches('/'),
        ty.dds_name(),
        ty.type_hash()
    )
}

/// Who a token is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    /// A node (`NN`).
    Node,
    /// A publisher (`MP`).
    Publisher,
    /// A subscription (`MS`).
    Subscription,
}

impl EntityKind {
    fn code(self) -> &'static str {
        match self {
            EntityKind::Node => "NN",
            EntityKind::Publisher => "MP",
            EntityKind::Subscription => "MS",
        }
    }
}

/// The node a token belongs to: the session's zenoh id, the node's id in its context,
/// its name (namespace and enclave `/`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// The ROS domain id.
    pub domain_id: u32,
    /// The zenoh session id, as zenoh prints it.
    pub zid: String,
    /// The node's id in the context.
    pub node_id: u64,
    /// The node's name.
    pub name: String,
}

/// The liveliness token of the node itself.
#[must_use]
pub fn node_token(node: &NodeInfo) -> String {
    format!(
        "{ADMIN_SPACE}/{}/{}/{}/{}/{}/%/%/{}",
        node.domain_id,
        node.zid,
        node.node_id,
        node.node_id,
        EntityKind::Node.code(),
        node.name
    )
}

/// The liveliness token of a publisher or subscription `entity_id` of `node` on `topic`
/// (fully qualified).
#[must_use]
pub fn endpoint_token(
    node: &NodeInfo,
    kind: EntityKind,
    entity_id: u64,
    topic: &str,
    ty: &MessageDef,
) -> String {
    format!(
        "{ADMIN_SPACE}/{}/{}/{}/{entity_id}/{}/%/%/{}/{}/{}/{}/{DEFAULT_QOS}",
        node.domain_id,
        node.zid,
        node.node_id,
        kind.code(),
        node.name,
        mangle(topic),
        ty.dds_name(),
        ty.type_hash()
    )
}

/// An endpoint's GID: the first 16 bytes of the SHA-256 of its liveliness token (rmw_zenoh
/// hashes the token too, with XXH3-128; the GID only has to be unique and stable).
#[must_use]
pub fn gid_of(token: &str) -> [u8; 16] {
    let digest = Sha256::digest(token.as_bytes());
    let mut gid = [0u8; 16];
    gid.copy_from_slice(&digest[..16]);
    gid
}

/// The attachment of one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// The publisher's sequence number, from 1.
    pub sequence_number: i64,
    /// When it was published, ns since the Unix epoch (the publisher's system clock).
    pub source_timestamp_ns: i64,
    /// The publisher's GID.
    pub source_gid: [u8; 16],
}

/// An attachment that is not rmw_zenoh's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AttachmentError {
    /// The sample has none (rmw_zenoh drops these too).
    #[error("the sample has no attachment")]
    Missing,
    /// Not 33 bytes.
    #[error("an attachment has 33 bytes, got {0}")]
    Length(usize),
    /// The GID's length byte is not 16.
    #[error("the source GID's length is {0}, not 16")]
    GidLength(u8),
    /// A sequence number below 1.
    #[error("sequence number {0} is below 1")]
    Sequence(i64),
}

impl Attachment {
    /// The 33 bytes.
    #[must_use]
    pub fn to_bytes(&self) -> [u8; ATTACHMENT_LEN] {
        let mut out = [0u8; ATTACHMENT_LEN];
        out[..8].copy_from_slice(&self.sequence_number.to_le_bytes());
        out[8..16].copy_from_slice(&self.source_timestamp_ns.to_le_bytes());
        out[16] = 16;
        out[17..].copy_from_slice(&self.source_gid);
        out
    }

    /// Reads an attachment.
    ///
    /// # Errors
    /// [`AttachmentError`]: missing, not 33 bytes, a GID length other than 16, a
    /// sequence number below 1.
    pub fn from_bytes(bytes: Option<&[u8]>) -> Result<Self, AttachmentError> {
        let b = bytes.ok_or(AttachmentError::Missing)?;
        if b.len() != ATTACHMENT_LEN {
            return Err(AttachmentError::Length(b.len()));
        }
        if b[16] != 16 {
            return Err(AttachmentError::GidLength(b[16]));
        }
        let word = |i: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&b[i..i + 8]);
            i64::from_le_bytes(w)
        };
        let sequence_number = word(0);
        if sequence_number < 1 {
            return Err(AttachmentError::Sequence(sequence_number));
        }
        let mut source_gid = [0u8; 16];
        source_gid.copy_from_slice(&b[17..]);
        Ok(Attachment {
            sequence_number,
            source_timestamp_ns: word(8),
            source_gid,
        })
    }
}

/// Why a subscription refused a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// From another publisher than the one the subscription locked onto.
    OtherPublisher,
    /// A sequence number not above the last one accepted (a replay, or out of order).
    Replayed,
    /// A sequence number more than [`MAX_SEQUENCE_JUMP`] above the last one: a forged
    /// sample that would lock the real publisher out if it were taken.
    Jump,
}

/// The largest step in sequence number a subscription takes (at 100 Hz, over 15 minutes
/// of lost samples).
pub const MAX_SEQUENCE_JUMP: i64 = 100_000;

/// Which samples a subscription accepts: the first publisher that sends a valid sample
/// is the topic's source (motion capture publishes one topic per rigid body, a Husky
/// listens to one controller); from then on only its samples, each with a sequence
/// number above the last one taken, so a replayed or reordered sample and a second
/// publisher on the topic (a forger, or a misconfigured lab) are refused and counted, and
/// so is a sequence number too far ahead, which would otherwise lock the real publisher
/// out. A publisher that restarts has a new GID: it is refused until the next trial, whose
/// stale-pose watchdog has by then ended this one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SourceLock {
    source: Option<([u8; 16], i64)>,
}

impl SourceLock {
    /// Whether to take a sample with `attachment`; updates the lock if so.
    ///
    /// # Errors
    /// The [`Refusal`].
    pub fn admit(&mut self, attachment: &Attachment) -> Result<(), Refusal> {
        match &mut self.source {
            None => {
                self.source = Some((attachment.source_gid, attachment.sequence_number));
                Ok(())
            }
            Some((gid, _)) if *gid != attachment.source_gid => Err(Refusal::OtherPublisher),
            Some((_, last)) if attachment.sequence_number <= *last => Err(Refusal::Replayed),
            Some((_, last)) if attachment.sequence_number - *last > MAX_SEQUENCE_JUMP => {
                Err(Refusal::Jump)
            }
            Some((_, last)) => {
                *last = attachment.sequence_number;
                Ok(())
            }
        }
    }

    /// The GID locked onto.
    #[must_use]
    pub fn source(&self) -> Option<[u8; 16]> {
        self.source.map(|(g, _)| g)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::ros2::types::{POSE_STAMPED, TWIST_MSG};

    fn node() -> NodeInfo {
        NodeInfo {
            domain_id: 3,
            zid: "a1b2".into(),
            node_id: 0,
            name: "dmpc_world".into(),
        }
    }

    #[test]
    fn tokens_have_rmw_zenohs_layout() {
        assert_eq!(node_token(&node()), "@ros2_lv/3/a1b2/0/0/NN/%/%/dmpc_world");
        let t = endpoint_token(
            &node(),
            EntityKind::Publisher,
            4,
            "/cf1/pose",
            &POSE_STAMPED,
        );
        assert_eq!(
            t,
            "@ros2_lv/3/a1b2/0/4/MP/%/%/dmpc_world/%cf1%pose/geometry_msgs::msg::dds_::PoseStamped_/\
             RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8/::,:,:,:,,"
        );
        // rmw_zenoh's parser: 13 chunks, none empty.
        let parts: Vec<&str> = t.split('/').collect();
        assert_eq!(parts.len(), 13);
        assert!(parts.iter().all(|p| !p.is_empty()));
        let s = endpoint_token(
            &node(),
            EntityKind::Subscription,
            5,
            "/husky/cmd_vel",
            &TWIST_MSG,
        );
        assert!(s.contains("/5/MS/%/%/dmpc_world/%husky%cmd_vel/"), "{s}");
        assert_ne!(gid_of(&t), gid_of(&s));
    }

    #[test]
    fn attachments_round_trip_and_bad_ones_are_refused() {
        let a = Attachment {
            sequence_number: 7,
            source_timestamp_ns: 1_766_000_000_123_456_789,
            source_gid: [9; 16],
        };
        let b = a.to_bytes();
        assert_eq!(&b[..8], &7i64.to_le_bytes());
        assert_eq!(b[16], 16);
        assert_eq!(Attachment::from_bytes(Some(&b)).unwrap(), a);
        assert_eq!(Attachment::from_bytes(None), Err(AttachmentError::Missing));
        assert_eq!(
            Attachment::from_bytes(Some(&b[..32])),
            Err(AttachmentError::Length(32))
        );
        let mut bad = b;
        bad[16] = 15;
        assert_eq!(
            Attachment::from_bytes(Some(&bad)),
            Err(AttachmentError::GidLength(15))
        );
        let mut zero = b;
        zero[..8].copy_from_slice(&0i64.to_le_bytes());
        assert_eq!(
            Attachment::from_bytes(Some(&zero)),
            Err(AttachmentError::Sequence(0))
        );
    }

    #[test]
    fn the_lock_takes_one_publisher_in_order() {
        let at = |gid: u8, seq: i64| Attachment {
            sequence_number: seq,
            source_timestamp_ns: 0,
            source_gid: [gid; 16],
        };
        let mut lock = SourceLock::default();
        assert_eq!(lock.admit(&at(1, 5)), Ok(()));
        assert_eq!(lock.admit(&at(1, 6)), Ok(()));
        assert_eq!(lock.admit(&at(1, 6)), Err(Refusal::Replayed));
        assert_eq!(lock.admit(&at(1, 2)), Err(Refusal::Replayed));
        assert_eq!(lock.admit(&at(2, 100)), Err(Refusal::OtherPublisher));
        assert_eq!(lock.admit(&at(1, i64::MAX)), Err(Refusal::Jump));
        assert_eq!(lock.admit(&at(1, 6 + MAX_SEQUENCE_JUMP)), Ok(()));
        assert_eq!(lock.admit(&at(1, 7)), Err(Refusal::Replayed));
        assert_eq!(lock.source(), Some([1; 16]));
    }
}
