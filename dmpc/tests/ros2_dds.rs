//! ROS 2 over DDS against an independent DDS: Eclipse Cyclone DDS (the Python binding,
//! `tests/ros2/dds_peer.py`, ROS 2's DDS type names) on the loopback, each test in its own
//! random domain. Our publications must reach it with exactly the values sent; its
//! PoseStamped must reach our subscription through our validation, and the invalid ones
//! be counted, not delivered; a best-effort (sensor-data) publisher must be heard, a
//! second publisher on the topic refused, a publisher our QoS cannot match named, and our
//! node and its endpoints listed on `ros_discovery_info`, where `ros2 node list` reads
//! them.
//!
//! Python comes from `$DMPC_PYTHON`, else `<workspace>/.venv/bin/python` (made by
//! `scripts/setup.sh` with `cyclonedds==11.0.1`). Without one that imports cyclonedds the
//! tests fail under `CI` and are skipped, loudly, elsewhere.
#![cfg(feature = "dds")]
#![allow(clippy::unwrap_used, clippy::float_cmp)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use dmpc::ros2::cdr::{PoseStamped, Twist, TwistStamped};
use dmpc::ros2::dds::{DdsError, DdsNetwork, DdsNode, Guid, ReaderQos, guid_string};
use serde_json::Value;

const CYCLONE_LOOPBACK: &str = r#"<?xml version="1.0" encoding="UTF-8" ?>
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
      <Peers>
        <Peer Address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
"#;

/// A Python that imports cyclonedds, or `None` (after failing under `CI`).
fn python() -> Option<PathBuf> {
    test_support::python_with(&["cyclonedds.domain", "cyclonedds.idl"])
}

/// A domain id in 1..=232 (0, ROS 2's default, is left to the machine's own ROS nodes)
/// no other test of this process uses, random across processes: the domain is all that
/// separates concurrent DDS test runs on one machine.
fn domain() -> u32 {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let base = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .subsec_nanos()
        ^ std::process::id().wrapping_mul(2_654_435_761);
    static BASE: std::sync::OnceLock<u32> = std::sync::OnceLock::new();
    let base = *BASE.get_or_init(|| base % 232);
    1 + (base + NEXT.fetch_add(1, Ordering::Relaxed)) % 232
}

/// The Cyclone peer: its stdout as JSON values, one a line.
struct Peer {
    child: Child,
    lines: Receiver<Value>,
    dir: PathBuf,
}

