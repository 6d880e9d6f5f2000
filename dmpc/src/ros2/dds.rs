//! ROS 2 over DDS, the default middleware of a stock ROS 2 installation: a node on a
//! RustDDS participant (through `ros2-client`, pure Rust, no ROS installation) with
//! publishers and subscriptions of the messages of [`super::cdr`]. `ros2 topic list`,
//! `ros2 topic echo` and rviz on the same domain see the topics without a bridge.
//!
//! What goes on the wire, as every ROS 2 rmw implementation on DDS maps it:
//!
//! * a ROS topic `/husky/cmd_vel` (validated by [`names::topic`]) is the DDS topic
//!   `rt/husky/cmd_vel`;
//! * a message type `geometry_msgs/msg/Twist` is the DDS type
//!   `geometry_msgs::msg::dds_::Twist_` ([`MessageDef::dds_name`]), its samples plain
//!   little-endian CDR (XCDR1) of the `.msg` fields in order ([`idl`]);
//! * QoS, chosen so that whatever a ROS 2 publisher or subscription uses is matched
//!   (DDS matches a writer with a reader when the writer offers at least what the reader
//!   requests: reliable ≥ best effort, transient local ≥ volatile):
//!   - publishers: reliable, volatile, keep last [`HISTORY_DEPTH`] (ROS 2's default
//!     profile), matched by reliable and best-effort subscriptions alike (a Husky's
//!     `cmd_vel` subscription is reliable, and a best-effort publisher would not be
//!     matched by it);
//!   - subscriptions: [`ReaderQos::SensorData`] by default, best effort, volatile, keep
//!     last [`SENSOR_DATA_DEPTH`] (ROS 2's sensor-data profile), matched by reliable
//!     publishers and by the best-effort ones motion capture drivers commonly use; a lost
//!     sample is not repaired, the next one replaces it (newest wins).
//!     [`ReaderQos::Reliable`] asks for ROS 2's default profile instead;
//!   - a publisher whose QoS still does not match (a best-effort one under
//!     [`ReaderQos::Reliable`], an exclusive-ownership one, a latency budget) is not
//!     silently ignored: the subscription reports it by its GUID and the policy
//!     ([`DdsError::IncompatibleWriter`], counted in
//!     [`DdsSubscriptionStats::incompatible_writers`], logged once);
//! * the ROS domain id picks the DDS domain (RTPS ports `7400 + 250 × id + …`); the
//!   caller decides it (`ros2-client` does not read `ROS_DOMAIN_ID`; use
//!   [`names::domain_id`]).
//!
//! A subscription treats what it receives as hostile: it takes at most [`MAX_TAKE`]
//! samples per call and never blocks; RustDDS's reader cache is bounded (it drops the
//! oldest unread samples beyond its limits, 64 samples by default, as samples arrive, and
//! caps in bytes what it withholds while repairing a gap); and every sample goes through
//! the same `validate` as a CDR-read message
//! (non-finite numbers, nanoseconds of 1e9 or more, frame ids over
//! [`super::cdr::MAX_FRAME_ID`] bytes and non-unit quaternions refused, near-unit ones
//! normalised); refused samples are counted in [`DdsSubscriptionStats`], never delivered.
//! It takes one writer's samples ([`WriterLock`], as rmw_zenoh's pose input takes one
//! publisher's): the first writer (by its GUID) whose sample is valid is the topic's
//! source; a second writer's samples are refused and counted (and logged once per
//! writer), and so is a sample of the source whose sequence number is not above the last
//! one taken. The lock outlives its writer: a motion capture driver that restarts has a
//! new GUID and is refused until the next trial, whose stale-pose watchdog has by then
//! ended this one.
//!
//! Publishing never waits either. Keep-last is DDS's "newest wins": a subscriber that
//! reads slower than we publish may see only the newest [`HISTORY_DEPTH`] of a burst (the
//! tests measure it). RustDDS's reliable send window (8192 unacknowledged or unsent
//! samples, its default) bounds what a reader that never acknowledges can make it hold;
//! when it is full the sample is dropped and [`DdsError::Full`] returned at once (a
//! control loop must not stall behind a stuck reader).
//!
//! `ros2 node list` and `ros2 topic info -v` name the node and its endpoints from the
//! `ParticipantEntitiesInfo` that `ros2-client` publishes on `ros_discovery_info`
//! (reliable, transient local, keep last 1, so a tool started later still gets it) when
//! the node and each endpoint are made. The node does not run `ros2-client`'s spinner
//! (its task reads the graph, `/clock` and parameter requests, none of which dmpc uses):
//! it answers no parameter services.
//!
//! Behind the `dds` feature of `dmpc`.

use std::net::Ipv4Addr;

use ros2_client::dds::rustdds::{DomainParticipantBuilder, RTPSEntity};
use ros2_client::dds::{Context, Node, Publisher, Subscription};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    MessageTypeName, Name, NodeName, NodeOptions, QosProfile, ReadError, WriteError,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

