//! `dmpc-cli run --hw CONFIG`: the simulator's agents on the testbed (MODEL.md, introduction), with
//! pre-flight checks, a geofence, watchdogs and an abort path on any fault or Ctrl-C; and
//! `dmpc-cli world --hw CONFIG`, the same loop as the distributed system's world node, its
//! commands from the agent processes (`remote`, feature `zenoh`).
//!
//! * [`config`]: the `[hw]` table of the configuration.
//! * [`rig`]: the devices ([`Devices`], one `R: RigParts`) and the loop's [`Clock`].
//! * [`report`]: what a run reports ([`HwTrialResult`], [`Fault`], [`HwRunError`]).
//! * [`preflight`](mod@preflight): the checks before arming.
//! * [`commander`]: where the trial's commands come from ([`Commander`], [`LocalAgents`]).
//! * [`trial`]: the loop ([`run_hw_loop`], [`run_hw_trial`]) with its watchdogs and abort
//!   path.
//! * [`world`]: the simulated vehicles behind the hardware traits, for dry runs and tests.
//! * `remote` (feature `zenoh`): the loop's commands from remote agents over zenoh,
//!   `dmpc-cli world --hw CONFIG` (the hardware world node).
//!
//! A dry run without any hardware: `pose.source = "sim"` (and the default
//! `crazyflie = "sim"`, `ground = "sim"`) with `--emulate-pad` spawns the pad emulator
//! behind a pseudo-terminal on a manual clock and runs the real pad driver against it, in
//! lockstep with the simulated vehicles, faster than real time:
//!
//! ```text
//! dmpc-cli run --hw configs/hw-dry-run.toml --emulate-pad
//! dmpc-cli run --hw configs/hw-dry-run.toml --emulate-pad --real-time   # try Ctrl-C
//! ```
//!
//! The loop lives here, not in `dmpc-hw`, because it runs the agents (and so the solver),
//! and `dmpc-hw` depends on `dmpc` for types only.

pub mod commander;
pub mod config;
mod poses;
pub mod preflight;
#[cfg(feature = "zenoh")]
pub mod remote;
pub mod report;
pub mod rig;
#[cfg(feature = "zenoh")]
pub mod ros2;
pub mod ros2_summary;
pub mod trial;
pub mod world;

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result, bail};
use hw::crazyflie::{Crazyflie, CrazyflieConfig};
use hw::emulator::{EmulatorClock, PtyEmulator};
use hw::ground::{GroundConfig, GroundRobot, MockGroundLink};
use hw::pose::{Pacing, PoseSample, PoseSource, ReplayPoseSource, UdpPoseSource};
use hw::{HwError, Pad, PadConfig, SerialTransport};

pub use commander::{AgentsSummary, Commander, LocalAgents, Measured, PeriodCommands, TrialPeriod};
pub use config::{AbortPolicy, HwConfig, HwTrialConfig};
pub use preflight::preflight;
pub use report::{Fault, HwRunError, HwTrialResult, RunEnd};
pub use rig::{Clock, Devices, Rig, RigParts, WallClock};
pub use trial::{run_hw_loop, run_hw_trial};
pub use world::{SharedWorld, SimClock, SimCrazyflie, SimGround, SimPoses, World};

use crate::trial_args::{RunArgs, TrialArgs};

/// The Crazyflie limits of a trial: the model's tilt and thrust limits (MODEL.md §2.1), the
/// default thrust map.
#[must_use]
pub fn crazyflie_config(config: &HwTrialConfig) -> CrazyflieConfig {
    let m = &config.trial.multirotor.model;
    CrazyflieConfig {
        max_tilt_rad: m.max_tilt_cmd_rad,
        max_thrust_mps2: m.thrust_range[1],
        ..CrazyflieConfig::default()
    }
}

/// The ground robot's limits of a trial: the unicycle's (MODEL.md §2.2), the default watchdog.
#[must_use]
pub fn ground_config(config: &HwTrialConfig) -> GroundConfig {
    let u = &config.trial.platform.model;
    GroundConfig {
        max_speed_mps: u.max_speed,
        max_yaw_rate_rad_s: u.max_turn_rate,
        ..GroundConfig::default()
    }
}

