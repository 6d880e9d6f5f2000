//! ROS 2 without a ROS installation: the messages (CDR), the names, the type hashes and
//! rmw_zenoh's conventions, so the testbed's ROS 2 devices (motion capture, the Husky)
//! and ROS tools (`ros2 topic echo`, rviz, rosbag) talk to dmpc directly.
//!
//! * [`cdr`]: `PoseStamped`, `Twist`, `TwistStamped`, `Odometry`, `Clock` in CDR.
//! * [`names`]: topic and node names and domain ids, validated as ROS validates them.
//! * [`types`]: the message definitions, their DDS names and RIHS01 type hashes.
//! * [`rmw_zenoh`]: key expressions, liveliness tokens and attachments of rmw_zenoh.
//! * `node` (feature `zenoh`): a ROS 2 node on a zenoh session.
//! * `any` (feature `zenoh`): a node, publisher or subscription on either middleware.
//! * `dds` (feature `dds`): a ROS 2 node over DDS (RustDDS), what a stock ROS 2 speaks by
//!   default: topics `rt/<name>`, types `pkg::msg::dds_::Name_`.

#[cfg(feature = "zenoh")]
pub mod any;
pub mod cdr;
#[cfg(feature = "dds")]
pub mod dds;
pub mod names;
#[cfg(feature = "zenoh")]
pub mod node;
pub mod rmw_zenoh;
pub mod types;

/// Which middleware carries a node's topics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Rmw {
    /// rmw_zenoh (`RMW_IMPLEMENTATION=rmw_zenoh_cpp`).
    #[default]
    Zenoh,
    /// DDS on every interface (ROS 2's default middleware; feature `dds`).
    Dds,
    /// DDS on 127.0.0.1 only (tests, one machine; feature `dds`).
    DdsLoopback,
}
