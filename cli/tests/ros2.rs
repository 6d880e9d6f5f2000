//! ROS 2 interoperability against an independent implementation of rmw_zenoh's
//! wire: `tests/ros2/rmw_zenoh_peer.py` (eclipse-zenoh, zenoh-ext's serializer, rosbags'
//! CDR and type hashes), never our code on both ends.
//!
//! - `world --ros2-poses` and `agent platform --ros2-cmd-vel` publish on the keys a stock
//!   rmw_zenoh subscriber declares (the peer computes them itself, type hash and all),
//!   with rmw_zenoh's attachment on every sample, and their nodes and publishers are
//!   seen through rmw_zenoh's liveliness tokens (what `ros2 node list` and
//!   `ros2 topic list` read).
//! - The hardware dry run with `pose.source = "ros2"` and `ground = "ros2"` lands with
//!   every pose it reads and every carrier command it sends passing through the peer.
//!
//! The peer needs scripts/setup.sh's `.venv` (or `DMPC_PYTHON`); without it the tests
//! skip loudly, and fail under CI.

#![cfg(feature = "zenoh")]
#![allow(clippy::unwrap_used, clippy::float_cmp)]

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde_json::Value;

use common::{Proc, PyPeer, System, free_port, python_with};

fn peer_script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/ros2/rmw_zenoh_peer.py")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dmpc-ros2-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A domain id of this test run's own (parallel runs on one machine do not mix).
fn domain_id(salt: u32) -> u32 {
    (std::process::id() + salt) % 200 + 1
}

/// A DDS domain id in 1..=232, random across processes (the time and the process id) and
/// distinct per `salt` within one: over DDS the domain is all that separates concurrent
/// test runs on one machine, so it is drawn from every id DDS allows.
fn dds_domain(salt: u32) -> u32 {
    static BASE: std::sync::OnceLock<u32> = std::sync::OnceLock::new();
    let base = *BASE.get_or_init(|| {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        (nanos ^ std::process::id().wrapping_mul(2_654_435_761)) % 232
    });
    1 + (base + salt) % 232
}

/// The chunks of an rmw_zenoh liveliness token, checked as rmw_zenoh's parser
/// (`Entity::make`) checks them: `@ros2_lv`, 9 chunks for a node and 13 for an
/// endpoint, none empty.
fn token_chunks(key: &str) -> Vec<String> {
    let parts: Vec<String> = key.split('/').map(str::to_owned).collect();
    assert_eq!(parts[0], "@ros2_lv", "{key}");
    let n = if parts[5] == "NN" { 9 } else { 13 };
    assert_eq!(parts.len(), n, "{key}");
    assert!(parts.iter().all(|p| !p.is_empty()), "{key}");
    parts
}

/// Waits (at most 90 s) for the world and the two agents to end, and asserts each
/// succeeded (its stderr in the message otherwise).
fn wait_for_success(nodes: &mut [Proc; 3], sys: &System) {
    let deadline = Instant::now() + Duration::from_secs(90);
    while !nodes
        .iter_mut()
        .all(|n| n.child.try_wait().unwrap().is_some())
    {
        assert!(Instant::now() < deadline, "the nodes did not finish");
        std::thread::sleep(Duration::from_millis(20));
    }
    for (n, name) in nodes.iter_mut().zip(["world", "multirotor", "platform"]) {
        assert!(n.child.wait().unwrap().success(), "{}", sys.stderr(name));
    }
}

