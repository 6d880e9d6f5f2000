//! The hardware world node (`dmpc-cli world --hw`) with the two agent processes
//! (`dmpc-cli agent multirotor|platform`) on loopback: the dry-run rig (simulated
//! Crazyflie, ground robot and poses, the real pad driver against the pad emulator).
//!
//! - In lockstep, the three processes land as the in-process `run --hw` of the same
//!   configuration does (to ~1e-16 m), deterministically.
//! - SIGKILL of an agent during the trial is a fault of the hardware loop naming the
//!   agent: the abort path holds and lands the multirotor in place, the carrier stops,
//!   the pad is levelled (in real time with three processes; in lockstep with the node
//!   in the test's process, to read the simulated vehicles' logs).
//! - Out-of-range commands are dropped and counted; a schedule off the loop's periods is
//!   refused naming the field.

#![cfg(feature = "zenoh")]
#![allow(clippy::unwrap_used, clippy::float_cmp)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;

use common::{Proc, System, exe, free_port, json_of};

/// One system of processes at a time: the real-time runs are judged against the wall
/// clock (a command older than 0.1 s is a fault), so they must not share the machine's
/// two cores with another trial of this file.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn dry_run_config() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/hw-dry-run.toml")
}

impl System {
    /// The hardware world node and both agents on loopback, on the dry-run rig.
    fn new(name: &str) -> System {
        let dir = std::env::temp_dir().join(format!(
            "dmpc-hw-distributed-test-{}-{name}",
            std::process::id()
        ));
        let prefix = format!("dmpc-test/{}/hw-{name}", std::process::id());
        System::at(dir, dry_run_config(), prefix)
    }

    /// Starts the three nodes (`timing`: extra flags of all three) and returns once the
    /// world node runs.
    fn start(&self, timing: &[&str]) -> [Proc; 3] {
        self.start_with(timing, &[])
    }

    /// [`System::start`] with `world_extra` flags for the world node.
    fn start_with(&self, timing: &[&str], world_extra: &[&str]) -> [Proc; 3] {
        let world = self.spawn_world(timing, world_extra);
        let [multirotor, platform] = self.spawn_agents(timing);
        let mut nodes = [world, multirotor, platform];
        for n in &mut nodes {
            n.wait_running();
        }
        nodes
    }

    /// Spawns the hardware world node (`timing` and `world_extra` its extra flags); it
    /// waits for the agents.
    fn spawn_world(&self, timing: &[&str], world_extra: &[&str]) -> Proc {
        let mut w = vec!["--hw", "--emulate-pad", "--listen", &self.world_ep];
        w.extend(timing);
        w.extend(world_extra);
        Proc::spawn(
            &self.args(&["world"], "world.json", &w),
            &self.dir.join("world.stderr"),
        )
    }

    /// Spawns the two agents (`timing`: their extra flags).
    fn spawn_agents(&self, timing: &[&str]) -> [Proc; 2] {
        let mut m = vec!["--listen", &self.multirotor_ep, "--connect", &self.world_ep];
        m.extend(timing);
        let mut p = vec![
            "--connect",
            &self.world_ep,
            "--connect",
            &self.multirotor_ep,
        ];
        p.extend(timing);
        [
            Proc::spawn(
                &self.args(&["agent", "multirotor"], "multirotor.json", &m),
                &self.dir.join("multirotor.stderr"),
            ),
            Proc::spawn(
                &self.args(&["agent", "platform"], "platform.json", &p),
                &self.dir.join("platform.stderr"),
            ),
        ]
    }
}

fn in_process_dry_run() -> Value {
    let config = dry_run_config();
    json_of(&[
        "run",
        "--hw",
        config.to_str().unwrap(),
        "--emulate-pad",
        "--json",
    ])
}

