//! `run --hw` end to end: the real pad driver over a pseudo-terminal to the pad emulator
//! (on a manual clock, in lockstep with the simulated vehicles), the simulated Crazyflie,
//! carrier and motion capture behind the hardware traits, and the same agents as the
//! simulator. Every command that left the host is checked against its limits.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns

use std::cell::RefCell;
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use dmpc::MapChoice;
use dmpc::models::multirotor::NX;
use dmpc_cli::hwrun::{
    AbortPolicy, Clock, Fault, HwRunError, HwTrialConfig, HwTrialResult, Rig, RunEnd, SharedWorld,
    SimClock, SimCrazyflie, SimGround, SimPoses, crazyflie_config, open_pad, run_hw_trial, sim_rig,
};
use hw::SerialTransport;
use hw::crazyflie::ArmState;
use hw::emulator::{EmulatorClock, PtyEmulator};
use hw::protocol::Request;

fn link_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("dmpc-hwrun-{name}-{}", std::process::id()))
}

/// A simulated-vehicle configuration. The pad's per-attempt timeout is generous: the
/// emulator thread shares two cores with the other tests (a real pad answers in ~2 ms).
fn config(extra: &str) -> HwTrialConfig {
    let text = format!(
        "seed = 1\nstrategy = \"proposed\"\n{extra}\n[hw]\ncrazyflie = \"sim\"\nground = \"sim\"\n\
         pad_timeout_secs = 0.25\npad_retries = 3\n[hw.pose]\nsource = \"sim\"\n"
    );
    HwTrialConfig::from_toml(&text).unwrap()
}

/// Something done to the world at a time (a fault).
type Action = Box<dyn FnMut()>;

/// The loop's clock, with a trace of the world and actions at given times.
struct Traced {
    inner: SimClock,
    world: SharedWorld,
    trace: Trace,
    actions: Vec<(f64, Action)>,
}

impl Clock for Traced {
    fn now(&self) -> f64 {
        self.inner.now()
    }
    fn sleep_until(&mut self, t: f64) {
        self.inner.sleep_until(t);
        let w = self.world.borrow();
        self.trace.borrow_mut().push((w.now(), w.multirotor()));
        let now = w.now();
        drop(w);
        for (at, action) in &mut self.actions {
            if now >= *at {
                action();
                *at = f64::INFINITY;
            }
        }
    }
}

/// World time and multirotor state after each period.
type Trace = Rc<RefCell<Vec<(f64, [f64; NX])>>>;

type TracedRig = Rig<SimCrazyflie, SimGround, SimPoses, SerialTransport, Traced>;

struct Setup {
    emu: Rc<PtyEmulator>,
    world: SharedWorld,
    rig: TracedRig,
    trace: Trace,
    flag: Arc<AtomicBool>,
}

fn setup(name: &str, config: &HwTrialConfig, flag_at: Option<f64>) -> Setup {
    let emu =
        Rc::new(PtyEmulator::spawn_with_clock(link_path(name), EmulatorClock::Manual).unwrap());
    let port = emu.path().display().to_string();
    let (rig, world) = sim_rig(config, &port, Some(&emu)).unwrap();
    let trace = Rc::new(RefCell::new(Vec::new()));
    let flag = Arc::new(AtomicBool::new(false));
    let rig = Rig {
        crazyflie: rig.crazyflie,
        ground: rig.ground,
        poses: rig.poses,
        pad: rig.pad,
        pad_port: rig.pad_port,
        clock: Traced {
            inner: rig.clock,
            world: world.clone(),
            trace: trace.clone(),
            actions: flag_at
                .map(|t| {
                    let flag = flag.clone();
                    let raise: Action = Box::new(move || flag.store(true, Ordering::SeqCst));
                    (t, raise)
                })
                .into_iter()
                .collect(),
        },
    };
    Setup {
        emu,
        world,
        rig,
        trace,
        flag,
    }
}

