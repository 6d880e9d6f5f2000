//! The distributed system as separate processes on loopback: `dmpc-cli world` and
//! `dmpc-cli agent multirotor|platform` over zenoh.
//!
//! - In lockstep, three processes land exactly as the in-process simulation of the same
//!   configuration and seed, with and without latency and drops on the link, and with
//!   the tilt map learned online.
//! - Killing the platform's process during the approach makes the multirotor hold and
//!   never descend; restarting it resumes the landing.
//! - With the platform gone for good, the multirotor lands in place or returns, as
//!   configured.
//! - A forged goal (the platform's id and session, sequence number 2^63), a replay, garbage and strangers injected by an independent node during `run
//!   --distributed` are refused, counted in its JSON and logged when they happen, and the
//!   landing is the in-process one; a restarted platform costs the world no stall; the
//!   nodes refuse to listen off loopback without TLS, authentication or `--insecure`, and
//!   refuse invalid key names before any session starts; `world --json` prints only JSON.
//!
//! Faults are injected at points of the lockstep trial's own clock, read off the wire
//! ([`ClockTap`]), not after wall-clock sleeps; the real-time run is judged on what real
//! time can promise (the outcome and bounded metrics), never on wall time.

#![cfg(feature = "zenoh")]
#![allow(clippy::unwrap_used, clippy::float_cmp)]

mod common;

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde_json::Value;

use common::{Proc, System, free_port, json_of};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "dmpc-distributed-test-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Every field of a trial's result except the wall-clock solve times.
fn without_wall_times(mut r: Value) -> Value {
    for agent in ["multirotor_solves", "platform_solves"] {
        let s = r[agent].as_object_mut().unwrap();
        for k in ["median_us", "p95_us", "max_us"] {
            s.remove(k);
        }
    }
    r
}

#[test]
fn three_processes_in_lockstep_land_exactly_as_the_in_process_trial() {
    let dir = scratch("lockstep");
    let cases = [
        ("nominal", String::new()),
        (
            "lossy",
            "[channel]\nlatency_secs = 0.3\njitter_secs = 0.02\ndrop_probability = 0.5\n\
             outages = [[3.2, 4.2]]\n"
                .into(),
        ),
        (
            "cooperative",
            "strategy = \"cooperative\"\nseed = 3\n".into(),
        ),
        // Online learning: the pad's samples reach both agents' maps in step order.
        (
            "online",
            "strategy = \"gp-mean-var\"\n[gp]\nonline = true\n".into(),
        ),
    ];
    let mut results = Vec::new();
    for (name, toml) in &cases {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, toml).unwrap();
        let p = path.to_str().unwrap();
        let in_process = json_of(&["run", p, "--json"]);
        let distributed = json_of(&["run", p, "--distributed", "--json"]);
        assert_eq!(
            without_wall_times(distributed.clone()),
            without_wall_times(in_process.clone()),
            "{name}: the distributed trial differs from the in-process one"
        );
        results.push(in_process);
    }
    let (nominal, lossy) = (&results[0], &results[1]);
    assert_eq!(nominal["outcome"], "success");
    // The injected link faults act as the channel model says: about half the goals lost
    // each way, descents abandoned on stale goals in the 1 s outage (silent for more than
    // 0.5 s), and a later landing than over the nominal link (7.1 s against 4.1 s). The
    // 0.3 s, 50 % link alone does not abort: a goal's delay and its silence are judged
    // apart (dmpc::freshness).
    for way in ["messages_to_platform", "messages_to_multirotor"] {
        let sent = lossy[way]["sent"].as_f64().unwrap();
        let dropped = lossy[way]["dropped"].as_f64().unwrap();
        assert!(sent > 30.0, "{way}: {sent} sent");
        assert!(
            (0.35..0.65).contains(&(dropped / sent)),
            "{way}: {dropped}/{sent} dropped"
        );
        assert_eq!(nominal[way]["dropped"], 0);
    }
    let t = |r: &Value| r["touchdown_time_secs"].as_f64().unwrap_or(f64::INFINITY);
    assert!(
        t(lossy) > t(nominal) + 1.0,
        "lossy {} vs nominal {}",
        t(lossy),
        t(nominal)
    );
    assert!(lossy["aborts"].as_u64().unwrap() > 0);
    assert_eq!(nominal["aborts"], 0);
    std::fs::remove_dir_all(&dir).ok();
}

impl System {
    /// The three nodes of one system on loopback, with the trial configuration `toml`.
    fn new(name: &str, toml: &str) -> System {
        let dir = scratch(name);
        let config = dir.join("trial.toml");
        std::fs::write(&config, toml).unwrap();
        System::at(
            dir,
            config,
            format!("dmpc-test/{}/{name}", std::process::id()),
        )
    }

