//! A ROS 2 node on a zenoh session, speaking rmw_zenoh ([`super::rmw_zenoh`]): its
//! liveliness token, publishers that attach rmw_zenoh's attachment to every sample and
//! subscriptions that check it. A stock ROS 2 installation with
//! `RMW_IMPLEMENTATION=rmw_zenoh_cpp`, connected to the same zenoh router or peers, lists
//! the node and its topics and echoes what it publishes.
//!
//! Behind the `zenoh` feature of `dmpc`.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use super::names::{self, NameError};
use super::rmw_zenoh::{
    Attachment, EntityKind, NodeInfo, Refusal, SourceLock, endpoint_token, gid_of, node_token,
    topic_key,
};
use super::types::MessageDef;

/// Samples a subscription holds before the oldest is dropped (a flood never blocks
/// zenoh's threads nor grows memory).
pub const SUBSCRIPTION_CAPACITY: usize = 256;
/// The largest payload a subscription decodes, bytes (a PoseStamped with a 256-byte
/// frame id is under 330).
pub const MAX_PAYLOAD: usize = 4096;

/// A ROS 2 endpoint could not be made or used.
#[derive(Debug, thiserror::Error)]
pub enum RosError {
    /// A name ROS would refuse.
    #[error(transparent)]
    Name(#[from] NameError),
    /// The other middleware (DDS) refused, or is not built in.
    #[error("{0}")]
    Middleware(String),
    /// zenoh refused a declaration or a put.
    #[error("zenoh ({what}): {reason}")]
    Zenoh {
        /// What was being done.
        what: String,
        /// zenoh's message.
        reason: String,
    },
}

fn zerr(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> RosError {
    let what = what.into();
    move |e| RosError::Zenoh {
        what,
        reason: e.to_string(),
    }
}

/// The system clock as ns since the Unix epoch (ROS time on hardware).
#[must_use]
pub fn system_time_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
}

/// A ROS 2 node: a name in a domain on a zenoh session.
pub struct RosNode {
    session: Session,
    info: NodeInfo,
    next_entity: u64,
    _token: LivelinessToken,
}

impl std::fmt::Debug for RosNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosNode")
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

impl RosNode {
    /// Declares the node `name` in `domain_id` on `session` (its liveliness token).
    ///
    /// # Errors
    /// [`RosError::Name`] for a bad name or domain id, [`RosError::Zenoh`] when the token
    /// cannot be declared.
    pub fn new(session: &Session, domain_id: u32, name: &str) -> Result<Self, RosError> {
        let name = names::node("ROS node name", name)?;
        let domain_id = names::domain_id(Some(domain_id), None)?;
        let info = NodeInfo {
            domain_id,
            zid: session.zid().to_string(),
            node_id: 0,
            name,
        };
        let key = node_token(&info);
        let token = session
            .liveliness()
            .declare_token(key.clone())
            .wait()
            .map_err(zerr(format!("declaring the node token {key}")))?;
        Ok(RosNode {
            session: session.clone(),
            info,
            next_entity: 1,
            _token: token,
        })
    }

    /// The node's identity in its tokens.
    #[must_use]
    pub fn info(&self) -> &NodeInfo {
        &self.info
    }

    fn endpoint(
        &mut self,
        kind: EntityKind,
        what: &str,
        topic: &str,
        ty: &MessageDef,
    ) -> Result<(String, String, LivelinessToken), RosError> {
        let topic = names::topic(what, topic)?;
        let id = self.next_entity;
        self.next_entity += 1;
        let token_key = endpoint_token(&self.info, kind, id, &topic, ty);
        let token = self
            .session
            .liveliness()
            .declare_token(token_key.clone())
            .wait()
            .map_err(zerr(format!("declaring the token of {topic}")))?;
        Ok((topic, token_key, token))
    }

    /// A publisher of `ty` on `topic` (a ROS name; `what` names its flag or key in
    /// errors).
    ///
    /// # Errors
    /// [`RosError`] for a bad name or a refused declaration.
    pub fn publisher(
        &mut self,
        what: &str,
        topic: &str,
        ty: &MessageDef,
    ) -> Result<RosPublisher, RosError> {
        let (topic, token_key, token) = self.endpoint(EntityKind::Publisher, what, topic, ty)?;
        let key = topic_key(self.info.domain_id, &topic, ty);
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .wait()
            .map_err(zerr(format!("declaring the publisher on {key}")))?;
        Ok(RosPublisher {
            publisher,
            gid: gid_of(&token_key),
            sequence_number: 0,
            topic,
            key,
            _token: token,
        })
    }

