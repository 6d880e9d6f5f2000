//! ROS 2 messages in CDR: `geometry_msgs/msg/PoseStamped` (poses in and out),
//! `geometry_msgs/msg/Twist` and `TwistStamped` (carrier commands out),
//! `nav_msgs/msg/Odometry` (the carrier's odometry in) and `rosgraph_msgs/msg/Clock`
//! (sim time out), as rmw implementations put them on the wire.
//!
//! A serialised message is a 4-byte encapsulation header (`00 01 00 00` little endian,
//! `00 00 00 00` big endian; both are read, little endian is written) and the fields in
//! declaration order, each primitive aligned to its own size counted from the end of the
//! header; a string is a `u32` length that counts its terminating NUL, the bytes, the NUL.
//!
//! ```text
//! PoseStamped: header { stamp { sec: i32, nanosec: u32 }, frame_id: string },
//!              pose { position { x, y, z: f64 }, orientation { x, y, z, w: f64 } }
//! Twist:       linear { x, y, z: f64 }, angular { x, y, z: f64 }
//! ```
//!
//! What a received message must satisfy (its `validate`, which the CDR readers here and
//! the DDS subscriptions of `dds`, feature `dds`, both apply): every number finite,
//! nanoseconds below 1e9, frame ids of at most [`MAX_FRAME_ID`] bytes, and for a
//! PoseStamped an orientation whose norm is within 1 % of one (then normalised).
//!
//! The carrier's command maps onto a Twist as REP 103 has it for a ground robot's base
//! frame: `linear.x = v`, `angular.z = ω`, the rest zero. The test fixtures come from an
//! independent serialiser (rosbags; `dmpc/fixtures/make_ros2_cdr.py`).

use crate::rotation::{from_xyzw, quaternion_norm, to_xyzw};
use crate::wire::{Command, Pose, Vehicle, WireError};

/// Little-endian CDR encapsulation header.
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Big-endian CDR encapsulation header.
pub const CDR_BE: [u8; 4] = [0x00, 0x00, 0x00, 0x00];
/// The longest `frame_id` accepted, bytes.
pub const MAX_FRAME_ID: usize = 256;

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseStamped {
    /// `header.stamp.sec`.
    pub sec: i32,
    /// `header.stamp.nanosec`, below 1e9.
    pub nanosec: u32,
    /// `header.frame_id`.
    pub frame_id: String,
    /// `pose.position`, m.
    pub position_m: [f64; 3],
    /// `pose.orientation` in ROS order `[x, y, z, w]`.
    pub orientation_xyzw: [f64; 4],
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Twist {
    /// `linear`, m/s.
    pub linear: [f64; 3],
    /// `angular`, rad/s.
    pub angular: [f64; 3],
}

/// `(sec, nanosec)` of a time in seconds (floor, nanoseconds rounded, carried).
#[must_use]
pub fn stamp(t_secs: f64) -> (i32, u32) {
    let mut sec = t_secs.floor();
    let mut nanos = ((t_secs - sec) * 1e9).round();
    if nanos >= 1e9 {
        sec += 1.0;
        nanos -= 1e9;
    }
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    (
        sec.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32,
        nanos as u32,
    )
}

/// Refuses a non-finite number among `values`, naming `field`.
///
/// # Errors
/// [`WireError::Invalid`] with the first non-finite value.
pub fn check_finite(field: &'static str, values: &[f64]) -> Result<(), WireError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(&value) => Err(WireError::Invalid { field, value }),
        None => Ok(()),
    }
}

fn check_nanosec(field: &'static str, nanosec: u32) -> Result<(), WireError> {
    if nanosec >= 1_000_000_000 {
        return Err(WireError::Invalid {
            field,
            value: f64::from(nanosec),
        });
    }
    Ok(())
}