#[test]
fn stock_rmw_zenoh_subscribers_receive_poses_commands_and_clock_and_see_the_nodes() {
    let Some(python) = python_with(&["zenoh", "rosbags"]) else {
        return;
    };
    let sys = System::at(
        scratch("echo"),
        scratch("echo").join("trial.toml"),
        format!("dmpc-test/{}/ros2", std::process::id()),
    );
    std::fs::write(&sys.config, "").unwrap();
    let domain = domain_id(0);
    let tap = format!("tcp/127.0.0.1:{}", free_port());
    let topics = [
        ("/lab/multirotor/pose", "geometry_msgs/msg/PoseStamped"),
        ("/lab/carrier/pose", "geometry_msgs/msg/PoseStamped"),
        ("/husky/cmd_vel", "geometry_msgs/msg/Twist"),
        ("/clock", "rosgraph_msgs/msg/Clock"),
    ];
    let mut peer_args = vec![
        "--listen-endpoint".into(),
        tap.clone(),
        "--domain".into(),
        domain.to_string(),
    ];
    for (topic, ty) in topics {
        peer_args.extend(["--listen".into(), format!("{topic}:{ty}")]);
    }
    let peer = PyPeer::spawn(
        &python,
        &peer_script(),
        &peer_args,
        &sys.dir.join("peer.stderr"),
    );
    assert!(
        peer.wait_for("ready", 20.0),
        "{}",
        std::fs::read_to_string(sys.dir.join("peer.stderr")).unwrap_or_default()
    );

    let ros = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
        v.extend([
            "--connect".into(),
            tap.clone(),
            "--ros-domain-id".into(),
            domain.to_string(),
        ]);
        v
    };
    let mut w = sys.args(&["world"], "world.json", &["--listen", &sys.world_ep]);
    w.extend(ros(&["--ros2-poses", "/lab"]));
    let mut m = sys.args(
        &["agent", "multirotor"],
        "multirotor.json",
        &["--listen", &sys.multirotor_ep, "--connect", &sys.world_ep],
    );
    m.extend(ros(&[]));
    let mut p = sys.args(
        &["agent", "platform"],
        "platform.json",
        &["--connect", &sys.world_ep, "--connect", &sys.multirotor_ep],
    );
    p.extend(ros(&["--ros2-cmd-vel", "husky/cmd_vel"]));
    let mut nodes = [
        Proc::spawn(&w, &sys.dir.join("world.stderr")),
        Proc::spawn(&m, &sys.dir.join("multirotor.stderr")),
        Proc::spawn(&p, &sys.dir.join("platform.stderr")),
    ];
    wait_for_success(&mut nodes, &sys);
    std::thread::sleep(Duration::from_millis(300));
    let world = sys.report("world.json");
    assert_eq!(world["result"]["outcome"], "success");

    // Liveliness: both nodes and the four publishers, as rmw_zenoh's graph cache reads them.
    let tokens: Vec<String> = peer
        .of_kind("token")
        .filter(|t| t["op"] == "SampleKind.PUT")
        .map(|t| t["key"].as_str().unwrap().to_owned())
        .collect();
    let nodes_seen: Vec<String> = tokens
        .iter()
        .map(|k| token_chunks(k))
        .filter(|c| c[5] == "NN")
        .map(|c| c[8].clone())
        .collect();
    for name in ["dmpc_world", "dmpc_platform", "py_peer"] {
        assert!(nodes_seen.contains(&name.to_owned()), "{name}: {tokens:?}");
    }
    let mut publishers: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for c in tokens.iter().map(|k| token_chunks(k)) {
        assert_eq!(c[1], domain.to_string());
        if c[5] == "MP" && c[8].starts_with("dmpc_") {
            assert_eq!((c[6].as_str(), c[7].as_str()), ("%", "%"), "{c:?}");
            publishers.insert(c[9].replace('%', "/"), c);
        }
    }

    let samples: Vec<Value> = peer.of_kind("sample").collect();
    let now_ns = i64::try_from(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos(),
    )
    .unwrap();
    let mut gids = Vec::new();
    for (topic, ty) in topics {
        let of: Vec<&Value> = samples.iter().filter(|s| s["topic"] == topic).collect();
        assert!(of.len() > 10, "{topic}: {} samples", of.len());
        // The key the peer subscribed (its own type hash) is the one the token announces.
        let key = of[0]["key"].as_str().unwrap();
        let token = &publishers[topic];
        let dds = ty.replace('/', "::").replace("::msg::", "::msg::dds_::") + "_";
        assert_eq!(token[10], dds, "{topic}");
        assert!(
            key.ends_with(&format!("/{dds}/{}", token[11])),
            "{key} vs {token:?}"
        );
        assert_eq!(token[12], "::,:,:,:,,");
        // Attachments: 33 bytes, one GID, sequence numbers 1, 2, 3, ... (TCP loses none),
        // stamped with the publisher's system clock.
        let gid = of[0]["attachment"]["gid"].as_str().unwrap().to_owned();
        assert_eq!(gid.len(), 32);
        for (i, s) in of.iter().enumerate() {
            let a = &s["attachment"];
            assert_eq!(a["len"], 33, "{s}");
            assert_eq!(a["gid"].as_str().unwrap(), gid);
            assert_eq!(
                a["seq"].as_i64().unwrap(),
                i64::try_from(i).unwrap() + 1,
                "{topic}"
            );
            assert!((now_ns - a["ts_ns"].as_i64().unwrap()).abs() < 120_000_000_000);
            assert!(s["msg"].get("error").is_none(), "{s}");
        }
        gids.push(gid);
    }
    eprintln!(
        "peer: {} tokens, {} samples ({} twists of the platform's periods)",
        tokens.len(),
        samples.len(),
        samples
            .iter()
            .filter(|s| s["topic"] == "/husky/cmd_vel")
            .count()
    );
    gids.sort();
    gids.dedup();
    assert_eq!(gids.len(), 4, "each publisher its own GID");

    // The messages, decoded by rosbags.
    let sim_secs = world["result"]["sim_duration_secs"].as_f64().unwrap();
    let stamp = |h: &Value| {
        h["stamp"]["sec"].as_f64().unwrap() + 1e-9 * h["stamp"]["nanosec"].as_f64().unwrap()
    };
    let of = |topic: &'static str| samples.iter().filter(move |s| s["topic"] == topic);
    let mut last = -1.0;
    for s in of("/lab/multirotor/pose") {
        let msg = &s["msg"];
        assert_eq!(msg["header"]["frame_id"], "world");
        let t = stamp(&msg["header"]);
        assert!(t >= last && t <= sim_secs + 1e-9, "trial time stamps: {t}");
        last = t;
        let q = &msg["pose"]["orientation"];
        let n: f64 = ["x", "y", "z", "w"]
            .iter()
            .map(|k| q[k].as_f64().unwrap().powi(2))
            .sum();
        assert!((n - 1.0).abs() < 1e-9);
    }
    let first = of("/lab/multirotor/pose").next().unwrap();
    assert!((first["msg"]["pose"]["position"]["z"].as_f64().unwrap() - 1.3).abs() < 0.05);
    let twists: Vec<&Value> = of("/husky/cmd_vel").map(|s| &s["msg"]).collect();
    assert!(twists.len() >= 40, "{} commands", twists.len());
    for tw in &twists {
        for (part, k) in [
            ("linear", "y"),
            ("linear", "z"),
            ("angular", "x"),
            ("angular", "y"),
        ] {
            assert_eq!(tw[part][k], 0.0, "REP 103: {tw}");
        }
    }
    assert!(
        twists
            .iter()
            .any(|tw| tw["linear"]["x"].as_f64().unwrap().abs() > 0.05)
    );
    let clocks: Vec<f64> = of("/clock")
        .map(|s| {
            let c = &s["msg"]["clock"];
            c["sec"].as_f64().unwrap() + 1e-9 * c["nanosec"].as_f64().unwrap()
        })
        .collect();
    assert!(clocks.windows(2).all(|w| w[0] <= w[1]));
    assert!(
        (clocks.last().unwrap() - sim_secs).abs() < 0.05,
        "{clocks:?}"
    );
}