/// Every command that left the host stays within its limits.
fn assert_within_limits(config: &HwTrialConfig, s: &Setup) {
    let cf = crazyflie_config(config);
    let max_tilt_deg = config.trial.multirotor.model.max_tilt_cmd_rad.to_degrees();
    let t_range = config.trial.multirotor.model.thrust_range;
    let lo = cf.thrust.command(t_range[0]).unwrap();
    let hi = cf.thrust.command(t_range[1]).unwrap();
    let w = s.world.borrow();
    assert!(!w.log.setpoints.is_empty());
    for (t, sp) in &w.log.setpoints {
        assert!(
            f64::from(sp.roll_deg.abs()) <= max_tilt_deg + 1e-4
                && f64::from(sp.pitch_deg.abs()) <= max_tilt_deg + 1e-4,
            "attitude beyond {max_tilt_deg}° at {t}: {sp:?}"
        );
        assert!(sp.yaw_rate_deg_s.is_finite() && sp.yaw_rate_deg_s.abs() <= 200.0);
        assert!(
            sp.thrust == 0 || (lo..=hi).contains(&sp.thrust),
            "thrust {} outside 0 ∪ [{lo}, {hi}] at {t}",
            sp.thrust
        );
        assert!(sp.thrust <= cf.thrust.max_command);
    }
    let u = &config.trial.platform.model;
    assert!(!w.log.ground.is_empty());
    for (t, [v, om]) in &w.log.ground {
        assert!(
            v.abs() <= u.max_speed && om.abs() <= u.max_turn_rate,
            "ground command ({v}, {om}) beyond its limits at {t}"
        );
    }
    let applied = s.emu.with_emulator(|e| e.applied().to_vec());
    assert!(!applied.is_empty());
    for a in &applied {
        if let Request::SetTilt {
            pitch_cdeg,
            roll_cdeg,
        } = a.request
        {
            for c in [pitch_cdeg, roll_cdeg] {
                assert!(c.abs() <= 6000, "pad command {c} cdeg beyond 60°");
                assert_eq!(c % 50, 0, "pad command {c} cdeg off the 0.5° grid");
            }
        }
    }
}

/// After the run: the pad level (NEUTRAL last, target and position 0), the robot stopped
/// (last command (0, 0)), the multirotor disarmed with its thrust cut.
fn assert_left_safe(s: &Setup, result: &HwTrialResult) {
    let (last, target, position) = s.emu.with_emulator(|e| {
        (
            e.applied().last().map(|a| a.request),
            e.model().target_cdeg(),
            e.model().position_cdeg(),
        )
    });
    assert_eq!(last, Some(Request::Neutral), "{result:?}");
    assert_eq!(target, [0, 0]);
    // The pad levels at 135°/s: at most 60° takes under 0.45 s of world time.
    s.world.borrow_mut().advance_to(result.duration_secs + 1.0);
    assert_eq!(s.emu.with_emulator(|e| e.model().position_cdeg()), [0, 0]);
    let _ = position;
    let w = s.world.borrow();
    assert_eq!(w.log.ground.last().map(|c| c.1), Some([0.0, 0.0]));
    let thrust_cut = w.log.setpoints.last().is_some_and(|(_, sp)| sp.thrust == 0);
    let stopped = !w.log.stops.is_empty() || w.faults.radio_dead_from.is_some();
    assert!(thrust_cut || stopped, "motors still on");
}

#[test]
fn whole_landing_through_the_hardware_traits_stays_within_limits() {
    let config = config("");
    let mut s = setup("landing", &config, None);
    let flag = s.flag.clone();
    let r = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap();
    eprintln!("{}", dmpc_cli::hwrun::table(&r));
    assert_eq!(r.end, RunEnd::Landed, "{r:?}");
    let td = r.touchdown.as_ref().unwrap();
    assert!(td.outcome.is_success(), "{td:?}");
    assert!(
        td.tilt_deg < 16.7,
        "touchdown tilt {}° beyond the friction limit",
        td.tilt_deg
    );
    assert!(td.pad_m[0].abs() <= 0.25 && td.pad_m[1].abs() <= 0.25);
    assert!(r.abort.is_none());
    assert!(r.landing_allowed_secs.is_some());
    assert_eq!(r.preflight.pad_firmware, "1.0");
    assert!(r.multirotor_solves.count > 50 && r.platform_solves.count > 5);
    // The world agrees: after the thrust cut the feet rest on the pad, touched gently, at
    // about the tilt the host saw.
    s.world.borrow_mut().advance_to(r.duration_secs + 0.5);
    let contact = s.world.borrow().contact().unwrap();
    assert!(contact.on_pad, "{contact:?}");
    // After the cut it falls the last `touchdown_height_m` freely.
    let fall = (td.speed_m_s.powi(2) + 2.0 * 9.81 * config.hw.touchdown_height_m).sqrt();
    assert!(contact.speed_m_s <= fall + 0.05, "{contact:?}, host {td:?}");
    assert!(
        (contact.tilt_rad.to_degrees() - td.tilt_deg).abs() < 3.0,
        "world tilt {}° vs host {}°",
        contact.tilt_rad.to_degrees(),
        td.tilt_deg
    );
    assert_eq!(s.rig.crazyflie.state(), ArmState::Disarmed);
    // The pad played the wave: it tilted during the approach.
    let max_cmd = s.emu.with_emulator(|e| {
        e.applied()
            .iter()
            .filter_map(|a| match a.request {
                Request::SetTilt { pitch_cdeg, .. } => Some(pitch_cdeg.abs()),
                _ => None,
            })
            .max()
            .unwrap_or(0)
    });
    assert!(max_cmd > 200, "the pad never tilted beyond 2°");
    assert_within_limits(&config, &s);
    assert_left_safe(&s, &r);
    assert_lockstep(&config, &s, &r);
}

