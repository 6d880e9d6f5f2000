//! The testbed's ROS 2 devices (feature `zenoh`): motion capture in as
//! `geometry_msgs/PoseStamped` per rigid body (`pose.source = "ros2"`), the Husky's
//! `cmd_vel` out (`ground = "ros2"`) and its odometry in, over rmw_zenoh's wire
//! (`dmpc::ros2`); and, for the ROS 2 dry run (`crazyflie = "sim"`), the simulated lab
//! that publishes the simulated bodies' poses and drives the simulated carrier from
//! `cmd_vel` as the real lab's ROS 2 nodes would.
//!
//! Time: a pose's stamp is ROS time, the system clock (what motion capture drivers
//! stamp with); its latency, `now − stamp`, is measured on arrival. A pose stamped more
//! than `max_pose_age_secs` ago or ahead is refused and counted (a replay, or clocks out
//! of step: synchronise them, e.g. with chrony), so the trial never flies on it.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use dmpc::net::{NetConfig, Node};
use dmpc::ros2::any::{AnyNode, AnyStats, CmdVel, Publisher, Subscription};
use dmpc::ros2::cdr::{Odometry, PoseStamped, Twist, TwistStamped};
use dmpc::ros2::names;
use hw::HwError;
use hw::ground::GroundLink;
use hw::pose::{PoseSample, PoseSource};

use super::config::HwConfig;
use super::rig::Clock;
pub use super::ros2_summary::{Ros2Summary, TopicSummary};
use super::world::{SharedWorld, SimClock, SimGround, SimPoses};

/// The most latencies kept for the summary's median (the newest).
const LATENCY_WINDOW: usize = 8192;

fn topic_summary(topic: &str, s: AnyStats) -> TopicSummary {
    TopicSummary {
        topic: topic.to_owned(),
        taken: s.zenoh.taken,
        bad_attachment: s.zenoh.bad_attachment,
        other_publisher: s.zenoh.other_publisher,
        replayed: s.zenoh.replayed,
        oversized: s.zenoh.oversized,
    }
}

/// The lab's `cmd_vel` subscription.
#[derive(Debug)]
enum CmdVelIn {
    Twist(Subscription<Twist>),
    Stamped(Subscription<TwistStamped>),
}

/// The trial's zenoh session and ROS domain.
#[derive(Debug)]
pub struct Ros2Session {
    node: Node,
    domain_id: u32,
}

impl Ros2Session {
    /// Opens the session of `[hw.ros2]` (its endpoints checked as the distributed nodes'
    /// are: no listening off loopback without TLS or authentication). Over DDS the zenoh
    /// session has no endpoints (nothing rides on it; DDS discovers its peers itself).
    ///
    /// # Errors
    /// A bad domain id (`ROS_DOMAIN_ID`), an endpoint zenoh refuses.
    pub fn open(hw: &HwConfig) -> Result<Self> {
        let env = std::env::var("ROS_DOMAIN_ID").ok();
        let domain_id = names::domain_id(hw.ros2.domain_id, env.as_deref())?;
        let net = if hw.ros2.rmw == dmpc::ros2::Rmw::Zenoh {
            NetConfig {
                listen: hw.ros2.listen.clone(),
                connect: hw.ros2.connect.clone(),
                ..NetConfig::default()
            }
        } else {
            NetConfig::default()
        };
        let node = Node::open(&net)
            .context("opening the ROS 2 node's zenoh session ([hw.ros2] connect/listen)")?;
        Ok(Ros2Session { node, domain_id })
    }

    fn node(&self, hw: &HwConfig, name: &str) -> Result<AnyNode> {
        AnyNode::new(hw.ros2.rmw, self.node.zenoh_session(), self.domain_id, name)
            .with_context(|| format!("declaring the ROS 2 node {name} ({:?})", hw.ros2.rmw))
    }

    /// The pose source of `[hw.pose]`'s two topics.
    ///
    /// # Errors
    /// A declaration zenoh refuses.
    pub fn poses(&self, hw: &HwConfig) -> Result<Ros2PoseSource> {
        let mut node = self.node(hw, &hw.ros2.node_name)?;
        let mut sub = |what: &str, topic: &str| {
            node.subscription(what, topic)
                .with_context(|| format!("subscribing {topic} ({what})"))
        };
        let subs = [
            sub("hw.pose.multirotor_topic", &hw.pose.multirotor_topic)?,
            sub("hw.pose.platform_topic", &hw.pose.platform_topic)?,
        ];
        Ok(Ros2PoseSource {
            _node: node,
            subs,
            bodies: [hw.pose.multirotor_body, hw.pose.platform_body],
            max_age_secs: hw.max_pose_age_secs,
            stale: 0,
            latencies: Vec::new(),
            latency_max: None,
            domain_id: self.domain_id,
        })
    }

