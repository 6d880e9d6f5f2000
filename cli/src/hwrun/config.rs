//! The `[hw]` table of a hardware trial's configuration: which devices, the geofence, the
//! staleness limits, the abort policy and the loop's timing. Every key is optional (the
//! defaults are below); unknown keys are rejected naming the key, and
//! [`HwConfig::validate`] names the field (`hw.geofence.z`, ...).
//!
//! ```toml
//! [hw]
//! pad_port = "/dev/ttyACM0"      # the pad's serial port (`--emulate-pad` replaces it)
//! crazyflie = "sim"              # or a radio URI, e.g. "radio://0/80/2M/E7E7E7E7E7"
//! ground = "sim"                 # "sim" (simulated carrier) or "parked" (no robot link)
//! abort_policy = "hold"          # "hold": up to the holding altitude, then land in place
//! control_period_secs = 0.02     # "land": land in place at once
//! max_duration_secs = 60.0
//!
//! [hw.pose]
//! source = "sim"                 # "udp" (address) or "replay" (file) or "sim"
//! address = "0.0.0.0:51001"
//! multirotor_body = 0
//! platform_body = 1
//!
//! [hw.geofence]                  # box the multirotor must stay in (x, y also the carrier)
//! x = [-1.8, 1.8]
//! y = [-1.8, 1.8]
//! z = [-0.05, 2.2]
//! ```

use std::path::PathBuf;

use dmpc::TrialConfig;
use dmpc::config::ConfigError;
use dmpc::landing::holding_altitude_m;
use dmpc::models::servo_pad::{LIMIT_CDEG, cdeg_to_rad, command_cdeg};
use serde::{Deserialize, Serialize};

/// What the multirotor does on a fault (our choice: `hold`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AbortPolicy {
    /// Climb (or descend) to the abort's holding altitude
    /// ([`HwTrialConfig::abort_holding_altitude_m`]), hold it for `abort_hold_secs`, then
    /// land in place.
    Hold,
    /// Land in place at once.
    Land,
}

/// Where poses come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PoseSourceKind {
    /// The simulated world (a dry run; needs `crazyflie = "sim"` and `ground = "sim"`).
    Sim,
    /// Motion capture over UDP (the datagram format of `dmpc_hw::pose`), at `address`.
    Udp,
    /// A CSV log replayed in real time, from `file`.
    Replay,
    /// ROS 2 `geometry_msgs/PoseStamped` per rigid body (`multirotor_topic`,
    /// `platform_topic`) over rmw_zenoh, the node set in `[hw.ros2]`.
    Ros2,
}

/// The ground robot's link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GroundKind {
    /// The simulated carrier of the dry run.
    Sim,
    /// No robot link: the carrier stands still where motion capture sees it and its
    /// commands are only logged (a testbed without the Husky's bridge).
    Parked,
    /// The Husky over ROS 2: `(v, ω)` as `geometry_msgs/Twist` (or `TwistStamped`) on
    /// `hw.ros2.cmd_vel` every control period, a stop on every abort path.
    Ros2,
}

/// The ROS 2 node of a hardware trial (`pose.source = "ros2"`, `ground = "ros2"`): a
/// node on rmw_zenoh's wire (`dmpc::ros2`), on a zenoh session of its own, or on DDS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ros2HwConfig {
    /// The middleware: `"zenoh"` (rmw_zenoh), `"dds"` (ROS 2's default; dmpc-cli feature
    /// `dds`) or `"dds-loopback"` (DDS on 127.0.0.1 only).
    pub rmw: dmpc::ros2::Rmw,
    /// The ROS domain id (none: `ROS_DOMAIN_ID`, else 0).
    pub domain_id: Option<u32>,
    /// The node's name.
    pub node_name: String,
    /// zenoh endpoints to connect to: rmw_zenoh's router (`ros2 run rmw_zenoh_cpp
    /// rmw_zenohd`) listens on `tcp/127.0.0.1:7447` by default. Not used over DDS.
    pub connect: Vec<String>,
    /// zenoh endpoints to listen on (loopback unless TLS or authentication, as for the
    /// distributed nodes); refused over DDS, which uses none.
    pub listen: Vec<String>,
    /// The Husky's velocity command topic (`ground = "ros2"`).
    pub cmd_vel: String,
    /// Publish `geometry_msgs/TwistStamped` instead of `Twist` (a Husky on Jazzy whose
    /// controller has `use_stamped_vel`).
    pub cmd_vel_stamped: bool,
    /// The Husky's odometry (`nav_msgs/Odometry`), read and reported if set.
    pub odometry: Option<String>,
    /// Dry run only (`crazyflie = "sim"`): the simulated lab publishes its poses and
    /// listens for `cmd_vel` under this namespace instead of on the topics themselves,
    /// for a bridge or relay in between (the interoperability test's independent peer).
    pub lab_namespace: Option<String>,
}

