//! The ROS 2 glue: the copies of the streams that a stock ROS 2 node lists and echoes
//! (the world's poses and `/clock`, the platform's `cmd_vel`), on rmw_zenoh or DDS
//! ([`crate::ros2`]).

use crate::net::Node;
use crate::ros2::any::{AnyNode, CmdVel, Publisher, Rmw};
use crate::wire::{Command, Pose, Vehicle};

use super::types::DistributedError;

/// ROS 2 copies of the streams ([`crate::ros2`]), as rmw_zenoh puts them on zenoh or
/// over DDS: a stock ROS 2 node in the same domain, on either middleware, lists the node
/// and its topics and echoes them.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Ros2Config {
    /// The middleware: rmw_zenoh (on this process's zenoh session) or DDS.
    pub rmw: Rmw,
    /// The ROS domain id.
    pub domain_id: u32,
    /// World: also publish each body's pose as `geometry_msgs/PoseStamped` (frame
    /// `world`) on the topics `{poses}/multirotor/pose` and `{poses}/carrier/pose`
    /// (`poses` a ROS namespace, e.g. `/lab`); in lockstep also `/clock`.
    pub poses: Option<String>,
    /// Platform: also publish the carrier's command on this topic (a Husky's `cmd_vel`),
    /// as `geometry_msgs/Twist`, or `TwistStamped` with `cmd_vel_stamped`.
    pub cmd_vel: Option<String>,
    /// Publish `cmd_vel` as `geometry_msgs/TwistStamped`.
    pub cmd_vel_stamped: bool,
}

/// The pose topic of `vehicle` under the namespace `ns`.
///
/// # Errors
/// A name ROS would refuse, naming `--ros2-poses`.
pub fn pose_topic(ns: &str, vehicle: Vehicle) -> Result<String, crate::ros2::names::NameError> {
    let ns = crate::ros2::names::topic("--ros2-poses", ns)?;
    crate::ros2::names::topic("--ros2-poses", &format!("{ns}/{}/pose", vehicle.name()))
}

/// The ROS 2 publishers of one process.
#[derive(Debug)]
pub struct Ros2Streams {
    _node: AnyNode,
    poses: Option<[Publisher<crate::ros2::cdr::PoseStamped>; 2]>,
    clock: Option<Publisher<crate::ros2::cdr::Clock>>,
    cmd_vel: Option<CmdVel>,
}

impl Ros2Streams {
    /// The node `name` on `config.rmw` (rmw_zenoh on `node`'s session, or DDS) with the
    /// publishers `config` asks for (`None` when it asks for none); `/clock` with
    /// `sim_clock`.
    ///
    /// # Errors
    /// A name ROS would refuse, or a declaration the middleware refuses.
    pub fn open(
        node: &Node,
        name: &str,
        config: &Ros2Config,
        sim_clock: bool,
    ) -> Result<Option<Self>, DistributedError> {
        if config.poses.is_none() && config.cmd_vel.is_none() {
            return Ok(None);
        }
        let mut ros = AnyNode::new(config.rmw, node.zenoh_session(), config.domain_id, name)?;
        let poses = match &config.poses {
            Some(ns) => {
                let mut p = |v| -> Result<_, DistributedError> {
                    let topic = pose_topic(ns, v).map_err(crate::ros2::node::RosError::from)?;
                    Ok(ros.publisher("--ros2-poses", &topic)?)
                };
                Some([p(Vehicle::Multirotor)?, p(Vehicle::Carrier)?])
            }
            None => None,
        };
        let clock = if sim_clock && poses.is_some() {
            Some(ros.publisher("/clock", "/clock")?)
        } else {
            None
        };
        let cmd_vel = match &config.cmd_vel {
            Some(topic) => Some(CmdVel::new(
                &mut ros,
                "--ros2-cmd-vel",
                topic,
                config.cmd_vel_stamped,
            )?),
            None => None,
        };
        Ok(Some(Ros2Streams {
            _node: ros,
            poses,
            clock,
            cmd_vel,
        }))
    }

    /// Publishes `pose` stamped `stamp_secs` (trial time in lockstep, the system clock
    /// otherwise).
    ///
    /// # Errors
    /// A transport failure.
    pub fn pose(&mut self, pose: &Pose, stamp_secs: f64) -> Result<(), DistributedError> {
        if let Some(p) = &mut self.poses {
            let i = usize::from(pose.vehicle == Vehicle::Carrier);
            p[i].publish(&crate::ros2::cdr::PoseStamped::from_pose(
                pose, stamp_secs, "world",
            ))?;
        }
        Ok(())
    }

    /// Publishes the sim time `t_secs` on `/clock` (if asked for).
    ///
    /// # Errors
    /// A transport failure.
    pub fn clock(&mut self, t_secs: f64) -> Result<(), DistributedError> {
        if let Some(c) = &mut self.clock {
            let (sec, nanosec) = crate::ros2::cdr::stamp(t_secs);
            c.publish(&crate::ros2::cdr::Clock { sec, nanosec })?;
        }
        Ok(())
    }

    /// Publishes the carrier's command (frame `base_link` when stamped).
    ///
    /// # Errors
    /// A transport failure.
    pub fn command(&mut self, command: &Command, stamp_secs: f64) -> Result<(), DistributedError> {
        if let (Some(p), Some(twist)) = (
            &mut self.cmd_vel,
            crate::ros2::cdr::Twist::from_command(command),
        ) {
            p.publish(twist, stamp_secs)?;
        }
        Ok(())
    }
}

/// The system clock in seconds since the Unix epoch (ROS time).
#[must_use]
pub fn ros_time_secs() -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let ns = crate::ros2::node::system_time_ns() as f64;
    ns * 1e-9
}