use super::cdr::{self, Odometry, PoseStamped, Twist, TwistStamped};
use super::names::{self, NameError};
use super::types::{self, MessageDef};
use crate::wire::WireError;

pub mod watch;

use watch::{Discovery, guid_bytes};
pub use watch::{Guid, WriterLock, WriterRefusal, guid_string};

/// Samples a subscription reads per call at most (a flood cannot hold the caller).
pub const MAX_TAKE: usize = 256;
/// The QoS history depth of every publisher and of a [`ReaderQos::Reliable`]
/// subscription (ROS 2's default): the newest samples DDS guarantees to keep for a slow
/// reader.
pub const HISTORY_DEPTH: usize = 10;
/// The history depth of a [`ReaderQos::SensorData`] subscription (ROS 2's
/// `rmw_qos_profile_sensor_data`).
pub const SENSOR_DATA_DEPTH: usize = 5;
/// The most writers a subscription logs by name when it refuses them (every refusal is
/// counted all the same).
pub const MAX_LOGGED_WRITERS: usize = 16;

/// The QoS a subscription requests. DDS matches a writer with a reader when the writer
/// offers at least what the reader requests (reliable ≥ best effort, transient local ≥
/// volatile, keep-last depths independent).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum ReaderQos {
    /// ROS 2's sensor-data profile: best effort, volatile, keep last
    /// [`SENSOR_DATA_DEPTH`]. Reliable and best-effort writers are both matched; a
    /// sample lost on the way is not repaired (the next one replaces it), which is what
    /// a pose, odometry or velocity stream wants.
    #[default]
    SensorData,
    /// ROS 2's default profile: reliable, volatile, keep last [`HISTORY_DEPTH`]. A
    /// best-effort writer is not matched; the subscription names it
    /// ([`DdsError::IncompatibleWriter`]).
    Reliable,
}

/// A DDS endpoint could not be made or used.
#[derive(Debug, Clone, thiserror::Error)]
pub enum DdsError {
    /// A name or domain id ROS would refuse.
    #[error(transparent)]
    Name(#[from] NameError),
    /// A topic name `ros2-client` refuses although ROS accepts it (it refuses `__`).
    #[error("DDS topic {topic:?}: {reason}")]
    TopicName {
        /// The fully qualified ROS topic.
        topic: String,
        /// `ros2-client`'s reason.
        reason: String,
    },
    /// RustDDS or `ros2-client` refused to create something or to publish.
    #[error("DDS ({what}): {reason}")]
    Dds {
        /// What was being done.
        what: String,
        /// The middleware's message.
        reason: String,
    },
    /// A publisher's reliable send window is full (RustDDS holds 8192 samples a
    /// subscriber has not acknowledged, or the socket has not drained): the sample was
    /// dropped.
    #[error("DDS topic {topic}: send window full, sample dropped")]
    Full {
        /// The fully qualified ROS topic.
        topic: String,
    },
    /// A received sample that does not decode as its type.
    #[error("DDS topic {topic}: undecodable sample: {reason}")]
    Undecodable {
        /// The fully qualified ROS topic.
        topic: String,
        /// The decoder's message.
        reason: String,
    },
    /// A received sample refused by the message's validation.
    #[error("DDS topic {topic}: {error}")]
    Invalid {
        /// The fully qualified ROS topic.
        topic: String,
        /// The field and value refused (part of the message, not a source: printed once).
        error: WireError,
    },
    /// A sample from a second writer on the topic, refused: the subscription takes the
    /// samples of the first writer that sent a valid one ([`WriterLock`]).
    #[error(
        "DDS topic {topic}: samples of writer {writer} refused: the subscription takes only \
         writer {locked}'s, the first whose sample was valid (two publishers on one topic)"
    )]
    OtherWriter {
        /// The fully qualified ROS topic.
        topic: String,
        /// The refused writer's GUID ([`guid_string`]).
        writer: String,
        /// The locked writer's GUID.
        locked: String,
    },
    /// A sample of the locked writer whose sequence number is not above the last one
    /// taken.
    #[error(
        "DDS topic {topic}: sample {sequence_number} of writer {writer} refused: not after \
         the last one taken, {last}"
    )]
    Replayed {
        /// The fully qualified ROS topic.
        topic: String,
        /// The writer's GUID.
        writer: String,
        /// The refused sample's sequence number.
        sequence_number: i64,
        /// The last sequence number taken.
        last: i64,
    },
    /// A writer on the topic that DDS did not match with the subscription: its QoS offers
    /// less than the subscription requests, so none of its samples arrive.
    #[error(
        "DDS topic {topic}: writer {writer} is not heard: its QoS policy {policy} does not \
         match the subscription's{}",
        describe_offer(requested, offered)
    )]
    IncompatibleWriter {
        /// The fully qualified ROS topic.
        topic: String,
        /// The writer's GUID.
        writer: String,
        /// The DDS policy (`RELIABILITY`, `DURABILITY`, ...).
        policy: &'static str,
        /// What the subscription requests (empty when not spelled out).
        requested: String,
        /// What the writer offers.
        offered: String,
    },
}