impl Default for Ros2HwConfig {
    fn default() -> Self {
        Self {
            rmw: dmpc::ros2::Rmw::Zenoh,
            domain_id: None,
            node_name: "dmpc_hw".into(),
            connect: vec!["tcp/127.0.0.1:7447".into()],
            listen: Vec::new(),
            cmd_vel: "/cmd_vel".into(),
            cmd_vel_stamped: false,
            odometry: None,
            lab_namespace: None,
        }
    }
}

/// Pose input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseConfig {
    /// The source.
    pub source: PoseSourceKind,
    /// UDP bind address (`udp`).
    pub address: Option<String>,
    /// CSV log (`replay`).
    pub file: Option<PathBuf>,
    /// Rigid-body id of the multirotor.
    pub multirotor_body: u8,
    /// Rigid-body id of the carrier (its reference point is under the pad's centre).
    pub platform_body: u8,
    /// Time constant of the first-order filter on the finite-difference velocity, s
    /// (0: the raw difference).
    pub velocity_filter_secs: f64,
    /// The multirotor's `PoseStamped` topic (`ros2`; motion_capture_tracking publishes
    /// `/<rigid body>/pose`, vrpn_mocap `/vrpn_mocap/<tracker>/pose`).
    pub multirotor_topic: String,
    /// The carrier's `PoseStamped` topic (`ros2`).
    pub platform_topic: String,
}

impl Default for PoseConfig {
    fn default() -> Self {
        Self {
            source: PoseSourceKind::Sim,
            address: None,
            file: None,
            multirotor_body: 0,
            platform_body: 1,
            velocity_filter_secs: 0.01,
            multirotor_topic: "/cf1/pose".into(),
            platform_topic: "/husky/pose".into(),
        }
    }
}

/// An axis-aligned box, m: `[min, max]` per axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Geofence {
    /// x range, m.
    pub x: [f64; 2],
    /// y range, m.
    pub y: [f64; 2],
    /// z range (multirotor only), m.
    pub z: [f64; 2],
}

impl Default for Geofence {
    /// The arena of MODEL.md §5.3 (±1.5 m) with 0.3 m of margin; from the floor to 2.2 m.
    fn default() -> Self {
        Self {
            x: [-1.8, 1.8],
            y: [-1.8, 1.8],
            z: [-0.05, 2.2],
        }
    }
}

impl Geofence {
    /// The first axis of `p` outside the box (the carrier is checked in x-y only:
    /// `with_z = false`), as `(axis name, value, range)`.
    #[must_use]
    pub fn violation(&self, p: [f64; 3], with_z: bool) -> Option<(&'static str, f64, [f64; 2])> {
        let axes = [
            ("x", p[0], self.x),
            ("y", p[1], self.y),
            ("z", p[2], self.z),
        ];
        let n = if with_z { 3 } else { 2 };
        axes.into_iter()
            .take(n)
            .find(|(_, v, r)| !(r[0]..=r[1]).contains(v))
    }
}