impl Peer {
    fn spawn(python: &Path, domain: u32, args: &[String]) -> Peer {
        let dir = std::env::temp_dir().join(format!(
            "dmpc-dds-{}-{domain}-{}",
            std::process::id(),
            SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .unwrap()
                .as_nanos()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let xml = dir.join("cyclone_loopback.xml");
        std::fs::write(&xml, CYCLONE_LOOPBACK).unwrap();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros2/dds_peer.py");
        let mut child = Command::new(python)
            .arg(script)
            .args(args)
            .args(["--domain", &domain.to_string()])
            .env("CYCLONEDDS_URI", format!("file://{}", xml.display()))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                match serde_json::from_str::<Value>(&line) {
                    Ok(v) => {
                        if tx.send(v).is_err() {
                            break;
                        }
                    }
                    Err(_) => eprintln!("[peer] {line}"),
                }
            }
        });
        Peer { child, lines, dir }
    }

    /// The next line, waiting until `deadline`.
    fn next(&self, deadline: Instant) -> Option<Value> {
        let left = deadline.saturating_duration_since(Instant::now());
        self.lines.recv_timeout(left).ok()
    }

    /// Waits for the peer's ready line and returns it.
    fn wait_ready(&self, deadline: Instant) -> Value {
        loop {
            match self.next(deadline) {
                Some(v) if v["event"] == "ready" => return v,
                Some(v) => eprintln!("[peer, before ready] {v}"),
                None => panic!("the Cyclone peer did not get ready in time"),
            }
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn xyz(v: &Value) -> [f64; 3] {
    [f(&v["x"]), f(&v["y"]), f(&v["z"])]
}

fn stamp(v: &Value) -> (i64, u64) {
    (
        v["header"]["stamp"]["sec"].as_i64().unwrap(),
        v["header"]["stamp"]["nanosec"].as_u64().unwrap(),
    )
}

#[test]
fn our_publications_reach_cyclone_with_the_values_sent() {
    let Some(py) = python() else { return };
    let d = domain();
    let t0 = Instant::now();
    let mut node = DdsNode::new(d, "dmpc_dds_test_pub", DdsNetwork::LoopbackOnly).unwrap();
    let mut pose_pub = node
        .publisher::<PoseStamped>("pose", "/dmpc_test/pose")
        .unwrap();
    let mut twist_pub = node
        .publisher::<Twist>("cmd_vel", "dmpc_test/cmd_vel")
        .unwrap();
    let mut stamped_pub = node
        .publisher::<TwistStamped>("cmd_vel_stamped", "/dmpc_test/cmd_vel_stamped")
        .unwrap();
    assert_eq!(twist_pub.topic(), "/dmpc_test/cmd_vel");

    let pose = PoseStamped {
        sec: 1_700_000_000,
        nanosec: 123_456_789,
        frame_id: "world".into(),
        position_m: [0.1, -2.5e10, std::f64::consts::PI],
        orientation_xyzw: [0.0, 0.0, 0.6, 0.8],
    };
    let twist = Twist {
        linear: [0.5, 1e-300, -3.25],
        angular: [0.0, 0.1, -0.2],
    };
    let stamped = TwistStamped {
        sec: -7,
        nanosec: 999_999_999,
        frame_id: "base_link".into(),
        twist: Twist {
            linear: [1.0 / 3.0, 0.0, 0.0],
            angular: [0.0, 0.0, -1.0e-9],
        },
    };

    let args: Vec<String> = [
        "echo",
        "--secs",
        "14",
        "--pose",
        "/dmpc_test/pose",
        "--twist",
        "/dmpc_test/cmd_vel",
        "--twist-stamped",
        "/dmpc_test/cmd_vel_stamped",
    ]
    .map(String::from)
    .to_vec();
    let spawned = Instant::now();
    let peer = Peer::spawn(&py, d, &args);
    peer.wait_ready(t0 + Duration::from_secs(8));
    let ready = Instant::now();
    let startup = ready.duration_since(spawned).as_secs_f64();

    // Volatile durability: what is published before the match is lost, so publish until
    // each topic has been heard.
    let deadline = ready + Duration::from_secs(10);
    let (mut got_pose, mut got_twist, mut got_stamped) = (None, None, None);
    let mut rounds = 0;
    while (got_pose.is_none() || got_twist.is_none() || got_stamped.is_none())
        && Instant::now() < deadline
    {
        pose_pub.publish(&pose).unwrap();
        twist_pub.publish(&twist).unwrap();
        stamped_pub.publish(&stamped).unwrap();
        rounds += 1;
        let until = Instant::now() + Duration::from_millis(50);
        while let Some(v) = peer.next(until) {
            let at = ready.elapsed().as_secs_f64();
            match v["type"].as_str() {
                Some("PoseStamped") => got_pose = got_pose.or(Some((at, v))),
                Some("Twist") => got_twist = got_twist.or(Some((at, v))),
                Some("TwistStamped") => got_stamped = got_stamped.or(Some((at, v))),
                _ => eprintln!("[peer] {v}"),
            }
        }
    }
    let (t_pose, p) = got_pose.expect("Cyclone never received our PoseStamped");
    let (t_twist, t) = got_twist.expect("Cyclone never received our Twist");
    let (t_stamped, s) = got_stamped.expect("Cyclone never received our TwistStamped");
    eprintln!(
        "dds discovery (domain {d}): Cyclone heard PoseStamped after {t_pose:.3} s, Twist \
         {t_twist:.3} s, TwistStamped {t_stamped:.3} s after the peer's ready, itself \
         {startup:.3} s after its spawn; {rounds} rounds of 3 published every 50 ms"
    );

    assert_eq!(p["topic"], "/dmpc_test/pose");
    assert_eq!(stamp(&p), (1_700_000_000, 123_456_789));
    assert_eq!(p["header"]["frame_id"], "world");
    assert_eq!(xyz(&p["pose"]["position"]), pose.position_m);
    let q = &p["pose"]["orientation"];
    assert_eq!(
        [f(&q["x"]), f(&q["y"]), f(&q["z"]), f(&q["w"])],
        pose.orientation_xyzw
    );

    assert_eq!(xyz(&t["linear"]), twist.linear);
    assert_eq!(xyz(&t["angular"]), twist.angular);

    assert_eq!(stamp(&s), (-7, 999_999_999));
    assert_eq!(s["header"]["frame_id"], "base_link");
    assert_eq!(xyz(&s["twist"]["linear"]), stamped.twist.linear);
    assert_eq!(xyz(&s["twist"]["angular"]), stamped.twist.angular);

    // Matched now: a burst, as fast as publish() returns. publish() must not wait; what
    // Cyclone hears is in order and ends with the last sample (reliable keep-last: a
    // reader slower than the burst keeps only the newest 10, "newest wins").
    let burst = 200;
    let mut sent = Vec::new();
    let mut full = 0;
    let started = Instant::now();
    for i in 0..burst {
        let tw = Twist {
            linear: [1000.0 + f64::from(i), 0.0, 0.0],
            angular: [0.0; 3],
        };
        match twist_pub.publish(&tw) {
            Ok(()) => sent.push(tw.linear[0]),
            Err(DdsError::Full { .. }) => full += 1,
            Err(e) => panic!("{e}"),
        }
    }
    let burst_secs = started.elapsed().as_secs_f64();
    let mut heard = Vec::new();
    let until = Instant::now() + Duration::from_secs(3);
    while heard.len() < sent.len() {
        let Some(v) = peer.next(until) else { break };
        if v["type"] == "Twist" && f(&v["linear"]["x"]) >= 1000.0 {
            heard.push(f(&v["linear"]["x"]));
        }
    }
    eprintln!(
        "dds burst: {burst} Twists in {burst_secs:.4} s: {} admitted, {full} dropped \
         (send window full), {} heard by Cyclone",
        sent.len(),
        heard.len()
    );
    assert_eq!(full, twist_pub.dropped() as usize);
    assert_eq!(
        full, 0,
        "200 samples are far from RustDDS's 8192-sample window"
    );
    assert!(
        burst_secs < 1.0,
        "publish() does not wait for acknowledgements"
    );
    assert!(
        heard.len() >= 10,
        "at least the newest 10 arrive: {heard:?}"
    );
    assert!(heard.windows(2).all(|w| w[0] < w[1]), "in order: {heard:?}");
    assert_eq!(heard.last(), sent.last(), "the newest sample arrives");
}

/// A pose for the peer's `--poses` list (numbers may be strings such as "nan").
fn pose_json(sec: i64, nanosec: u64, frame_id: &str, pos: [Value; 3], q: [Value; 4]) -> Value {
    serde_json::json!({
        "sec": sec, "nanosec": nanosec, "frame_id": frame_id,
        "position": pos, "orientation": q,
    })
}

#[test]
fn cyclone_poses_reach_our_subscription_validated_and_bad_ones_are_counted() {
    let Some(py) = python() else { return };
    let d = domain();
    let t0 = Instant::now();
    let mut node = DdsNode::new(d, "dmpc_dds_test_sub", DdsNetwork::LoopbackOnly).unwrap();
    let mut sub = node
        .subscription::<PoseStamped>("mocap pose", "/dmpc_test/mocap/pose")
        .unwrap();

    let sent = PoseStamped {
        sec: 1_700_000_001,
        nanosec: 5,
        frame_id: "mocap".into(),
        position_m: [1.25, -0.1, 3e-7],
        // norm 1.00245: within 1 %, so normalised on the way in.
        orientation_xyzw: [0.1, 0.2, 0.3, 0.93],
    };
    let expected = sent.clone().validate().unwrap();
    assert_ne!(expected.orientation_xyzw, sent.orientation_xyzw);
    let n = |v: f64| Value::from(v);
    let good = pose_json(
        1_700_000_001,
        5,
        "mocap",
        sent.position_m.map(n),
        sent.orientation_xyzw.map(n),
    );
    let unit = [n(0.0), n(0.0), n(0.0), n(1.0)];
    let origin = [n(0.0), n(0.0), n(0.0)];
    let bad_norm = pose_json(
        1,
        0,
        "mocap",
        origin.clone(),
        [n(0.0), n(0.0), n(0.0), n(2.0)],
    );
    let bad_nan = pose_json(1, 0, "mocap", ["nan".into(), n(0.0), n(0.0)], unit.clone());
    let bad_nanosec = pose_json(1, 1_000_000_000, "mocap", origin.clone(), unit.clone());
    let bad_frame = pose_json(1, 0, &"f".repeat(300), origin, unit);
    let poses = Value::Array(vec![good, bad_norm, bad_nan, bad_nanosec, bad_frame]);

    let args: Vec<String> = [
        "publish".to_string(),
        "--secs".into(),
        "14".into(),
        "--rate".into(),
        "50".into(),
        "--topic".into(),
        "/dmpc_test/mocap/pose".into(),
        "--poses".into(),
        poses.to_string(),
    ]
    .to_vec();
    let spawned = Instant::now();
    let peer = Peer::spawn(&py, d, &args);
    peer.wait_ready(t0 + Duration::from_secs(8));
    let ready = Instant::now();
    let startup = ready.duration_since(spawned).as_secs_f64();

    let deadline = ready + Duration::from_secs(10);
    let mut delivered = Vec::new();
    let mut first = None;
    while Instant::now() < deadline {
        let got = sub.take();
        if first.is_none() && !got.is_empty() {
            first = Some(ready.elapsed().as_secs_f64());
        }
        delivered.extend(got);
        let s = sub.stats();
        if s.taken >= 4 && s.invalid >= 12 {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let stats = sub.stats();
    eprintln!(
        "dds subscription (domain {d}): first valid PoseStamped {:.3} s after the peer's \
         ready (itself {startup:.3} s after its spawn); {stats:?}; last refusal: {}",
        first.unwrap_or(f64::NAN),
        sub.last_refusal()
            .map(ToString::to_string)
            .unwrap_or_default()
    );
    assert!(
        stats.taken >= 4,
        "our subscription took {} valid poses",
        stats.taken
    );
    assert_eq!(stats.taken as usize, delivered.len());
    for m in &delivered {
        assert_eq!(m, &expected, "only the valid pose is delivered, normalised");
    }
    assert!(
        stats.invalid >= 12,
        "invalid poses refused and counted: {stats:?}"
    );
    assert_eq!(stats.undecodable, 0);
    assert_eq!(stats.read_errors, 0);
    assert!(matches!(sub.last_refusal(), Some(DdsError::Invalid { .. })));
}

#[test]
fn names_are_checked_before_anything_is_declared() {
    // No peer needed: bad ROS names never reach DDS.
    let mut node = DdsNode::new(domain(), "dmpc_dds_test_names", DdsNetwork::LoopbackOnly).unwrap();
    assert!(matches!(
        node.publisher::<Twist>("--cmd-vel", "/husky//cmd_vel"),
        Err(DdsError::Name(_))
    ));
    assert!(matches!(
        node.subscription::<PoseStamped>("--pose", "/2cf/pose"),
        Err(DdsError::Name(_))
    ));
    // ROS accepts "__" in a name, ros2-client does not: a typed error, not a panic.
    let e = node
        .publisher::<Twist>("--cmd-vel", "/a__b/cmd_vel")
        .unwrap_err();
    assert!(matches!(e, DdsError::TopicName { .. }), "{e}");
}

/// A GUID from the peer's hex.
fn guid_of(v: &Value) -> Guid {
    let s = v.as_str().unwrap_or_else(|| panic!("not a hex GUID: {v}"));
    assert_eq!(s.len(), 32, "{s}");
    let mut g = [0u8; 16];
    for (i, b) in g.iter_mut().enumerate() {
        *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap();
    }
    g
}

/// The peer's arguments to publish `poses` on `topic` at 50 Hz with `qos`.
fn publish_args(topic: &str, qos: &str, poses: &[Value]) -> Vec<String> {
    [
        "publish",
        "--secs",
        "30",
        "--rate",
        "50",
        "--topic",
        topic,
        "--qos",
        qos,
        "--poses",
        &Value::Array(poses.to_vec()).to_string(),
    ]
    .map(String::from)
    .to_vec()
}

/// A valid pose at `x` for the peer.
fn pose_at(x: f64) -> (Value, PoseStamped) {
    let n = |v: f64| Value::from(v);
    let json = pose_json(
        1_700_000_002,
        0,
        "mocap",
        [n(x), n(0.5), n(1.0)],
        [n(0.0), n(0.0), n(0.0), n(1.0)],
    );
    let pose = PoseStamped {
        sec: 1_700_000_002,
        nanosec: 0,
        frame_id: "mocap".into(),
        position_m: [x, 0.5, 1.0],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };
    (json, pose)
}

/// Takes from `sub` every 10 ms until `done` holds of its stats or `secs` pass; what was
/// delivered.
fn take_until(
    sub: &mut dmpc::ros2::dds::DdsSubscription<PoseStamped>,
    secs: u64,
    mut done: impl FnMut(&dmpc::ros2::dds::DdsSubscriptionStats) -> bool,
) -> Vec<PoseStamped> {
    let deadline = Instant::now() + Duration::from_secs(secs);
    let mut out = Vec::new();
    while Instant::now() < deadline {
        out.extend(sub.take());
        if done(&sub.stats()) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    out
}

#[test]
fn a_best_effort_sensor_data_publisher_is_heard() {
    let Some(py) = python() else { return };
    let d = domain();
    let mut node = DdsNode::new(d, "dmpc_dds_test_qos", DdsNetwork::LoopbackOnly).unwrap();
    let mut sub = node
        .subscription::<PoseStamped>("mocap pose", "/dmpc_test/be/pose")
        .unwrap();
    assert_eq!(sub.qos(), ReaderQos::SensorData);
    let (json, expected) = pose_at(1.5);
    let peer = Peer::spawn(
        &py,
        d,
        &publish_args("/dmpc_test/be/pose", "sensor-data", &[json]),
    );
    let ready = peer.wait_ready(Instant::now() + Duration::from_secs(20));
    let writer = guid_of(&ready["writer"]);
    let got = take_until(&mut sub, 20, |s| s.taken >= 10);
    let stats = sub.stats();
    eprintln!("dds best-effort publisher (domain {d}): {stats:?}");
    assert!(
        stats.taken >= 10,
        "the sensor-data publisher's poses were taken: {stats:?}"
    );
    assert_eq!(got.len() as u64, stats.taken);
    assert!(got.iter().all(|p| *p == expected), "{got:?}");
    assert_eq!(sub.locked_writer(), Some(writer));
    assert_eq!(stats.incompatible_writers, 0);
    assert_eq!(stats.other_writer + stats.invalid + stats.replayed, 0);
}

#[test]
fn a_reliable_subscription_names_the_best_effort_writer_it_cannot_hear() {
    let Some(py) = python() else { return };
    let d = domain();
    let mut node = DdsNode::new(d, "dmpc_dds_test_qos_named", DdsNetwork::LoopbackOnly).unwrap();
    let mut sub = node
        .subscription_with::<PoseStamped>("mocap pose", "/dmpc_test/rel/pose", ReaderQos::Reliable)
        .unwrap();
    let (json, _) = pose_at(2.0);
    let peer = Peer::spawn(
        &py,
        d,
        &publish_args("/dmpc_test/rel/pose", "sensor-data", &[json]),
    );
    let ready = peer.wait_ready(Instant::now() + Duration::from_secs(20));
    let writer = guid_of(&ready["writer"]);
    let got = take_until(&mut sub, 20, |s| s.incompatible_writers >= 1);
    // Once more after the report: the writer is reported once, and nothing of it arrives.
    std::thread::sleep(Duration::from_millis(300));
    let got_after = sub.take();
    let stats = sub.stats();
    eprintln!(
        "dds reliable subscription, best-effort writer (domain {d}): {stats:?}; {}",
        sub.last_refusal()
            .map(ToString::to_string)
            .unwrap_or_default()
    );
    assert_eq!(stats.incompatible_writers, 1, "{stats:?}");
    assert!(got.is_empty() && got_after.is_empty());
    assert_eq!(stats.taken, 0);
    let e = sub
        .last_refusal()
        .expect("the incompatible writer is reported");
    assert_eq!(
        e.to_string(),
        format!(
            "DDS topic /dmpc_test/rel/pose: writer {} is not heard: its QoS policy \
             RELIABILITY does not match the subscription's (requested reliable, offered \
             best effort)",
            guid_string(&writer)
        )
    );
}

#[test]
fn a_second_publisher_on_the_topic_is_refused_and_counted() {
    let Some(py) = python() else { return };
    let d = domain();
    let topic = "/dmpc_test/two/pose";
    let mut node = DdsNode::new(d, "dmpc_dds_test_lock", DdsNetwork::LoopbackOnly).unwrap();
    let mut sub = node
        .subscription::<PoseStamped>("mocap pose", topic)
        .unwrap();
    let (first_json, first) = pose_at(1.0);
    let (second_json, _) = pose_at(-4.0);

    let a = Peer::spawn(&py, d, &publish_args(topic, "default", &[first_json]));
    let writer_a = guid_of(&a.wait_ready(Instant::now() + Duration::from_secs(20))["writer"]);
    let mut got = take_until(&mut sub, 20, |s| s.taken >= 5);
    assert!(
        sub.stats().taken >= 5,
        "the first publisher was heard: {:?}",
        sub.stats()
    );
    assert_eq!(sub.locked_writer(), Some(writer_a));

    // The second one, best effort as a mocap driver would be: matched, and refused.
    let b = Peer::spawn(&py, d, &publish_args(topic, "sensor-data", &[second_json]));
    let writer_b = guid_of(&b.wait_ready(Instant::now() + Duration::from_secs(20))["writer"]);
    assert_ne!(writer_a, writer_b);
    let taken_before = sub.stats().taken;
    got.extend(take_until(&mut sub, 20, |s| {
        s.other_writer >= 20 && s.taken >= taken_before + 20
    }));
    let both = sub.stats();
    assert!(
        got.iter().all(|p| *p == first),
        "only the first publisher's pose is delivered: {:?} among {} ({both:?})",
        got.iter().find(|p| **p != first),
        got.len()
    );
    assert!(
        both.other_writer >= 20,
        "the second publisher's poses refused: {both:?}"
    );
    assert!(
        both.taken >= taken_before + 20,
        "the first publisher's poses still taken: {both:?}"
    );
    let e = sub
        .last_refusal()
        .map(ToString::to_string)
        .unwrap_or_default();
    assert_eq!(
        e,
        format!(
            "DDS topic {topic}: samples of writer {} refused: the subscription takes only \
             writer {}'s, the first whose sample was valid (two publishers on one topic)",
            guid_string(&writer_b),
            guid_string(&writer_a)
        )
    );

    // The first one goes away: the lock stays (a restarted driver has a new GUID), so the
    // second one's poses are still refused.
    drop(a);
    std::thread::sleep(Duration::from_millis(200));
    let refused = sub.stats().other_writer;
    got.extend(take_until(&mut sub, 20, |s| s.other_writer >= refused + 20));
    let after = sub.stats();
    eprintln!(
        "dds two publishers (domain {d}): with both {both:?}; after the first left {after:?}"
    );
    assert!(after.other_writer >= refused + 20, "{after:?}");
    assert_eq!(sub.locked_writer(), Some(writer_a));
    assert_eq!(got.len() as u64, after.taken);
    assert!(
        got.iter().all(|p| *p == first),
        "only the first publisher's pose is delivered: {:?}",
        got.iter().find(|p| **p != first)
    );
    assert_eq!(after.invalid + after.undecodable + after.replayed, 0);
}

/// The nodes a `nodes` peer has printed so far for `participant`: (namespace, name,
/// readers, writers) of the newest entry.
fn listed(
    peer: &Peer,
    participant: &Guid,
    until: impl Fn(&[(String, String, Vec<Guid>, Vec<Guid>)]) -> bool,
    secs: u64,
) -> Vec<(String, String, Vec<Guid>, Vec<Guid>)> {
    let deadline = Instant::now() + Duration::from_secs(secs);
    let mut newest = Vec::new();
    while let Some(v) = peer.next(deadline) {
        if v["event"] != "participant" || guid_of(&v["gid"]) != *participant {
            continue;
        }
        newest = v["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| {
                let gids = |k: &str| n[k].as_array().unwrap().iter().map(guid_of).collect();
                (
                    n["namespace"].as_str().unwrap().to_owned(),
                    n["name"].as_str().unwrap().to_owned(),
                    gids("readers"),
                    gids("writers"),
                )
            })
            .collect();
        if until(&newest) {
            break;
        }
    }
    newest
}

#[test]
fn the_node_and_its_endpoints_are_listed_on_ros_discovery_info() {
    let Some(py) = python() else { return };
    let d = domain();
    // One reader there before the node, as a running `ros2 daemon` is; one after, as a
    // `ros2 node list` started later (transient local: it still gets the last update).
    let early = Peer::spawn(&py, d, &["nodes".to_string(), "--secs".into(), "40".into()]);
    early.wait_ready(Instant::now() + Duration::from_secs(20));
    let mut node = DdsNode::new(d, "dmpc_dds_test_graph", DdsNetwork::LoopbackOnly).unwrap();
    let publisher = node
        .publisher::<Twist>("cmd_vel", "/dmpc_test/graph/cmd_vel")
        .unwrap();
    let sub = node
        .subscription::<PoseStamped>("pose", "/dmpc_test/graph/pose")
        .unwrap();
    let participant = node.participant_guid();
    let complete = |nodes: &[(String, String, Vec<Guid>, Vec<Guid>)]| {
        nodes.iter().any(|(ns, name, readers, writers)| {
            ns == "/"
                && name == "dmpc_dds_test_graph"
                && readers.contains(&sub.guid())
                && writers.contains(&publisher.guid())
        })
    };
    let seen_early = listed(&early, &participant, complete, 20);
    let late = Peer::spawn(&py, d, &["nodes".to_string(), "--secs".into(), "40".into()]);
    late.wait_ready(Instant::now() + Duration::from_secs(20));
    let seen_late = listed(&late, &participant, complete, 20);
    eprintln!(
        "ros_discovery_info (domain {d}): participant {}: before {seen_early:?}; after \
         {seen_late:?}",
        guid_string(&participant)
    );
    assert!(
        complete(&seen_early),
        "a reader there first: {seen_early:?}"
    );
    assert!(
        complete(&seen_late),
        "a reader that joined later: {seen_late:?}"
    );
    assert_eq!(
        seen_late.len(),
        1,
        "one node on the participant: {seen_late:?}"
    );
}