    fn world(&self, speed: f64) -> Proc {
        let mut a = self.args(&["world"], "world.json", &["--listen", &self.world_ep]);
        a.extend(["--speed".into(), speed.to_string()]);
        Proc::spawn(&a, &self.dir.join("world.stderr"))
    }

    fn multirotor(&self) -> Proc {
        let a = self.args(
            &["agent", "multirotor"],
            "multirotor.json",
            &["--listen", &self.multirotor_ep, "--connect", &self.world_ep],
        );
        Proc::spawn(&a, &self.dir.join("multirotor.stderr"))
    }

    fn platform(&self, run: usize) -> Proc {
        let a = self.args(
            &["agent", "platform"],
            &format!("platform-{run}.json"),
            &[
                "--connect",
                &self.world_ep,
                "--connect",
                &self.multirotor_ep,
            ],
        );
        Proc::spawn(&a, &self.dir.join(format!("platform-{run}.stderr")))
    }

    /// Starts all three, and a tap on the world's clock connected before the agents
    /// start, and returns once the trial runs.
    fn start(&self, speed: f64) -> (ClockTap, Proc, Proc, Proc) {
        let mut world = self.world(speed);
        let clock = ClockTap::connect(self);
        let mut multirotor = self.multirotor();
        let mut platform = self.platform(1);
        world.wait_running();
        multirotor.wait_running();
        platform.wait_running();
        (clock, world, multirotor, platform)
    }
}

/// A relay on loopback to the zenoh endpoint `to` that hands on every byte `delay` after
/// it arrived, in order, both ways: a slow link. Returns the relay's endpoint.
fn slow_relay(to: &str, delay: Duration) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let target = to.strip_prefix("tcp/").unwrap().to_owned();
    std::thread::spawn(move || {
        for inbound in listener.incoming() {
            let Ok(inbound) = inbound else { return };
            // The node behind may not listen yet.
            let outbound = (0..3000).find_map(|_| {
                let s = TcpStream::connect(&target).ok();
                if s.is_none() {
                    std::thread::sleep(Duration::from_millis(10));
                }
                s
            });
            let Some(outbound) = outbound else { continue };
            let (i, o) = (inbound.try_clone().unwrap(), outbound.try_clone().unwrap());
            delayed_copy(i, outbound, delay);
            delayed_copy(o, inbound, delay);
        }
    });
    format!("tcp/127.0.0.1:{port}")
}

/// Copies `from` to `to`, each chunk `delay` after it was read.
fn delayed_copy(mut from: TcpStream, mut to: TcpStream, delay: Duration) {
    let (tx, rx) = std::sync::mpsc::channel::<(Instant, Vec<u8>)>();
    std::thread::spawn(move || {
        let mut buf = vec![0; 1 << 16];
        while let Ok(n @ 1..) = from.read(&mut buf) {
            if tx
                .send((Instant::now() + delay, buf[..n].to_vec()))
                .is_err()
            {
                return;
            }
        }
    });
    std::thread::spawn(move || {
        for (due, bytes) in rx {
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
            if to.write_all(&bytes).is_err() {
                return;
            }
        }
        let _ = to.shutdown(Shutdown::Write);
    });
}