/// The `[hw]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HwConfig {
    /// The pad's serial port.
    pub pad_port: String,
    /// Per-attempt timeout of a pad request, s (the driver retries `pad_retries` times).
    pub pad_timeout_secs: f64,
    /// Retries after a pad request's first attempt.
    pub pad_retries: u32,
    /// Oldest firmware accepted, `[major, minor]`.
    pub min_pad_firmware: [u8; 2],
    /// Largest time since the pad's last acknowledgement, s, before it is a fault.
    pub max_pad_silence_secs: f64,
    /// `"sim"` or the Crazyflie's radio URI.
    pub crazyflie: String,
    /// Lowest battery voltage at pre-flight, V (checked when the link reports it).
    pub min_battery_volts: f64,
    /// Consecutive Crazyflie (or ground) link errors before it is a fault.
    pub max_link_errors: u32,
    /// The ground robot's link.
    pub ground: GroundKind,
    /// Pose input.
    pub pose: PoseConfig,
    /// The geofence.
    pub geofence: Geofence,
    /// Largest age of the newest pose of either body, s (host clock, from reception).
    pub max_pose_age_secs: f64,
    /// Hardware world node (`dmpc-cli world --hw`) only: the longest the multirotor may go
    /// without a fresh command from its remote agent, s (host clock, from reception),
    /// before it is a fault. Until then a missing command is replaced by an altitude hold
    /// (never a descent). (A silent platform agent is lost after
    /// `distributed.peer_timeout_secs`; the robot's own watchdog stops it before.)
    pub max_command_age_secs: f64,
    /// How long pre-flight waits for the first poses of both bodies, s.
    pub preflight_pose_wait_secs: f64,
    /// What the multirotor does on a fault.
    pub abort_policy: AbortPolicy,
    /// How long the `hold` policy holds the holding height before landing in place, s.
    pub abort_hold_secs: f64,
    /// Descent speed when landing in place (abort), m/s.
    pub land_speed_m_s: f64,
    /// Climb speed of the take-off to the start altitude, m/s.
    pub takeoff_speed_m_s: f64,
    /// An abort that has not landed after this long ends in an emergency stop, s.
    pub abort_timeout_secs: f64,
    /// Consecutive periods in which an agent's solve failed (fallback commands) before it
    /// is a fault.
    pub max_solver_failures: u32,
    /// Period of the host loop, s (the multirotor's MPC runs every period; the platform's
    /// at its own rate, rounded to whole periods).
    pub control_period_secs: f64,
    /// Largest duration of the whole run (take-off, trial, abort), s.
    pub max_duration_secs: f64,
    /// Touchdown: the feet are within this height above the pad's surface (or the floor,
    /// landing in place), m; the thrust is cut.
    pub touchdown_height_m: f64,
    /// The ROS 2 node (`pose.source = "ros2"`, `ground = "ros2"`).
    pub ros2: Ros2HwConfig,
}

impl Default for HwConfig {
    fn default() -> Self {
        Self {
            pad_port: "/dev/ttyACM0".into(),
            pad_timeout_secs: 0.05,
            pad_retries: 2,
            min_pad_firmware: [1, 0],
            max_pad_silence_secs: 0.25,
            crazyflie: "sim".into(),
            min_battery_volts: 3.5,
            max_link_errors: 3,
            ground: GroundKind::Sim,
            pose: PoseConfig::default(),
            geofence: Geofence::default(),
            max_pose_age_secs: 0.1,
            max_command_age_secs: 0.1,
            preflight_pose_wait_secs: 1.0,
            abort_policy: AbortPolicy::Hold,
            abort_hold_secs: 1.0,
            land_speed_m_s: 0.3,
            takeoff_speed_m_s: 0.5,
            abort_timeout_secs: 15.0,
            max_solver_failures: 25,
            control_period_secs: 0.02,
            max_duration_secs: 60.0,
            touchdown_height_m: 0.01,
            ros2: Ros2HwConfig::default(),
        }
    }
}

fn invalid(field: &str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field: format!("hw.{field}"),
        reason: reason.into(),
    }
}

fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be positive and finite, got {v}"),
        ))
    }
}