fn check_frame_id(field: &'static str, frame_id: &str) -> Result<(), WireError> {
    if frame_id.len() > MAX_FRAME_ID {
        return Err(WireError::Invalid {
            field,
            value: frame_id.len() as f64,
        });
    }
    Ok(())
}

impl PoseStamped {
    /// This message if it is one dmpc accepts, its orientation normalised.
    ///
    /// # Errors
    /// A [`WireError`] naming the field: nanoseconds of 1e9 or more, a frame id over
    /// [`MAX_FRAME_ID`] bytes, a non-finite number, or an orientation whose norm is off
    /// by more than 1 %.
    pub fn validate(self) -> Result<Self, WireError> {
        check_nanosec("PoseStamped.header.stamp.nanosec", self.nanosec)?;
        check_frame_id("PoseStamped.header.frame_id", &self.frame_id)?;
        check_finite("PoseStamped.pose.position", &self.position_m)?;
        let q = self.orientation_xyzw;
        check_finite("PoseStamped.pose.orientation", &q)?;
        let norm = quaternion_norm(&q);
        if (norm - 1.0).abs() > 0.01 {
            return Err(WireError::Invalid {
                field: "PoseStamped.pose.orientation (norm)",
                value: norm,
            });
        }
        Ok(PoseStamped {
            orientation_xyzw: q.map(|v| v / norm),
            ..self
        })
    }

    /// The ROS message of a pose at `t_secs` in `frame_id`.
    #[must_use]
    pub fn from_pose(pose: &Pose, t_secs: f64, frame_id: &str) -> Self {
        let (sec, nanosec) = stamp(t_secs);
        PoseStamped {
            sec,
            nanosec,
            frame_id: frame_id.to_owned(),
            position_m: pose.position_m,
            orientation_xyzw: to_xyzw(pose.orientation_wxyz),
        }
    }

    /// The pose of `vehicle` this message gives, and its time in seconds. ROS poses carry
    /// no velocity: `velocity_mps` is zero, for the receiver to estimate.
    #[must_use]
    pub fn to_pose(&self, vehicle: Vehicle) -> (f64, Pose) {
        (
            f64::from(self.sec) + 1e-9 * f64::from(self.nanosec),
            Pose {
                vehicle,
                position_m: self.position_m,
                orientation_wxyz: from_xyzw(self.orientation_xyzw),
                velocity_mps: [0.0; 3],
            },
        )
    }

    /// The little-endian CDR serialisation.
    #[must_use]
    pub fn to_cdr(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.header(self.sec, self.nanosec, &self.frame_id);
        w.f64s(self.position_m.iter().chain(&self.orientation_xyzw));
        w.out
    }

    /// Reads a CDR-serialised PoseStamped (either byte order).
    ///
    /// # Errors
    /// A [`WireError`] naming the field: a bad header or length, a frame id that is too
    /// long, not NUL-terminated or not UTF-8, nanoseconds of 1e9 or more, a non-finite
    /// number, or an orientation whose norm is off by more than 1 % (one within 1 % is
    /// normalised).
    pub fn from_cdr(bytes: &[u8]) -> Result<Self, WireError> {
        let mut r = CdrReader::new(bytes, "PoseStamped")?;
        let (sec, nanosec) = r.stamp()?;
        let frame_id = r.string("PoseStamped.header.frame_id")?;
        let position_m = r.f64s()?;
        let orientation_xyzw = r.f64s()?;
        r.finish()?;
        PoseStamped {
            sec,
            nanosec,
            frame_id,
            position_m,
            orientation_xyzw,
        }
        .validate()
    }
}

impl Twist {
    /// This message if every number is finite, the two vectors named as given.
    fn check(self, linear: &'static str, angular: &'static str) -> Result<Self, WireError> {
        check_finite(linear, &self.linear)?;
        check_finite(angular, &self.angular)?;
        Ok(self)
    }