fn describe_offer(requested: &str, offered: &str) -> String {
    if requested.is_empty() && offered.is_empty() {
        String::new()
    } else {
        format!(" (requested {requested}, offered {offered})")
    }
}

fn dds_err(what: impl Into<String>) -> impl FnOnce(String) -> DdsError {
    let what = what.into();
    move |reason| DdsError::Dds { what, reason }
}

/// Which networks the DDS participant uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DdsNetwork {
    /// Every interface RustDDS finds, multicast discovery (a lab network).
    #[default]
    Default,
    /// 127.0.0.1 only, unicast discovery on the loopback: tests and single-machine labs.
    /// A peer must be told the same (Cyclone DDS: `NetworkInterface address="127.0.0.1"`,
    /// `AllowMulticast` false, a `Peer` at 127.0.0.1).
    LoopbackOnly,
}

/// The wire structs `ros2-client` serialises: one per `.msg`, the fields in the order and
/// of the types of the definition, so serde writes exactly the CDR of ROS 2 (fixed
/// arrays without a length, strings with a `u32` length counting their NUL).
pub mod idl {
    use serde::{Deserialize, Serialize};

    /// `builtin_interfaces/msg/Time`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Time {
        /// Seconds.
        pub sec: i32,
        /// Nanoseconds, below 1e9.
        pub nanosec: u32,
    }

    /// `std_msgs/msg/Header`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct Header {
        /// The stamp.
        pub stamp: Time,
        /// The frame.
        pub frame_id: String,
    }

    /// `geometry_msgs/msg/Point` (and, same layout, `Vector3`).
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Point {
        /// x.
        pub x: f64,
        /// y.
        pub y: f64,
        /// z.
        pub z: f64,
    }

    /// `geometry_msgs/msg/Vector3`.
    pub type Vector3 = Point;

    /// `geometry_msgs/msg/Quaternion`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Quaternion {
        /// x.
        pub x: f64,
        /// y.
        pub y: f64,
        /// z.
        pub z: f64,
        /// w.
        pub w: f64,
    }

    /// `geometry_msgs/msg/Pose`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Pose {
        /// Position, m.
        pub position: Point,
        /// Orientation.
        pub orientation: Quaternion,
    }

    /// `geometry_msgs/msg/PoseStamped`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct PoseStamped {
        /// Header.
        pub header: Header,
        /// Pose.
        pub pose: Pose,
    }

    /// `geometry_msgs/msg/Twist`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Twist {
        /// m/s.
        pub linear: Vector3,
        /// rad/s.
        pub angular: Vector3,
    }

    /// `geometry_msgs/msg/TwistStamped`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct TwistStamped {
        /// Header.
        pub header: Header,
        /// Twist.
        pub twist: Twist,
    }

    /// `rosgraph_msgs/msg/Clock`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Clock {
        /// The time.
        pub clock: Time,
    }

    /// A `float64[36]` covariance (serde derives stop at 32 elements; CDR writes a fixed
    /// array as its elements, no length).
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Covariance(pub [f64; 36]);

    impl Default for Covariance {
        fn default() -> Self {
            Covariance([0.0; 36])
        }
    }

    impl Serialize for Covariance {
        fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            use serde::ser::SerializeTuple;
            let mut t = s.serialize_tuple(36)?;
            for v in &self.0 {
                t.serialize_element(v)?;
            }
            t.end()
        }
    }

    impl<'de> Deserialize<'de> for Covariance {
        fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            struct V;
            impl<'de> serde::de::Visitor<'de> for V {
                type Value = Covariance;
                fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                    f.write_str("36 float64")
                }
                fn visit_seq<A: serde::de::SeqAccess<'de>>(
                    self,
                    mut seq: A,
                ) -> Result<Covariance, A::Error> {
                    let mut c = [0.0; 36];
                    for (i, x) in c.iter_mut().enumerate() {
                        *x = seq
                            .next_element()?
                            .ok_or_else(|| serde::de::Error::invalid_length(i, &self))?;
                    }
                    Ok(Covariance(c))
                }
            }
            d.deserialize_tuple(36, V)
        }
    }

    /// `geometry_msgs/msg/PoseWithCovariance`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct PoseWithCovariance {
        /// Pose.
        pub pose: Pose,
        /// Row-major 6×6 covariance.
        pub covariance: Covariance,
    }

    /// `geometry_msgs/msg/TwistWithCovariance`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct TwistWithCovariance {
        /// Twist.
        pub twist: Twist,
        /// Row-major 6×6 covariance.
        pub covariance: Covariance,
    }

    /// `nav_msgs/msg/Odometry`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct Odometry {
        /// Header (the odometry frame).
        pub header: Header,
        /// The base frame.
        pub child_frame_id: String,
        /// Pose in `header.frame_id`.
        pub pose: PoseWithCovariance,
        /// Twist in `child_frame_id`.
        pub twist: TwistWithCovariance,
    }
}