#[test]
fn the_hardware_node_and_two_agent_processes_land_as_the_in_process_dry_run() {
    let _one = serial();
    let local = in_process_dry_run();
    assert_eq!(local["end"], "landed", "{local}");

    let sys = System::new("landing");
    let start = Instant::now();
    let [world, multirotor, platform] = sys.start(&[]);
    world.wait(Duration::from_secs(120));
    multirotor.wait(Duration::from_secs(10));
    platform.wait(Duration::from_secs(10));
    let wall = start.elapsed().as_secs_f64();
    let w = sys.report("world.json");
    let m = sys.report("multirotor.json");
    let r = &w["result"];
    let a = &w["agents"];
    eprintln!("remote: {r}\nagents: {a}\nwall {wall:.2} s\nlocal: {local}");

    assert_eq!(r["end"], "landed", "{r}");
    let (td, td_local) = (&r["touchdown"], &local["touchdown"]);
    assert_eq!(td["outcome"], "success", "{td}");
    assert_eq!(td["outcome"], td_local["outcome"]);
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
    // The same trial to the last bit but for the touchdown point's lateral coordinate
    // in the pad's frame (5.3e-6 m, equal to ~2e-16 m): the agents step at the schedule's
    // times i·dt (3.7 s) where the in-process ones get the loop's accumulated host time
    // (3.699999999999703 s), and see the orientations through the wire's normalised
    // quaternions.
    for k in [
        "outcome",
        "trial_time_secs",
        "t_secs",
        "tilt_deg",
        "speed_m_s",
        "world_m",
    ] {
        assert_eq!(td[k], td_local[k], "{k}: {td} vs {td_local}");
    }
    let (p, p_local) = (&td["pad_m"], &td_local["pad_m"]);
    for i in 0..2 {
        let d = (p[i].as_f64().unwrap() - p_local[i].as_f64().unwrap()).abs();
        eprintln!("touchdown point (pad frame) differs by {d:e} m in axis {i}");
        assert!(d < 1e-12, "touchdown point {p} vs {p_local}");
    }
    assert_eq!(r["sent"], local["sent"]);
    assert_eq!(r["duration_secs"], local["duration_secs"]);
    assert_eq!(r["trial_start_secs"], local["trial_start_secs"]);
    // Nothing went missing, nothing was out of range, nothing was waited for in vain.
    assert_eq!(a["waits_timed_out"], 0, "{a}");
    assert_eq!(a["held_periods"], 0, "{a}");
    assert_eq!(a["commands_dropped"], 0, "{a}");
    assert_eq!(a["events"].as_array().unwrap().len(), 0, "{a}");
    // Every platform period's command reached the ground robot (one per 0.1 s from
    // 0.02 s).
    let trial = f(td, "trial_time_secs");
    let forwarded = a["carrier_commands"].as_u64().unwrap();
    assert_eq!(forwarded, ((trial - 0.02) / 0.1).floor() as u64 + 1, "{a}");
    // The multirotor's agent descended once and landing was allowed where in-process.
    assert_eq!(m["aborts"], local["descents_aborted"]);
    let allowed = f(&m, "landing_allowed_secs");
    assert!(
        (allowed - f(&local, "landing_allowed_secs")).abs() < 1e-9,
        "{allowed} vs {}",
        local["landing_allowed_secs"]
    );
}

#[test]
fn killing_an_agent_during_the_trial_aborts_and_lands_in_place() {
    let _one = serial();
    // Real time: the dry run's trial lasts about 3.7 s (after a short take-off); the
    // agent is killed 1 s into it, during the approach.
    for (victim, fault) in [("platform", "agent-lost"), ("multirotor", "stale-command")] {
        let sys = System::new(&format!("kill-{victim}"));
        let [world, multirotor, platform] = sys.start(&["--real-time"]);
        std::thread::sleep(Duration::from_millis(1000));
        let (mut dead, alive) = match victim {
            "platform" => (platform, multirotor),
            _ => (multirotor, platform),
        };
        dead.child.kill().unwrap(); // SIGKILL: no goodbye
        dead.child.wait().unwrap();
        world.wait(Duration::from_secs(60));
        alive.wait(Duration::from_secs(10));
        let w = sys.report("world.json");
        let r = &w["result"];
        eprintln!("{victim}: {r}\n{}", w["agents"]);
        assert_eq!(r["end"], "aborted-landed", "{victim}: {r}");
        let abort = &r["abort"];
        assert_eq!(abort["reason"]["kind"], fault, "{victim}: {abort}");
        assert_eq!(abort["reason"]["agent"], victim, "{victim}: {abort}");
        assert_eq!(abort["policy"], "hold");
        assert_eq!(abort["pad_level"], true);
        assert!(abort["emergency_stop"].is_null(), "{abort}");
        assert!(r["touchdown"].is_null(), "{r}");
        // Killed in the trial, noticed within the limits (heartbeats 0.5 s, commands
        // 0.1 s, plus a period and the scheduling of a loaded machine).
        let t_fault = abort["t_secs"].as_f64().unwrap() - r["trial_start_secs"].as_f64().unwrap();
        assert!(
            (0.9..2.5).contains(&t_fault),
            "{victim}: fault at trial time {t_fault} s"
        );
        // Held above where the fault happened, then landed there: not on the pad's edge
        // of a descent.
        if victim == "multirotor" {
            // Between the last command and the fault it held its altitude (no descent).
            let held = w["agents"]["held_periods"].as_u64().unwrap();
            assert!((1..=15).contains(&held), "{held} periods held");
        }
        let landed = abort["landed_at_m"].as_array().unwrap();
        let z = landed[2].as_f64().unwrap();
        assert!(z == 0.0 || (0.9..1.2).contains(&z), "{landed:?}");
    }
}