    /// This message if it is one dmpc accepts.
    ///
    /// # Errors
    /// [`WireError::Invalid`] for a non-finite number, naming the field.
    pub fn validate(self) -> Result<Self, WireError> {
        self.check("Twist.linear", "Twist.angular")
    }

    /// The Twist of a command to the carrier (`None` for a multirotor command).
    #[must_use]
    pub fn from_command(c: &Command) -> Option<Self> {
        match *c {
            Command::Carrier { v_mps, omega_rad_s } => Some(Twist {
                linear: [v_mps, 0.0, 0.0],
                angular: [0.0, 0.0, omega_rad_s],
            }),
            Command::Multirotor { .. } => None,
        }
    }

    /// The carrier command of this Twist (`linear.x`, `angular.z`; a unicycle ignores the
    /// other components).
    #[must_use]
    pub fn to_command(&self) -> Command {
        Command::Carrier {
            v_mps: self.linear[0],
            omega_rad_s: self.angular[2],
        }
    }

    /// The little-endian CDR serialisation.
    #[must_use]
    pub fn to_cdr(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.f64s(self.linear.iter().chain(&self.angular));
        w.out
    }

    /// Reads a CDR-serialised Twist (either byte order).
    ///
    /// # Errors
    /// A bad header or length, or a non-finite number, naming the field.
    pub fn from_cdr(bytes: &[u8]) -> Result<Self, WireError> {
        let mut r = CdrReader::new(bytes, "Twist")?;
        let linear = r.f64s()?;
        let angular = r.f64s()?;
        r.finish()?;
        Twist { linear, angular }.validate()
    }
}

/// `geometry_msgs/msg/TwistStamped`: a [`Twist`] with a header (what a Husky's
/// `cmd_vel` takes from Jazzy on when its controller has `use_stamped_vel`).
#[derive(Debug, Clone, PartialEq)]
pub struct TwistStamped {
    /// `header.stamp.sec`.
    pub sec: i32,
    /// `header.stamp.nanosec`, below 1e9.
    pub nanosec: u32,
    /// `header.frame_id`.
    pub frame_id: String,
    /// `twist`.
    pub twist: Twist,
}

impl TwistStamped {
    /// This message if it is one dmpc accepts.
    ///
    /// # Errors
    /// A [`WireError`] naming the field: nanoseconds of 1e9 or more, a frame id over
    /// [`MAX_FRAME_ID`] bytes or a non-finite number.
    pub fn validate(self) -> Result<Self, WireError> {
        check_nanosec("TwistStamped.header.stamp.nanosec", self.nanosec)?;
        check_frame_id("TwistStamped.header.frame_id", &self.frame_id)?;
        let twist = self
            .twist
            .check("TwistStamped.twist.linear", "TwistStamped.twist.angular")?;
        Ok(TwistStamped { twist, ..self })
    }

    /// The little-endian CDR serialisation.
    #[must_use]
    pub fn to_cdr(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.header(self.sec, self.nanosec, &self.frame_id);
        w.f64s(self.twist.linear.iter().chain(&self.twist.angular));
        w.out
    }

    /// Reads a CDR-serialised TwistStamped (either byte order).
    ///
    /// # Errors
    /// As [`PoseStamped::from_cdr`], naming the field.
    pub fn from_cdr(bytes: &[u8]) -> Result<Self, WireError> {
        let mut r = CdrReader::new(bytes, "TwistStamped")?;
        let (sec, nanosec) = r.stamp()?;
        let frame_id = r.string("TwistStamped.header.frame_id")?;
        let linear = r.f64s()?;
        let angular = r.f64s()?;
        r.finish()?;
        TwistStamped {
            sec,
            nanosec,
            frame_id,
            twist: Twist { linear, angular },
        }
        .validate()
    }
}

/// `rosgraph_msgs/msg/Clock` (sim time for ROS tools).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Clock {
    /// `clock.sec`.
    pub sec: i32,
    /// `clock.nanosec`, below 1e9.
    pub nanosec: u32,
}