/// The loop ran on the world's clock in lockstep: every period advanced the world by
/// exactly one control period (no late period on a simulated clock), one trace entry and
/// one multirotor solve per trial period up to the touchdown's;
/// and the world received every setpoint, ground and pad command the host counted.
fn assert_lockstep(config: &HwTrialConfig, s: &Setup, r: &HwTrialResult) {
    let dt = config.hw.control_period_secs;
    assert_eq!(r.sent.overruns, 0, "{:?}", r.sent);
    let trace = s.trace.borrow();
    let steps: Vec<f64> = trace.windows(2).map(|w| w[1].0 - w[0].0).collect();
    assert!(
        steps.iter().all(|step| (step - dt).abs() < 1e-9),
        "not one period of {dt} s per step: {steps:?}"
    );
    let td = r.touchdown.as_ref().unwrap();
    let periods = (td.trial_time_secs / dt).round() as usize;
    assert!(
        (td.trial_time_secs - periods as f64 * dt).abs() < 1e-9,
        "{td:?}"
    );
    assert_eq!(r.multirotor_solves.count, periods, "{r:?}");
    // Pre-flight's one wait for the first poses, then one sleep per trial period before
    // the touchdown's, which ends the loop.
    assert_eq!(trace.len(), periods + 1, "{r:?}");
    drop(trace);
    let w = s.world.borrow();
    assert_eq!(
        w.log.setpoints.len() as u64,
        r.sent.setpoints,
        "{:?}",
        r.sent
    );
    // Pre-flight stops the carrier and levels the pad once each, before the loop counts
    // its commands.
    assert_eq!(w.log.ground.first().map(|c| c.1), Some([0.0, 0.0]));
    assert_eq!(
        w.log.ground.len() as u64,
        r.sent.ground_commands + 1,
        "{:?}",
        r.sent
    );
    drop(w);
    let applied = s.emu.with_emulator(|e| e.applied().to_vec());
    assert_eq!(applied.first().map(|a| a.request), Some(Request::Neutral));
    assert_eq!(
        applied.len() as u64,
        r.sent.pad_commands + 1,
        "{:?}",
        r.sent
    );
}