/// Opens the pad on `port` and waits for it to answer (pre-flight's first check).
///
/// # Errors
/// [`HwRunError::PadLink`] naming the port.
pub fn open_pad(port: &str, hw: &HwConfig) -> Result<Pad<SerialTransport>, HwRunError> {
    let config = PadConfig {
        timeout: std::time::Duration::from_secs_f64(hw.pad_timeout_secs),
        retries: hw.pad_retries,
        ..PadConfig::default()
    };
    Pad::open_with(port, config).map_err(|source| HwRunError::PadLink {
        port: port.to_owned(),
        source,
    })
}

/// The simulated vehicles, the real pad driver and the world's clock.
pub type SimRig = Rig<SimCrazyflie, SimGround, SimPoses, SerialTransport, SimClock>;

/// The simulated vehicles with the real pad driver on `pad_port`: the rig and its world.
/// `pad` is the emulator behind the port (on [`EmulatorClock::Manual`]) whose servo model
/// gives the world its pad attitude; without it the world's pad stays level.
///
/// # Errors
/// The pad cannot be opened ([`HwRunError::PadLink`]).
pub fn sim_rig(
    config: &HwTrialConfig,
    pad_port: &str,
    pad: Option<&PtyEmulator>,
) -> Result<(SimRig, SharedWorld), HwRunError> {
    let cf = crazyflie_config(config);
    let mut world = World::new(&config.trial, cf.thrust, pad.map(PtyEmulator::handle));
    world.bodies = [config.hw.pose.multirotor_body, config.hw.pose.platform_body];
    let world = world.shared();
    let rig = Rig {
        crazyflie: Crazyflie::new(SimCrazyflie(world.clone()), cf),
        ground: GroundRobot::new(SimGround(world.clone()), ground_config(config)),
        poses: SimPoses(world.clone()),
        pad: open_pad(pad_port, &config.hw)?,
        pad_port: pad_port.to_owned(),
        clock: SimClock::new(world.clone()),
    };
    Ok((rig, world))
}

/// A pose source chosen by the configuration.
#[derive(Debug)]
pub enum AnyPoseSource {
    /// Motion capture over UDP.
    Udp(UdpPoseSource),
    /// A replayed log.
    Replay(ReplayPoseSource),
    /// ROS 2 `PoseStamped` topics.
    #[cfg(feature = "zenoh")]
    Ros2(Box<ros2::Ros2PoseSource>),
}

impl PoseSource for AnyPoseSource {
    fn next_pose(&mut self, timeout: std::time::Duration) -> Result<Option<PoseSample>, HwError> {
        match self {
            Self::Udp(s) => s.next_pose(timeout),
            Self::Replay(s) => s.next_pose(timeout),
            #[cfg(feature = "zenoh")]
            Self::Ros2(s) => s.next_pose(timeout),
        }
    }
}

/// The ground robot's link chosen by the configuration.
#[derive(Debug)]
pub enum AnyGroundLink {
    /// No link (`parked`): commands are only logged.
    Parked(MockGroundLink),
    /// The Husky over ROS 2.
    #[cfg(feature = "zenoh")]
    Ros2(Box<ros2::Ros2Ground>),
}

impl hw::ground::GroundLink for AnyGroundLink {
    fn send_velocity(&mut self, v_mps: f64, omega_rad_s: f64) -> Result<(), HwError> {
        match self {
            Self::Parked(l) => l.send_velocity(v_mps, omega_rad_s),
            #[cfg(feature = "zenoh")]
            Self::Ros2(l) => l.send_velocity(v_mps, omega_rad_s),
        }
    }
}

/// The ROS 2 session of a run, when the configuration uses ROS 2.
#[cfg(feature = "zenoh")]
type MaybeRos2 = Option<ros2::Ros2Session>;
#[cfg(not(feature = "zenoh"))]
type MaybeRos2 = Option<std::convert::Infallible>;