    /// A subscription to `ty` on `topic`. It matches any type hash, so publishers of
    /// distributions before Iron (`TypeHashNotSupported`) are heard as well.
    ///
    /// # Errors
    /// [`RosError`] for a bad name or a refused declaration.
    pub fn subscription(
        &mut self,
        what: &str,
        topic: &str,
        ty: &MessageDef,
    ) -> Result<RosSubscription, RosError> {
        let (topic, _, token) = self.endpoint(EntityKind::Subscription, what, topic, ty)?;
        let key = format!(
            "{}/{}/{}/*",
            self.info.domain_id,
            topic.trim_matches('/'),
            ty.dds_name()
        );
        let sub = self
            .session
            .declare_subscriber(key.clone())
            .with(RingChannel::new(SUBSCRIPTION_CAPACITY))
            .wait()
            .map_err(zerr(format!("declaring the subscriber on {key}")))?;
        Ok(RosSubscription {
            sub,
            lock: SourceLock::default(),
            stats: SubscriptionStats::default(),
            topic,
            _token: token,
        })
    }
}

/// A publisher: every sample carries the next sequence number, the system time and
/// this publisher's GID.
pub struct RosPublisher {
    publisher: Publisher<'static>,
    gid: [u8; 16],
    sequence_number: i64,
    topic: String,
    key: String,
    _token: LivelinessToken,
}

impl std::fmt::Debug for RosPublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosPublisher")
            .field("key", &self.key)
            .field("sequence_number", &self.sequence_number)
            .finish_non_exhaustive()
    }
}

impl RosPublisher {
    /// Publishes a CDR-serialised message.
    ///
    /// # Errors
    /// [`RosError::Zenoh`] when the put fails.
    pub fn publish(&mut self, cdr: Vec<u8>) -> Result<(), RosError> {
        self.sequence_number += 1;
        let attachment = Attachment {
            sequence_number: self.sequence_number,
            source_timestamp_ns: system_time_ns(),
            source_gid: self.gid,
        };
        self.publisher
            .put(cdr)
            .attachment(attachment.to_bytes().to_vec())
            .wait()
            .map_err(zerr(format!("publishing on {}", self.topic)))
    }

    /// The fully qualified topic.
    #[must_use]
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The data key expression.
    #[must_use]
    pub fn key(&self) -> &str {
        &self.key
    }

    /// Samples published.
    #[must_use]
    pub fn published(&self) -> u64 {
        u64::try_from(self.sequence_number).unwrap_or(0)
    }
}

/// What a subscription took and refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SubscriptionStats {
    /// Samples taken.
    pub taken: u64,
    /// Refused: no valid attachment.
    pub bad_attachment: u64,
    /// Refused: from a second publisher.
    pub other_publisher: u64,
    /// Refused: replayed or out of order, or a sequence number far ahead.
    pub replayed: u64,
    /// Refused: a payload over [`MAX_PAYLOAD`] bytes.
    pub oversized: u64,
}

/// One sample taken: the CDR bytes and their attachment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RosSample {
    /// The CDR payload (not yet decoded).
    pub cdr: Vec<u8>,
    /// The rmw_zenoh attachment.
    pub attachment: Attachment,
}

/// A subscription: it takes the samples of one publisher in order
/// ([`SourceLock`]) and counts what it refuses.
pub struct RosSubscription {
    sub: Subscriber<RingChannelHandler<Sample>>,
    lock: SourceLock,
    stats: SubscriptionStats,
    topic: String,
    _token: LivelinessToken,
}

impl std::fmt::Debug for RosSubscription {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosSubscription")
            .field("topic", &self.topic)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl RosSubscription {
    /// The next sample taken, waiting up to `timeout` (`Duration::ZERO`: only what has
    /// arrived); `None` when nothing acceptable arrived in time. Refused samples are
    /// counted in [`stats`](Self::stats) and skipped.
    #[must_use]
    pub fn next(&mut self, timeout: Duration) -> Option<RosSample> {
        let deadline = std::time::Instant::now() + timeout;
        // Bounded: a flood of refused samples cannot hold the caller here.
        for _ in 0..SUBSCRIPTION_CAPACITY * 2 {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let sample = if left.is_zero() {
                self.sub.try_recv().ok().flatten()
            } else {
                self.sub.recv_timeout(left).ok().flatten()
            }?;
            if let Some(s) = self.admit(&sample) {
                return Some(s);
            }
        }
        None
    }

    fn admit(&mut self, sample: &Sample) -> Option<RosSample> {
        let bytes = sample.attachment().map(zenoh::bytes::ZBytes::to_bytes);
        let Ok(attachment) = Attachment::from_bytes(bytes.as_deref()) else {
            self.stats.bad_attachment += 1;
            return None;
        };
        if sample.payload().len() > MAX_PAYLOAD {
            self.stats.oversized += 1;
            return None;
        }
        match self.lock.admit(&attachment) {
            Ok(()) => {
                self.stats.taken += 1;
                Some(RosSample {
                    cdr: sample.payload().to_bytes().into_owned(),
                    attachment,
                })
            }
            Err(Refusal::OtherPublisher) => {
                self.stats.other_publisher += 1;
                None
            }
            Err(Refusal::Replayed | Refusal::Jump) => {
                self.stats.replayed += 1;
                None
            }
        }
    }

    /// What was taken and refused so far.
    #[must_use]
    pub fn stats(&self) -> SubscriptionStats {
        self.stats
    }

    /// The fully qualified topic.
    #[must_use]
    pub fn topic(&self) -> &str {
        &self.topic
    }
}