/// The result without what depends on the wall clock or the process (solve times, the
/// emulator's pseudo-terminal).
fn without_wall_times(mut r: Value) -> Value {
    for agent in ["multirotor_solves", "platform_solves"] {
        let s = r[agent].as_object_mut().unwrap();
        for k in ["median_us", "p95_us", "max_us"] {
            s.remove(k);
        }
    }
    r["preflight"].as_object_mut().unwrap().remove("pad_port");
    r
}

#[test]
fn run_hw_distributed_is_deterministic_in_lockstep_and_reports_the_agents() {
    let _one = serial();
    let config = dry_run_config();
    let run = || {
        json_of(&[
            "run",
            "--hw",
            config.to_str().unwrap(),
            "--emulate-pad",
            "--distributed",
            "--json",
        ])
    };
    let (a, b) = (run(), run());
    assert_eq!(without_wall_times(a.clone()), without_wall_times(b));
    assert_eq!(a["end"], "landed", "{a}");
    assert_eq!(a["touchdown"]["outcome"], "success", "{a}");
    // The agents' side, from their reports: every period solved, goals both ways.
    let t = a["touchdown"]["trial_time_secs"].as_f64().unwrap();
    let periods = (t / 0.02).round() as u64; // the first at 0.02 s
    assert_eq!(a["multirotor_solves"]["count"], periods, "{a}");
    assert_eq!(a["multirotor_solves"]["failures"], 0, "{a}");
    assert!(a["platform_solves"]["count"].as_u64().unwrap() >= periods / 5);
    assert!(a["landing_allowed_secs"].as_f64().unwrap() < t);
    assert!(a["messages_to_platform"]["delivered"].as_u64().unwrap() > 150);
    assert!(a["messages_to_multirotor"]["delivered"].as_u64().unwrap() > 30);
}