fn ros2_session(hw: &HwConfig) -> Result<MaybeRos2> {
    if !hw.uses_ros2() {
        return Ok(None);
    }
    #[cfg(feature = "zenoh")]
    {
        Ok(Some(ros2::Ros2Session::open(hw)?))
    }
    #[cfg(not(feature = "zenoh"))]
    bail!(
        "pose.source = \"ros2\" and ground = \"ros2\" need the ROS 2 node: build dmpc-cli \
         with `--features zenoh`"
    )
}

fn ground_link(hw: &HwConfig, ros: &MaybeRos2) -> Result<AnyGroundLink> {
    match (hw.ground, ros) {
        #[cfg(feature = "zenoh")]
        (config::GroundKind::Ros2, Some(r)) => Ok(AnyGroundLink::Ros2(Box::new(r.ground(hw)?))),
        (config::GroundKind::Parked, _) => Ok(AnyGroundLink::Parked(MockGroundLink::default())),
        (g, _) => bail!("hw.ground = {g:?} has no link here"),
    }
}

fn pose_source(hw: &HwConfig, ros: &MaybeRos2) -> Result<AnyPoseSource> {
    use config::PoseSourceKind;
    #[cfg(not(feature = "zenoh"))]
    let _ = ros;
    Ok(match hw.pose.source {
        PoseSourceKind::Udp => {
            let addr = hw.pose.address.as_deref().unwrap_or("0.0.0.0:51001");
            AnyPoseSource::Udp(
                UdpPoseSource::bind(addr)
                    .with_context(|| format!("binding the pose socket {addr} (hw.pose.address)"))?,
            )
        }
        PoseSourceKind::Replay => {
            let file = hw.pose.file.clone().unwrap_or_default();
            let text = crate::files::read_text(
                &file,
                crate::files::POSE_REPLAY_BYTES,
                "motion-capture replay (hw.pose.file)",
            )?;
            AnyPoseSource::Replay(
                ReplayPoseSource::from_csv(&text, Pacing::RealTime)
                    .with_context(|| format!("in {}", file.display()))?,
            )
        }
        #[cfg(feature = "zenoh")]
        PoseSourceKind::Ros2 => match ros {
            Some(r) => AnyPoseSource::Ros2(Box::new(r.poses(hw)?)),
            None => bail!("hw.pose.source = \"ros2\" without its session"),
        },
        #[cfg(not(feature = "zenoh"))]
        PoseSourceKind::Ros2 => bail!("hw.pose.source = \"ros2\" needs `--features zenoh`"),
        PoseSourceKind::Sim => bail!("hw.pose.source = \"sim\" has no real pose source"),
    })
}

/// Reads and validates a hardware trial's configuration, then applies the flags.
///
/// # Errors
/// An unreadable or invalid file.
pub fn config_of(args: &RunArgs) -> Result<HwTrialConfig> {
    hw_config_of(args.config.as_deref(), &args.trial)
}

/// Reads and validates the hardware configuration at `path`, then applies the trial's
/// flags.
///
/// # Errors
/// No file, an unreadable or invalid file.
pub fn hw_config_of(path: Option<&std::path::Path>, trial: &TrialArgs) -> Result<HwTrialConfig> {
    let Some(path) = path else {
        bail!("--hw needs a configuration file with a [hw] table");
    };
    let text = crate::files::read_text(path, crate::files::CONFIG_BYTES, "configuration")?;
    let mut config =
        HwTrialConfig::from_toml(&text).with_context(|| format!("in {}", path.display()))?;
    crate::trial_args::apply_args(&mut config.trial, trial)?;
    config
        .validate()
        .with_context(|| format!("in {} (with the flags)", path.display()))?;
    Ok(config)
}

