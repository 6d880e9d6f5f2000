//! The 2-DOF tilting pad (MODEL.md §2.3, paper Table I): pitch `α` about y, roll `β` about x,
//! in the carrier's frame. A command is clamped to the range and quantised to the
//! resolution; the pad then moves toward it no faster than the rate limit. The tilt angle
//! is `φ_tilt = arccos(cos α cos β)` (paper eq. tilt).
//!
//! The pad's plane ([`PadPlane`]) is rotated by `R = R_z(ψ) R_y(α) R_x(β)` (carrier heading
//! ψ, then pitch α, then roll β; the crate's one convention, [`crate::rotation`]), so its
//! unit normal is `n = R e_z = (cψ sα cβ + sψ sβ, sψ sα cβ − cψ sβ, cα cβ)` and a point
//! `l` of the pad's frame is `c + R l` in the world.

use crate::rotation::{Mat3, mat_t_vec, matrix_from_rpy};

/// Limits and size of the pad.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TiltingPad {
    /// Range `|α|, |β| ≤` this, rad (±60°).
    pub range_rad: f64,
    /// Resolution (quantum of a command), rad (0.5°).
    pub resolution_rad: f64,
    /// Rate limit, rad/s (135°/s).
    pub max_rate_rad_s: f64,
    /// Side of the square pad, m.
    pub side_m: f64,
    /// Moment of inertia about either axis, kg·m².
    pub inertia_kg_m2: f64,
    /// Move the pad as its firmware does ([`ServoPad`](super::ServoPad)) instead of
    /// continuously: commands through the host's centidegree conversion, 50 Hz servo
    /// frames of at most 2.7°, levelling 500 ms after the last command. The range,
    /// resolution and rate are then the firmware's, which are this struct's defaults.
    pub servo_frames: bool,
}

impl Default for TiltingPad {
    fn default() -> Self {
        Self {
            range_rad: 60f64.to_radians(),
            resolution_rad: 0.5f64.to_radians(),
            max_rate_rad_s: 135f64.to_radians(),
            side_m: 0.5,
            inertia_kg_m2: 0.014,
            servo_frames: false,
        }
    }
}

/// The pad's attitude `[α, β]`, rad.
pub type PadAttitude = [f64; 2];

impl TiltingPad {
    /// A command as the pad applies it: clamped to the range, rounded to the resolution
    /// (non-finite commands are treated as level).
    #[must_use]
    pub fn quantise(&self, command: PadAttitude) -> PadAttitude {
        command.map(|c| {
            if !c.is_finite() {
                return 0.0;
            }
            let c = c.clamp(-self.range_rad, self.range_rad);
            let q = (c / self.resolution_rad).round() * self.resolution_rad;
            // Rounding at the end of the range may step past it.
            if q.abs() > self.range_rad + 1e-12 {
                q - q.signum() * self.resolution_rad
            } else {
                q
            }
        })
    }

    /// One step of `dt_secs`: each axis moves toward the quantised command by at most
    /// `max_rate · dt`.
    #[must_use]
    pub fn step(&self, attitude: PadAttitude, command: PadAttitude, dt_secs: f64) -> PadAttitude {
        let target = self.quantise(command);
        let max_step = self.max_rate_rad_s * dt_secs;
        [0, 1].map(|i| attitude[i] + (target[i] - attitude[i]).clamp(-max_step, max_step))
    }

    /// `φ_tilt = arccos(cos α cos β)`, rad.
    #[must_use]
    pub fn tilt_rad(attitude: PadAttitude) -> f64 {
        (attitude[0].cos() * attitude[1].cos())
            .clamp(-1.0, 1.0)
            .acos()
    }

    /// Rotational kinetic energy `½ I (α̇² + β̇²)`, J.
    #[must_use]
    pub fn rotational_energy(&self, rate_rad_s: PadAttitude) -> f64 {
        0.5 * self.inertia_kg_m2 * (rate_rad_s[0].powi(2) + rate_rad_s[1].powi(2))
    }
}

/// The pad's surface as a plane through its centre `c` (world), tilted by the carrier's
/// heading `ψ` and the pad's `(α, β)`: the unit normal is `n = R_z(ψ) R_y(α) R_x(β) e_z`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PadPlane {
    /// Centre of the pad, world, m.
    pub centre: [f64; 3],
    /// Carrier heading `ψ`, rad.
    pub heading_rad: f64,
    /// Pad attitude `[α, β]`, rad.
    pub attitude: PadAttitude,
}

impl PadPlane {
    /// Rotation `R = R_z(ψ) R_y(α) R_x(β)` (columns are the pad's axes in the world): the
    /// crate's Euler convention ([`crate::rotation::matrix_from_rpy`]) with roll β,
    /// pitch α and yaw ψ.
    #[must_use]
    pub fn rotation(&self) -> Mat3 {
        matrix_from_rpy(self.attitude[1], self.attitude[0], self.heading_rad)
    }

    /// Height of the surface below/above the world point `(x, y)`, m.
    #[must_use]
    pub fn height_at(&self, x: f64, y: f64) -> f64 {
        let r = self.rotation();
        let n = [r[0][2], r[1][2], r[2][2]];
        let (dx, dy) = (x - self.centre[0], y - self.centre[1]);
        self.centre[2] - (n[0] * dx + n[1] * dy) / n[2]
    }

    /// The unit normal `n = R e_z` of the surface, world.
    #[must_use]
    pub fn normal(&self) -> [f64; 3] {
        let r = self.rotation();
        [r[0][2], r[1][2], r[2][2]]
    }