impl Clock {
    /// The little-endian CDR serialisation.
    #[must_use]
    pub fn to_cdr(&self) -> Vec<u8> {
        clock_cdr(self.sec, self.nanosec)
    }

    /// Reads a CDR-serialised Clock (either byte order).
    ///
    /// # Errors
    /// A bad header or length, nanoseconds of 1e9 or more.
    pub fn from_cdr(bytes: &[u8]) -> Result<Self, WireError> {
        let mut r = CdrReader::new(bytes, "Clock")?;
        let (sec, nanosec) = r.stamp()?;
        r.finish()?;
        if nanosec >= 1_000_000_000 {
            return Err(WireError::Invalid {
                field: "Clock.clock.nanosec",
                value: f64::from(nanosec),
            });
        }
        Ok(Clock { sec, nanosec })
    }
}

/// `rosgraph_msgs/msg/Clock` at `(sec, nanosec)`, little-endian CDR (ROS tools on sim
/// time read `/clock`).
#[must_use]
pub fn clock_cdr(sec: i32, nanosec: u32) -> Vec<u8> {
    let mut w = Writer::new();
    w.stamp(sec, nanosec);
    w.out
}

/// The parts of `nav_msgs/msg/Odometry` dmpc reads (the covariances are checked for
/// size and finiteness, not kept).
#[derive(Debug, Clone, PartialEq)]
pub struct Odometry {
    /// `header.stamp` as `(sec, nanosec)`.
    pub stamp: (i32, u32),
    /// `header.frame_id` (the odometry frame).
    pub frame_id: String,
    /// `child_frame_id` (the base frame).
    pub child_frame_id: String,
    /// `pose.pose.position`, m.
    pub position_m: [f64; 3],
    /// `pose.pose.orientation` `[x, y, z, w]`.
    pub orientation_xyzw: [f64; 4],
    /// `twist.twist.linear`, m/s, in the child frame.
    pub linear: [f64; 3],
    /// `twist.twist.angular`, rad/s.
    pub angular: [f64; 3],
}

impl Odometry {
    /// This message if it is one dmpc accepts (the covariances, not kept, are the
    /// reader's to check with [`check_finite`]).
    ///
    /// # Errors
    /// A [`WireError`] naming the field: nanoseconds of 1e9 or more, a frame id over
    /// [`MAX_FRAME_ID`] bytes or a non-finite number.
    pub fn validate(self) -> Result<Self, WireError> {
        check_nanosec("Odometry.header.stamp.nanosec", self.stamp.1)?;
        check_frame_id("Odometry.header.frame_id", &self.frame_id)?;
        check_frame_id("Odometry.child_frame_id", &self.child_frame_id)?;
        check_finite("Odometry.pose.pose.position", &self.position_m)?;
        check_finite("Odometry.pose.pose.orientation", &self.orientation_xyzw)?;
        check_finite("Odometry.twist.twist.linear", &self.linear)?;
        check_finite("Odometry.twist.twist.angular", &self.angular)?;
        Ok(self)
    }

    /// Reads a CDR-serialised Odometry (either byte order).
    ///
    /// # Errors
    /// A [`WireError`] naming the field.
    pub fn from_cdr(bytes: &[u8]) -> Result<Self, WireError> {
        let mut r = CdrReader::new(bytes, "Odometry")?;
        let stamp = r.stamp()?;
        let frame_id = r.string("Odometry.header.frame_id")?;
        let child_frame_id = r.string("Odometry.child_frame_id")?;
        let position_m = r.f64s()?;
        let orientation_xyzw = r.f64s()?;
        let pose_covariance: [f64; 36] = r.f64s()?;
        let linear = r.f64s()?;
        let angular = r.f64s()?;
        let twist_covariance: [f64; 36] = r.f64s()?;
        r.finish()?;
        check_finite("Odometry.pose.covariance", &pose_covariance)?;
        check_finite("Odometry.twist.covariance", &twist_covariance)?;
        Odometry {
            stamp,
            frame_id,
            child_frame_id,
            position_m,
            orientation_xyzw,
            linear,
            angular,
        }
        .validate()
    }
}