    /// The Husky's link: `cmd_vel` out, odometry in if configured.
    ///
    /// # Errors
    /// A declaration zenoh refuses.
    pub fn ground(&self, hw: &HwConfig) -> Result<Ros2Ground> {
        let mut node = self.node(hw, &format!("{}_ground", hw.ros2.node_name))?;
        let (what, topic) = ("hw.ros2.cmd_vel", &hw.ros2.cmd_vel);
        let cmd_vel = CmdVel::new(&mut node, what, topic, hw.ros2.cmd_vel_stamped)?;
        let odometry = match &hw.ros2.odometry {
            Some(topic) => Some(
                node.subscription("hw.ros2.odometry", topic)
                    .context("subscribing the odometry")?,
            ),
            None => None,
        };
        Ok(Ros2Ground {
            _node: node,
            cmd_vel,
            odometry,
            odometry_taken: 0,
            odometry_last_speed_mps: None,
        })
    }

    /// The simulated lab of the ROS 2 dry run on `world`.
    ///
    /// # Errors
    /// A bad name or a declaration zenoh refuses.
    pub fn lab(&self, hw: &HwConfig, world: SharedWorld) -> Result<Ros2Lab> {
        let mut node = self.node(hw, "dmpc_sim_lab")?;
        let ns = hw.ros2.lab_namespace.clone().unwrap_or_default();
        let under = |topic: &str| {
            if ns.is_empty() {
                topic.to_owned()
            } else {
                format!("{}{topic}", ns.trim_end_matches('/'))
            }
        };
        let what = "hw.ros2.lab_namespace";
        let publishers = [
            node.publisher(what, &under(&hw.pose.multirotor_topic))?,
            node.publisher(what, &under(&hw.pose.platform_topic))?,
        ];
        let topic = under(&hw.ros2.cmd_vel);
        let cmd_vel = if hw.ros2.cmd_vel_stamped {
            CmdVelIn::Stamped(node.subscription(what, &topic)?)
        } else {
            CmdVelIn::Twist(node.subscription(what, &topic)?)
        };
        Ok(Ros2Lab {
            _node: node,
            poses: SimPoses(world.clone()),
            ground: SimGround(world),
            publishers,
            bodies: [hw.pose.multirotor_body, hw.pose.platform_body],
            cmd_vel,
            ros_offset_secs: dmpc::distributed::ros_time_secs(),
        })
    }
}

/// Poses from two `PoseStamped` topics, one per rigid body.
#[derive(Debug)]
pub struct Ros2PoseSource {
    _node: AnyNode,
    subs: [Subscription<PoseStamped>; 2],
    bodies: [u8; 2],
    max_age_secs: f64,
    stale: u64,
    latencies: Vec<f64>,
    latency_max: Option<f64>,
    domain_id: u32,
}

impl Ros2PoseSource {
    fn take(&mut self, i: usize) -> Option<PoseSample> {
        while let Some(msg) = self.subs[i].take_next() {
            let (stamp, pose) = msg.to_pose(dmpc::wire::Vehicle::Multirotor);
            let latency = dmpc::distributed::ros_time_secs() - stamp;
            if latency.abs() > self.max_age_secs {
                self.stale += 1;
                continue;
            }
            if self.latencies.len() == LATENCY_WINDOW {
                self.latencies.remove(0);
            }
            self.latencies.push(latency);
            self.latency_max = Some(self.latency_max.map_or(latency, |m| m.max(latency)));
            return Some(PoseSample {
                t_secs: stamp,
                body: self.bodies[i],
                position_m: pose.position_m,
                orientation_wxyz: pose.orientation_wxyz,
            });
        }
        None
    }

    /// What the subscriptions took and refused, and the latencies.
    #[must_use]
    pub fn summary(&self) -> Ros2Summary {
        let mut sorted = self.latencies.clone();
        sorted.sort_by(f64::total_cmp);
        Ros2Summary {
            domain_id: self.domain_id,
            poses: self
                .subs
                .iter()
                .map(|s| topic_summary(s.topic(), s.stats()))
                .collect(),
            poses_stale_by_stamp: self.stale,
            poses_malformed: self.subs.iter().map(|s| s.stats().malformed).sum(),
            pose_latency_median_secs: sorted.get(sorted.len() / 2).copied(),
            pose_latency_max_secs: self.latency_max,
            ..Ros2Summary::default()
        }
    }
}