#[test]
fn a_schedule_off_the_loops_periods_is_refused_naming_the_field() {
    let _one = serial();
    // The default platform offset (5 ms) never falls on a 20 ms control period.
    let dir =
        std::env::temp_dir().join(format!("dmpc-hw-distributed-offset-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(dry_run_config()).unwrap();
    let text = text.replace(
        "[platform.mpc]\nstart_offset_secs = 0.02",
        "[platform.mpc]\nstart_offset_secs = 0.005",
    );
    let path = dir.join("offset.toml");
    std::fs::write(&path, text).unwrap();
    let out = Command::new(exe())
        .args(["run", "--hw"])
        .arg(&path)
        .args(["--emulate-pad", "--distributed"])
        .output()
        .unwrap();
    std::fs::remove_dir_all(&dir).ok();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("platform.mpc.start_offset_secs"), "{err}");
}

#[test]
fn in_real_time_the_hardware_node_and_agents_land_close_to_the_in_process_dry_run() {
    let _one = serial();
    // Against the wall clock the agents step on their own clocks and the node uses the
    // newest commands: close to, not bit for bit, the in-process run (touchdown 3.68 s
    // against 3.70 s, tilt 0.5° as in-process, 0.31-0.38 m/s against 0.37 m/s).
    let local = in_process_dry_run();
    // The dry run's touchdown limits (it keeps the defaults).
    let limits = dmpc::config::TouchdownConfig::default();
    // The longest command age the node allows (0.4 s, default 0.1 s): this test is about
    // where the landing ends, and on a loaded 2-core machine a command can arrive a few
    // periods late (the kill test checks the default limit).
    let config = std::env::temp_dir().join(format!("dmpc-hw-rt-{}.toml", std::process::id()));
    let text = std::fs::read_to_string(dry_run_config()).unwrap();
    std::fs::write(
        &config,
        text.replacen("[hw]\n", "[hw]\nmax_command_age_secs = 0.4\n", 1),
    )
    .unwrap();
    let r = json_of(&[
        "run",
        "--hw",
        config.to_str().unwrap(),
        "--emulate-pad",
        "--distributed",
        "--real-time",
        "--json",
    ]);
    // What real time promises: the outcome class (landed, a success as in-process), a
    // touchdown inside the safety limits (vertical speed ≤ 0.5 m/s, tan φ ≤ μ_s = 0.3),
    // near the in-process time and tilt, every solve solved. Not the speed to a few cm/s:
    // under load the agents' periods slip against the node's, and the touchdown speed
    // spreads (0.31 m/s seen against 0.37 m/s in process).
    assert_eq!(r["end"], "landed", "{r}");
    let (td, td_local) = (&r["touchdown"], &local["touchdown"]);
    assert_eq!(td["outcome"], "success", "{td}");
    assert_eq!(td["outcome"], td_local["outcome"]);
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
    let speed = f(td, "speed_m_s");
    assert!(
        speed > 0.0 && speed <= limits.max_speed_m_s,
        "touchdown at {speed} m/s: {td}"
    );
    let tilt = f(td, "tilt_deg");
    assert!(
        tilt.to_radians().tan() <= limits.friction,
        "touchdown tilt {tilt}°: {td}"
    );
    let t = f(td, "trial_time_secs");
    assert!(
        (t - f(td_local, "trial_time_secs")).abs() < 0.15,
        "{td} vs {td_local}"
    );
    assert!(
        (tilt - f(td_local, "tilt_deg")).abs() < 3.0,
        "{td} vs {td_local}"
    );
    assert_eq!(r["multirotor_solves"]["failures"], 0, "{r}");
}

#[test]
fn out_of_range_commands_are_dropped_and_counted() {
    let _one = serial();
    let local = in_process_dry_run();
    let (w, reports) = out_of_range_system();
    let a = &w["agents"];
    eprintln!("agents: {a}");
    // The impostors flood every 2 ms from before the trial: over the lockstep trial's
    // ~185 periods the world drops hundreds; at least one of each kind in any case.
    let dropped = a["commands_dropped"].as_u64().unwrap();
    assert!(dropped >= 3, "{dropped} commands dropped: {a}");
    // Neither agent took a command under its peer's id for a restart of the peer.
    for r in &reports {
        assert_eq!(r["peer_restarts"], 0, "{r}");
    }
    // None of them was applied: the landing is the in-process one.
    let (td, td_local) = (&w["result"]["touchdown"], &local["touchdown"]);
    for k in ["outcome", "trial_time_secs", "tilt_deg", "speed_m_s"] {
        assert_eq!(td[k], td_local[k], "{k}: {td} vs {td_local}");
    }
}

/// Sets its flag when dropped.
struct StopOnDrop<'a>(&'a std::sync::atomic::AtomicBool);

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Waits until `inbox` holds a heartbeat of the world (at most 60 s).
fn hears_the_world(inbox: &mut dmpc::net::Inbox) -> bool {
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut buf = Vec::new();
    while Instant::now() < deadline {
        buf.clear();
        inbox.wait(Duration::from_millis(50), &mut buf);
        let world = buf.iter().any(|m| {
            matches!(
                m.payload,
                dmpc::wire::Payload::Heartbeat {
                    role: dmpc::wire::Role::World,
                    ..
                }
            )
        });
        if world {
            return true;
        }
    }
    false
}

