//! Pose input: where the vehicles are, from motion capture over UDP or replayed from a
//! log, behind one [`PoseSource`] trait.
//!
//! ## UDP datagram format (version 1)
//!
//! One rigid body per datagram, 72 bytes, little endian, as a bridge from the
//! motion-capture SDK (Vicon DataStream, OptiTrack NatNet, a ROS topic) would send it:
//!
//! | bytes | field | unit |
//! | --- | --- | --- |
//! | 0..4 | magic `b"DMPC"` | |
//! | 4 | version = 1 | |
//! | 5 | body id (0 multirotor, 1 platform by convention) | |
//! | 6..8 | reserved, 0 | |
//! | 8..16 | time `t`, f64, on the sender's clock | s |
//! | 16..40 | position `x, y, z`, 3 × f64, world frame (x forward, y left, z up) | m |
//! | 40..72 | orientation `qw, qx, qy, qz`, 4 × f64, world-from-body unit quaternion | |
//!
//! A datagram with another size, magic or version, a non-finite number, or a quaternion
//! whose norm is off by more than 1 % is rejected with [`PoseError`]; a quaternion within
//! 1 % is normalised. The replay log is CSV with the header `t,body,x,y,z,qw,qx,qy,qz`.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};

use crate::error::HwError;
pub use crate::error::PoseError;

/// Size of a version-1 datagram.
pub const DATAGRAM_LEN: usize = 72;
const MAGIC: [u8; 4] = *b"DMPC";

/// One pose measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    /// Time on the sender's (or the log's) clock, s.
    pub t_secs: f64,
    /// Rigid-body id.
    pub body: u8,
    /// Position in the world frame, m.
    pub position_m: [f64; 3],
    /// World-from-body unit quaternion `[w, x, y, z]`.
    pub orientation_wxyz: [f64; 4],
}

impl PoseSample {
    /// The yaw angle ψ (about z) of the orientation, rad.
    #[must_use]
    pub fn yaw_rad(&self) -> f64 {
        self.roll_pitch_yaw_rad()[2]
    }

    /// Roll φ (about x), pitch θ (about y) and yaw ψ (about z) of the orientation, rad:
    /// the Z-Y-X Euler angles of `R = Rz(ψ) Ry(θ) Rx(φ)`, the convention of the
    /// multirotor model (MODEL.md §2.1: with ψ = 0 the thrust axis is
    /// `(cos φ sin θ, −sin φ, cos φ cos θ)`). Pitch is clamped to ±90° at the singularity.
    ///
    /// ```
    /// use dmpc_hw::pose::{PoseSample, quaternion_from_rpy};
    /// let s = PoseSample { t_secs: 0.0, body: 0, position_m: [0.0; 3],
    ///                      orientation_wxyz: quaternion_from_rpy(0.1, -0.2, 0.3) };
    /// let [r, p, y] = s.roll_pitch_yaw_rad();
    /// assert!((r - 0.1).abs() < 1e-12 && (p + 0.2).abs() < 1e-12 && (y - 0.3).abs() < 1e-12);
    /// ```
    #[must_use]
    pub fn roll_pitch_yaw_rad(&self) -> [f64; 3] {
        dmpc::wire::roll_pitch_yaw_of(self.orientation_wxyz)
    }