#[test]
fn ctrl_c_mid_approach_holds_then_lands_in_place() {
    let config = config("");
    assert_eq!(config.hw.abort_policy, AbortPolicy::Hold);
    let mut s = setup("ctrl-c", &config, Some(1.0));
    let flag = s.flag.clone();
    let r = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap();
    eprintln!("{}", dmpc_cli::hwrun::table(&r));
    assert_eq!(r.end, RunEnd::AbortedLanded, "{r:?}");
    let a = r.abort.as_ref().unwrap();
    assert_eq!(a.reason, Fault::UserAbort);
    assert!((a.t_secs - 1.0).abs() < 0.05, "{a:?}");
    assert!(a.pad_level && a.emergency_stop.is_none());
    assert!(r.touchdown.is_none());
    // After the fault: the holding altitude reached and held, then a descent in place.
    let z_hold = a.holding_altitude_m.unwrap();
    let trace = s.trace.borrow();
    let after: Vec<_> = trace.iter().filter(|(t, _)| *t > a.t_secs).collect();
    let held = after
        .iter()
        .filter(|(_, x)| (x[2] - z_hold).abs() < 0.05)
        .count();
    assert!(
        held as f64 * config.hw.control_period_secs >= config.hw.abort_hold_secs,
        "held the holding altitude {z_hold} for {held} periods only"
    );
    let landed = a.landed_at_m.unwrap();
    s.world.borrow_mut().advance_to(r.duration_secs + 0.5);
    let contact = s.world.borrow().contact().unwrap();
    assert!(
        contact.t_secs > a.t_secs + config.hw.abort_hold_secs,
        "{contact:?}"
    );
    assert!(
        (contact.point_m[2] - landed[2]).abs() < 0.03,
        "{contact:?} vs {landed:?}"
    );
    // Landing in place at land_speed_m_s, then the last touchdown_height_m in free fall.
    let fall =
        (config.hw.land_speed_m_s.powi(2) + 2.0 * 9.81 * config.hw.touchdown_height_m).sqrt();
    assert!(
        contact.speed_m_s <= fall + 0.05,
        "landing in place too hard: {contact:?}"
    );
    // In place: the horizontal drift after the fault stays small.
    let at_fault = after.first().unwrap().1;
    let drift = (contact.point_m[0] - at_fault[0]).hypot(contact.point_m[1] - at_fault[1]);
    assert!(drift < 0.3, "drifted {drift} m while landing in place");
    drop(trace);
    assert_within_limits(&config, &s);
    assert_left_safe(&s, &r);
}

#[test]
fn geofence_violation_lands_in_place_under_the_land_policy() {
    // A gust pushes the multirotor out of a narrow fence in y.
    let config = config("[hw.geofence]\ny = [-0.3, 1.8]\n");
    let mut config = config;
    config.hw.abort_policy = AbortPolicy::Land;
    let mut s = setup("geofence", &config, None);
    s.world.borrow_mut().faults.gust = Some((0.3, 0.8, [0.0, -15.0]));
    let flag = s.flag.clone();
    let r = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap();
    eprintln!("{}", dmpc_cli::hwrun::table(&r));
    assert_eq!(r.end, RunEnd::AbortedLanded, "{r:?}");
    let a = r.abort.as_ref().unwrap();
    assert!(
        matches!(&a.reason, Fault::Geofence { body, axis, .. } if body == "multirotor" && axis == "y"),
        "{a:?}"
    );
    assert_eq!(a.policy, AbortPolicy::Land);
    let landed = a.landed_at_m.unwrap();
    // In place: at the fault's x-y, brought back inside the fence.
    assert!(landed[1] >= -0.3 - 0.1, "{landed:?}");
    s.world.borrow_mut().advance_to(r.duration_secs + 0.5);
    let contact = s.world.borrow().contact().unwrap();
    assert!(contact.speed_m_s < 0.6, "{contact:?}");
    assert_within_limits(&config, &s);
    assert_left_safe(&s, &r);
}

#[test]
fn poses_lost_mid_approach_abort_then_stop_the_motors() {
    let config = config("");
    let mut s = setup("stale", &config, None);
    s.world.borrow_mut().faults.multirotor_poses_stop_at = Some(0.8);
    let flag = s.flag.clone();
    let r = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap();
    eprintln!("{}", dmpc_cli::hwrun::table(&r));
    assert_eq!(r.end, RunEnd::AbortedStopped, "{r:?}");
    let a = r.abort.as_ref().unwrap();
    assert!(
        matches!(&a.reason, Fault::StalePose { body, .. } if body == "multirotor"),
        "{a:?}"
    );
    // Detected within the staleness limit (plus a period).
    assert!(
        a.t_secs - 0.8 <= config.hw.max_pose_age_secs + 2.0 * config.hw.control_period_secs,
        "{a:?}"
    );
    assert!(a.emergency_stop.as_deref().unwrap().contains("poses"));
    assert_eq!(s.world.borrow().log.stops.len(), 1);
    assert_eq!(s.rig.crazyflie.state(), ArmState::EmergencyStopped);
    assert_within_limits(&config, &s);
    assert_left_safe(&s, &r);
}