/// The configuration of `run --hw`, its flags checked; `None` once printed
/// (`--print-config`).
///
/// # Errors
/// A bad configuration, or a flag not available with `--hw`.
pub fn cli_config(args: &RunArgs) -> Result<Option<HwTrialConfig>> {
    let config = config_of(args)?;
    if args.print_config {
        print!("{}", to_toml(&config)?);
        return Ok(None);
    }
    if args.real_time && !config.hw.simulated() {
        bail!("--real-time paces the simulated vehicles; real ones run on the real clock anyway");
    }
    if config.hw.uses_ros2() && !cfg!(feature = "zenoh") {
        bail!(
            "pose.source = \"ros2\" and ground = \"ros2\" need the ROS 2 node: build dmpc-cli \
             with `--features zenoh` (and `dds` for hw.ros2.rmw = \"dds\")"
        );
    }
    if config.hw.uses_ros2()
        && config.hw.ros2.rmw != dmpc::ros2::Rmw::Zenoh
        && !cfg!(feature = "dds")
    {
        bail!(
            "hw.ros2.rmw = {:?} needs dmpc-cli built with `--features dds`",
            config.hw.ros2.rmw
        );
    }
    if args.rrd.is_some() || args.spawn || args.connect.is_some() {
        bail!("recordings (--rrd, --spawn, --connect) are not available with --hw yet");
    }
    Ok(Some(config))
}

/// Runs `run --hw` in this process (not `--distributed`): the agents beside the loop.
/// Prints the result (as JSON with `--json`, else as [`table`]) and returns it: a trial
/// that aborted is a result ([`HwTrialResult::end`]), not an error.
///
/// # Errors
/// A failed pre-flight check, a missing device or feature.
pub fn run_local(config: &HwTrialConfig, args: &RunArgs) -> Result<HwTrialResult> {
    let map = crate::trial_args::map_of(&config.trial)?;
    let mut agents = LocalAgents::new(config, &map)?;
    let result = fly(config, args.emulate_pad, args.real_time, &mut agents)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&result)?);
    } else {
        print!("{}", table(&result));
    }
    Ok(result)
}

/// The whole configuration as TOML: the trial's tables, then `[hw]`.
///
/// # Errors
/// A value TOML cannot hold.
pub fn to_toml(config: &HwTrialConfig) -> Result<String> {
    #[derive(serde::Serialize)]
    struct HwTable<'a> {
        hw: &'a HwConfig,
    }
    Ok(format!(
        "{}\n{}",
        config.trial.to_toml()?,
        toml::to_string(&HwTable { hw: &config.hw })?
    ))
}

/// Runs the hardware loop of `config` with its commands from `agents`: on the simulated
/// rig (`pose.source = "sim"`; paced to the wall clock with `real_time`) or on the
/// configured devices, the pad behind an emulator with `emulate_pad`.
///
/// # Errors
/// A missing device or feature, a failed pre-flight check, agents not ready.
pub fn fly(
    config: &HwTrialConfig,
    emulate_pad: bool,
    real_time: bool,
    agents: &mut dyn Commander,
) -> Result<HwTrialResult> {
    // The agents first: a simulated rig paced to the wall clock starts its clock with
    // the rig.
    agents.ready()?;
    let flag = crate::signal::interrupt_flag();
    let simulated = config.hw.simulated();
    let emulator = if emulate_pad {
        let link = std::env::temp_dir().join(format!("dmpc-hw-pad-{}", std::process::id()));
        // The simulated world (and the ROS 2 dry run's) drives the emulator's clock.
        let clock = if simulated || config.hw.ros2_lab() {
            EmulatorClock::Manual
        } else {
            EmulatorClock::RealTime
        };
        let emu =
            PtyEmulator::spawn_with_clock(&link, clock).context("starting the pad emulator")?;
        eprintln!("emulated pad at {}", link.display());
        Some(emu)
    } else {
        None
    };
    let port: PathBuf = emulator.as_ref().map_or_else(
        || PathBuf::from(&config.hw.pad_port),
        |e| e.path().to_path_buf(),
    );
    let port = port.display().to_string();
    if config.hw.ros2_lab() {
        return ros2_lab_run(config, &port, emulator.as_ref(), &flag, agents);
    }
    Ok(if simulated {
        let (mut rig, _world) = sim_rig(config, &port, emulator.as_ref())?;
        if real_time {
            rig.clock.paced_from = Some(std::time::Instant::now());
        }
        run_hw_loop(config, &mut rig, &flag, agents)?
    } else {
        real_run(config, &port, &flag, agents)?
    })
}