/// Little-endian CDR writer (alignment counted after the encapsulation header).
struct Writer {
    out: Vec<u8>,
}

impl Writer {
    fn new() -> Self {
        Writer {
            out: CDR_LE.to_vec(),
        }
    }
    fn align(&mut self, n: usize) {
        while !(self.out.len() - 4).is_multiple_of(n) {
            self.out.push(0);
        }
    }
    fn u32(&mut self, le: [u8; 4]) {
        self.align(4);
        self.out.extend_from_slice(&le);
    }
    fn f64(&mut self, v: f64) {
        self.align(8);
        self.out.extend_from_slice(&v.to_le_bytes());
    }
    fn f64s<'v>(&mut self, values: impl IntoIterator<Item = &'v f64>) {
        for v in values {
            self.f64(*v);
        }
    }
    fn string(&mut self, s: &str) {
        let len = u32::try_from(s.len() + 1).unwrap_or(u32::MAX);
        self.u32(len.to_le_bytes());
        self.out.extend_from_slice(s.as_bytes());
        self.out.push(0);
    }
    /// `builtin_interfaces/Time`.
    fn stamp(&mut self, sec: i32, nanosec: u32) {
        self.u32(sec.to_le_bytes());
        self.u32(nanosec.to_le_bytes());
    }
    /// `std_msgs/Header`.
    fn header(&mut self, sec: i32, nanosec: u32, frame_id: &str) {
        self.stamp(sec, nanosec);
        self.string(frame_id);
    }
}

/// CDR reader of either byte order; words come back in native order.
struct CdrReader<'a> {
    body: &'a [u8],
    at: usize,
    big_endian: bool,
    what: &'static str,
}

impl<'a> CdrReader<'a> {
    fn new(bytes: &'a [u8], what: &'static str) -> Result<Self, WireError> {
        let header = bytes.get(..4).ok_or(WireError::Length {
            kind: what,
            expected: 4,
            got: bytes.len(),
        })?;
        let big_endian = match header {
            h if h == CDR_LE => false,
            h if h == CDR_BE => true,
            _ => {
                return Err(WireError::Invalid {
                    field: "CDR encapsulation header",
                    value: f64::from(u16::from_be_bytes([header[0], header[1]])),
                });
            }
        };
        Ok(CdrReader {
            body: &bytes[4..],
            at: 0,
            big_endian,
            what,
        })
    }

    fn bytes<const N: usize>(&mut self) -> Result<[u8; N], WireError> {
        self.at = self.at.div_ceil(N) * N;
        let s = self
            .body
            .get(self.at..self.at + N)
            .ok_or(WireError::Length {
                kind: self.what,
                expected: 4 + self.at + N,
                got: 4 + self.body.len(),
            })?;
        let mut b = [0u8; N];
        b.copy_from_slice(s);
        if self.big_endian == cfg!(target_endian = "little") {
            b.reverse();
        }
        self.at += N;
        Ok(b)
    }

    fn word4(&mut self) -> Result<[u8; 4], WireError> {
        self.bytes::<4>()
    }

    /// `(sec, nanosec)`, unchecked (the message's `validate` checks them).
    fn stamp(&mut self) -> Result<(i32, u32), WireError> {
        let sec = i32::from_ne_bytes(self.word4()?);
        let nanosec = u32::from_ne_bytes(self.word4()?);
        Ok((sec, nanosec))
    }

    /// `N` doubles, unchecked (the message's `validate` checks them).
    fn f64s<const N: usize>(&mut self) -> Result<[f64; N], WireError> {
        let mut v = [0.0; N];
        for x in &mut v {
            *x = f64::from_ne_bytes(self.bytes::<8>()?);
        }
        Ok(v)
    }

