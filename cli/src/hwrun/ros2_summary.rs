//! What a run's ROS 2 devices did (`HwTrialResult::ros2`), in every build.

use serde::{Deserialize, Serialize};

/// What the ROS 2 devices did in a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Ros2Summary {
    /// The ROS domain id.
    pub domain_id: u32,
    /// Per pose topic `[multirotor, carrier]`: its name and what its subscription took
    /// and refused.
    pub poses: Vec<TopicSummary>,
    /// Poses refused for a stamp too old or ahead (`max_pose_age_secs`).
    pub poses_stale_by_stamp: u64,
    /// Poses refused as malformed CDR or non-finite.
    pub poses_malformed: u64,
    /// Median latency of the poses taken, `now − header.stamp`, s.
    pub pose_latency_median_secs: Option<f64>,
    /// Largest latency of the poses taken, s.
    pub pose_latency_max_secs: Option<f64>,
    /// Velocity commands published on `cmd_vel`.
    pub cmd_vel_published: u64,
    /// Odometry messages taken (when `hw.ros2.odometry` is set).
    pub odometry_taken: u64,
    /// The last odometry's forward speed, m/s.
    pub odometry_last_speed_mps: Option<f64>,
}

/// One topic's subscription counts.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TopicSummary {
    /// The topic.
    pub topic: String,
    /// Samples taken.
    pub taken: u64,
    /// Refused: no valid rmw_zenoh attachment.
    pub bad_attachment: u64,
    /// Refused: from a second publisher.
    pub other_publisher: u64,
    /// Refused: replayed, out of order or far ahead.
    pub replayed: u64,
    /// Refused: too large.
    pub oversized: u64,
}