    /// The version-1 datagram of this sample.
    #[must_use]
    pub fn encode(&self) -> [u8; DATAGRAM_LEN] {
        let mut out = [0u8; DATAGRAM_LEN];
        out[..4].copy_from_slice(&MAGIC);
        out[4] = 1;
        out[5] = self.body;
        let values = [self.t_secs]
            .into_iter()
            .chain(self.position_m)
            .chain(self.orientation_wxyz);
        for (i, v) in values.enumerate() {
            out[8 + 8 * i..16 + 8 * i].copy_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// Parses a version-1 datagram.
    ///
    /// # Errors
    /// [`PoseError`] naming what is wrong.
    ///
    /// ```
    /// use dmpc_hw::pose::PoseSample;
    /// let s = PoseSample { t_secs: 1.5, body: 1, position_m: [0.5, -0.2, 1.0],
    ///                      orientation_wxyz: [1.0, 0.0, 0.0, 0.0] };
    /// assert_eq!(PoseSample::decode(&s.encode()).unwrap(), s);
    /// ```
    pub fn decode(bytes: &[u8]) -> Result<Self, PoseError> {
        if bytes.len() != DATAGRAM_LEN {
            return Err(PoseError::Length { len: bytes.len() });
        }
        if bytes[..4] != MAGIC {
            return Err(PoseError::Magic);
        }
        if bytes[4] != 1 {
            return Err(PoseError::Version { version: bytes[4] });
        }
        let mut v = [0f64; 8];
        for (i, slot) in v.iter_mut().enumerate() {
            let mut b = [0u8; 8];
            b.copy_from_slice(&bytes[8 + 8 * i..16 + 8 * i]);
            *slot = f64::from_le_bytes(b);
        }
        Self::checked(v[0], bytes[5], [v[1], v[2], v[3]], [v[4], v[5], v[6], v[7]])
    }

    fn checked(
        t_secs: f64,
        body: u8,
        position_m: [f64; 3],
        q: [f64; 4],
    ) -> Result<Self, PoseError> {
        let all = [t_secs].into_iter().chain(position_m).chain(q);
        if all.into_iter().any(|x| !x.is_finite()) {
            return Err(PoseError::NonFinite);
        }
        let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 0.01 {
            return Err(PoseError::Quaternion { norm });
        }
        Ok(Self {
            t_secs,
            body,
            position_m,
            orientation_wxyz: q.map(|x| x / norm),
        })
    }
}

/// The world-from-body unit quaternion `[w, x, y, z]` of the Z-Y-X Euler angles roll φ,
/// pitch θ, yaw ψ (rad), the inverse of [`PoseSample::roll_pitch_yaw_rad`] (one definition,
/// in `dmpc::wire`).
pub use dmpc::wire::quaternion_from_rpy;

/// A stream of poses.
pub trait PoseSource {
    /// The next sample, waiting at most `timeout`; `Ok(None)` if none came (or the log
    /// has ended).
    ///
    /// # Errors
    /// A malformed sample ([`HwError::Pose`]; the source stays usable) or an I/O error.
    fn next_pose(&mut self, timeout: Duration) -> Result<Option<PoseSample>, HwError>;
}

/// Poses from motion capture, one version-1 datagram per sample.
#[derive(Debug)]
pub struct UdpPoseSource {
    socket: UdpSocket,
}

impl UdpPoseSource {
    /// Listens on `addr` (for example `0.0.0.0:51001`).
    ///
    /// # Errors
    /// [`HwError::Io`] if the socket cannot be bound.
    pub fn bind(addr: impl ToSocketAddrs) -> Result<Self, HwError> {
        Ok(Self {
            socket: UdpSocket::bind(addr)?,
        })
    }

    /// The address it listens on.
    ///
    /// # Errors
    /// [`HwError::Io`].
    pub fn local_addr(&self) -> Result<SocketAddr, HwError> {
        Ok(self.socket.local_addr()?)
    }
}

impl PoseSource for UdpPoseSource {
    fn next_pose(&mut self, timeout: Duration) -> Result<Option<PoseSample>, HwError> {
        self.socket
            .set_read_timeout(Some(timeout.max(Duration::from_micros(1))))?;
        let mut buf = [0u8; 512];
        match self.socket.recv(&mut buf) {
            Ok(n) => Ok(Some(PoseSample::decode(&buf[..n])?)),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(None)
            }
            Err(e) => Err(e.into()),
        }
    }
}

/// How a replay hands out its samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// One sample per call, at once.
    AsFastAsPolled,
    /// Each sample once the wall clock since the first call reaches its time offset.
    RealTime,
}

/// Poses replayed from a log.
#[derive(Debug, Clone)]
pub struct ReplayPoseSource {
    samples: Vec<PoseSample>,
    next: usize,
    pacing: Pacing,
    start: Option<Instant>,
}

impl ReplayPoseSource {
    /// Replays `samples` (in time order).
    #[must_use]
    pub fn new(samples: Vec<PoseSample>, pacing: Pacing) -> Self {
        Self {
            samples,
            next: 0,
            pacing,
            start: None,
        }
    }