fn xyz(v: [f64; 3]) -> idl::Point {
    idl::Point {
        x: v[0],
        y: v[1],
        z: v[2],
    }
}

fn arr(p: idl::Point) -> [f64; 3] {
    [p.x, p.y, p.z]
}

fn quat(q: [f64; 4]) -> idl::Quaternion {
    idl::Quaternion {
        x: q[0],
        y: q[1],
        z: q[2],
        w: q[3],
    }
}

fn header(sec: i32, nanosec: u32, frame_id: &str) -> idl::Header {
    idl::Header {
        stamp: idl::Time { sec, nanosec },
        frame_id: frame_id.to_owned(),
    }
}

/// A message dmpc exchanges over DDS: its definition, its wire struct and the
/// conversions, the received direction through the message's validation.
pub trait DdsMessage: Sized {
    /// The definition: `name` (`pkg/msg/Name`) and [`MessageDef::dds_name`], the DDS
    /// type name.
    const DEF: MessageDef;
    /// The wire struct ([`idl`]).
    type Idl: Serialize + DeserializeOwned + 'static;
    /// The wire struct of this message.
    fn to_idl(&self) -> Self::Idl;
    /// The message a received wire struct gives, if it passes validation.
    ///
    /// # Errors
    /// The [`WireError`] of the message's `validate`, naming the field.
    fn from_idl(idl: Self::Idl) -> Result<Self, WireError>;
}

/// `geometry_msgs/msg/PoseStamped`; received through [`PoseStamped::validate`].
impl DdsMessage for PoseStamped {
    const DEF: MessageDef = types::POSE_STAMPED;
    type Idl = idl::PoseStamped;
    fn to_idl(&self) -> idl::PoseStamped {
        idl::PoseStamped {
            header: header(self.sec, self.nanosec, &self.frame_id),
            pose: idl::Pose {
                position: xyz(self.position_m),
                orientation: quat(self.orientation_xyzw),
            },
        }
    }
    fn from_idl(m: idl::PoseStamped) -> Result<Self, WireError> {
        let q = m.pose.orientation;
        PoseStamped {
            sec: m.header.stamp.sec,
            nanosec: m.header.stamp.nanosec,
            frame_id: m.header.frame_id,
            position_m: arr(m.pose.position),
            orientation_xyzw: [q.x, q.y, q.z, q.w],
        }
        .validate()
    }
}

/// `geometry_msgs/msg/Twist`; received through [`Twist::validate`].
impl DdsMessage for Twist {
    const DEF: MessageDef = types::TWIST_MSG;
    type Idl = idl::Twist;
    fn to_idl(&self) -> idl::Twist {
        idl::Twist {
            linear: xyz(self.linear),
            angular: xyz(self.angular),
        }
    }
    fn from_idl(m: idl::Twist) -> Result<Self, WireError> {
        Twist {
            linear: arr(m.linear),
            angular: arr(m.angular),
        }
        .validate()
    }
}

/// `geometry_msgs/msg/TwistStamped`; received through [`TwistStamped::validate`].
impl DdsMessage for TwistStamped {
    const DEF: MessageDef = types::TWIST_STAMPED;
    type Idl = idl::TwistStamped;
    fn to_idl(&self) -> idl::TwistStamped {
        idl::TwistStamped {
            header: header(self.sec, self.nanosec, &self.frame_id),
            twist: self.twist.to_idl(),
        }
    }
    fn from_idl(m: idl::TwistStamped) -> Result<Self, WireError> {
        TwistStamped {
            sec: m.header.stamp.sec,
            nanosec: m.header.stamp.nanosec,
            frame_id: m.header.frame_id,
            twist: Twist {
                linear: arr(m.twist.linear),
                angular: arr(m.twist.angular),
            },
        }
        .validate()
    }
}

/// `nav_msgs/msg/Odometry`; received through [`Odometry::validate`] and the covariances
/// checked finite as [`Odometry::from_cdr`] checks them. Published with zero
/// covariances ([`Odometry`] does not keep them).
impl DdsMessage for Odometry {
    const DEF: MessageDef = types::ODOMETRY;
    type Idl = idl::Odometry;
    fn to_idl(&self) -> idl::Odometry {
        idl::Odometry {
            header: header(self.stamp.0, self.stamp.1, &self.frame_id),
            child_frame_id: self.child_frame_id.clone(),
            pose: idl::PoseWithCovariance {
                pose: idl::Pose {
                    position: xyz(self.position_m),
                    orientation: quat(self.orientation_xyzw),
                },
                covariance: idl::Covariance::default(),
            },
            twist: idl::TwistWithCovariance {
                twist: idl::Twist {
                    linear: xyz(self.linear),
                    angular: xyz(self.angular),
                },
                covariance: idl::Covariance::default(),
            },
        }
    }
    fn from_idl(m: idl::Odometry) -> Result<Self, WireError> {
        cdr::check_finite("Odometry.pose.covariance", &m.pose.covariance.0)?;
        cdr::check_finite("Odometry.twist.covariance", &m.twist.covariance.0)?;
        let q = m.pose.pose.orientation;
        Odometry {
            stamp: (m.header.stamp.sec, m.header.stamp.nanosec),
            frame_id: m.header.frame_id,
            child_frame_id: m.child_frame_id,
            position_m: arr(m.pose.pose.position),
            orientation_xyzw: [q.x, q.y, q.z, q.w],
            linear: arr(m.twist.twist.linear),
            angular: arr(m.twist.twist.angular),
        }
        .validate()
    }
}

