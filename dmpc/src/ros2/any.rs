//! One ROS 2 node, publisher or subscription on either middleware: rmw_zenoh's wire over
//! a zenoh session ([`super::node`]) or DDS through RustDDS ([`super::dds`], feature
//! `dds`), chosen by [`Rmw`]. What dmpc publishes and reads is the same on both; only
//! the subscription's defences differ in what identifies a publisher (rmw_zenoh's
//! attachment carries its GID and sequence number; DDS gives each sample its writer's
//! GUID and sequence number): both lock onto the first publisher and refuse the others'
//! samples and replays, counted as `other_publisher` and `replayed`.
//!
//! Behind the `zenoh` feature of `dmpc`.

use std::marker::PhantomData;
use std::time::Duration;

use zenoh::Session;

use super::cdr::{Clock, Odometry, PoseStamped, Twist, TwistStamped};
use super::node::{RosError, RosNode, RosPublisher, RosSubscription, SubscriptionStats};
use super::types::{self, MessageDef};
use crate::wire::WireError;

pub use super::Rmw;

/// A message dmpc reads: its definition and its CDR reader.
#[cfg(feature = "dds")]
pub trait Msg: Sized + super::dds::DdsMessage {
    /// The definition.
    fn def() -> &'static MessageDef;
    /// Reads CDR bytes (with the message's validation).
    ///
    /// # Errors
    /// The field refused.
    fn parse(bytes: &[u8]) -> Result<Self, WireError>;
}

/// A message dmpc reads: its definition and its CDR reader.
#[cfg(not(feature = "dds"))]
pub trait Msg: Sized {
    /// The definition.
    fn def() -> &'static MessageDef;
    /// Reads CDR bytes (with the message's validation).
    ///
    /// # Errors
    /// The field refused.
    fn parse(bytes: &[u8]) -> Result<Self, WireError>;
}

/// A message dmpc publishes.
pub trait PublishMsg: Msg {
    /// Its CDR bytes.
    fn cdr(&self) -> Vec<u8>;
}

macro_rules! msg {
    ($t:ty, $def:expr) => {
        impl Msg for $t {
            fn def() -> &'static MessageDef {
                &$def
            }
            fn parse(bytes: &[u8]) -> Result<Self, WireError> {
                <$t>::from_cdr(bytes)
            }
        }
    };
    ($t:ty, $def:expr, publish) => {
        msg!($t, $def);
        impl PublishMsg for $t {
            fn cdr(&self) -> Vec<u8> {
                self.to_cdr()
            }
        }
    };
}

msg!(PoseStamped, types::POSE_STAMPED, publish);
msg!(Twist, types::TWIST_MSG, publish);
msg!(TwistStamped, types::TWIST_STAMPED, publish);
msg!(Clock, types::CLOCK, publish);
msg!(Odometry, types::ODOMETRY);

#[cfg(not(feature = "dds"))]
fn dds_missing() -> RosError {
    RosError::Middleware("ROS 2 over DDS needs dmpc built with the `dds` feature".into())
}

/// A ROS 2 node on one middleware.
#[derive(Debug)]
pub enum AnyNode {
    /// On rmw_zenoh's wire.
    Zenoh(RosNode),
    /// On DDS.
    #[cfg(feature = "dds")]
    Dds(Box<super::dds::DdsNode>),
}

impl AnyNode {
    /// The node `name` in `domain_id` on `rmw` (`session` carries rmw_zenoh's wire).
    ///
    /// # Errors
    /// A bad name or domain id, a middleware that refuses, DDS without the feature.
    pub fn new(rmw: Rmw, session: &Session, domain_id: u32, name: &str) -> Result<Self, RosError> {
        match rmw {
            Rmw::Zenoh => Ok(AnyNode::Zenoh(RosNode::new(session, domain_id, name)?)),
            #[cfg(feature = "dds")]
            Rmw::Dds | Rmw::DdsLoopback => {
                let network = if rmw == Rmw::Dds {
                    super::dds::DdsNetwork::Default
                } else {
                    super::dds::DdsNetwork::LoopbackOnly
                };
                super::dds::DdsNode::new(domain_id, name, network)
                    .map(|n| AnyNode::Dds(Box::new(n)))
                    .map_err(|e| RosError::Middleware(e.to_string()))
            }
            #[cfg(not(feature = "dds"))]
            Rmw::Dds | Rmw::DdsLoopback => Err(dds_missing()),
        }
    }

    /// A publisher of `M` on `topic` (`what` names its flag or key in errors).
    ///
    /// # Errors
    /// A bad name, a declaration the middleware refuses.
    pub fn publisher<M: PublishMsg>(
        &mut self,
        what: &str,
        topic: &str,
    ) -> Result<Publisher<M>, RosError> {
        Ok(match self {
            AnyNode::Zenoh(n) => Publisher::Zenoh(n.publisher(what, topic, M::def())?, PhantomData),
            #[cfg(feature = "dds")]
            AnyNode::Dds(n) => Publisher::Dds(
                n.publisher(what, topic)
                    .map_err(|e| RosError::Middleware(e.to_string()))?,
            ),
        })
    }

    /// A subscription to `M` on `topic`.
    ///
    /// # Errors
    /// A bad name, a declaration the middleware refuses.
    pub fn subscription<M: Msg>(
        &mut self,
        what: &str,
        topic: &str,
    ) -> Result<Subscription<M>, RosError> {
        Ok(match self {
            AnyNode::Zenoh(n) => Subscription::Zenoh {
                sub: n.subscription(what, topic, M::def())?,
                malformed: 0,
                _m: PhantomData,
            },
            #[cfg(feature = "dds")]
            AnyNode::Dds(n) => Subscription::Dds {
                sub: Box::new(
                    n.subscription(what, topic)
                        .map_err(|e| RosError::Middleware(e.to_string()))?,
                ),
                queue: std::collections::VecDeque::new(),
            },
        })
    }
}