fn real_run(
    config: &HwTrialConfig,
    port: &str,
    flag: &AtomicBool,
    agents: &mut dyn Commander,
) -> Result<HwTrialResult> {
    let ros = ros2_session(&config.hw)?;
    let poses = pose_source(&config.hw, &ros)?;
    let pad = open_pad(port, &config.hw)?;
    let ground = GroundRobot::new(ground_link(&config.hw, &ros)?, ground_config(config));
    let link = real_crazyflie(&config.hw.crazyflie)?;
    let mut rig = Rig {
        crazyflie: Crazyflie::new(link, crazyflie_config(config)),
        ground,
        poses,
        pad,
        pad_port: port.to_owned(),
        clock: WallClock::default(),
    };
    let result = run_hw_loop(config, &mut rig, flag, agents);
    // The carrier stopped on every path out of the loop; a last stop for good measure.
    let _ = rig.ground.stop();
    #[cfg_attr(not(feature = "zenoh"), allow(unused_mut))]
    let mut result = result?;
    #[cfg(feature = "zenoh")]
    {
        let mut summary = match &rig.poses {
            AnyPoseSource::Ros2(p) => Some(p.summary()),
            _ => None,
        };
        if let AnyGroundLink::Ros2(g) = rig.ground.link() {
            g.summarise(summary.get_or_insert_with(ros2::Ros2Summary::default));
        }
        result.ros2 = summary;
    }
    Ok(result)
}

/// The ROS 2 dry run: the simulated vehicles behind a simulated lab that speaks ROS 2
/// (poses out, `cmd_vel` in), the loop reading and commanding them over ROS 2 as on the
/// testbed, paced to the wall clock.
#[cfg(feature = "zenoh")]
fn ros2_lab_run(
    config: &HwTrialConfig,
    port: &str,
    emulator: Option<&PtyEmulator>,
    flag: &AtomicBool,
    agents: &mut dyn Commander,
) -> Result<HwTrialResult> {
    let Some(ros) = ros2_session(&config.hw)? else {
        bail!("the ROS 2 dry run needs pose.source = \"ros2\" and ground = \"ros2\"");
    };
    let (sim, world) = sim_rig(config, port, emulator)?;
    let lab = ros.lab(&config.hw, world)?;
    let mut clock = ros2::LabClock {
        inner: sim.clock,
        lab,
        error: None,
    };
    clock.inner.paced_from = Some(std::time::Instant::now());
    clock.lab.ros_offset_secs = dmpc::distributed::ros_time_secs() - clock.inner.now();
    let mut rig = Rig {
        crazyflie: sim.crazyflie,
        ground: GroundRobot::new(ros.ground(&config.hw)?, ground_config(config)),
        poses: ros.poses(&config.hw)?,
        pad: sim.pad,
        pad_port: sim.pad_port,
        clock,
    };
    let result = run_hw_loop(config, &mut rig, flag, agents);
    let _ = rig.ground.stop();
    if let Some(e) = &rig.clock.error {
        eprintln!("the simulated lab failed: {e}");
    }
    let mut result = result?;
    let mut summary = rig.poses.summary();
    rig.ground.link().summarise(&mut summary);
    result.ros2 = Some(summary);
    Ok(result)
}

#[cfg(not(feature = "zenoh"))]
fn ros2_lab_run(
    _: &HwTrialConfig,
    _: &str,
    _: Option<&PtyEmulator>,
    _: &AtomicBool,
    _: &mut dyn Commander,
) -> Result<HwTrialResult> {
    bail!("the ROS 2 dry run needs the ROS 2 node: build dmpc-cli with `--features zenoh`")
}