pub use super::cdr::Clock;

/// `rosgraph_msgs/msg/Clock`; a received one must have nanoseconds below 1e9.
impl DdsMessage for Clock {
    const DEF: MessageDef = types::CLOCK;
    type Idl = idl::Clock;
    fn to_idl(&self) -> idl::Clock {
        idl::Clock {
            clock: idl::Time {
                sec: self.sec,
                nanosec: self.nanosec,
            },
        }
    }
    fn from_idl(m: idl::Clock) -> Result<Self, WireError> {
        if m.clock.nanosec >= 1_000_000_000 {
            return Err(WireError::Invalid {
                field: "Clock.clock.nanosec",
                value: f64::from(m.clock.nanosec),
            });
        }
        Ok(Clock {
            sec: m.clock.sec,
            nanosec: m.clock.nanosec,
        })
    }
}

/// The `ros2-client` type name of a definition (`pkg`, `Name`), whose DDS name is
/// [`MessageDef::dds_name`].
fn type_name(def: &MessageDef) -> MessageTypeName {
    let mut parts = def.name.split('/');
    let package = parts.next().unwrap_or_default();
    let name = parts.next_back().unwrap_or_default();
    MessageTypeName::new(package, name)
}

/// ROS 2's default QoS: reliable (a full send window fails at once), volatile, keep last
/// [`HISTORY_DEPTH`]; what every publisher offers.
fn qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Fail)
        .durability(Durability::Volatile)
        .history(History::KeepLast {
            depth: HISTORY_DEPTH,
        })
}

/// What a subscription requests.
fn reader_qos(choice: ReaderQos) -> QosProfile {
    match choice {
        ReaderQos::Reliable => qos(),
        ReaderQos::SensorData => QosProfile::subscription_default()
            .reliability_best_effort()
            .durability(Durability::Volatile)
            .history(History::KeepLast {
                depth: SENSOR_DATA_DEPTH,
            }),
    }
}

/// A ROS 2 node on its own DDS participant in one domain.
pub struct DdsNode {
    node: Node,
    name: String,
    domain_id: u32,
    participant: Guid,
    discovery: Discovery,
}

impl std::fmt::Debug for DdsNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DdsNode")
            .field("name", &self.name)
            .field("domain_id", &self.domain_id)
            .finish_non_exhaustive()
    }
}

impl DdsNode {
    /// The node `name` (namespace `/`) on a new DDS participant in `domain_id`, on the
    /// networks `network` says.
    ///
    /// # Errors
    /// [`DdsError::Name`] for a bad node name or a domain id above
    /// [`names::MAX_DOMAIN_ID`], [`DdsError::Dds`] when RustDDS cannot make the
    /// participant (its ports taken, no usable interface) or the node.
    pub fn new(domain_id: u32, name: &str, network: DdsNetwork) -> Result<Self, DdsError> {
        let name = names::node("ROS node name", name)?;
        let domain_id = names::domain_id(Some(domain_id), None)?;
        let dds_domain = u16::try_from(domain_id).map_err(|_| NameError {
            what: "--ros-domain-id".into(),
            name: domain_id.to_string(),
            reason: "is not a DDS domain id",
        })?;
        let mut builder = DomainParticipantBuilder::new(dds_domain);
        if network == DdsNetwork::LoopbackOnly {
            builder = builder.with_only_networks([Ipv4Addr::LOCALHOST]);
        }
        let what = format!("the DDS participant of domain {domain_id}");
        let participant = builder
            .build()
            .map_err(|e| e.to_string())
            .map_err(dds_err(what.clone()))?;
        let discovery = Discovery::new(participant.status_listener());
        let participant_guid = guid_bytes(participant.guid());
        let context = Context::from_domain_participant(participant)
            .map_err(|e| e.to_string())
            .map_err(dds_err(what))?;
        let node_name = NodeName::new("/", &name)
            .map_err(|e| e.to_string())
            .map_err(dds_err(format!("the node name {name:?}")))?;
        let options = NodeOptions::new().start_parameter_services(false);
        let node = context
            .new_node(node_name, options)
            .map_err(|e| e.to_string())
            .map_err(dds_err(format!("the node {name}")))?;
        Ok(DdsNode {
            node,
            name,
            domain_id,
            participant: participant_guid,
            discovery,
        })
    }