/// One system with impostors flooding out-of-range commands: the world's report and the
/// two agents' reports. The agents start only once both impostors the world connects to
/// have heard its heartbeat: the world subscribes before it first beats and zenoh keeps
/// a link's order, so from then on the impostors' commands reach it.
fn out_of_range_system() -> (Value, [Value; 2]) {
    use dmpc::net::{NetConfig, Node};
    use dmpc::wire::{Command as Cmd, Payload, Role, Topic};

    let sys = System::new("ranges");
    // Impostors with the agents' ids (the transport accepts the three nodes' ids only)
    // sending commands beyond the models' limits: tilt 1 rad (limit 0.5), thrust 40 m/s²,
    // carrier 5 m/s. The world connects to them.
    let eps = [free_port(), free_port()].map(|p| format!("tcp/127.0.0.1:{p}"));
    let tap = |id: u32, ep: &str| {
        Node::open(&NetConfig {
            prefix: sys.prefix.clone(),
            node_id: id,
            listen: vec![ep.to_owned()],
            // Every command goes out (a full queue otherwise drops them, as real-time
            // nodes prefer).
            block_on_congestion: true,
            ..NetConfig::default()
        })
        .unwrap()
    };
    let (mut m_tap, mut p_tap) = (tap(1, &eps[0]), tap(2, &eps[1]));
    let mut heard = [&m_tap, &p_tap].map(|t| t.subscribe(Topic::Heartbeat(Role::World)).unwrap());
    let carrier = Cmd::Carrier {
        v_mps: 5.0,
        omega_rad_s: 0.0,
    };
    // The two impostors the world connects to flood from before the nodes start.
    let stop = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|scope| {
        // The flood ends however this body ends (a failed assertion too): the scope joins
        // the flooding thread.
        let flood = StopOnDrop(&stop);
        scope.spawn(|| {
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                for u in [[1.0, 0.0, 9.81], [0.0, 0.0, 40.0]] {
                    let c = Cmd::Multirotor {
                        roll_rad: u[0],
                        pitch_rad: u[1],
                        yaw_rate_rad_s: 0.0,
                        thrust_mps2: u[2],
                    };
                    m_tap.publish(1e6, Payload::Command(c)).unwrap();
                }
                p_tap.publish(1e6, Payload::Command(carrier)).unwrap();
                std::thread::sleep(Duration::from_millis(2));
            }
        });
        let mut world = sys.spawn_world(&[], &["--connect", &eps[0], "--connect", &eps[1]]);
        for inbox in &mut heard {
            assert!(hears_the_world(inbox), "{}", sys.stderr("world"));
        }
        // Not read any more: a full queue would hold up the impostors' sessions.
        drop(heard);
        let [mut multirotor, mut platform] = sys.spawn_agents(&[]);
        for n in [&mut world, &mut multirotor, &mut platform] {
            n.wait_running();
        }
        // A third impostor under the platform's id, connected to the multirotor's agent
        // itself: its carrier commands reach that agent, which must not take them for its
        // peer restarting (it would stop waiting for the platform's goals in lockstep).
        let mut direct_tap = Node::open(&NetConfig {
            prefix: sys.prefix.clone(),
            node_id: 2,
            connect: vec![sys.multirotor_ep.clone()],
            block_on_congestion: true,
            ..NetConfig::default()
        })
        .unwrap();
        let deadline = Instant::now() + Duration::from_secs(60);
        while world.child.try_wait().unwrap().is_none() {
            assert!(Instant::now() < deadline, "the world did not finish");
            direct_tap.publish(1e6, Payload::Command(carrier)).unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
        drop(flood);
        world.wait(Duration::from_secs(1));
        multirotor.wait(Duration::from_secs(10));
        platform.wait(Duration::from_secs(10));
    });
    (
        sys.report("world.json"),
        [sys.report("multirotor.json"), sys.report("platform.json")],
    )
}

/// The loop's clock with an action at a world time (killing an agent).
struct KillAt {
    inner: dmpc_cli::hwrun::SimClock,
    at: f64,
    victim: std::rc::Rc<std::cell::RefCell<Option<Proc>>>,
}

impl dmpc_cli::hwrun::Clock for KillAt {
    fn now(&self) -> f64 {
        self.inner.now()
    }
    fn sleep_until(&mut self, t: f64) {
        self.inner.sleep_until(t);
        if self.inner.now() >= self.at
            && let Some(mut victim) = self.victim.borrow_mut().take()
        {
            victim.child.kill().unwrap(); // SIGKILL
            victim.child.wait().unwrap();
        }
    }
}