/// A publisher on one middleware.
#[derive(Debug)]
pub enum Publisher<M: PublishMsg> {
    /// rmw_zenoh.
    Zenoh(RosPublisher, PhantomData<M>),
    /// DDS.
    #[cfg(feature = "dds")]
    Dds(super::dds::DdsPublisher<M>),
}

impl<M: PublishMsg> Publisher<M> {
    /// Publishes `msg`.
    ///
    /// # Errors
    /// The middleware refused the sample.
    pub fn publish(&mut self, msg: &M) -> Result<(), RosError> {
        match self {
            Publisher::Zenoh(p, _) => p.publish(msg.cdr()),
            #[cfg(feature = "dds")]
            Publisher::Dds(p) => p
                .publish(msg)
                .map_err(|e| RosError::Middleware(e.to_string())),
        }
    }

    /// Samples published.
    #[must_use]
    pub fn published(&self) -> u64 {
        match self {
            Publisher::Zenoh(p, _) => p.published(),
            #[cfg(feature = "dds")]
            Publisher::Dds(p) => p.published(),
        }
    }
}

/// A subscription on one middleware.
#[derive(Debug)]
pub enum Subscription<M: Msg> {
    /// rmw_zenoh: the attachment checked, then the CDR.
    Zenoh {
        /// The subscription.
        sub: RosSubscription,
        /// Samples whose CDR was refused.
        malformed: u64,
        /// The message type.
        _m: PhantomData<M>,
    },
    /// DDS.
    #[cfg(feature = "dds")]
    Dds {
        /// The subscription.
        sub: Box<super::dds::DdsSubscription<M>>,
        /// Samples taken, not yet handed out.
        queue: std::collections::VecDeque<M>,
    },
}

/// What a subscription took and refused, on either middleware.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AnyStats {
    /// rmw_zenoh's counts (DDS: `taken`, `other_publisher`, `replayed`).
    pub zenoh: SubscriptionStats,
    /// Samples refused as malformed or invalid (CDR, non-finite, a bad quaternion).
    pub malformed: u64,
}

impl<M: Msg> Subscription<M> {
    /// The next valid message that has arrived, if any.
    pub fn take_next(&mut self) -> Option<M> {
        match self {
            Subscription::Zenoh { sub, malformed, .. } => {
                while let Some(s) = sub.next(Duration::ZERO) {
                    match M::parse(&s.cdr) {
                        Ok(m) => return Some(m),
                        Err(_) => *malformed += 1,
                    }
                }
                None
            }
            #[cfg(feature = "dds")]
            Subscription::Dds { sub, queue } => {
                if queue.is_empty() {
                    queue.extend(sub.take());
                }
                queue.pop_front()
            }
        }
    }

    /// What it took and refused so far.
    #[must_use]
    pub fn stats(&self) -> AnyStats {
        match self {
            Subscription::Zenoh { sub, malformed, .. } => AnyStats {
                zenoh: sub.stats(),
                malformed: *malformed,
            },
            #[cfg(feature = "dds")]
            Subscription::Dds { sub, .. } => {
                let s = sub.stats();
                AnyStats {
                    zenoh: SubscriptionStats {
                        taken: s.taken,
                        other_publisher: s.other_writer,
                        replayed: s.replayed,
                        ..SubscriptionStats::default()
                    },
                    malformed: s.invalid + s.undecodable,
                }
            }
        }
    }

    /// The fully qualified topic.
    #[must_use]
    pub fn topic(&self) -> &str {
        match self {
            Subscription::Zenoh { sub, .. } => sub.topic(),
            #[cfg(feature = "dds")]
            Subscription::Dds { sub, .. } => sub.topic(),
        }
    }
}

/// The carrier's velocity command publisher: `geometry_msgs/Twist`, or `TwistStamped`
/// (frame `base_link`) for a controller with `use_stamped_vel`.
#[derive(Debug)]
pub enum CmdVel {
    /// `Twist`.
    Twist(Publisher<Twist>),
    /// `TwistStamped`.
    Stamped(Publisher<TwistStamped>),
}

impl CmdVel {
    /// A publisher on `topic` of `node` (`what` names its flag or key in errors).
    ///
    /// # Errors
    /// A bad name, a declaration the middleware refuses.
    pub fn new(
        node: &mut AnyNode,
        what: &str,
        topic: &str,
        stamped: bool,
    ) -> Result<Self, RosError> {
        Ok(if stamped {
            CmdVel::Stamped(node.publisher(what, topic)?)
        } else {
            CmdVel::Twist(node.publisher(what, topic)?)
        })
    }

    /// Publishes `twist`, stamped `stamp_secs` (ROS time) when stamped.
    ///
    /// # Errors
    /// The middleware refused the sample.
    pub fn publish(&mut self, twist: Twist, stamp_secs: f64) -> Result<(), RosError> {
        match self {
            CmdVel::Twist(p) => p.publish(&twist),
            CmdVel::Stamped(p) => {
                let (sec, nanosec) = super::cdr::stamp(stamp_secs);
                p.publish(&TwistStamped {
                    sec,
                    nanosec,
                    frame_id: "base_link".into(),
                    twist,
                })
            }
        }
    }

    /// Commands published.
    #[must_use]
    pub fn published(&self) -> u64 {
        match self {
            CmdVel::Twist(p) => p.published(),
            CmdVel::Stamped(p) => p.published(),
        }
    }
}