    /// The GUID of the node's DDS participant (what `ros_discovery_info` lists it under).
    #[must_use]
    pub fn participant_guid(&self) -> Guid {
        self.participant
    }

    /// The node's name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The ROS domain id.
    #[must_use]
    pub fn domain_id(&self) -> u32 {
        self.domain_id
    }

    fn topic<M: DdsMessage>(
        &self,
        what: &str,
        topic: &str,
    ) -> Result<(String, ros2_client::dds::rustdds::Topic), DdsError> {
        let full = names::topic(what, topic)?;
        let name = Name::parse(&full).map_err(|e| DdsError::TopicName {
            topic: full.clone(),
            reason: e.to_string(),
        })?;
        let t = self
            .node
            .create_topic(&name, type_name(&M::DEF), &qos())
            .map_err(|e| e.to_string())
            .map_err(dds_err(format!("the topic {full} ({})", M::DEF.name)))?;
        Ok((full, t))
    }

    /// A publisher of `M` on `topic`, a ROS name (`what` names its flag or key in
    /// errors): DDS topic `rt/<topic>`, type [`DdsMessage::DEF`]'s `dds_name()`, QoS
    /// reliable, volatile, keep last [`HISTORY_DEPTH`].
    ///
    /// # Errors
    /// [`DdsError::Name`] or [`DdsError::TopicName`] for a bad topic, [`DdsError::Dds`]
    /// when RustDDS refuses the topic (say, declared with another type) or the writer.
    pub fn publisher<M: DdsMessage>(
        &mut self,
        what: &str,
        topic: &str,
    ) -> Result<DdsPublisher<M>, DdsError> {
        let (topic, t) = self.topic::<M>(what, topic)?;
        let publisher = self
            .node
            .create_publisher::<M::Idl>(&t, Some(qos()))
            .map_err(|e| e.to_string())
            .map_err(dds_err(format!("the publisher on {topic}")))?;
        Ok(DdsPublisher {
            publisher,
            topic,
            published: 0,
            dropped: 0,
        })
    }

    /// A subscription to `M` on `topic` (as [`publisher`](Self::publisher)) with
    /// [`ReaderQos::SensorData`]: it matches every publisher of the type on the topic,
    /// reliable or best effort, and takes the samples of the first one whose sample is
    /// valid ([`WriterLock`]).
    ///
    /// # Errors
    /// As [`publisher`](Self::publisher).
    pub fn subscription<M: DdsMessage>(
        &mut self,
        what: &str,
        topic: &str,
    ) -> Result<DdsSubscription<M>, DdsError> {
        self.subscription_with(what, topic, ReaderQos::default())
    }

    /// A subscription to `M` on `topic` requesting `qos`.
    ///
    /// # Errors
    /// As [`publisher`](Self::publisher).
    pub fn subscription_with<M: DdsMessage>(
        &mut self,
        what: &str,
        topic: &str,
        qos: ReaderQos,
    ) -> Result<DdsSubscription<M>, DdsError> {
        let (topic, t) = self.topic::<M>(what, topic)?;
        let sub = self
            .node
            .create_subscription::<M::Idl>(&t, Some(reader_qos(qos)))
            .map_err(|e| e.to_string())
            .map_err(dds_err(format!("the subscription to {topic}")))?;
        Ok(DdsSubscription {
            reader: guid_bytes(sub.guid()),
            sub,
            topic,
            qos,
            lock: WriterLock::default(),
            discovery: self.discovery.clone(),
            incompatible_seen: Vec::new(),
            logged_writers: Vec::new(),
            stats: DdsSubscriptionStats::default(),
            last_refusal: None,
        })
    }
}

/// A publisher of `M` on one topic.
pub struct DdsPublisher<M: DdsMessage> {
    publisher: Publisher<M::Idl>,
    topic: String,
    published: u64,
    dropped: u64,
}

impl<M: DdsMessage> std::fmt::Debug for DdsPublisher<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DdsPublisher")
            .field("topic", &self.topic)
            .field("type", &M::DEF.name)
            .field("published", &self.published)
            .field("dropped", &self.dropped)
            .finish_non_exhaustive()
    }
}

impl<M: DdsMessage> DdsPublisher<M> {
    /// Publishes `msg` (serialised as [`DdsMessage::to_idl`] gives it); never waits.
    ///
    /// # Errors
    /// [`DdsError::Full`] when the reliable send window is full (the sample is dropped
    /// and counted), [`DdsError::Dds`] when RustDDS fails otherwise.
    pub fn publish(&mut self, msg: &M) -> Result<(), DdsError> {
        match self.publisher.publish(msg.to_idl()) {
            Ok(()) => {
                self.published += 1;
                Ok(())
            }
            Err(WriteError::WouldBlock { .. }) => {
                self.dropped += 1;
                Err(DdsError::Full {
                    topic: self.topic.clone(),
                })
            }
            Err(e) => {
                self.dropped += 1;
                Err(DdsError::Dds {
                    what: format!("publishing on {}", self.topic),
                    reason: e.to_string(),
                })
            }
        }
    }