#[cfg(feature = "crazyflie")]
fn real_crazyflie(uri: &str) -> Result<hw::crazyflie::CrazyflieLibLink> {
    hw::crazyflie::CrazyflieLibLink::connect(uri)
        .with_context(|| format!("pre-flight: Crazyflie link {uri} (hw.crazyflie)"))
}

#[cfg(not(feature = "crazyflie"))]
fn real_crazyflie(uri: &str) -> Result<NoRadio> {
    bail!(
        "hw.crazyflie = {uri:?} needs the real radio link: build with `--features crazyflie` \
         (dmpc-cli), or use \"sim\""
    )
}

/// Stands in for the radio link in builds without it (never constructed).
#[cfg(not(feature = "crazyflie"))]
#[derive(Debug)]
enum NoRadio {}

#[cfg(not(feature = "crazyflie"))]
impl hw::crazyflie::CrazyflieLink for NoRadio {
    fn send_rpyt(&mut self, _: &hw::crazyflie::RpytSetpoint) -> Result<(), HwError> {
        match *self {}
    }
    fn stop_motors(&mut self) -> Result<(), HwError> {
        match *self {}
    }
}

/// The result as a two-column table.
#[must_use]
pub fn table(r: &HwTrialResult) -> String {
    let mut rows: Vec<(String, String)> = vec![
        ("strategy".into(), r.strategy.clone()),
        ("seed".into(), r.seed.to_string()),
        ("end".into(), format!("{:?}", r.end)),
        (
            "pad".into(),
            format!(
                "{} (protocol {}, firmware {})",
                r.preflight.pad_port, r.preflight.pad_protocol, r.preflight.pad_firmware
            ),
        ),
        (
            "battery".into(),
            r.preflight
                .battery_volts
                .map_or_else(|| "not reported".into(), |v| format!("{v:.2} V")),
        ),
        (
            "trial started at".into(),
            format!("{:.3} s (after take-off)", r.trial_start_secs),
        ),
    ];
    if let Some(t) = &r.touchdown {
        rows.push((
            "outcome".into(),
            format!("{:?} ({})", t.outcome, t.outcome.reason()),
        ));
        rows.push(("touchdown tilt".into(), format!("{:.2}°", t.tilt_deg)));
        rows.push((
            "touchdown time".into(),
            format!("{:.3} s (trial time)", t.trial_time_secs),
        ));
        rows.push((
            "touchdown point (pad)".into(),
            format!("({:.3}, {:.3}) m", t.pad_m[0], t.pad_m[1]),
        ));
        rows.push((
            "touchdown speed rel. pad".into(),
            format!("{:.3} m/s", t.speed_m_s),
        ));
    }
    if let Some(a) = &r.abort {
        rows.push((
            "abort".into(),
            format!("{} at {:.3} s, policy {:?}", a.reason, a.t_secs, a.policy),
        ));
        if let Some(p) = a.landed_at_m {
            rows.push((
                "landed in place at".into(),
                format!("({:.3}, {:.3}, {:.3}) m", p[0], p[1], p[2]),
            ));
        }
        if let Some(e) = &a.emergency_stop {
            rows.push(("emergency stop".into(), e.clone()));
        }
        rows.push(("pad levelled".into(), a.pad_level.to_string()));
    }
    rows.push((
        "landing allowed at".into(),
        r.landing_allowed_secs
            .map_or_else(|| "never".into(), |t| format!("{t:.3} s")),
    ));
    rows.push(("descents aborted".into(), r.descents_aborted.to_string()));
    rows.push(("duration".into(), format!("{:.3} s", r.duration_secs)));
    rows.push((
        "sent".into(),
        format!(
            "{} setpoints, {} ground commands, {} pad commands ({} timeouts, {} reconnects); \
             {} late periods",
            r.sent.setpoints,
            r.sent.ground_commands,
            r.sent.pad_commands,
            r.sent.pad_timeouts,
            r.sent.pad_reconnects,
            r.sent.overruns
        ),
    ));
    rows.extend(crate::trial_args::solve_rows(
        &r.multirotor_solves,
        &r.platform_solves,
        false,
    ));
    crate::trial_args::two_columns(&rows)
}