#[test]
fn preflight_failures_name_what_failed() {
    let config = config("");
    // No pad on the port.
    let port = "/dev/dmpc-no-such-pad";
    let e = open_pad(port, &config.hw).unwrap_err();
    assert!(matches!(e, HwRunError::PadLink { .. }));
    assert!(e.to_string().contains(port), "{e}");

    // The carrier outside the geofence.
    let fenced = {
        let mut c = config.clone();
        c.hw.geofence.x = [-1.8, 0.9];
        c
    };
    let mut s = setup("fence", &fenced, None);
    let flag = s.flag.clone();
    let e = run_hw_trial(&fenced, &MapChoice::Oracle, &mut s.rig, &flag).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(
            e,
            HwRunError::OutsideGeofence {
                body: "carrier",
                axis: "x",
                ..
            }
        ),
        "{msg}"
    );
    assert!(
        msg.contains("carrier") && msg.contains("hw.geofence.x"),
        "{msg}"
    );
    assert!(
        s.world.borrow().log.setpoints.is_empty(),
        "armed despite a failed check"
    );
    drop(s);

    // No pose of the multirotor's rigid body.
    let mut s = setup("no-pose", &config, None);
    s.world.borrow_mut().bodies = [7, 1];
    let flag = s.flag.clone();
    let e = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap_err();
    assert!(
        matches!(
            e,
            HwRunError::NoPose {
                body: "multirotor",
                id: 0,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("multirotor"), "{e}");
    drop(s);

    // A flat battery.
    let mut s = setup("battery", &config, None);
    s.world.borrow_mut().battery_volts = 3.2;
    let flag = s.flag.clone();
    let e = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap_err();
    assert!(e.to_string().contains("battery 3.20 V"), "{e}");
    drop(s);

    // A pad that does not answer (emulator unplugged after opening).
    let mut s = setup("silent", &config, None);
    s.emu.unplug().unwrap();
    let flag = s.flag.clone();
    let e = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap_err();
    assert!(matches!(e, HwRunError::PadLink { .. }), "{e}");
    assert!(e.to_string().contains("dmpc-hwrun-silent"), "{e}");
}

#[test]
fn config_errors_name_the_field() {
    let cases = [
        ("[hw]\npad_prot = \"x\"\n", "pad_prot"),
        ("[hw.pose]\nsorce = \"udp\"\n", "sorce"),
        ("[hw.geofence]\nz = [1.0, 0.5]\n", "hw.geofence.z"),
        (
            "[hw]\ncontrol_period_secs = 0.0\n",
            "hw.control_period_secs",
        ),
        ("[hw]\nabort_policy = \"panic\"\n", "abort_policy"),
        ("[hw.pose]\nsource = \"udp\"\n", "hw.crazyflie"),
        (
            "[hw]\ncrazyflie = \"radio://0/80/2M/E7E7E7E7E7\"\nground = \"parked\"\n[hw.pose]\nsource = \"udp\"\n",
            "hw.pose.address",
        ),
        ("[hw]\nmax_pose_age_secs = 0.001\n", "hw.max_pose_age_secs"),
        (
            "[hw]\ncrazyflie = \"radio://0/80/2M/E7E7E7E7E7\"\nground = \"parked\"\n\
             pad_timeout_secs = 0.2\n[hw.pose]\nsource = \"udp\"\naddress = \"0.0.0.0:51001\"\n",
            "hw.pad_timeout_secs",
        ),
        ("[hw.geofence]\nz = [0.0, 1.0]\n", "multirotor.start_m"),
        ("[multirotor]\nhorizn = 3\n", "horizn"),
        // ROS 2: names as ROS checks them, each naming its key.
        (
            "[hw]\nground = \"sim\"\n[hw.pose]\nsource = \"ros2\"\n",
            "hw.ground`: crazyflie = \"sim\" with pose.source = \"ros2\" is the ROS 2 dry run",
        ),
        (
            "[hw]\nground = \"ros2\"\n[hw.pose]\nsource = \"ros2\"\nmultirotor_topic = \"/cf1//pose\"\n",
            "hw.pose.multirotor_topic`: \"/cf1//pose\": has an empty token",
        ),
        (
            "[hw]\nground = \"ros2\"\n[hw.pose]\nsource = \"ros2\"\nplatform_topic = \"/cf1/pose\"\n",
            "hw.pose.platform_topic`: must differ from pose.multirotor_topic",
        ),
        (
            "[hw]\nground = \"ros2\"\n[hw.pose]\nsource = \"ros2\"\n[hw.ros2]\ncmd_vel = \"husky/cmd-vel\"\n",
            "hw.ros2.cmd_vel`: \"husky/cmd-vel\": may hold only letters",
        ),
        (
            "[hw]\nground = \"ros2\"\n[hw.pose]\nsource = \"ros2\"\n[hw.ros2]\ndomain_id = 300\n",
            "hw.ros2.domain_id`: is above 232",
        ),
        (
            "[hw]\nground = \"ros2\"\n[hw.pose]\nsource = \"ros2\"\n[hw.ros2]\nnode_name = \"dmpc-hw\"\n",
            "hw.ros2.node_name",
        ),
        (
            "[hw]\nground = \"ros2\"\n[hw.pose]\nsource = \"ros2\"\n[hw.ros2]\nconnect = []\n",
            "hw.ros2.connect`: the ROS 2 node needs an endpoint",
        ),
        (
            "[hw.ros2]\nlab_namespace = \"/sim\"\n",
            "hw.ros2.lab_namespace`: is for the ROS 2 dry run only",
        ),
        ("[hw.ros2]\ncmd_vell = \"/x\"\n", "cmd_vell"),
    ];
    for (text, field) in cases {
        let e = HwTrialConfig::from_toml(text).unwrap_err().to_string();
        assert!(e.contains(field), "{text:?}: {e}");
    }
    let ok = HwTrialConfig::from_toml(
        "[hw]\ncrazyflie = \"radio://0/80/2M/E7E7E7E7E7\"\nground = \"parked\"\n\
         [hw.pose]\nsource = \"udp\"\naddress = \"0.0.0.0:51001\"\n",
    )
    .unwrap();
    assert!(!ok.hw.simulated());
    let file = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/hw-dry-run.toml"
    ))
    .unwrap();
    let dry = HwTrialConfig::from_toml(&file).unwrap();
    assert!(dry.hw.simulated());
    let ros = HwTrialConfig::from_toml(
        "[hw]\ncrazyflie = \"radio://0/80/2M/E7E7E7E7E7\"\nground = \"ros2\"\n\
         [hw.pose]\nsource = \"ros2\"\n[hw.ros2]\ncmd_vel = \"husky/cmd_vel\"\n",
    )
    .unwrap();
    assert!(!ros.hw.simulated() && !ros.hw.ros2_lab() && ros.hw.uses_ros2());
    let lab = HwTrialConfig::from_toml(
        "[hw]\nground = \"ros2\"\npad_timeout_secs = 0.2\npad_retries = 3\n\
         [hw.pose]\nsource = \"ros2\"\n",
    )
    .unwrap();
    assert!(lab.hw.ros2_lab());
    for (name, ros2_lab) in [("hw-ros2-lab.toml", false), ("hw-ros2-dry-run.toml", true)] {
        let path = format!("{}/../configs/{name}", env!("CARGO_MANIFEST_DIR"));
        let c = HwTrialConfig::from_toml(&std::fs::read_to_string(path).unwrap()).unwrap();
        assert!(c.hw.uses_ros2() && c.hw.ros2_lab() == ros2_lab, "{name}");
    }
}