/// The hardware dry run on ROS 2: the simulated lab publishes its poses under `/sim` and
/// listens for `/sim/husky/cmd_vel`; the independent peer relays `/sim/cf1/pose` →
/// `/cf1/pose`, `/sim/husky/pose` → `/husky/pose` and `/husky/cmd_vel` →
/// `/sim/husky/cmd_vel` (decoded and re-encoded by rosbags, its own attachments and
/// GIDs), so every pose the loop flies on and every command the carrier gets went
/// through the peer. The landing completes as the lockstep dry run's does.
#[test]
fn the_hardware_dry_run_lands_on_poses_and_cmd_vel_relayed_by_an_independent_peer() {
    let Some(python) = python_with(&["zenoh", "rosbags"]) else {
        return;
    };
    let dir = scratch("hw");
    let domain = domain_id(7);
    let port = free_port();
    let relay = [
        "/sim/cf1/pose=/cf1/pose:geometry_msgs/msg/PoseStamped",
        "/sim/husky/pose=/husky/pose:geometry_msgs/msg/PoseStamped",
        "/husky/cmd_vel=/sim/husky/cmd_vel:geometry_msgs/msg/Twist",
    ];
    let mut args = vec![
        "--listen-endpoint".to_owned(),
        format!("tcp/127.0.0.1:{port}"),
        "--domain".into(),
        domain.to_string(),
        "--listen".into(),
        "/husky/cmd_vel:geometry_msgs/msg/Twist".into(),
    ];
    for r in relay {
        args.extend(["--relay".into(), r.into()]);
    }
    args.extend(["--forge".into(), "/cf1/pose".into()]);
    let peer = PyPeer::spawn(&python, &peer_script(), &args, &dir.join("peer.stderr"));
    assert!(peer.wait_for("ready", 20.0));

    let dry_run = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/hw-dry-run.toml"),
    )
    .unwrap();
    let config = dry_run
        .replace("ground = \"sim\"", "ground = \"ros2\"")
        .replace("source = \"sim\"", "source = \"ros2\"")
        // The Python relay adds ~20 ms (median) and, on a loaded machine, spikes.
        .replace("max_pose_age_secs = 0.1", "max_pose_age_secs = 0.3")
        + &format!(
            "\n[hw.ros2]\ndomain_id = {domain}\nconnect = [\"tcp/127.0.0.1:{port}\"]\n\
             cmd_vel = \"/husky/cmd_vel\"\nlab_namespace = \"/sim\"\n"
        );
    assert!(config.contains("source = \"ros2\"") && config.contains("ground = \"ros2\""));
    let path = dir.join("ros2-dry-run.toml");
    std::fs::write(&path, config).unwrap();
    let out = std::process::Command::new(common::exe())
        .args([
            "run",
            "--hw",
            path.to_str().unwrap(),
            "--emulate-pad",
            "--json",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["end"], "landed", "{r}");
    assert_eq!(r["touchdown"]["outcome"], "success", "{r}");
    // The lockstep dry run of the same configuration (its own test pins it) lands at
    // 0.5°; over ROS 2 the poses are up to a period later, so within a few degrees.
    assert!(r["touchdown"]["tilt_deg"].as_f64().unwrap() < 5.0, "{r}");
    let ros2 = &r["ros2"];
    assert_eq!(ros2["domain_id"], domain);
    // The multirotor's topic was attacked once every 10 relayed poses: every kind of
    // forgery refused and counted as such, the landing the same; the carrier's topic,
    // not attacked, refused nothing.
    let forged = peer.of_kind("forged").count() as u64;
    assert!(forged > 20, "{forged} attacks");
    let [mr, carrier] = [&ros2["poses"][0], &ros2["poses"][1]];
    assert_eq!(mr["topic"], "/cf1/pose");
    for refused in ["bad_attachment", "other_publisher"] {
        assert!(
            mr[refused].as_u64().unwrap() + 2 >= forged,
            "{refused}: {mr}"
        );
    }
    // A far jump and a replay per attack: both counted as replayed.
    assert!(mr["replayed"].as_u64().unwrap() + 4 >= 2 * forged, "{mr}");
    for t in [mr, carrier] {
        assert!(t["taken"].as_u64().unwrap() > 300, "{t}");
        assert_eq!(t["oversized"], 0, "{t}");
    }
    for refused in ["bad_attachment", "other_publisher", "replayed"] {
        assert_eq!(carrier[refused], 0, "{carrier}");
    }
    // The peer's first relayed poses come late (rosbags compiles its serialisers on
    // first use, ~0.2 s) and may be refused by their stamps during pre-flight, as a
    // replayed or delayed pose should be.
    let stale = ros2["poses_stale_by_stamp"].as_u64().unwrap();
    let taken = ros2["poses"][0]["taken"].as_u64().unwrap();
    assert!(stale * 20 < taken, "{ros2}");
    let latency = ros2["pose_latency_median_secs"].as_f64().unwrap();
    assert!((0.0..0.05).contains(&latency), "{ros2}");
    // Every command the loop published reached the peer (and through it the carrier).
    let published = ros2["cmd_vel_published"].as_u64().unwrap();
    assert!(published >= 40, "{ros2}");
    let heard = peer.of_kind("sample").count() as u64;
    assert!(
        heard + 2 >= published && heard <= published,
        "{heard} of {published}"
    );
    assert!(!peer.of_kind("relayed").collect::<Vec<_>>().is_empty());
    // The loop's node, its two subscriptions and its publisher, as rmw_zenoh sees them.
    let tokens: Vec<Vec<String>> = peer
        .of_kind("token")
        .map(|t| token_chunks(t["key"].as_str().unwrap()))
        .collect();
    let has = |kind: &str, node: &str, topic: &str| {
        tokens.iter().any(|c| {
            c[5] == kind && c[8] == node && (kind == "NN" || c[9] == topic.replace('/', "%"))
        })
    };
    assert!(has("NN", "dmpc_hw", ""), "{tokens:?}");
    assert!(has("MS", "dmpc_hw", "/cf1/pose"), "{tokens:?}");
    assert!(has("MS", "dmpc_hw", "/husky/pose"), "{tokens:?}");
    assert!(has("MP", "dmpc_hw_ground", "/husky/cmd_vel"), "{tokens:?}");
    eprintln!(
        "ROS 2 dry run: {} tilt, {taken} poses per body ({stale} refused as stale), latency \
         median {:.1} ms, {published} cmd_vel; {forged} attacks on /cf1/pose: {mr}",
        r["touchdown"]["tilt_deg"],
        latency * 1e3
    );
}