    /// The fully qualified ROS topic (the DDS topic is `rt` and this).
    #[must_use]
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The GUID of the publisher's DDS writer (its GID in `ros_discovery_info`).
    #[must_use]
    pub fn guid(&self) -> Guid {
        guid_bytes(self.publisher.guid())
    }

    /// Samples published.
    #[must_use]
    pub fn published(&self) -> u64 {
        self.published
    }

    /// Samples dropped (send window full or a RustDDS error).
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// What a DDS subscription took and refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct DdsSubscriptionStats {
    /// Samples taken (valid, delivered).
    pub taken: u64,
    /// Refused: decoded but failed the message's validation.
    pub invalid: u64,
    /// Refused: did not decode as the type (truncated, a bad string).
    pub undecodable: u64,
    /// Reads that failed inside RustDDS (the call stopped there).
    pub read_errors: u64,
    /// Refused: from another writer than the locked one.
    pub other_writer: u64,
    /// Refused: from the locked writer, not after the last sample taken.
    pub replayed: u64,
    /// Writers on the topic that DDS did not match with the subscription (their QoS
    /// offers less than it requests).
    pub incompatible_writers: u64,
}

/// A subscription to `M` on one topic.
pub struct DdsSubscription<M: DdsMessage> {
    sub: Subscription<M::Idl>,
    reader: Guid,
    topic: String,
    qos: ReaderQos,
    lock: WriterLock,
    discovery: Discovery,
    incompatible_seen: Vec<Guid>,
    logged_writers: Vec<Guid>,
    stats: DdsSubscriptionStats,
    last_refusal: Option<DdsError>,
}