impl PoseSource for Ros2PoseSource {
    fn next_pose(&mut self, timeout: Duration) -> Result<Option<PoseSample>, HwError> {
        let deadline = Instant::now() + timeout;
        loop {
            for i in 0..2 {
                if let Some(s) = self.take(i) {
                    return Ok(Some(s));
                }
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// The Husky over ROS 2.
#[derive(Debug)]
pub struct Ros2Ground {
    _node: AnyNode,
    cmd_vel: CmdVel,
    odometry: Option<Subscription<Odometry>>,
    odometry_taken: u64,
    odometry_last_speed_mps: Option<f64>,
}

impl Ros2Ground {
    /// Adds the ground's counts to `summary`.
    pub fn summarise(&self, summary: &mut Ros2Summary) {
        summary.cmd_vel_published = self.cmd_vel.published();
        summary.odometry_taken = self.odometry_taken;
        summary.odometry_last_speed_mps = self.odometry_last_speed_mps;
    }
}

impl GroundLink for Ros2Ground {
    fn send_velocity(&mut self, v_mps: f64, omega_rad_s: f64) -> Result<(), HwError> {
        let twist = Twist {
            linear: [v_mps, 0.0, 0.0],
            angular: [0.0, 0.0, omega_rad_s],
        };
        self.cmd_vel
            .publish(twist, dmpc::distributed::ros_time_secs())
            .map_err(|e| HwError::Link(format!("cmd_vel: {e}")))?;
        if let Some(sub) = &mut self.odometry {
            while let Some(odom) = sub.take_next() {
                self.odometry_taken += 1;
                self.odometry_last_speed_mps = Some(odom.linear[0]);
            }
        }
        Ok(())
    }
}

/// The simulated lab of the ROS 2 dry run: after each step of the world it publishes
/// the poses the simulated motion capture took (stamped with the system clock) and
/// hands the newest `cmd_vel` to the simulated carrier's base controller.
#[derive(Debug)]
pub struct Ros2Lab {
    _node: AnyNode,
    poses: SimPoses,
    ground: SimGround,
    publishers: [Publisher<PoseStamped>; 2],
    bodies: [u8; 2],
    cmd_vel: CmdVelIn,
    /// ROS time at world time 0, s (the world is paced to the wall clock from then).
    pub ros_offset_secs: f64,
}

impl Ros2Lab {
    /// Publishes the new poses, applies the commands received.
    ///
    /// # Errors
    /// A put zenoh refuses.
    pub fn step(&mut self) -> Result<(), HwError> {
        while let Some(s) = self.poses.next_pose(Duration::ZERO)? {
            let Some(i) = self.bodies.iter().position(|b| *b == s.body) else {
                continue;
            };
            let pose = dmpc::wire::Pose {
                vehicle: dmpc::wire::Vehicle::Multirotor,
                position_m: s.position_m,
                orientation_wxyz: s.orientation_wxyz,
                velocity_mps: [0.0; 3],
            };
            // Stamped when the frame was taken, as a motion capture driver stamps it.
            let msg = PoseStamped::from_pose(&pose, self.ros_offset_secs + s.t_secs, "world");
            self.publishers[i]
                .publish(&msg)
                .map_err(|e| HwError::Link(format!("lab poses: {e}")))?;
        }
        loop {
            let twist = match &mut self.cmd_vel {
                CmdVelIn::Twist(s) => s.take_next(),
                CmdVelIn::Stamped(s) => s.take_next().map(|t| t.twist),
            };
            let Some(t) = twist else { break };
            self.ground.send_velocity(t.linear[0], t.angular[2])?;
        }
        Ok(())
    }
}

/// The dry run's clock: the simulated world's, paced to the wall clock, with the lab
/// stepped after every advance.
#[derive(Debug)]
pub struct LabClock {
    /// The world's clock.
    pub inner: SimClock,
    /// The lab.
    pub lab: Ros2Lab,
    /// The first error of the lab (the loop sees stale poses and aborts).
    pub error: Option<HwError>,
}

impl Clock for LabClock {
    fn now(&self) -> f64 {
        self.inner.now()
    }

    fn sleep_until(&mut self, t_secs: f64) {
        self.inner.sleep_until(t_secs);
        if let Err(e) = self.lab.step()
            && self.error.is_none()
        {
            self.error = Some(e);
        }
    }
}