/// Over DDS (`--rmw dds-loopback`), against Cyclone DDS's Python binding
/// (`dmpc/tests/ros2/dds_peer.py`, an independent DDS): the world's poses and the
/// platform's `cmd_vel` reach a stock DDS subscriber of ROS 2's types on `rt/<topic>`.
#[cfg(feature = "dds")]
#[test]
fn over_dds_a_cyclone_subscriber_receives_the_poses_and_commands() {
    let Some(python) = python_with(&["cyclonedds"]) else {
        return;
    };
    let dir = scratch("dds");
    let sys = System::at(
        dir.clone(),
        dir.join("trial.toml"),
        format!("dmpc-test/{}/dds", std::process::id()),
    );
    std::fs::write(&sys.config, "").unwrap();
    let domain = dds_domain(0);
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../dmpc/tests/ros2/dds_peer.py");
    let xml = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/ros2/cyclone_loopback.xml");
    let mut child = std::process::Command::new(&python)
        .arg(&script)
        .args(["echo", "--domain", &domain.to_string(), "--secs", "60"])
        .args([
            "--pose",
            "/lab/multirotor/pose",
            "--pose",
            "/lab/carrier/pose",
        ])
        .args(["--twist", "/husky/cmd_vel"])
        .env("CYCLONEDDS_URI", format!("file://{}", xml.display()))
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::fs::File::create(dir.join("peer.stderr")).unwrap())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut out, &mut line).unwrap();
    assert!(line.contains("ready"), "{line}");
    let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::<Value>::new()));
    let sink = lines.clone();
    std::thread::spawn(move || {
        for l in std::io::BufRead::lines(out).map_while(Result::ok) {
            if let Ok(v) = serde_json::from_str(&l) {
                sink.lock().unwrap().push(v);
            }
        }
    });
    let dds = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
        v.extend([
            "--rmw".into(),
            "dds-loopback".into(),
            "--ros-domain-id".into(),
            domain.to_string(),
        ]);
        v
    };
    let mut w = sys.args(&["world"], "world.json", &["--listen", &sys.world_ep]);
    w.extend(dds(&["--ros2-poses", "/lab"]));
    let m = sys.args(
        &["agent", "multirotor"],
        "multirotor.json",
        &["--listen", &sys.multirotor_ep, "--connect", &sys.world_ep],
    );
    let mut p = sys.args(
        &["agent", "platform"],
        "platform.json",
        &["--connect", &sys.world_ep, "--connect", &sys.multirotor_ep],
    );
    p.extend(dds(&["--ros2-cmd-vel", "/husky/cmd_vel"]));
    let mut nodes = [
        Proc::spawn(&w, &dir.join("world.stderr")),
        Proc::spawn(&m, &dir.join("multirotor.stderr")),
        Proc::spawn(&p, &dir.join("platform.stderr")),
    ];
    wait_for_success(&mut nodes, &sys);
    std::thread::sleep(Duration::from_millis(500));
    drop(child.stdin.take());
    let _ = child.kill();
    let _ = child.wait();
    let got = lines.lock().unwrap().clone();
    let of = |topic: &str| got.iter().filter(|v| v["topic"] == topic).count();
    // Volatile DDS: the samples before discovery matched (~0.2 s) are not delivered.
    assert!(
        of("/lab/multirotor/pose") > 100,
        "{}",
        of("/lab/multirotor/pose")
    );
    assert!(of("/lab/carrier/pose") > 100);
    assert!(of("/husky/cmd_vel") > 20, "{}", of("/husky/cmd_vel"));
    for v in got.iter().filter(|v| v["topic"] == "/husky/cmd_vel") {
        assert_eq!(v["type"], "Twist");
        assert_eq!(v["linear"]["y"].as_f64().unwrap(), 0.0, "{v}");
        assert_eq!(v["angular"]["x"].as_f64().unwrap(), 0.0, "{v}");
    }
    for v in got.iter().filter(|v| v["topic"] == "/lab/multirotor/pose") {
        assert_eq!(v["header"]["frame_id"], "world", "{v}");
        let z = v["pose"]["position"]["z"].as_f64().unwrap();
        assert!((0.9..2.2).contains(&z), "{v}");
    }
    eprintln!(
        "DDS: {} multirotor poses, {} carrier poses, {} commands",
        of("/lab/multirotor/pose"),
        of("/lab/carrier/pose"),
        of("/husky/cmd_vel")
    );
}