/// `run --hw configs/hw-dry-run.toml --emulate-pad --json` as the command line parses and
/// runs it: the trial lands on the pad, descending (speed relative to the pad `v > 0`) no
/// faster than `touchdown.max_speed_m_s`, at a tilt with `tan φ_tilt ≤ μ_s`, inside the
/// pad's footprint `|x|, |y| ≤ s/2`, without an abort.
#[test]
fn the_cli_dry_run_lands() {
    let cli = <dmpc_cli::Cli as clap::Parser>::parse_from([
        "dmpc-cli",
        "run",
        "--hw",
        concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/hw-dry-run.toml"),
        "--emulate-pad",
        "--json",
    ]);
    let dmpc_cli::Command::Run(args) = cli.command else {
        panic!("not `run`: {cli:?}");
    };
    let config = dmpc_cli::hwrun::cli_config(&args).unwrap().unwrap();
    let r = dmpc_cli::hwrun::run_local(&config, &args).unwrap();
    assert_eq!(r.end, RunEnd::Landed, "{r:?}");
    assert!(r.abort.is_none(), "{:?}", r.abort);
    let td = r.touchdown.as_ref().unwrap();
    let limits = &config.trial.touchdown;
    assert!(
        td.speed_m_s > 0.0 && td.speed_m_s <= limits.max_speed_m_s,
        "touchdown speed {} m/s, limit {} m/s",
        td.speed_m_s,
        limits.max_speed_m_s
    );
    assert!(
        td.tilt_deg.to_radians().tan() <= limits.friction,
        "touchdown tilt {}°, friction {}",
        td.tilt_deg,
        limits.friction
    );
    let half_side = 0.5 * config.trial.pad.side_m;
    assert!(
        td.pad_m.iter().all(|c| c.abs() <= half_side),
        "touchdown at {:?} m, pad half side {half_side} m",
        td.pad_m
    );
    assert_eq!(td.outcome, dmpc::sim::Outcome::Success, "{td:?}");
    // In order: the trial's start (no take-off: the configuration starts in the air),
    // landing allowed, the touchdown, and the run ends in the touchdown's period.
    assert!(r.trial_start_secs.abs() < 1e-12, "{r:?}");
    let allowed = r.landing_allowed_secs.unwrap();
    assert!(0.0 < allowed && allowed < td.trial_time_secs, "{r:?}");
    assert!(
        (r.duration_secs - r.trial_start_secs - td.trial_time_secs).abs() < 1e-9,
        "{r:?}"
    );
    // One multirotor solve per control period of the trial, before the touchdown's.
    let periods = (td.trial_time_secs / config.hw.control_period_secs).round() as usize;
    assert_eq!(r.multirotor_solves.count, periods, "{r:?}");
    assert_eq!(r.sent.overruns, 0, "{:?}", r.sent);
}