    /// The world point of the pad-frame point `l` (`c + R l`), m.
    #[must_use]
    pub fn from_pad_frame(&self, l: [f64; 3]) -> [f64; 3] {
        let r = self.rotation();
        [0, 1, 2].map(|i| self.centre[i] + r[i][0] * l[0] + r[i][1] * l[1] + r[i][2] * l[2])
    }

    /// Coordinates of the world point `p` in the pad's frame (`Rᵀ(p − c)`), m.
    #[must_use]
    pub fn to_pad_frame(&self, p: [f64; 3]) -> [f64; 3] {
        let d = [0, 1, 2].map(|i| p[i] - self.centre[i]);
        mat_t_vec(&self.rotation(), d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_are_clamped_and_quantised() {
        let pad = TiltingPad::default();
        let q = pad.quantise([0.3f64.to_radians(), 70f64.to_radians()]);
        assert!((q[0] - 0.5f64.to_radians()).abs() < 1e-12);
        assert!((q[1] - 60f64.to_radians()).abs() < 1e-12);
        let q = pad.quantise([-0.24f64.to_radians(), f64::NAN]);
        assert!(q[0].abs() < 1e-12 && q[1] == 0.0);
        let q = pad.quantise([12.74f64.to_radians(), -12.76f64.to_radians()]);
        assert!((q[0] - 12.5f64.to_radians()).abs() < 1e-12);
        assert!((q[1] + 13.0f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn rate_limit_takes_the_analytic_time() {
        // 0 → 45° at 135°/s takes 1/3 s; after 0.2 s the pad is at 27°.
        let pad = TiltingPad::default();
        let mut a = [0.0, 0.0];
        let cmd = [45f64.to_radians(), -10f64.to_radians()];
        for _ in 0..200 {
            a = pad.step(a, cmd, 1e-3);
        }
        assert!(
            (a[0] - 27f64.to_radians()).abs() < 1e-9,
            "{}",
            a[0].to_degrees()
        );
        assert!(
            (a[1] + 10f64.to_radians()).abs() < 1e-12,
            "reached in 74 ms"
        );
        for _ in 0..134 {
            a = pad.step(a, cmd, 1e-3);
        }
        assert!((a[0] - 45f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn the_plane_turns_by_heading_then_pitch_then_roll() {
        use crate::rotation::{
            mat_mul, matrix_of_quaternion, quaternion_of_matrix, rot_x, rot_y, rot_z,
        };
        for (psi, a, b) in [
            (0.3, -0.4, 0.2),
            (3.0, 0.1, -0.05),
            (-2.5, 1.0, 0.9),
            (0.0, 0.0, 3.1),
        ] {
            let plane = PadPlane {
                centre: [0.0, 0.0, 1.0],
                heading_rad: psi,
                attitude: [a, b],
            };
            let r = plane.rotation();
            let want = mat_mul(&rot_z(psi), &mat_mul(&rot_y(a), &rot_x(b)));
            let back = matrix_of_quaternion(quaternion_of_matrix(&r));
            for i in 0..3 {
                for j in 0..3 {
                    assert!((r[i][j] - want[i][j]).abs() < 1e-15, "{psi} {a} {b}");
                    assert!((back[i][j] - r[i][j]).abs() < 1e-14, "{psi} {a} {b}");
                }
            }
            // The normal in the module docs.
            let (sp, cp) = f64::sin_cos(psi);
            let (sa, ca) = f64::sin_cos(a);
            let (sb, cb) = f64::sin_cos(b);
            let n = [cp * sa * cb + sp * sb, sp * sa * cb - cp * sb, ca * cb];
            assert!((0..3).all(|i| (plane.normal()[i] - n[i]).abs() < 1e-15));
        }
    }

    #[test]
    fn tilt_and_plane_geometry() {
        let a = [30f64.to_radians(), 0.0];
        assert!((TiltingPad::tilt_rad(a) - 30f64.to_radians()).abs() < 1e-12);
        let b = [30f64.to_radians(), 40f64.to_radians()];
        let expected = (30f64.to_radians().cos() * 40f64.to_radians().cos()).acos();
        assert!((TiltingPad::tilt_rad(b) - expected).abs() < 1e-12);
        // Pitch α > 0 about y tips +x down: the surface 0.1 m ahead is lower by 0.1 tan α.
        let plane = PadPlane {
            centre: [1.0, 1.0, 1.0],
            heading_rad: 0.0,
            attitude: a,
        };
        let h = plane.height_at(1.1, 1.3);
        assert!((h - (1.0 - 0.1 * 30f64.to_radians().tan())).abs() < 1e-12);
        // Turned by 90°, the same pitch tips +y down instead.
        let turned = PadPlane {
            heading_rad: std::f64::consts::FRAC_PI_2,
            ..plane
        };
        assert!((turned.height_at(1.0, 1.1) - h).abs() < 1e-12);
        // A point on the surface has zero height in the pad frame.
        let p = [1.1, 1.3, h];
        let local = plane.to_pad_frame(p);
        let back = plane.from_pad_frame(local);
        assert!((0..3).all(|i| (back[i] - p[i]).abs() < 1e-12), "{back:?}");
        let n = plane.normal();
        assert!((n[0] - 30f64.to_radians().sin()).abs() < 1e-12 && n[1].abs() < 1e-12);
        assert!(local[2].abs() < 1e-12);
        assert!((local[1] - 0.3).abs() < 1e-12);
        assert!((local[0] - 0.1 / 30f64.to_radians().cos()).abs() < 1e-12);
    }
}