/// The DDS dry run's intruder (`dds_peer.py publish --after 2 --after-twist
/// /husky/cmd_vel`): a best-effort publisher of a pose 3 m away on `/cf1/pose`, freshly
/// stamped, at 100 Hz for 2 s once the trial runs; its JSON lines on the receiver.
#[cfg(feature = "dds")]
fn spawn_intruder(
    python: &std::path::Path,
    domain: u32,
    dir: &std::path::Path,
) -> (std::process::Child, std::sync::mpsc::Receiver<Value>) {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../dmpc/tests/ros2/dds_peer.py");
    let xml = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/ros2/cyclone_loopback.xml");
    let far = serde_json::json!([{
        "sec": 0, "nanosec": 0, "frame_id": "world",
        "position": [3.0, 0.0, 1.0], "orientation": [0.0, 0.0, 0.0, 1.0],
    }]);
    let mut child = std::process::Command::new(python)
        .arg(&script)
        .args(["publish", "--domain", &domain.to_string(), "--secs", "2"])
        .args([
            "--rate",
            "100",
            "--topic",
            "/cf1/pose",
            "--qos",
            "sensor-data",
        ])
        .args(["--after", "2", "--after-twist", "/husky/cmd_vel"])
        .args(["--now-stamps", "--poses", &far.to_string()])
        .env("CYCLONEDDS_URI", format!("file://{}", xml.display()))
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::fs::File::create(dir.join("peer.stderr")).unwrap())
        .spawn()
        .unwrap();
    let out = child.stdout.take().unwrap();
    let (tx, lines) = std::sync::mpsc::channel::<Value>();
    std::thread::spawn(move || {
        for l in std::io::BufRead::lines(std::io::BufReader::new(out)).map_while(Result::ok) {
            if let Ok(v) = serde_json::from_str(&l) {
                let _ = tx.send(v);
            }
        }
    });
    (child, lines)
}