#[test]
fn takes_off_from_the_floor_before_the_trial() {
    let config = config("");
    let mut s = setup("takeoff", &config, None);
    let mut x = [0.0; NX];
    x[2] = config.trial.multirotor.feet_offset_m + 0.001; // standing on the floor
    s.world.borrow_mut().set_multirotor(x);
    let flag = s.flag.clone();
    let r = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap();
    eprintln!("{}", dmpc_cli::hwrun::table(&r));
    // About 1.27 m at 0.5 m/s, then the settling band.
    assert!(
        (2.0..5.0).contains(&r.trial_start_secs),
        "{}",
        r.trial_start_secs
    );
    let trace = s.trace.borrow();
    let climb_peak = trace
        .iter()
        .filter(|(t, _)| *t <= r.trial_start_secs)
        .map(|(_, x)| x[2])
        .fold(f64::MIN, f64::max);
    assert!(
        (climb_peak - config.trial.multirotor.start_m[2]).abs() < 0.05,
        "{climb_peak}"
    );
    drop(trace);
    assert_eq!(r.end, RunEnd::Landed, "{r:?}");
    assert!(r.touchdown.as_ref().unwrap().outcome.is_success());
    assert_within_limits(&config, &s);
    assert_left_safe(&s, &r);
}

#[test]
fn the_trial_time_limit_aborts_and_lands_in_place() {
    let config = config("time_limit_secs = 1.0\n");
    let mut s = setup("time-limit", &config, None);
    let flag = s.flag.clone();
    let r = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap();
    assert_eq!(r.end, RunEnd::AbortedLanded, "{r:?}");
    let a = r.abort.as_ref().unwrap();
    assert_eq!(a.reason, Fault::TimeLimit { secs: 1.0 });
    assert!((a.t_secs - 1.0).abs() < 0.05, "{a:?}");
    assert_within_limits(&config, &s);
    assert_left_safe(&s, &r);
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains("\"kind\":\"time-limit\""), "{json}");
}

#[test]
fn a_pad_unplugged_mid_approach_aborts_and_the_firmware_levels_it() {
    let config = config("");
    let mut s = setup("unplug", &config, None);
    let emu = s.emu.clone();
    s.rig
        .clock
        .actions
        .push((1.0, Box::new(move || emu.unplug().unwrap())));
    let flag = s.flag.clone();
    let r = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap();
    eprintln!("{}", dmpc_cli::hwrun::table(&r));
    assert_eq!(r.end, RunEnd::AbortedLanded, "{r:?}");
    let a = r.abort.as_ref().unwrap();
    assert!(matches!(a.reason, Fault::PadLink { .. }), "{a:?}");
    assert!((a.t_secs - 1.0).abs() < 0.1, "{a:?}");
    assert!(!a.pad_level, "NEUTRAL cannot have been acknowledged");
    assert!(a.landed_at_m.is_some());
    // The firmware's watchdog levelled the pad 0.5 s after the last SET_TILT.
    let levelled = s
        .emu
        .with_emulator(|e| (e.model().target_cdeg(), e.model().position_cdeg()));
    assert_eq!(levelled, ([0, 0], [0, 0]));
    assert_within_limits(&config, &s);
    let w = s.world.borrow();
    assert_eq!(w.log.ground.last().map(|c| c.1), Some([0.0, 0.0]));
    assert!(w.log.setpoints.last().is_some_and(|(_, sp)| sp.thrust == 0));
}