impl HwConfig {
    /// Whether the vehicles are the simulated world's (`pose.source = "sim"`).
    #[must_use]
    pub fn simulated(&self) -> bool {
        self.pose.source == PoseSourceKind::Sim
    }

    /// Whether this is the ROS 2 dry run: the simulated vehicles in a lab that speaks
    /// ROS 2 (`crazyflie = "sim"`, `pose.source = "ros2"`, `ground = "ros2"`), paced to
    /// the wall clock since ROS stamps are the system clock.
    #[must_use]
    pub fn ros2_lab(&self) -> bool {
        self.crazyflie == "sim" && self.pose.source == PoseSourceKind::Ros2
    }

    /// Whether the ROS 2 node is needed.
    #[must_use]
    pub fn uses_ros2(&self) -> bool {
        self.pose.source == PoseSourceKind::Ros2 || self.ground == GroundKind::Ros2
    }

    /// Checks ranges and consistency, naming the field.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the first bad field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.pad_port.trim().is_empty() {
            return Err(invalid("pad_port", "must name a serial port"));
        }
        for (name, v) in [
            ("pad_timeout_secs", self.pad_timeout_secs),
            ("max_pad_silence_secs", self.max_pad_silence_secs),
            ("max_pose_age_secs", self.max_pose_age_secs),
            ("max_command_age_secs", self.max_command_age_secs),
            ("preflight_pose_wait_secs", self.preflight_pose_wait_secs),
            ("land_speed_m_s", self.land_speed_m_s),
            ("takeoff_speed_m_s", self.takeoff_speed_m_s),
            ("abort_timeout_secs", self.abort_timeout_secs),
            ("control_period_secs", self.control_period_secs),
            ("max_duration_secs", self.max_duration_secs),
            ("touchdown_height_m", self.touchdown_height_m),
            ("min_battery_volts", self.min_battery_volts),
        ] {
            positive(name, v)?;
        }
        if !(self.abort_hold_secs.is_finite() && self.abort_hold_secs >= 0.0) {
            return Err(invalid("abort_hold_secs", "must be finite and ≥ 0"));
        }
        if !(self.pose.velocity_filter_secs.is_finite() && self.pose.velocity_filter_secs >= 0.0) {
            return Err(invalid(
                "pose.velocity_filter_secs",
                "must be finite and ≥ 0",
            ));
        }
        if self.control_period_secs > 0.1 {
            return Err(invalid(
                "control_period_secs",
                "must be at most 0.1 s (the Crazyflie's commander levels after 0.5 s)",
            ));
        }
        if self.max_pad_silence_secs < self.control_period_secs {
            return Err(invalid(
                "max_pad_silence_secs",
                "must be at least one control period",
            ));
        }
        if self.max_pose_age_secs < self.control_period_secs {
            return Err(invalid(
                "max_pose_age_secs",
                "must be at least one control period",
            ));
        }
        // At least a control period; at most what the Crazyflie's commander tolerates
        // without setpoints (0.5 s) less a margin.
        if !(self.control_period_secs..=0.4).contains(&self.max_command_age_secs) {
            return Err(invalid(
                "max_command_age_secs",
                format!(
                    "must be between one control period ({} s) and 0.4 s, got {}",
                    self.control_period_secs, self.max_command_age_secs
                ),
            ));
        }
        if self.max_link_errors == 0 {
            return Err(invalid("max_link_errors", "must be at least 1"));
        }
        if self.max_solver_failures == 0 {
            return Err(invalid("max_solver_failures", "must be at least 1"));
        }
        if self.pose.multirotor_body == self.pose.platform_body {
            return Err(invalid(
                "pose.platform_body",
                "must differ from pose.multirotor_body",
            ));
        }
        for (axis, r) in [
            ("x", self.geofence.x),
            ("y", self.geofence.y),
            ("z", self.geofence.z),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] < r[1]) {
                return Err(invalid(
                    &format!("geofence.{axis}"),
                    format!("must be [min, max] with min < max, got {r:?}"),
                ));
            }
        }
        // A pad request blocks the loop; with real vehicles its worst case must stay well
        // under the Crazyflie commander's 0.5 s setpoint timeout.
        let worst = f64::from(self.pad_retries + 1) * self.pad_timeout_secs.max(0.1);
        if !(self.simulated() || self.ros2_lab()) && worst > 0.4 {
            return Err(invalid(
                "pad_timeout_secs",
                format!(
                    "a failing pad request blocks the loop for up to (pad_retries + 1) × \
                     max(pad_timeout_secs, 0.1 s reconnect back-off) = {worst:.2} s; keep it \
                     under 0.4 s with real vehicles"
                ),
            ));
        }
        self.validate_devices()?;
        self.validate_ros2()
    }

    /// Which devices go together: the simulated vehicles come together, a real
    /// Crazyflie needs a radio URI and real poses, each source its address or file.
    fn validate_devices(&self) -> Result<(), ConfigError> {
        let cf_sim = self.crazyflie == "sim";
        match self.pose.source {
            PoseSourceKind::Sim => {
                if !cf_sim {
                    return Err(invalid(
                        "crazyflie",
                        "must be \"sim\" with pose.source = \"sim\" (the simulated vehicles \
                         come together)",
                    ));
                }
                if self.ground != GroundKind::Sim {
                    return Err(invalid(
                        "ground",
                        "must be \"sim\" with pose.source = \"sim\"",
                    ));
                }
            }
            PoseSourceKind::Ros2 if cf_sim => {
                if self.ground != GroundKind::Ros2 {
                    return Err(invalid(
                        "ground",
                        "crazyflie = \"sim\" with pose.source = \"ros2\" is the ROS 2 dry run \
                         (the simulated lab on ROS 2): it needs ground = \"ros2\"",
                    ));
                }
            }
            PoseSourceKind::Udp | PoseSourceKind::Replay | PoseSourceKind::Ros2 => {
                if cf_sim {
                    return Err(invalid(
                        "crazyflie",
                        "\"sim\" needs pose.source = \"sim\"; give the radio URI",
                    ));
                }
                if !self.crazyflie.starts_with("radio://") && !self.crazyflie.starts_with("usb://")
                {
                    return Err(invalid(
                        "crazyflie",
                        format!(
                            "must be \"sim\" or a radio://… or usb://… URI, got {:?}",
                            self.crazyflie
                        ),
                    ));
                }
                if self.ground == GroundKind::Sim {
                    return Err(invalid(
                        "ground",
                        "\"sim\" needs pose.source = \"sim\"; use \"parked\"",
                    ));
                }
                if self.pose.source == PoseSourceKind::Udp && self.pose.address.is_none() {
                    return Err(invalid("pose.address", "needed with source = \"udp\""));
                }
                if self.pose.source == PoseSourceKind::Replay && self.pose.file.is_none() {
                    return Err(invalid("pose.file", "needed with source = \"replay\""));
                }
            }
        }
        Ok(())
    }

    /// The ROS 2 names and domain id, checked as ROS checks them (only those in use).
    fn validate_ros2(&self) -> Result<(), ConfigError> {
        use dmpc::ros2::names;
        let name = |field: &str, topic: &str| {
            names::topic(&format!("hw.{field}"), topic)
                .map(|_| ())
                .map_err(|e| invalid(field, format!("{:?}: {}", e.name, e.reason)))
        };
        if self.pose.source == PoseSourceKind::Ros2 {
            name("pose.multirotor_topic", &self.pose.multirotor_topic)?;
            name("pose.platform_topic", &self.pose.platform_topic)?;
            if self.pose.multirotor_topic == self.pose.platform_topic {
                return Err(invalid(
                    "pose.platform_topic",
                    "must differ from pose.multirotor_topic (one topic per rigid body)",
                ));
            }
        }
        if self.ground == GroundKind::Ros2 {
            name("ros2.cmd_vel", &self.ros2.cmd_vel)?;
        }
        if let Some(odom) = &self.ros2.odometry {
            name("ros2.odometry", odom)?;
        }
        if let Some(ns) = &self.ros2.lab_namespace {
            if !self.ros2_lab() {
                return Err(invalid(
                    "ros2.lab_namespace",
                    "is for the ROS 2 dry run only (crazyflie = \"sim\", pose.source = \"ros2\")",
                ));
            }
            name("ros2.lab_namespace", ns)?;
        }
        names::node("hw.ros2.node_name", &self.ros2.node_name)
            .map_err(|e| invalid("ros2.node_name", format!("{:?}: {}", e.name, e.reason)))?;
        if let Some(id) = self.ros2.domain_id {
            names::domain_id(Some(id), None).map_err(|e| invalid("ros2.domain_id", e.reason))?;
        }
        let zenoh = self.ros2.rmw == dmpc::ros2::Rmw::Zenoh;
        if self.uses_ros2() && zenoh && self.ros2.connect.is_empty() && self.ros2.listen.is_empty()
        {
            return Err(invalid(
                "ros2.connect",
                "the ROS 2 node needs an endpoint to connect to (rmw_zenoh's router, \
                 tcp/127.0.0.1:7447) or to listen on",
            ));
        }
        if !zenoh && !self.ros2.listen.is_empty() {
            return Err(invalid(
                "ros2.listen",
                "is a zenoh endpoint for rmw = \"zenoh\"; over DDS the node finds its peers by \
                 DDS discovery and listens on no zenoh port (remove it, or set rmw = \"zenoh\")",
            ));
        }
        Ok(())
    }
}