    /// Parses a CSV log with the header `t,body,x,y,z,qw,qx,qy,qz`.
    ///
    /// # Errors
    /// [`PoseError::Log`] naming the line; samples out of time order are an error.
    pub fn from_csv(text: &str, pacing: Pacing) -> Result<Self, HwError> {
        // A spreadsheet's UTF-8 byte-order mark is not part of the header.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text.lines().enumerate();
        let header = lines.next().map(|(_, l)| l.replace(' ', ""));
        if header.as_deref() != Some("t,body,x,y,z,qw,qx,qy,qz") {
            return Err(PoseError::Log {
                line: 1,
                reason: format!(
                    "header must be t,body,x,y,z,qw,qx,qy,qz, got `{}`",
                    header.unwrap_or_default().escape_debug()
                ),
            }
            .into());
        }
        let mut samples: Vec<PoseSample> = Vec::new();
        for (i, line) in lines {
            let line_no = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            let bad = |reason: String| PoseError::Log {
                line: line_no,
                reason,
            };
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != 9 {
                return Err(bad(format!("{} fields, expected 9", fields.len())).into());
            }
            let body: u8 = fields[1]
                .parse()
                .map_err(|_| bad(format!("body {:?} is not 0-255", fields[1])))?;
            let mut v = [0f64; 8];
            for (slot, (k, f)) in v
                .iter_mut()
                .zip(fields.iter().enumerate().filter(|(k, _)| *k != 1))
            {
                *slot = f
                    .parse()
                    .map_err(|_| bad(format!("field {} ({f:?}) is not a number", k + 1)))?;
            }
            let s = PoseSample::checked(v[0], body, [v[1], v[2], v[3]], [v[4], v[5], v[6], v[7]])
                .map_err(|e| bad(e.to_string()))?;
            if samples.last().is_some_and(|p| p.t_secs > s.t_secs) {
                return Err(bad("time goes backwards".into()).into());
            }
            samples.push(s);
        }
        Ok(Self::new(samples, pacing))
    }

    /// Samples left.
    #[must_use]
    pub fn remaining(&self) -> usize {
        self.samples.len() - self.next
    }
}

impl PoseSource for ReplayPoseSource {
    fn next_pose(&mut self, timeout: Duration) -> Result<Option<PoseSample>, HwError> {
        let Some(sample) = self.samples.get(self.next).copied() else {
            return Ok(None);
        };
        if self.pacing == Pacing::RealTime {
            let start = *self.start.get_or_insert_with(Instant::now);
            let offset = sample.t_secs - self.samples[0].t_secs;
            let due = start + Duration::from_secs_f64(offset.max(0.0));
            let now = Instant::now();
            if due > now + timeout {
                std::thread::sleep(timeout);
                return Ok(None);
            }
            std::thread::sleep(due.saturating_duration_since(now));
        }
        self.next += 1;
        Ok(Some(sample))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t: f64, yaw: f64) -> PoseSample {
        PoseSample {
            t_secs: t,
            body: 0,
            position_m: [t, -t, 1.0],
            orientation_wxyz: [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()],
        }
    }

    #[test]
    fn datagrams_round_trip_and_bad_ones_are_typed() {
        let s = sample(2.5, 0.7);
        let d = s.encode();
        assert_eq!(PoseSample::decode(&d).unwrap(), s);
        assert!((s.yaw_rad() - 0.7).abs() < 1e-12);
        assert_eq!(
            PoseSample::decode(&d[..71]),
            Err(PoseError::Length { len: 71 })
        );
        let mut bad = d;
        bad[0] = b'X';
        assert_eq!(PoseSample::decode(&bad), Err(PoseError::Magic));
        let mut bad = d;
        bad[4] = 2;
        assert_eq!(
            PoseSample::decode(&bad),
            Err(PoseError::Version { version: 2 })
        );
        let mut bad = d;
        bad[16..24].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(PoseSample::decode(&bad), Err(PoseError::NonFinite));
        let mut bad = d;
        bad[40..48].copy_from_slice(&2.0f64.to_le_bytes());
        assert!(matches!(
            PoseSample::decode(&bad),
            Err(PoseError::Quaternion { .. })
        ));
        // Slightly off quaternions are normalised.
        let mut near = s;
        near.orientation_wxyz = near.orientation_wxyz.map(|q| q * 1.005);
        let n = PoseSample::decode(&near.encode()).unwrap();
        let norm: f64 = n.orientation_wxyz.iter().map(|q| q * q).sum();
        assert!((norm - 1.0).abs() < 1e-12);
    }

