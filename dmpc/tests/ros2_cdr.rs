//! `dmpc::ros2::cdr` against ROS 2 CDR bytes from an independent serialiser (rosbags,
//! `fixtures/make_ros2_cdr.py`): our encodings are byte for byte the reference's, and
//! both byte orders decode to the reference's fields.

#![allow(clippy::unwrap_used, clippy::float_cmp)]

use dmpc::ros2::cdr::{PoseStamped, Twist};

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn f3(v: &serde_json::Value) -> [f64; 3] {
    let a: Vec<f64> = serde_json::from_value(v.clone()).unwrap();
    [a[0], a[1], a[2]]
}

fn cases() -> Vec<serde_json::Value> {
    let path = format!("{}/fixtures/ros2_cdr.json", env!("CARGO_MANIFEST_DIR"));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    doc["cases"].as_array().unwrap().clone()
}

#[test]
fn pose_stamped_and_twist_match_the_reference_bytes() {
    let (mut poses, mut twists) = (0, 0);
    for c in cases() {
        let bytes = hex(c["hex"].as_str().unwrap());
        let little = c["little_endian"].as_bool().unwrap();
        match c["type"].as_str().unwrap() {
            "PoseStamped" => {
                poses += 1;
                let q: Vec<f64> = serde_json::from_value(c["orientation_xyzw"].clone()).unwrap();
                let expected = PoseStamped {
                    sec: c["sec"].as_i64().unwrap() as i32,
                    nanosec: c["nanosec"].as_u64().unwrap() as u32,
                    frame_id: c["frame_id"].as_str().unwrap().to_owned(),
                    position_m: f3(&c["position"]),
                    orientation_xyzw: [q[0], q[1], q[2], q[3]],
                };
                assert_eq!(PoseStamped::from_cdr(&bytes).unwrap(), expected, "{c}");
                if little {
                    assert_eq!(expected.to_cdr(), bytes, "{c}");
                }
            }
            _ => {
                twists += 1;
                let expected = Twist {
                    linear: f3(&c["linear"]),
                    angular: f3(&c["angular"]),
                };
                assert_eq!(Twist::from_cdr(&bytes).unwrap(), expected, "{c}");
                if little {
                    assert_eq!(expected.to_cdr(), bytes, "{c}");
                }
            }
        }
    }
    assert_eq!((poses, twists), (6, 4), "both byte orders of every case");
}

#[test]
fn corrupted_ros_messages_are_rejected_naming_the_field() {
    let pose = cases()
        .into_iter()
        .find(|c| c["type"] == "PoseStamped" && c["frame_id"] == "world")
        .unwrap();
    let good = hex(pose["hex"].as_str().unwrap());
    let err = |b: &[u8]| PoseStamped::from_cdr(b).unwrap_err().to_string();
    // Encapsulation header, a frame id longer than its bytes, a missing NUL, nanoseconds
    // out of range, a NaN, a truncated message, a non-unit quaternion.
    let mut b = good.clone();
    b[1] = 7;
    assert!(err(&b).contains("CDR encapsulation header"));
    let mut b = good.clone();
    b[12] = 200;
    assert!(err(&b).contains("PoseStamped"), "{}", err(&b));
    let mut b = good.clone();
    b[21] = b'!';
    assert!(err(&b).contains("frame_id"), "{}", err(&b));
    let mut b = good.clone();
    b[8..12].copy_from_slice(&1_000_000_000u32.to_le_bytes());
    assert!(err(&b).contains("nanosec"), "{}", err(&b));
    let mut b = good.clone();
    b[28..36].copy_from_slice(&f64::NAN.to_le_bytes());
    assert!(err(&b).contains("position: NaN"), "{}", err(&b));
    assert!(err(&good[..60]).contains("PoseStamped message has"));
    let mut b = good.clone();
    b[76..84].copy_from_slice(&3.0f64.to_le_bytes());
    assert!(err(&b).contains("orientation (norm)"), "{}", err(&b));
    let twist = cases().into_iter().find(|c| c["type"] == "Twist").unwrap();
    let t = hex(twist["hex"].as_str().unwrap());
    let extra = [t.clone(), vec![0; 8]].concat();
    assert!(
        Twist::from_cdr(&extra)
            .unwrap_err()
            .to_string()
            .contains("Twist")
    );
}

fn types_fixture() -> serde_json::Value {
    let path = format!("{}/fixtures/ros2_types.json", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Our RIHS01 hashes, computed from our definitions, are rosbags' (`make_ros2_types.py`)
/// and the ones ROS 2 Jazzy publishes (the rmw_zenoh keys of `ros2 topic echo`).
#[test]
fn type_hashes_are_the_references() {
    use dmpc::ros2::types::{CLOCK, ODOMETRY, POSE_STAMPED, TWIST_MSG, TWIST_STAMPED};
    let doc = types_fixture();
    let ours = [POSE_STAMPED, TWIST_MSG, TWIST_STAMPED, CLOCK, ODOMETRY];
    let refs = doc["types"].as_array().unwrap();
    assert_eq!(refs.len(), ours.len());
    for (def, r) in ours.iter().zip(refs) {
        assert_eq!(def.name, r["name"].as_str().unwrap());
        assert_eq!(def.type_hash(), r["hash"].as_str().unwrap(), "{}", def.name);
    }
    // As published by ROS 2 (Jazzy) itself, e.g. in rmw_zenoh's key expressions.
    assert_eq!(
        POSE_STAMPED.type_hash(),
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
    );
    assert_eq!(
        TWIST_STAMPED.type_hash(),
        "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64"
    );
}

#[test]
fn twist_stamped_clock_and_odometry_match_the_reference_bytes() {
    use dmpc::ros2::cdr::{Odometry, TwistStamped, clock_cdr};
    let doc = types_fixture();
    let msg = |k: &str| hex(doc["messages"][k].as_str().unwrap());
    let ts = TwistStamped {
        sec: 12,
        nanosec: 500_000_000,
        frame_id: "base_link".into(),
        twist: Twist {
            linear: [0.5, 0.0, 0.0],
            angular: [0.0, 0.0, -0.2],
        },
    };
    assert_eq!(ts.to_cdr(), msg("twist_stamped"));
    assert_eq!(TwistStamped::from_cdr(&msg("twist_stamped")).unwrap(), ts);
    assert_eq!(clock_cdr(3, 20_000_000), msg("clock"));
    let odom = Odometry::from_cdr(&msg("odometry")).unwrap();
    assert_eq!(odom.stamp, (5, 250_000_000));
    assert_eq!(odom.frame_id, "odom");
    assert_eq!(odom.child_frame_id, "base_link");
    assert_eq!(odom.position_m, [1.5, -0.25, 0.0]);
    assert_eq!(odom.orientation_xyzw, [0.0, 0.0, 0.6, 0.8]);
    assert_eq!(odom.linear, [0.4, 0.0, 0.0]);
    assert_eq!(odom.angular, [0.0, 0.0, -0.3]);
    // Truncated anywhere: an error, never a panic.
    let full = msg("odometry");
    for n in 0..full.len() - 3 {
        assert!(Odometry::from_cdr(&full[..n]).is_err(), "{n} bytes");
    }
}