#[test]
fn in_lockstep_a_slow_link_between_the_agents_changes_nothing_not_even_a_message_count() {
    // Everything between the two agents takes 100 ms more: the platform connects only to
    // a relay to the multirotor (it finds the world through the multirotor and connects
    // to it directly). So the goals an agent sent after its peer's last step are still
    // on their way when the world beats "finished": the platform's goal of the
    // touchdown step (4.105 s, the multirotor's last at 4.10 s) in the nominal trial,
    // the multirotor's of 6.82 to 6.86 s (the platform's last at 6.805 s) in the online
    // one. Lockstep is the in-process trial whatever the delays, and the in-process
    // trial counts every goal sent.
    let timeout = "[distributed]\npeer_timeout_secs = 2.0\n";
    let online = "strategy = \"gp-mean-var\"\n[gp]\nonline = true\n";
    let mut differences = Vec::new();
    for (name, toml) in [("nominal", String::new()), ("online", online.to_owned())] {
        let sys = System::new(&format!("slow-link-{name}"), &(toml + timeout));
        let in_process = json_of(&["run", sys.config.to_str().unwrap(), "--json"]);
        let relay = slow_relay(&sys.multirotor_ep, Duration::from_millis(100));
        let mut world = sys.world(0.0);
        let mut multirotor = sys.multirotor();
        let a = sys.args(
            &["agent", "platform"],
            "platform.json",
            &["--connect", &relay],
        );
        let mut platform = Proc::spawn(&a, &sys.dir.join("platform.stderr"));
        world.wait_running();
        multirotor.wait_running();
        platform.wait_running();
        world.wait(Duration::from_secs(180));
        multirotor.wait(Duration::from_secs(10));
        platform.wait(Duration::from_secs(10));
        let (w, m, p) = (
            sys.report("world.json"),
            sys.report("multirotor.json"),
            sys.report("platform.json"),
        );
        let mut compare = |what: String, got: &Value, want: &Value| {
            if got != want {
                differences.push(format!("{name}: {what} {got}, in-process {want}"));
            }
        };
        for k in ["outcome", "touchdown_time_secs", "touchdown_tilt_deg"] {
            compare(k.into(), &w["result"][k], &in_process[k]);
        }
        compare(
            "to the platform".into(),
            &p["link"],
            &in_process["messages_to_platform"],
        );
        compare(
            "to the multirotor".into(),
            &m["link"],
            &in_process["messages_to_multirotor"],
        );
        // The goals were waited for, never given up on.
        for (node, r) in [("world", &w), ("multirotor", &m), ("platform", &p)] {
            compare(
                format!("{node} waits timed out"),
                &r["waits_timed_out"],
                &0.into(),
            );
        }
    }
    assert!(differences.is_empty(), "{differences:#?}");
}