#[test]
fn in_lockstep_a_killed_platform_stops_the_carrier_and_the_multirotor_holds_then_lands() {
    let _one = serial();
    use dmpc::distributed::{Timing, net_config};
    use dmpc::wire::Role;
    use dmpc_cli::hwrun::remote::RemoteAgents;
    use dmpc_cli::hwrun::{Fault, HwTrialConfig, Rig, RunEnd, run_hw_loop, sim_rig};
    use hw::emulator::{EmulatorClock, PtyEmulator};
    use std::sync::atomic::AtomicBool;

    // The hardware node in this process (so the simulated world's logs can be read), the
    // agents as processes; the platform killed at 1.0 s of world time.
    let text = std::fs::read_to_string(dry_run_config()).unwrap();
    let config = HwTrialConfig::from_toml(&text).unwrap();
    let sys = System::new("lockstep-kill");
    let link = sys.dir.join("pad");
    let emu = PtyEmulator::spawn_with_clock(&link, EmulatorClock::Manual).unwrap();
    let port = emu.path().display().to_string();
    let (rig, world) = sim_rig(&config, &port, Some(&emu)).unwrap();
    let m_args = sys.args(
        &["agent", "multirotor"],
        "multirotor.json",
        &["--listen", &sys.multirotor_ep, "--connect", &sys.world_ep],
    );
    let p_args = sys.args(
        &["agent", "platform"],
        "platform.json",
        &["--connect", &sys.world_ep, "--connect", &sys.multirotor_ep],
    );
    let multirotor = Proc::spawn(&m_args, &sys.dir.join("multirotor.stderr"));
    let platform = Proc::spawn(&p_args, &sys.dir.join("platform.stderr"));
    let victim = std::rc::Rc::new(std::cell::RefCell::new(Some(platform)));
    let mut rig = Rig {
        crazyflie: rig.crazyflie,
        ground: rig.ground,
        poses: rig.poses,
        pad: rig.pad,
        pad_port: rig.pad_port,
        clock: KillAt {
            inner: rig.clock,
            at: 1.0,
            victim: victim.clone(),
        },
    };
    let net = net_config(
        Role::World,
        &sys.prefix,
        vec![sys.world_ep.clone()],
        Vec::new(),
        false,
    );
    let mut agents = RemoteAgents::new(
        &config,
        &net,
        Timing::Lockstep { speed: 0.0 },
        Box::new(|| {}),
    )
    .unwrap();
    let flag = AtomicBool::new(false);
    let r = run_hw_loop(&config, &mut rig, &flag, &mut agents).unwrap();
    multirotor.wait(Duration::from_secs(10));
    eprintln!("{}", dmpc_cli::hwrun::table(&r));
    eprintln!("{:?}", agents.report());

    assert_eq!(r.end, RunEnd::AbortedLanded, "{r:?}");
    let a = r.abort.as_ref().unwrap();
    assert!(
        matches!(&a.reason, Fault::AgentLost { agent, .. } if agent == "platform"),
        "{a:?}"
    );
    // Noticed within a few periods of world time (each lockstep wait for the dead agent
    // costs up to peer_timeout_secs of wall time, not of world time).
    assert!((1.0..1.2).contains(&a.t_secs), "fault at {} s", a.t_secs);
    assert!(a.pad_level && a.emergency_stop.is_none(), "{a:?}");
    let w = world.borrow();
    // The carrier: stopped at the fault, and only stops sent after it.
    let after: Vec<_> = w
        .log
        .ground
        .iter()
        .filter(|(t, _)| *t >= a.t_secs)
        .collect();
    assert!(!after.is_empty());
    assert!(after.iter().all(|(_, u)| *u == [0.0, 0.0]), "{after:?}");
    let carrier = w.platform();
    eprintln!("carrier ended at {carrier:?}");
    // The multirotor: climbed back to the abort's holding altitude over where the fault
    // happened and landed there, on the floor or the level pad. The altitude clears the
    // pad's edge by c_d at the largest commanded tilt (42.5°): 1 + 0.03 + 0.25 sin 42.5° + 0.1.
    let z_hold = a.holding_altitude_m.unwrap();
    assert!((z_hold - 1.298_897_551_9).abs() < 1e-9, "{z_hold}");
    let landed = a.landed_at_m.unwrap();
    assert!(
        landed[2] == 0.0 || (landed[2] - 1.0).abs() < 0.01,
        "{landed:?}"
    );
    let (_, last) = w.log.setpoints.last().unwrap();
    assert_eq!(last.thrust, 0, "thrust not cut");
    drop(w);
    let (last, target) = emu.with_emulator(|e| {
        (
            e.applied().last().map(|a| a.request),
            e.model().target_cdeg(),
        )
    });
    assert_eq!(last, Some(hw::protocol::Request::Neutral));
    assert_eq!(target, [0, 0]);
}