/// The hardware dry run over DDS (`hw.ros2.rmw = "dds-loopback"`) with a second, best-effort
/// publisher on `/cf1/pose`: Cyclone DDS's Python binding (`dmpc/tests/ros2/dds_peer.py`)
/// waits until the trial runs (it has heard two of the loop's `cmd_vel`, so the loop has
/// taken the lab's poses), then publishes a pose 3 m away at 100 Hz, freshly stamped (so
/// that only the writer lock stands between it and the loop). A publisher that is there
/// first becomes the source instead, and pre-flight refuses to start on its poses (the
/// geofence), as on rmw_zenoh. The loop stays on the lab's writer: it lands as without
/// the intruder, and the intruder's poses are refused and counted in the result's `ros2`
/// block.
#[cfg(feature = "dds")]
#[test]
fn over_dds_the_dry_run_refuses_a_second_publisher_and_lands() {
    let Some(python) = python_with(&["cyclonedds"]) else {
        return;
    };
    let dir = scratch("dds-hw");
    let domain = dds_domain(1);
    let (mut child, lines) = spawn_intruder(&python, domain, &dir);
    let ready = lines.recv_timeout(Duration::from_secs(20)).unwrap();
    assert_eq!(ready["event"], "ready", "{ready}");

    let dry_run = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/hw-ros2-dry-run.toml"),
    )
    .unwrap();
    // `connect = []` and no `listen`: over DDS the node needs no zenoh endpoint.
    let listen = "listen = [\"tcp/127.0.0.1:7447\"]";
    let dds = format!("rmw = \"dds-loopback\"\ndomain_id = {domain}");
    let config = dry_run
        .replace(listen, &dds)
        // As for the relayed dry run: a loaded machine delays poses, the Python peer more.
        .replace("max_pose_age_secs = 0.1", "max_pose_age_secs = 0.3");
    assert!(config.contains("max_pose_age_secs = 0.3"), "{config}");
    assert!(
        config.contains("connect = []") && config.contains(&dds),
        "{config}"
    );
    let path = dir.join("ros2-dds-dry-run.toml");
    std::fs::write(&path, config).unwrap();
    let run = std::process::Command::new(common::exe())
        .args([
            "run",
            "--hw",
            path.to_str().unwrap(),
            "--emulate-pad",
            "--json",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    let mut events = Vec::new();
    let wait = if run.status.success() { 30 } else { 0 };
    while let Ok(v) = lines.recv_timeout(Duration::from_secs(wait)) {
        let done = v["event"] == "done";
        events.push(v);
        if done {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(run.status.success(), "{stderr}\nthe intruder: {events:?}");
    let heard = events
        .iter()
        .find(|v| v["event"] == "intruding")
        .and_then(|v| v["heard"].as_u64());
    assert!(heard >= Some(2), "the trial's commands first: {events:?}");
    let published = events
        .iter()
        .find(|v| v["event"] == "done")
        .and_then(|v| v["published"].as_u64())
        .unwrap_or_else(|| panic!("the intruder did not finish: {events:?}"));

    let r: Value = serde_json::from_slice(&run.stdout).unwrap();
    let [mr, carrier] = [&r["ros2"]["poses"][0], &r["ros2"]["poses"][1]];
    assert_eq!(mr["topic"], "/cf1/pose");
    // The lock held the lab's writer: what it refused is the intruder's (the lab sent
    // far more than the intruder's 200), most of them.
    let refused = mr["other_publisher"].as_u64().unwrap();
    assert!(
        refused >= 50 && refused <= published,
        "{refused} of the intruder's {published} poses refused: {mr}"
    );
    // The trial is paced to the wall clock: on a machine loaded far beyond its cores
    // it may end in a safe abort of its own (a stale pose, a late step), which says
    // nothing about the intruder; what must not happen is an abort on the intruder's
    // pose (x = 3 m, outside the geofence), which is how this run ends without the lock.
    let reason = &r["abort"]["reason"];
    assert!(
        !(reason["kind"] == "geofence" && reason["value"].as_f64() == Some(3.0)),
        "flew on the intruder's pose: {r}"
    );
    let tilt = r["touchdown"]["tilt_deg"].as_f64();
    if r["abort"].is_null() {
        // As the lockstep dry run and the DDS dry run without an intruder: 0.50°.
        assert_eq!(r["end"], "landed", "{r}");
        assert_eq!(r["touchdown"]["outcome"], "success", "{r}");
        assert!(tilt < Some(5.0), "{r}");
    } else {
        eprintln!(
            "the loaded machine aborted the dry run (safely): {}",
            r["abort"]
        );
    }
    assert_eq!(carrier["other_publisher"], 0, "{carrier}");
    assert_eq!(r["ros2"]["poses_malformed"], 0, "{r}");
    // The first refusal is logged, naming both writers.
    let writer = ready["writer"].as_str().unwrap();
    let dotted = format!(
        "{}.{}.{}.{}",
        &writer[0..8],
        &writer[8..16],
        &writer[16..24],
        &writer[24..32]
    );
    assert_eq!(
        stderr
            .matches(&format!(
                "DDS topic /cf1/pose: samples of writer {dotted} refused"
            ))
            .count(),
        1,
        "{stderr}"
    );
    eprintln!(
        "ROS 2 dry run over DDS: {tilt:?}° at {} s; {refused} of the intruder's {published} \
         poses refused; {mr}",
        r["touchdown"]["trial_time_secs"]
    );
}

#[cfg(feature = "dds")]
#[test]
fn over_dds_a_zenoh_listen_endpoint_is_refused_by_name() {
    let dir = scratch("dds-listen");
    let dry_run = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/hw-ros2-dry-run.toml"),
    )
    .unwrap();
    let config = dry_run.replace("connect = []", "connect = []\nrmw = \"dds\"");
    let path = dir.join("dds-listen.toml");
    std::fs::write(&path, config).unwrap();
    let run = std::process::Command::new(common::exe())
        .args(["run", "--hw", path.to_str().unwrap(), "--emulate-pad"])
        .output()
        .unwrap();
    assert!(!run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains(
            "configuration field `hw.ros2.listen`: is a zenoh endpoint for rmw = \"zenoh\"; \
             over DDS the node finds its peers by DDS discovery and listens on no zenoh port \
             (remove it, or set rmw = \"zenoh\")"
        ),
        "{stderr}"
    );
}