fn events(report: &Value, node: &str, event: &str) -> Vec<f64> {
    report["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["node"] == node && e["event"] == event)
        .map(|e| e["t_secs"].as_f64().unwrap())
        .collect()
}

/// A node that reads the world's lockstep clock off the wire: its sender id is none of
/// the system's, it publishes nothing and takes only the world's clock messages.
struct ClockTap {
    _node: dmpc::net::Node,
    inbox: dmpc::net::Inbox,
    t_secs: f64,
    clocks: u64,
}

impl ClockTap {
    /// Connects to `sys`'s world (its subscription is in place before the trial starts:
    /// the world waits for its agents, which are started after this).
    fn connect(sys: &System) -> Self {
        let node = dmpc::net::Node::open(&dmpc::net::NetConfig {
            prefix: sys.prefix.clone(),
            node_id: 78,
            accept_from: vec![dmpc::distributed::WORLD_NODE_ID],
            connect: vec![sys.world_ep.clone()],
            ..dmpc::net::NetConfig::default()
        })
        .unwrap();
        let inbox = node.subscribe(dmpc::wire::Topic::Clock).unwrap();
        ClockTap {
            _node: node,
            inbox,
            t_secs: f64::NEG_INFINITY,
            clocks: 0,
        }
    }

    /// Reads the clock until it reads `t_secs` or later; returns the trial time read. A
    /// world that stops publishing it (a hung trial) fails the test after 120 s.
    fn wait_until(&mut self, t_secs: f64) -> f64 {
        let deadline = Instant::now() + Duration::from_secs(120);
        let mut buf = Vec::new();
        while self.t_secs < t_secs {
            assert!(
                Instant::now() < deadline,
                "the world's clock stopped at {} s ({} clocks), before {t_secs} s",
                self.t_secs,
                self.clocks
            );
            buf.clear();
            self.inbox.wait(Duration::from_millis(50), &mut buf);
            for m in &buf {
                if let dmpc::wire::Payload::Clock(c) = m.payload {
                    self.clocks += 1;
                    self.t_secs = self.t_secs.max(c.t_secs);
                }
            }
        }
        self.t_secs
    }
}

#[test]
fn killing_the_platform_during_the_approach_holds_the_multirotor_and_a_restart_resumes_the_landing()
{
    // Landing is first allowed at 3.04 s of this trial (in-process, seed 0). The platform
    // is killed at 0.8 s of trial time, in the approach, and restarted at 3.3 s.
    let sys = System::new("restart", "");
    let (mut clock, world, multirotor, mut platform) = sys.start(1.0);
    let t_kill = clock.wait_until(0.8);
    platform.child.kill().unwrap(); // SIGKILL: no goodbye
    platform.child.wait().unwrap();
    let t_restart = clock.wait_until(3.3);
    drop(clock);
    let mut restarted = sys.platform(2);
    restarted.wait_running();
    world.wait(Duration::from_secs(60));
    multirotor.wait(Duration::from_secs(10));
    restarted.wait(Duration::from_secs(10));

    let w = sys.report("world.json");
    let m = sys.report("multirotor.json");
    let lost = events(&w, "platform", "lost");
    let back = events(&w, "platform", "rejoined");
    assert_eq!((lost.len(), back.len()), (1, 1), "{:?}", w["events"]);
    let (t_lost, t_back) = (lost[0], back[0]);
    // In order: killed, noticed lost (within the 0.5 s timeout and a few periods of trial
    // time: the world's waits for the dead platform stall its clock), restarted, back.
    assert!(
        t_kill < t_lost && t_lost < t_kill + 1.0,
        "killed at {t_kill} s, lost at {t_lost} s"
    );
    assert!(t_lost < 2.5, "lost at t = {t_lost} s, not in the approach");
    assert!(
        t_restart < t_back,
        "restarted at {t_restart} s, back at {t_back} s"
    );
    // The world stalled (a lockstep wait ended at the 0.5 s timeout) only when the
    // platform died, never for its rejoin, and the multirotor never took the waiting
    // world for a lost one.
    assert!(
        w["waits_timed_out"].as_u64().unwrap() <= 1,
        "{} stalls (platform lost at {t_lost} s, back at {t_back} s)",
        w["waits_timed_out"]
    );
    let stalls: Vec<f64> = w["waits_timed_out_secs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        stalls.iter().all(|&t| t <= t_lost + 0.1),
        "stalls at {stalls:?} (platform lost at {t_lost} s, back at {t_back} s)"
    );
    assert!(
        events(&m, "world", "lost").is_empty(),
        "spurious world lost: {:?}",
        m["events"]
    );
    // The multirotor saw it too, and held: no descent while the platform was away, never
    // below the holding altitude z_d + h_d = 1.16 m less 5 cm (it holds at 1.18 m).
    assert_eq!(events(&m, "platform", "lost").len(), 1, "{:?}", m["events"]);
    assert_eq!(m["peer_restarts"], 1, "{m}");
    let descents: Vec<f64> = m["descents_started_secs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(!descents.is_empty());
    assert!(
        descents.iter().all(|&t| t < t_lost || t > t_back),
        "{descents:?}"
    );
    let held: Vec<f64> = w["trace"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| (t_lost..=t_back).contains(&r["t_secs"].as_f64().unwrap()))
        .map(|r| r["multirotor_m"][2].as_f64().unwrap())
        .collect();
    assert!(held.len() > 20);
    let lowest = held.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        lowest > 1.11,
        "down to z = {lowest} m while the platform was lost"
    );
    assert!(w["carrier_stopped_steps"].as_u64().unwrap() > 0);
    // ...and after the restart the landing resumed and succeeded.
    let r = &w["result"];
    assert_eq!(r["outcome"], "success", "{r}");
    assert!(r["touchdown_time_secs"].as_f64().unwrap() > t_back);
}

#[test]
fn with_the_platform_gone_the_multirotor_lands_in_place_or_returns_as_configured() {
    for policy in ["land", "return"] {
        let sys = System::new(
            policy,
            &format!(
                "time_limit_secs = 12.0\n[distributed]\nlost_peer = \"{policy}\"\nlost_peer_hold_secs = 1.0\n"
            ),
        );
        let (mut clock, world, multirotor, mut platform) = sys.start(4.0);
        let t_kill = clock.wait_until(1.0);
        drop(clock);
        platform.child.kill().unwrap();
        platform.child.wait().unwrap();
        world.wait(Duration::from_secs(60));
        multirotor.wait(Duration::from_secs(10));
        let w = sys.report("world.json");
        let m = sys.report("multirotor.json");
        let t_lost = events(&w, "platform", "lost")[0];
        assert!(
            t_kill < t_lost && t_lost < 2.5,
            "{policy}: killed at {t_kill} s, lost at {t_lost} s"
        );
        assert!(m["peer_lost_steps"].as_u64().unwrap() > 10, "{policy}");
        let trace = w["trace"].as_array().unwrap();
        let last = trace.last().unwrap();
        let r = &w["result"];
        match policy {
            "land" => {
                // Down in place, gently, after holding for a second.
                assert_ne!(r["outcome"], "timed-out", "{r}");
                let t_td = r["touchdown_time_secs"].as_f64().unwrap();
                assert!(t_td > t_lost + 1.0, "touchdown {t_td} s, lost {t_lost} s");
                assert!(r["touchdown_speed_m_s"].as_f64().unwrap() < 0.5, "{r}");
            }
            _ => {
                // Back over the start (0, 0), until the time limit, at the agent's holding
                // altitude: over this deck (the harsh wave tilts it by 21.5° to 27° in the
                // rows judged) the feet clear the pad's raised edge, `z − l_f − (z_d + ½ s
                // sin φ)` with the pad's tilt φ of each trace row, by about c_d = 0.1 m
                // (0.094 m to 0.113 m measured; z_d + h_d + 0.02 = 1.18 m leaves 0.037 m
                // to 0.058 m).
                assert_eq!(r["outcome"], "timed-out", "{r}");
                let p = last["multirotor_m"].as_array().unwrap();
                let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
                assert!(x.hypot(y) < 0.15, "ended at ({x}, {y})");
                let f = |v: &Value| v.as_f64().unwrap();
                let held: Vec<(f64, f64)> = trace
                    .iter()
                    .filter(|row| f(&row["t_secs"]) > t_lost + 5.0)
                    .map(|row| {
                        let edge = 1.0 + 0.25 * f(&row["tilt_deg"]).to_radians().sin();
                        (
                            f(&row["multirotor_m"][2]) - 0.03 - edge,
                            f(&row["tilt_deg"]),
                        )
                    })
                    .collect();
                assert!(held.len() > 100, "{} rows", held.len());
                let lowest = held.iter().map(|h| h.0).fold(f64::INFINITY, f64::min);
                let steepest = held.iter().map(|h| h.1).fold(0.0, f64::max);
                assert!(steepest > 15.0, "the deck reached only {steepest}°");
                assert!(
                    lowest > 0.08,
                    "the feet came within {lowest} m of the pad's raised edge ({steepest}°)"
                );
            }
        }
    }
}

#[test]
fn in_real_time_the_three_processes_land_as_in_process_within_a_period() {
    // Against the wall clock the agents step on their own clocks (offset measured from
    // the world's), so the run is close to, not bit for bit, the in-process trial: the
    // same outcome, the touchdown within a few periods and a degree of tilt, no goal lost.
    let in_process = json_of(&["run", "--json"]);
    let real_time = json_of(&["run", "--distributed", "--real-time", "--json"]);
    assert_eq!(real_time["outcome"], "success", "{real_time}");
    let t = |r: &Value, k: &str| r[k].as_f64().unwrap();
    assert!(
        (t(&real_time, "touchdown_time_secs") - t(&in_process, "touchdown_time_secs")).abs() < 0.1
    );
    assert!(
        (t(&real_time, "touchdown_tilt_deg") - t(&in_process, "touchdown_tilt_deg")).abs() < 1.0
    );
    assert_eq!(real_time["messages_to_platform"]["dropped"], 0);
}

/// A platform goal encoded by hand from the layout in `dmpc::wire`'s documentation, not by
/// its encoder: the injector is independent of the code under test. It speaks the
/// version it heard (version 1 had no session in its header), so it can be pointed at
/// an older build (`DMPC_CLI_EXE`).
fn goal_bytes(version: u8, sender_id: u32, session: u64, seq: u64, goal_m: [f64; 3]) -> Vec<u8> {
    let mut b = vec![b'D', b'M', version, 1];
    b.extend(sender_id.to_le_bytes());
    if version >= 2 {
        b.extend(session.to_le_bytes());
    }
    b.extend(seq.to_le_bytes());
    b.extend(0.0f64.to_le_bytes());
    b.extend([1, 1]); // the platform's goal, landing possible
    for v in goal_m {
        b.extend(v.to_le_bytes());
    }
    b
}

/// What the injector sniffed of a running system: its prefix and wire version, the
/// platform's session, and the last platform goal (bytes) seen.
struct Sniffed {
    prefix: String,
    version: u8,
    platform_session: u64,
    platform_goal: Vec<u8>,
}

/// Reads the system's traffic until both agents beat `running` and three platform goals
/// have gone by (header fields at the documented offsets); `None` if not within `within`.
fn sniff(tap: &mut dmpc::net::RawInbox, within: Duration) -> Option<Sniffed> {
    let deadline = Instant::now() + within;
    let (mut running, mut goals) = ([false; 2], 0);
    let mut seen: Option<Sniffed> = None;
    let mut buf = Vec::new();
    while !(running.iter().all(|&r| r) && goals >= 3) {
        if Instant::now() > deadline {
            return None;
        }
        buf.clear();
        tap.drain(&mut buf);
        for (key, bytes) in &buf {
            let version = bytes[2];
            let header = if version >= 2 { 32 } else { 24 };
            let session = u64::from_le_bytes(bytes[8..16].try_into().unwrap());
            let v = format!("/v{version}/");
            for (k, agent) in ["multirotor", "platform"].iter().enumerate() {
                if key.ends_with(&format!("{v}heartbeat/{agent}")) && bytes[header + 1] == 1 {
                    running[k] = true;
                }
            }
            if let Some(prefix) = key.strip_suffix(&format!("{v}goal/platform")) {
                goals += 1;
                seen = Some(Sniffed {
                    prefix: prefix.to_owned(),
                    version,
                    platform_session: session,
                    platform_goal: bytes.clone(),
                });
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    seen
}

/// The injector: a node listening on `endpoint`, as anyone on the network could be
/// without TLS. Every injected message must go out (a burst is otherwise dropped when the
/// queue is full, as real-time nodes prefer).
fn injector(endpoint: &str) -> dmpc::net::Node {
    dmpc::net::Node::open(&dmpc::net::NetConfig {
        prefix: "dmpc".into(),
        node_id: 77,
        listen: vec![endpoint.to_owned()],
        block_on_congestion: true,
        ..dmpc::net::NetConfig::default()
    })
    .unwrap()
}

#[test]
fn a_forged_goal_replays_garbage_and_strangers_are_refused_counted_and_logged() {
    // The injector: a node on the network, as anyone could be without TLS.
    let tap_ep = format!("tcp/127.0.0.1:{}", free_port());
    let mut tap = injector(&tap_ep);
    let mut traffic = tap.subscribe_bytes("dmpc/**").unwrap();
    let in_process = json_of(&["run", "--json"]);
    let mut run = std::process::Command::new(common::exe())
        .args(["run", "--distributed", "--json", "--speed", "1", "--attach"])
        .arg(&tap_ep)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let Some(s) = sniff(&mut traffic, Duration::from_secs(60)) else {
        run.kill().ok();
        let out = run.wait_with_output().unwrap();
        panic!(
            "the system was not heard: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    // The tap stops listening once it has what it forges from: a full subscriber queue
    // would block its session, and through it the run's nodes.
    drop(traffic);
    // The nodes' subscriptions reach the tap a moment after their publications do.
    std::thread::sleep(Duration::from_millis(300));
    let key = format!("{}/v{}/goal/platform", s.prefix, s.version);
    // The forgery: the platform's id and its running session, number 2^63, a goal inside
    // the arena; then a replay of a real platform goal.
    let forged = goal_bytes(s.version, 2, s.platform_session, 1 << 63, [-1.0, -1.0, 0.0]);
    tap.put_bytes(&key, forged).unwrap();
    tap.put_bytes(&key, s.platform_goal.clone()).unwrap();
    const N: u64 = 40;
    for seq in 1..=N {
        tap.put_bytes(&key, vec![0xAA; 30]).unwrap();
        let stranger = goal_bytes(s.version, 99, 5, seq, [0.0; 3]);
        tap.put_bytes(&key, stranger).unwrap();
    }
    let out = run.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    // The landing is the in-process one (lockstep): the forgery moved nothing.
    for k in ["outcome", "touchdown_time_secs", "touchdown_tilt_deg"] {
        assert_eq!(r[k], in_process[k], "{k}: {r}");
    }
    // Both agents received every injected message: each garbage payload and stranger is
    // counted twice; the forgery and the replay once (by the multirotor: the platform
    // ignores messages under its own id).
    assert_eq!(r["messages_malformed"], 2 * N, "{r}");
    assert_eq!(r["messages_unknown_sender"], 2 * N, "{r}");
    let rejected_in_process = in_process["messages_rejected"].as_u64().unwrap();
    assert_eq!(r["messages_rejected"], rejected_in_process + 2, "{r}");
    // Logged when they happened, at most one line per second per cause: the first at
    // once, the rest counted when the node ends.
    let lines = |node: &str, needle: &str| {
        err.lines()
            .filter(|l| l.starts_with(&format!("[{node}]")) && l.contains(needle))
            .count()
    };
    assert_eq!(
        lines(
            "multirotor",
            "sequence number 9223372036854775808 is more than 64 above"
        ),
        1,
        "{err}"
    );
    assert_eq!(
        lines("multirotor", "1 more dropped messages (sequence)"),
        1,
        "{err}"
    );
    for node in ["multirotor", "platform"] {
        assert_eq!(lines(node, "dropped a message: on"), 1, "{node}: {err}");
        assert_eq!(
            lines(node, "39 more dropped messages (malformed)"),
            1,
            "{err}"
        );
        assert_eq!(lines(node, "dropped a message: sender id 99"), 1, "{err}");
        assert_eq!(
            lines(node, "39 more dropped messages (unknown sender)"),
            1,
            "{err}"
        );
    }
}

#[test]
fn a_forged_platform_goal_numbered_2_pow_63_does_not_stop_the_landing() {
    // World and agents as their own processes, an injector on the network sending one
    // goal under the platform's id (and, with sessions, its running session) numbered
    // 2^63.
    let sys = System::new("forged", "");
    let tap_ep = format!("tcp/127.0.0.1:{}", free_port());
    let mut tap = injector(&tap_ep);
    let mut traffic = tap.subscribe_bytes(&format!("{}/**", sys.prefix)).unwrap();
    let node = |name: &str, args: &[&str], report: &str| {
        let mut a = sys.args(args, report, &["--connect", &tap_ep]);
        if name == "world" {
            a.extend(["--listen".into(), sys.world_ep.clone()]);
            a.extend(["--speed".into(), "1".into()]);
        } else if name == "multirotor" {
            a.extend(["--listen".into(), sys.multirotor_ep.clone()]);
            a.extend(["--connect".into(), sys.world_ep.clone()]);
        } else {
            a.extend(["--connect".into(), sys.world_ep.clone()]);
            a.extend(["--connect".into(), sys.multirotor_ep.clone()]);
        }
        Proc::spawn(&a, &sys.dir.join(format!("{name}.stderr")))
    };
    let world = node("world", &["world"], "world.json");
    let multirotor = node("multirotor", &["agent", "multirotor"], "multirotor.json");
    let platform = node("platform", &["agent", "platform"], "platform.json");
    let s = sniff(&mut traffic, Duration::from_secs(60))
        .unwrap_or_else(|| panic!("not heard: {}", sys.stderr("world")));
    drop(traffic);
    std::thread::sleep(Duration::from_millis(300));
    let key = format!("{}/v{}/goal/platform", s.prefix, s.version);
    let forged = goal_bytes(s.version, 2, s.platform_session, 1 << 63, [-1.0, -1.0, 0.0]);
    tap.put_bytes(&key, forged).unwrap();
    world.wait(Duration::from_secs(60));
    multirotor.wait(Duration::from_secs(10));
    platform.wait(Duration::from_secs(10));
    let in_process = json_of(&["run", "--json"]);
    let r = &sys.report("world.json")["result"];
    for k in ["outcome", "touchdown_time_secs", "touchdown_tilt_deg"] {
        assert_eq!(r[k], in_process[k], "{k}: {r}");
    }
    // Counted (by the multirotor's transport, not its goal inbox) and logged at once.
    let m = sys.report("multirotor.json");
    // At least the forgery (under load the transport may refuse one more number); the log
    // line below names the forgery's.
    assert!(m["inbox"]["rejected_seq"].as_u64().unwrap() >= 1, "{m}");
    assert_eq!(m["rejected"], in_process["messages_rejected"], "{m}");
    let log = sys.stderr("multirotor");
    assert!(
        log.contains("WARN")
            && log.contains("sequence number 9223372036854775808 is more than 64 above"),
        "{log}"
    );
}

#[test]
fn listening_off_loopback_needs_tls_authentication_or_insecure() {
    let port = free_port();
    let sys = System::new("insecure", "");
    for extra in [
        vec!["--listen".to_owned(), format!("tcp/0.0.0.0:{port}")],
        vec!["--listen".to_owned(), format!("tcp/[::]:{port}")],
        vec!["--multicast".to_owned()],
    ] {
        let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
        let out = std::process::Command::new(common::exe())
            .args(sys.args(&["world"], "world.json", &extra))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{extra:?} was not refused");
        assert!(
            err.contains("without TLS or authentication") && err.contains("--insecure"),
            "{extra:?}: {err}"
        );
        assert!(
            err.contains(extra.last().unwrap()) || extra[0] == "--multicast",
            "{err}"
        );
        // Refused before anything started: not the start-up timeout of a world that
        // waited for its agents, and never running.
        assert!(!err.contains("heard within"), "{extra:?}: {err}");
        assert!(!String::from_utf8_lossy(&out.stdout).contains("running"));
    }
    // With `--insecure` the world starts and waits for its agents.
    let a = sys.args(
        &["world"],
        "world.json",
        &["--listen", &format!("tcp/0.0.0.0:{port}"), "--insecure"],
    );
    let mut world = Proc::spawn(&a, &sys.dir.join("world.stderr"));
    let ep = format!("tcp/127.0.0.1:{port}");
    assert!(
        hears_world_starting(&sys.prefix, &ep),
        "no `starting` heartbeat: {}",
        sys.stderr("world")
    );
    assert!(
        world.child.try_wait().unwrap().is_none(),
        "{}",
        sys.stderr("world")
    );
    world.child.kill().unwrap();
    world.child.wait().unwrap();
    // Loopback stays open: the other tests listen on 127.0.0.1 without the flag.
}

/// Whether a node connected to `endpoint` hears the world of `prefix` beat `starting`
/// (it has started and waits for its agents) within 60 s.
fn hears_world_starting(prefix: &str, endpoint: &str) -> bool {
    use dmpc::wire::{NodeState, Payload, Role, Topic};
    let node = dmpc::net::Node::open(&dmpc::net::NetConfig {
        prefix: prefix.to_owned(),
        node_id: 79,
        connect: vec![endpoint.to_owned()],
        ..dmpc::net::NetConfig::default()
    })
    .unwrap();
    let mut inbox = node.subscribe(Topic::Heartbeat(Role::World)).unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut buf = Vec::new();
    while Instant::now() < deadline {
        buf.clear();
        inbox.wait(Duration::from_millis(50), &mut buf);
        let starting = buf.iter().any(|m| {
            matches!(
                m.payload,
                Payload::Heartbeat {
                    role: Role::World,
                    state: NodeState::Starting
                }
            )
        });
        if starting {
            return true;
        }
    }
    false
}

#[test]
fn invalid_key_and_ros_names_are_refused_before_any_session_starts() {
    let sys = System::new("keys", "");
    let ros_name = |flag: &str, name: &str, why: &str| format!("{flag} {name:?}: {why}");
    for (flags, env, needle) in [
        (
            vec!["world", "--ros2-poses", "lab/*"],
            None,
            ros_name(
                "--ros2-poses",
                "lab/*",
                "may hold only letters, digits, '_' and '/' separators",
            ),
        ),
        (
            vec!["world", "--ros2-poses", "/"],
            None,
            ros_name("--ros2-poses", "/", "is empty"),
        ),
        (
            vec!["world", "--ros2-poses", "/lab/2"],
            None,
            ros_name(
                "--ros2-poses",
                "/lab/2",
                "a token must not start with a digit",
            ),
        ),
        (
            vec!["world", "--prefix", "a//b"],
            None,
            "--prefix `a//b` is not a valid key name".into(),
        ),
        (
            vec!["world", "--prefix", "lab 1"],
            None,
            "--prefix `lab 1` is not a valid key name".into(),
        ),
        (
            vec!["agent", "platform", "--ros2-cmd-vel", "husky/cmd_vel?x"],
            None,
            ros_name(
                "--ros2-cmd-vel",
                "husky/cmd_vel?x",
                "may hold only letters, digits, '_' and '/' separators",
            ),
        ),
        (
            vec!["agent", "platform", "--ros2-cmd-vel", "/husky/cmd_vel/"],
            None,
            ros_name("--ros2-cmd-vel", "/husky/cmd_vel/", "must not end with '/'"),
        ),
        (
            vec!["world", "--ros2-poses", "/lab", "--ros-domain-id", "233"],
            None,
            ros_name(
                "--ros-domain-id",
                "233",
                "is above 232, the largest ROS domain id",
            ),
        ),
        (
            vec!["world", "--ros2-poses", "/lab"],
            Some("zero"),
            ros_name("ROS_DOMAIN_ID", "zero", "is not a whole number"),
        ),
    ] {
        let mut args = flags.clone();
        let config = sys.config.to_str().unwrap();
        args.insert(if flags[0] == "agent" { 2 } else { 1 }, config);
        let mut cmd = std::process::Command::new(common::exe());
        cmd.args(&args).env_remove("ROS_DOMAIN_ID");
        if let Some(v) = env {
            cmd.env("ROS_DOMAIN_ID", v);
        }
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        assert!(err.contains(&needle), "{args:?}: {err}");
        // Refused at once, not after the start-up timeout of a session waiting for peers.
        assert!(!err.contains("heard within"), "{args:?}: {err}");
    }
}

#[test]
fn world_json_prints_only_json_on_stdout() {
    let sys = System::new("world-json", "");
    let mut a = sys.args(&["world"], "world.json", &["--listen", &sys.world_ep]);
    a.push("--json".into());
    let mut world = Proc::spawn(&a, &sys.dir.join("world.stderr"));
    let mut multirotor = sys.multirotor();
    let mut platform = sys.platform(1);
    multirotor.wait_running();
    platform.wait_running();
    multirotor.wait(Duration::from_secs(60));
    platform.wait(Duration::from_secs(10));
    let mut stdout = String::new();
    std::io::Read::read_to_string(&mut world.stdout, &mut stdout).unwrap();
    assert!(world.child.wait().unwrap().success());
    let r: Value = serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    assert_eq!(r["outcome"], "success", "{r}");
    assert!(sys.stderr("world").contains("world: running"));
}