/// Parses a configuration that may carry a `[hw]` table: the trial (not validated) and
/// the `[hw]` table if present (validated, so `dmpc-cli run` on a hardware configuration
/// still reports a typo in it).
///
/// # Errors
/// [`ConfigError`] naming the unknown key or the bad field.
pub fn split_toml(text: &str) -> Result<(TrialConfig, Option<HwConfig>), ConfigError> {
    let mut table: toml::Table =
        toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
    let hw = match table.remove("hw") {
        Some(value) => {
            let hw = HwConfig::deserialize(value)
                .map_err(|e| ConfigError::Parse(format!("in [hw]: {e}")))?;
            hw.validate()?;
            Some(hw)
        }
        None => None,
    };
    let rest = toml::to_string(&table).map_err(|e| ConfigError::Parse(e.to_string()))?;
    Ok((TrialConfig::from_toml(&rest)?, hw))
}

/// A hardware trial's configuration: the trial (every table of `dmpc::TrialConfig`) and
/// its `[hw]` table.
#[derive(Debug, Clone, PartialEq)]
pub struct HwTrialConfig {
    /// The trial: agents, strategy, wave, touchdown limits.
    pub trial: TrialConfig,
    /// The hardware.
    pub hw: HwConfig,
}

impl HwTrialConfig {
    /// Parses TOML: the `[hw]` table into [`HwConfig`], the rest into [`TrialConfig`],
    /// both validated.
    ///
    /// # Errors
    /// [`ConfigError`] naming the unknown key or the bad field.
    ///
    /// ```
    /// use dmpc_cli::hwrun::HwTrialConfig;
    /// let c = HwTrialConfig::from_toml("seed = 3\n[hw]\nabort_policy = \"land\"\n").unwrap();
    /// assert_eq!(c.trial.seed, 3);
    /// let e = HwTrialConfig::from_toml("[hw]\npad_prot = \"x\"\n").unwrap_err();
    /// assert!(e.to_string().contains("pad_prot"), "{e}");
    /// ```
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let (trial, hw) = split_toml(text)?;
        let config = Self {
            trial,
            hw: hw.unwrap_or_default(),
        };
        config.validate()?;
        Ok(config)
    }

    /// Checks both parts, and that the trial fits the hardware loop.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.trial.validate()?;
        self.hw.validate()?;
        if self.trial.gp.online {
            return Err(ConfigError::Invalid {
                field: "gp.online".into(),
                reason: "online learning is not available on hardware yet (the pad has no \
                         tilt sensor); use a GP model file"
                    .into(),
            });
        }
        let start = self.trial.multirotor.start_m;
        if let Some((axis, v, r)) = self.hw.geofence.violation(start, true) {
            return Err(ConfigError::Invalid {
                field: "multirotor.start_m".into(),
                reason: format!("{axis} = {v} is outside the geofence {r:?} (hw.geofence.{axis})"),
            });
        }
        Ok(())
    }

    /// The largest pad tilt the trial can command, rad: every SET_TILT of the trial is the
    /// wave's pitch `θ(q_x, t) = A (q_x + b) sin(π (T0 + t + q_x))` at the carrier's measured
    /// `q_x`, which the geofence keeps in `[x_0, x_1]` (a violation enters the abort path
    /// before that period's command, and no SET_TILT follows a fault), with the roll 0; so
    ///
    /// ```text
    /// φ̄ = q(min(60°, |A| · max(|x_0 + b|, |x_1 + b|)))
    /// ```
    ///
    /// with `q` the host's command quantisation (the 0.5° grid, rounded to nearest,
    /// [`command_cdeg`]), which is monotone, so no command exceeds `φ̄`. The pad's servos
    /// move toward their target at a bounded rate and never past it, so the pad's tilt
    /// never exceeds `φ̄` either, before the fault or after it.
    #[must_use]
    pub fn max_commanded_tilt_rad(&self) -> f64 {
        let wave = &self.trial.wave.model;
        let [x0, x1] = self.hw.geofence.x;
        let reach_deg = wave.envelope_deg(x0).max(wave.envelope_deg(x1));
        let cdeg = command_cdeg(reach_deg.to_radians(), "wave").unwrap_or(LIMIT_CDEG);
        cdeg_to_rad(cdeg.abs())
    }

    /// The altitude the abort path holds (`abort_policy = "hold"`), m:
    /// `z_d + max(h_d + 0.02, l_f + ½ s sin φ̄ + c_d)`
    /// ([`dmpc::landing::holding_altitude_m`]) with the deck height `z_d`, the holding
    /// height `h_d`, the feet's offset `l_f`, the pad side `s`, the clearance `c_d` and
    /// [`HwTrialConfig::max_commanded_tilt_rad`] as `φ̄`: the feet held there stay at least
    /// `c_d` above the pad's raised edge whatever the pad's attitude at the fault.
    #[must_use]
    pub fn abort_holding_altitude_m(&self) -> f64 {
        let tc = &self.trial;
        let mc = &tc.multirotor;
        tc.platform.deck_height_m
            + holding_altitude_m(
                mc.holding_height_m,
                mc.feet_offset_m,
                mc.deck_clearance_m,
                tc.pad.side_m,
                self.max_commanded_tilt_rad(),
            )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dmpc::models::PadPlane;

    fn config(extra: &str) -> HwTrialConfig {
        HwTrialConfig::from_toml(extra).unwrap_or_else(|e| panic!("{e}"))
    }

    /// The highest point of the pad's footprint (its four corners; the surface is a
    /// plane) above the deck centre, m, at `attitude` and heading `heading_rad`.
    fn raised_edge_m(config: &HwTrialConfig, attitude: [f64; 2], heading_rad: f64) -> f64 {
        let tc = &config.trial;
        let z_d = tc.platform.deck_height_m;
        let plane = PadPlane {
            centre: [0.4, -0.2, z_d],
            heading_rad,
            attitude,
        };
        let h = 0.5 * tc.pad.side_m;
        [[h, h], [h, -h], [-h, h], [-h, -h]]
            .iter()
            .map(|&[x, y]| plane.from_pad_frame([x, y, 0.0])[2] - z_d)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    #[test]
    fn the_largest_commanded_tilt_is_the_quantised_wave_crest_at_the_fence_edge() {
        // Harsh wave A = 8 °/m, b = 3.5 m, fence x ∈ [−1.8, 1.8]: 8 · 5.3 = 42.4°, sent as
        // 42.5° on the 0.5° grid.
        let c = config("");
        let bound = c.max_commanded_tilt_rad();
        assert!((bound - 42.5_f64.to_radians()).abs() < 1e-15, "{bound}");
        // Every command the loop can send (the wave at the carrier's x inside the fence,
        // quantised as the driver does) stays within it, and the crest reaches it.
        let wave = &c.trial.wave.model;
        let bound_cdeg = command_cdeg(bound, "bound").unwrap();
        let mut largest = 0;
        for i in 0..=360 {
            let x = -1.8 + 3.6 * f64::from(i) / 360.0;
            for j in 0..400 {
                let t = 2.0 * f64::from(j) / 400.0;
                let cmd = command_cdeg(wave.pitch_deg(x, t).to_radians(), "pitch").unwrap();
                largest = largest.max(cmd.abs());
            }
        }
        assert!(largest <= bound_cdeg, "{largest} > {bound_cdeg}");
        assert!(largest >= bound_cdeg - 50, "{largest} vs {bound_cdeg}");
        // A wave beyond the pad's range is held to its ±60°.
        let c = config("[wave.model]\namplitude_deg = -30.0\n");
        assert!((c.max_commanded_tilt_rad() - 60.0_f64.to_radians()).abs() < 1e-15);
    }

    #[test]
    fn the_abort_hold_keeps_the_feet_c_d_above_the_raised_edge_at_the_largest_tilt() {
        let c = config("");
        let tc = &c.trial;
        let mc = &tc.multirotor;
        let z_d = tc.platform.deck_height_m;
        let z_hold = c.abort_holding_altitude_m();
        // l_f + ½ s sin 42.5° + c_d = 0.03 + 0.25 · 0.675 590 + 0.1 above the deck.
        assert!(
            (z_hold - (z_d + 0.298_897_551_903_915)).abs() < 1e-12,
            "{z_hold}"
        );
        let phi = c.max_commanded_tilt_rad();
        let feet = z_hold - z_d - mc.feet_offset_m;
        for heading in [0.0, 0.7, -2.0] {
            for attitude in [[phi, 0.0], [-phi, 0.0], [0.5 * phi, 0.0]] {
                let clearance = feet - raised_edge_m(&c, attitude, heading);
                assert!(
                    clearance >= mc.deck_clearance_m - 1e-12,
                    "{clearance} at {attitude:?}, heading {heading}"
                );
            }
            // At the largest tilt the clearance is exactly c_d: the hold is no higher.
            let clearance = feet - raised_edge_m(&c, [phi, 0.0], heading);
            assert!(
                (clearance - mc.deck_clearance_m).abs() < 1e-12,
                "{clearance}"
            );
        }
    }

    #[test]
    fn a_gentle_wave_holds_at_the_holding_height_plus_the_margin() {
        // Calm wave A = 2.3 °/m in a fence x ∈ [−1, 1]: 2.3 · 4.5 = 10.35° → 10.5°, below
        // the 11.5° at which the pad's edge reaches h_d + 0.02 − l_f − c_d.
        let c = config("[wave.model]\namplitude_deg = 2.3\n[hw.geofence]\nx = [-1.0, 1.0]\n");
        assert!((c.max_commanded_tilt_rad() - 10.5_f64.to_radians()).abs() < 1e-15);
        let z_d = c.trial.platform.deck_height_m;
        assert!((c.abort_holding_altitude_m() - (z_d + 0.18)).abs() < 1e-12);
        // In the default fence the crest is 2.3 · 5.3 = 12.19° → 12°: just above it.
        let c = config("[wave.model]\namplitude_deg = 2.3\n");
        let expected = z_d + 0.03 + 0.25 * 12.0_f64.to_radians().sin() + 0.1;
        assert!((c.abort_holding_altitude_m() - expected).abs() < 1e-12);
        assert!((expected - z_d - 0.181_977_922_704_44).abs() < 1e-12);
    }
}