impl<M: DdsMessage> std::fmt::Debug for DdsSubscription<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DdsSubscription")
            .field("topic", &self.topic)
            .field("type", &M::DEF.name)
            .field("qos", &self.qos)
            .field("locked", &self.lock.source().as_ref().map(guid_string))
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl<M: DdsMessage> DdsSubscription<M> {
    /// The valid messages of the locked writer that have arrived, oldest first, without
    /// waiting. At most [`MAX_TAKE`] samples are read per call (the rest wait for the
    /// next call, the oldest dropped by RustDDS past its cache's limits); refused ones
    /// (invalid, undecodable, from a second writer, not after the last one taken) are
    /// counted in [`stats`](Self::stats) and the last kept in
    /// [`last_refusal`](Self::last_refusal), and so are the writers DDS did not match.
    pub fn take(&mut self) -> Vec<M> {
        self.note_incompatible_writers();
        let mut out = Vec::new();
        for _ in 0..MAX_TAKE {
            match self.sub.take() {
                Ok(None) => break,
                Ok(Some((idl, info))) => {
                    let writer = info.publisher_gid().to_bytes16();
                    let sequence_number = info.sequence_number();
                    if let Err(refusal) = self.lock.check(&writer, sequence_number) {
                        self.refuse(refusal, writer, sequence_number);
                        continue;
                    }
                    match M::from_idl(idl) {
                        Ok(m) => {
                            self.lock.accept(writer, sequence_number);
                            self.stats.taken += 1;
                            out.push(m);
                        }
                        Err(error) => {
                            self.stats.invalid += 1;
                            self.last_refusal = Some(DdsError::Invalid {
                                topic: self.topic.clone(),
                                error,
                            });
                        }
                    }
                }
                Err(ReadError::Deserialization { reason }) => {
                    self.stats.undecodable += 1;
                    self.last_refusal = Some(DdsError::Undecodable {
                        topic: self.topic.clone(),
                        reason,
                    });
                }
                Err(e) => {
                    self.stats.read_errors += 1;
                    self.last_refusal = Some(DdsError::Dds {
                        what: format!("reading {}", self.topic),
                        reason: e.to_string(),
                    });
                    break;
                }
            }
        }
        out
    }

    fn refuse(&mut self, refusal: WriterRefusal, writer: Guid, sequence_number: i64) {
        let locked = self.lock.source().unwrap_or_default();
        let e = match refusal {
            WriterRefusal::OtherWriter => {
                self.stats.other_writer += 1;
                DdsError::OtherWriter {
                    topic: self.topic.clone(),
                    writer: guid_string(&writer),
                    locked: guid_string(&locked),
                }
            }
            WriterRefusal::Replayed => {
                self.stats.replayed += 1;
                DdsError::Replayed {
                    topic: self.topic.clone(),
                    writer: guid_string(&writer),
                    sequence_number,
                    last: self.lock.last_sequence().unwrap_or_default(),
                }
            }
        };
        if !self.logged_writers.contains(&writer) && self.logged_writers.len() < MAX_LOGGED_WRITERS
        {
            self.logged_writers.push(writer);
            tracing::warn!("{e}");
        }
        self.last_refusal = Some(e);
    }

    fn note_incompatible_writers(&mut self) {
        for i in self
            .discovery
            .incompatible_for(&self.reader, &mut self.incompatible_seen)
        {
            self.stats.incompatible_writers += 1;
            let e = DdsError::IncompatibleWriter {
                topic: self.topic.clone(),
                writer: guid_string(&i.writer),
                policy: i.policy,
                requested: i.requested,
                offered: i.offered,
            };
            tracing::warn!("{e}");
            self.last_refusal = Some(e);
        }
    }

    /// The writer whose samples the subscription takes, once one sent a valid sample.
    #[must_use]
    pub fn locked_writer(&self) -> Option<Guid> {
        self.lock.source()
    }

    /// The GUID of the subscription's DDS reader (its GID in `ros_discovery_info`).
    #[must_use]
    pub fn guid(&self) -> Guid {
        self.reader
    }

    /// The QoS it requests.
    #[must_use]
    pub fn qos(&self) -> ReaderQos {
        self.qos
    }

    /// The newest valid message of what has arrived ([`take`](Self::take), the rest
    /// discarded): what a pose input wants.
    pub fn latest(&mut self) -> Option<M> {
        self.take().pop()
    }

    /// What was taken and refused so far.
    #[must_use]
    pub fn stats(&self) -> DdsSubscriptionStats {
        self.stats
    }

    /// Why the last refused sample was refused.
    #[must_use]
    pub fn last_refusal(&self) -> Option<&DdsError> {
        self.last_refusal.as_ref()
    }

    /// The fully qualified ROS topic.
    #[must_use]
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::float_cmp)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_sample_names_its_field_once_in_an_error_chain() {
        let e = DdsError::Invalid {
            topic: "/pose".into(),
            error: WireError::Length {
                kind: "pose",
                expected: 48,
                got: 3,
            },
        };
        assert_eq!(
            e.to_string(),
            "DDS topic /pose: a pose message has 48 bytes, got 3"
        );
        assert!(std::error::Error::source(&e).is_none());
    }

    #[test]
    fn type_names_are_ros_dds_names() {
        for def in [
            <PoseStamped as DdsMessage>::DEF,
            <Twist as DdsMessage>::DEF,
            <TwistStamped as DdsMessage>::DEF,
            <Odometry as DdsMessage>::DEF,
            <Clock as DdsMessage>::DEF,
        ] {
            assert_eq!(
                type_name(&def).dds_msg_type(),
                def.dds_name(),
                "{}",
                def.name
            );
        }
        assert_eq!(
            type_name(&types::TWIST_MSG).dds_msg_type(),
            "geometry_msgs::msg::dds_::Twist_"
        );
    }

    #[test]
    fn received_messages_go_through_validation() {
        let good = PoseStamped {
            sec: 3,
            nanosec: 5,
            frame_id: "world".into(),
            position_m: [1.0, 2.0, 3.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.005],
        };
        let back = PoseStamped::from_idl(good.to_idl()).unwrap();
        assert_eq!(back.orientation_xyzw, [0.0, 0.0, 0.0, 1.0]);
        let mut idl = good.to_idl();
        idl.pose.orientation.w = 2.0;
        let e = PoseStamped::from_idl(idl).unwrap_err();
        assert!(e.to_string().contains("orientation (norm)"), "{e}");
        let mut idl = good.to_idl();
        idl.pose.position.y = f64::NAN;
        assert!(PoseStamped::from_idl(idl).is_err());
        let mut idl = good.to_idl();
        idl.header.stamp.nanosec = 1_000_000_000;
        assert!(PoseStamped::from_idl(idl).is_err());
        let mut idl = good.to_idl();
        idl.header.frame_id = "x".repeat(cdr::MAX_FRAME_ID + 1);
        assert!(PoseStamped::from_idl(idl).is_err());
        let mut tw = Twist {
            linear: [1.0, 0.0, 0.0],
            angular: [0.0, 0.0, 0.5],
        }
        .to_idl();
        tw.angular.z = f64::INFINITY;
        assert!(Twist::from_idl(tw).is_err());
        let mut odom = Odometry {
            stamp: (1, 2),
            frame_id: "odom".into(),
            child_frame_id: "base_link".into(),
            position_m: [0.0; 3],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            linear: [0.0; 3],
            angular: [0.0; 3],
        }
        .to_idl();
        odom.twist.covariance.0[35] = f64::NAN;
        let e = Odometry::from_idl(odom).unwrap_err();
        assert!(e.to_string().contains("twist.covariance"), "{e}");
        assert!(
            Clock::from_idl(idl::Clock {
                clock: idl::Time {
                    sec: 0,
                    nanosec: 1_000_000_000
                }
            })
            .is_err()
        );
    }

    #[test]
    fn bad_names_and_domains_are_refused_before_dds() {
        assert!(matches!(
            DdsNode::new(233, "dmpc_x", DdsNetwork::LoopbackOnly),
            Err(DdsError::Name(_))
        ));
        assert!(matches!(
            DdsNode::new(0, "dmpc-x", DdsNetwork::LoopbackOnly),
            Err(DdsError::Name(_))
        ));
    }
}