    #[test]
    #[allow(clippy::float_cmp)] // the datagram carries the f64 bits unchanged
    fn udp_source_receives_and_survives_junk() {
        let mut source = UdpPoseSource::bind("127.0.0.1:0").unwrap();
        let addr = source.local_addr().unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        assert_eq!(source.next_pose(Duration::from_millis(5)).unwrap(), None);
        tx.send_to(b"junk", addr).unwrap();
        tx.send_to(&sample(1.0, 0.1).encode(), addr).unwrap();
        let err = source.next_pose(Duration::from_secs(1)).unwrap_err();
        assert!(
            matches!(err, HwError::Pose(PoseError::Length { len: 4 })),
            "{err}"
        );
        let s = source.next_pose(Duration::from_secs(1)).unwrap().unwrap();
        assert_eq!(s.position_m, [1.0, -1.0, 1.0]);
    }

    #[test]
    fn replay_from_csv() {
        let log =
            "t,body,x,y,z,qw,qx,qy,qz\n0.0,1,0.5,0.5,1.0,1,0,0,0\n\n0.01,1,0.51,0.5,1.0,1,0,0,0\n";
        let mut r = ReplayPoseSource::from_csv(log, Pacing::AsFastAsPolled).unwrap();
        assert_eq!(r.remaining(), 2);
        let a = r.next_pose(Duration::ZERO).unwrap().unwrap();
        assert_eq!((a.body, a.position_m[0]), (1, 0.5));
        let b = r.next_pose(Duration::ZERO).unwrap().unwrap();
        assert!((b.t_secs - 0.01).abs() < 1e-15);
        assert_eq!(r.next_pose(Duration::ZERO).unwrap(), None);

        let bad = "t,body,x,y,z,qw,qx,qy,qz\n0.0,1,0.5,0.5,1.0,1,0,0,0\n0.1,1,oops,0,0,1,0,0,0\n";
        let err = ReplayPoseSource::from_csv(bad, Pacing::AsFastAsPolled).unwrap_err();
        assert!(err.to_string().contains("line 3"), "{err}");
        let backwards = "t,body,x,y,z,qw,qx,qy,qz\n1,0,0,0,0,1,0,0,0\n0.5,0,0,0,0,1,0,0,0\n";
        assert!(ReplayPoseSource::from_csv(backwards, Pacing::AsFastAsPolled).is_err());
        assert!(ReplayPoseSource::from_csv("x,y\n", Pacing::AsFastAsPolled).is_err());

        // A spreadsheet's byte-order mark before the header is not part of it; anything
        // else invisible is shown escaped, so the message does not look like a match.
        let bom = "\u{feff}t,body,x,y,z,qw,qx,qy,qz\n0.0,1,0.5,0.5,1.0,1,0,0,0\n";
        let r = ReplayPoseSource::from_csv(bom, Pacing::AsFastAsPolled).unwrap();
        assert_eq!(r.remaining(), 1);
        let zwsp = "t\u{200b},body,x,y,z,qw,qx,qy,qz\n";
        let err = ReplayPoseSource::from_csv(zwsp, Pacing::AsFastAsPolled).unwrap_err();
        assert!(err.to_string().contains(r"got `t\u{200b},body"), "{err}");

        // Real-time pacing: the second sample 30 ms after the first.
        let mut r =
            ReplayPoseSource::new(vec![sample(5.0, 0.0), sample(5.03, 0.0)], Pacing::RealTime);
        let t0 = Instant::now();
        r.next_pose(Duration::from_secs(1)).unwrap().unwrap();
        assert_eq!(r.next_pose(Duration::from_millis(1)).unwrap(), None);
        r.next_pose(Duration::from_secs(1)).unwrap().unwrap();
        assert!(t0.elapsed() >= Duration::from_millis(30));
    }
}