    fn string(&mut self, field: &'static str) -> Result<String, WireError> {
        let len = u32::from_ne_bytes(self.word4()?) as usize;
        if len == 0 || len > MAX_FRAME_ID + 1 {
            return Err(WireError::Invalid {
                field,
                value: len as f64,
            });
        }
        let s = self
            .body
            .get(self.at..self.at + len)
            .ok_or(WireError::Length {
                kind: self.what,
                expected: 4 + self.at + len,
                got: 4 + self.body.len(),
            })?;
        self.at += len;
        let (text, nul) = s.split_at(len - 1);
        if nul != [0] {
            return Err(WireError::Invalid {
                field,
                value: f64::from(nul[0]),
            });
        }
        String::from_utf8(text.to_vec()).map_err(|e| WireError::Invalid {
            field,
            value: e.utf8_error().valid_up_to() as f64,
        })
    }

    /// Accepts at most 3 bytes of trailing padding (some serialisers round up to 4).
    fn finish(&self) -> Result<(), WireError> {
        if self.body.len() > self.at + 3 {
            return Err(WireError::Length {
                kind: self.what,
                expected: 4 + self.at,
                got: 4 + self.body.len(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::float_cmp)]
mod tests {
    use super::*;

    #[test]
    fn stamps_split_and_carry() {
        assert_eq!(stamp(12.5), (12, 500_000_000));
        assert_eq!(stamp(3.999_999_999_9), (4, 0));
        assert_eq!(stamp(-0.25), (-1, 750_000_000));
    }

    #[test]
    fn a_pose_goes_to_ros_and_back() {
        let pose = Pose {
            vehicle: Vehicle::Multirotor,
            position_m: [1.0, -2.0, 0.5],
            orientation_wxyz: [0.6, 0.0, 0.0, 0.8],
            velocity_mps: [0.0; 3],
        };
        let ros = PoseStamped::from_pose(&pose, 12.25, "world");
        assert_eq!(ros.orientation_xyzw, [0.0, 0.0, 0.8, 0.6]);
        let back = PoseStamped::from_cdr(&ros.to_cdr()).unwrap();
        assert_eq!(back, ros);
        let (t, p) = back.to_pose(Vehicle::Multirotor);
        assert_eq!((t, p), (12.25, pose));
        let cmd = Command::Carrier {
            v_mps: 0.5,
            omega_rad_s: -0.2,
        };
        let tw = Twist::from_command(&cmd).unwrap();
        assert_eq!(Twist::from_cdr(&tw.to_cdr()).unwrap().to_command(), cmd);
    }

    mod round_trip {
        //! Round-trip properties of the messages dmpc writes (Odometry is only read; its
        //! fixtures come from rosbags). CDR as read here is not canonical: either byte
        //! order is accepted, alignment padding is not checked, up to 3 trailing bytes are
        //! accepted, and a PoseStamped's orientation is normalised. The properties say that
        //! re-encoding a decoded message gives exactly the input with those four freedoms
        //! undone (little endian, zero padding, no trailing bytes, normalised orientation).
        use super::*;
        use proptest::prelude::*;

        /// Any finite f64, every bit pattern alike, and ±0.
        fn finite() -> impl Strategy<Value = f64> {
            prop_oneof![
                4 => any::<u64>()
                    .prop_map(f64::from_bits)
                    .prop_filter("finite", |v| v.is_finite()),
                1 => proptest::sample::select(vec![0.0, -0.0, f64::from_bits(1), -f64::MAX]),
            ]
        }

        fn finite3() -> impl Strategy<Value = [f64; 3]> {
            proptest::array::uniform3(finite())
        }

        fn near_unit_quaternion() -> impl Strategy<Value = [f64; 4]> {
            (proptest::array::uniform4(-1.0f64..1.0), 0.9905f64..1.0095)
                .prop_filter("not near zero", |(q, _)| quaternion_norm(q) > 0.1)
                .prop_map(|(q, s)| {
                    let n = quaternion_norm(&q);
                    q.map(|v| v * s / n)
                })
        }

        /// Any frame id of printable characters (multi-byte UTF-8 included).
        fn frame_id() -> impl Strategy<Value = String> {
            "\\PC{0,24}"
        }

        fn pose() -> impl Strategy<Value = PoseStamped> {
            (
                any::<i32>(),
                0u32..1_000_000_000,
                frame_id(),
                finite3(),
                near_unit_quaternion(),
            )
                .prop_map(|(sec, nanosec, frame_id, position_m, orientation_xyzw)| {
                    PoseStamped {
                        sec,
                        nanosec,
                        frame_id,
                        position_m,
                        orientation_xyzw,
                    }
                })
        }

        fn twist() -> impl Strategy<Value = Twist> {
            (finite3(), finite3()).prop_map(|(linear, angular)| Twist { linear, angular })
        }

        fn twist_stamped() -> impl Strategy<Value = TwistStamped> {
            (any::<i32>(), 0u32..1_000_000_000, frame_id(), twist()).prop_map(
                |(sec, nanosec, frame_id, twist)| TwistStamped {
                    sec,
                    nanosec,
                    frame_id,
                    twist,
                },
            )
        }

        /// The primitives of a serialisation: `(offset, size, swapped with the byte
        /// order)`; a string's bytes are one unswapped run. Alignment as the writer's.
        fn layout(frame_id: Option<&str>, n_f64: usize) -> Vec<(usize, usize, bool)> {
            let mut out = vec![];
            let mut at = 0usize;
            let mut put = |size: usize, swap: bool, at: &mut usize| {
                let align = if swap { size } else { 1 };
                *at = at.div_ceil(align) * align;
                out.push((4 + *at, size, swap));
                *at += size;
            };
            if let Some(f) = frame_id {
                put(4, true, &mut at);
                put(4, true, &mut at);
                put(4, true, &mut at);
                put(f.len() + 1, false, &mut at);
            }
            for _ in 0..n_f64 {
                put(8, true, &mut at);
            }
            out
        }

        /// The serialisation `le` (little endian, from the writer) varied as a reader must
        /// accept: big endian if `big`, padding bytes set to `pad`, `trailing` bytes added.
        fn vary(
            le: &[u8],
            layout: &[(usize, usize, bool)],
            big: bool,
            pad: u8,
            trailing: &[u8],
        ) -> Vec<u8> {
            let mut b = vec![pad; le.len()];
            b[..4].copy_from_slice(if big { &CDR_BE } else { &CDR_LE });
            for &(at, size, swap) in layout {
                let field = &le[at..at + size];
                if big && swap {
                    b[at..at + size]
                        .iter_mut()
                        .zip(field.iter().rev())
                        .for_each(|(d, s)| *d = *s);
                } else {
                    b[at..at + size].copy_from_slice(field);
                }
            }
            b.extend_from_slice(trailing);
            b
        }

        /// Every padding byte of `le` is zero and the layout covers the rest.
        fn padding_is_zero(le: &[u8], layout: &[(usize, usize, bool)]) -> bool {
            let mut covered = vec![false; le.len()];
            covered[..4].iter_mut().for_each(|c| *c = true);
            for &(at, size, _) in layout {
                covered[at..at + size].iter_mut().for_each(|c| *c = true);
            }
            covered.iter().zip(le).all(|(&c, &v)| c || v == 0)
        }

        /// Bit-for-bit equality (`Debug` prints each f64 so that it parses back to the
        /// same bits; `==` would take −0.0 for 0.0).
        fn same<T: std::fmt::Debug>(a: &T, b: &T) -> bool {
            format!("{a:?}") == format!("{b:?}")
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(1024))]

            #[test]
            fn a_pose_stamped_decodes_to_itself_in_any_accepted_form(
                m in pose(), big in any::<bool>(), pad in any::<u8>(),
                trailing in proptest::collection::vec(any::<u8>(), 0..=3),
            ) {
                let le = m.to_cdr();
                let layout = layout(Some(&m.frame_id), 7);
                prop_assert!(padding_is_zero(&le, &layout));
                let want = m.clone().validate().unwrap();
                let back = PoseStamped::from_cdr(&vary(&le, &layout, big, pad, &trailing)).unwrap();
                prop_assert!(same(&back, &want), "{:?} vs {:?}", back, want);
                // The canonical re-encoding is the writer's bytes but for the normalised
                // orientation (the last 32), and decodes to the same message to 4 ulp.
                let e = back.to_cdr();
                prop_assert_eq!(&e[..e.len() - 32], &le[..le.len() - 32]);
                let again = PoseStamped::from_cdr(&e).unwrap();
                let close = (0..4).all(|i| (again.orientation_xyzw[i] - back.orientation_xyzw[i]).abs() <= 4.0 * f64::EPSILON);
                prop_assert!(close && same(&again.position_m, &back.position_m) && again.frame_id == back.frame_id);
            }

            #[test]
            fn twists_and_clocks_decode_to_themselves_and_re_encode_canonically(
                t in twist(), ts in twist_stamped(), sec in any::<i32>(), nanosec in 0u32..1_000_000_000,
                big in any::<bool>(), pad in any::<u8>(),
                trailing in proptest::collection::vec(any::<u8>(), 0..=3),
            ) {
                let le = t.to_cdr();
                let lay = layout(None, 6);
                prop_assert!(padding_is_zero(&le, &lay));
                let back = Twist::from_cdr(&vary(&le, &lay, big, pad, &trailing)).unwrap();
                prop_assert!(same(&back, &t));
                prop_assert_eq!(back.to_cdr(), le);

                let le = ts.to_cdr();
                let lay = layout(Some(&ts.frame_id), 6);
                prop_assert!(padding_is_zero(&le, &lay));
                let back = TwistStamped::from_cdr(&vary(&le, &lay, big, pad, &trailing)).unwrap();
                prop_assert!(same(&back, &ts));
                prop_assert_eq!(back.to_cdr(), le);

                let c = Clock { sec, nanosec };
                let le = c.to_cdr();
                let lay = vec![(4, 4, true), (8, 4, true)];
                let back = Clock::from_cdr(&vary(&le, &lay, big, pad, &trailing)).unwrap();
                prop_assert_eq!(back, c);
                prop_assert_eq!(back.to_cdr(), le);
            }

            #[test]
            fn edited_bytes_that_decode_re_encode_to_themselves(
                m in pose(), edits in proptest::collection::vec((0usize..200, any::<u8>()), 1..4),
            ) {
                // Edit only the stamp, the frame id's bytes (not its length or NUL) and
                // the numbers, so the layout stays; any edit that still decodes must come
                // back verbatim (the orientation to its normalisation).
                let mut b = m.to_cdr();
                let lay = layout(Some(&m.frame_id), 7);
                let editable: Vec<usize> = lay
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| *k != 2)
                    .flat_map(|(k, &(at, size, _))| at..at + size - usize::from(k == 3))
                    .collect();
                for (i, v) in edits {
                    b[editable[i % editable.len()]] = v;
                }
                if let Ok(d) = PoseStamped::from_cdr(&b) {
                    let e = d.to_cdr();
                    prop_assert_eq!(e.len(), b.len());
                    prop_assert_eq!(&e[..e.len() - 32], &b[..b.len() - 32]);
                }
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..120)) {
            let _ = PoseStamped::from_cdr(&bytes);
            let _ = Twist::from_cdr(&bytes);
            let _ = TwistStamped::from_cdr(&bytes);
            let _ = Odometry::from_cdr(&bytes);
        }
    }
}