#[test]
fn a_dead_radio_is_a_fault_and_ends_in_an_emergency_stop() {
    let config = config("");
    let mut s = setup("radio", &config, None);
    s.world.borrow_mut().faults.radio_dead_from = Some(1.0);
    let flag = s.flag.clone();
    let r = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap();
    eprintln!("{}", dmpc_cli::hwrun::table(&r));
    assert_eq!(r.end, RunEnd::AbortedStopped, "{r:?}");
    let a = r.abort.as_ref().unwrap();
    assert!(matches!(a.reason, Fault::CrazyflieLink { .. }), "{a:?}");
    // max_link_errors failed sends to raise it, as many more in the abort to give up.
    let n = f64::from(config.hw.max_link_errors);
    assert!(
        a.t_secs <= 1.0 + (n + 1.0) * config.hw.control_period_secs,
        "{a:?}"
    );
    let why = a.emergency_stop.as_deref().unwrap();
    assert!(
        why.contains("Crazyflie link down") && why.contains("not delivered"),
        "{why}"
    );
    assert_eq!(s.rig.crazyflie.state(), ArmState::EmergencyStopped);
    // The pad is level and the robot stopped although the vehicle is unreachable; its
    // commander levels it and stops the motors by itself (the world models that).
    assert_within_limits(&config, &s);
    assert_left_safe(&s, &r);
    s.world.borrow_mut().advance_to(r.duration_secs + 10.0);
    assert!(
        s.world.borrow().contact().is_some(),
        "still flying without setpoints: {:?} at {}",
        s.world.borrow().multirotor(),
        s.world.borrow().now()
    );
}

#[test]
fn a_dead_ground_link_is_a_fault_and_the_multirotor_lands_in_place() {
    let config = config("");
    let mut s = setup("ground", &config, None);
    s.world.borrow_mut().faults.ground_dead_from = Some(0.5);
    let flag = s.flag.clone();
    let r = run_hw_trial(&config, &MapChoice::Oracle, &mut s.rig, &flag).unwrap();
    eprintln!("{}", dmpc_cli::hwrun::table(&r));
    assert_eq!(r.end, RunEnd::AbortedLanded, "{r:?}");
    let a = r.abort.as_ref().unwrap();
    assert!(matches!(a.reason, Fault::GroundLink { .. }), "{a:?}");
    assert!(a.pad_level && a.landed_at_m.is_some());
    assert_within_limits(&config, &s);
    // The robot's own watchdog stopped it; nothing was delivered after the fault.
    let w = s.world.borrow();
    assert!(w.log.ground.iter().all(|(t, _)| *t < 0.5));
    let p0 = w.platform();
    drop(w);
    s.world.borrow_mut().advance_to(r.duration_secs + 1.0);
    let p1 = s.world.borrow().platform();
    assert!(
        (p1[0] - p0[0]).hypot(p1[1] - p0[1]) < 1e-9,
        "the carrier still moves"
    );
}

#[test]
fn a_trial_at_sea_or_on_the_vessel_is_refused_by_name_on_the_hardware() {
    use dmpc_cli::hwrun::LocalAgents;
    // The testbed's pad cannot heave, and its carrier is the Husky.
    for (extra, field) in [
        ("[sea.state]\nsignificant_height_m = 0.1\n", "`sea`"),
        ("[platform]\ncarrier = \"usv\"\n", "`platform.carrier`"),
    ] {
        let Err(e) = LocalAgents::new(&config(extra), &MapChoice::Oracle) else {
            panic!("{extra}: not refused");
        };
        let e = e.to_string();
        assert!(e.contains(field), "{extra}: {e}");
    }
}
