//! Rotations: the one convention of the crate, and the conversions at its boundaries.
//!
//! **Convention.** Rotations are *active* and map body coordinates to world coordinates
//! (`p_world = R p_body`; the columns of `R` are the body's axes in the world). Matrices
//! are [`Mat3`], row-major. Quaternions are Hamilton (`i² = j² = k² = ijk = −1`), unit,
//! stored **`[w, x, y, z]`** (scalar first), and rotate a vector by `v ↦ q v q*`; as a
//! matrix,
//!
//! ```text
//!     ⎡ 1 − 2(y² + z²)   2(xy − wz)       2(xz + wy)     ⎤
//! R = ⎢ 2(xy + wz)       1 − 2(x² + z²)   2(yz − wx)     ⎥
//!     ⎣ 2(xz − wy)       2(yz + wx)       1 − 2(x² + y²) ⎦
//! ```
//!
//! **Euler angles.** Roll φ about x, pitch θ about y, yaw ψ about z, composed
//! `R = R_z(ψ) R_y(θ) R_x(φ)` (intrinsic Z-Y-X, equivalently extrinsic X-Y-Z; ROS's
//! `setRPY`), with the elementary rotations
//!
//! ```text
//! R_x(φ) = ⎡1 0 0; 0 cφ −sφ; 0 sφ cφ⎤,  R_y(θ) = ⎡cθ 0 sθ; 0 1 0; −sθ 0 cθ⎤,
//! R_z(ψ) = ⎡cψ −sψ 0; sψ cψ 0; 0 0 1⎤.
//! ```
//!
//! This is the order the dynamics use: the multirotor's thrust axis is
//! `R_y(θ) R_x(φ) e_z = (cφ sθ, −sφ, cφ cθ)` (MODEL.md §2.1), and the pad's plane is
//! `R_z(ψ) R_y(α) R_x(β)` with the carrier's heading ψ, the pad's pitch α and roll β.
//!
//! **Boundaries.** ROS messages (`geometry_msgs/Quaternion`) and rerun store quaternions
//! scalar last, `[x, y, z, w]`, with the same Hamilton meaning: convert with
//! [`to_xyzw`] and [`from_xyzw`] where the data leave or enter the crate, nowhere else.
//!
//! This module is a leaf: it uses nothing else of the crate.

/// A 3×3 matrix, row-major: `m[i][j]` is row `i`, column `j`.
pub type Mat3 = [[f64; 3]; 3];

/// The identity quaternion `[w, x, y, z] = [1, 0, 0, 0]`.
pub const IDENTITY_WXYZ: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

/// `R_x(φ)`, the rotation by `roll_rad` about x.
#[must_use]
pub fn rot_x(roll_rad: f64) -> Mat3 {
    let (s, c) = roll_rad.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

/// `R_y(θ)`, the rotation by `pitch_rad` about y.
#[must_use]
pub fn rot_y(pitch_rad: f64) -> Mat3 {
    let (s, c) = pitch_rad.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

/// `R_z(ψ)`, the rotation by `yaw_rad` about z.
#[must_use]
pub fn rot_z(yaw_rad: f64) -> Mat3 {
    let (s, c) = yaw_rad.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// The matrix product `a b`.
#[must_use]
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut c = [[0.0; 3]; 3];
    for (i, row) in c.iter_mut().enumerate() {
        for (j, cij) in row.iter_mut().enumerate() {
            *cij = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// `R v`.
#[must_use]
pub fn mat_vec(r: &Mat3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

/// `Rᵀ v` (for a rotation, the inverse map: world to body).
#[must_use]
pub fn mat_t_vec(r: &Mat3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|j| r[0][j] * v[0] + r[1][j] * v[1] + r[2][j] * v[2])
}

/// `R = R_z(ψ) R_y(θ) R_x(φ)` of roll φ, pitch θ, yaw ψ (rad), in closed form:
///
/// ```text
///     ⎡ cψcθ   cψsθsφ − sψcφ   cψsθcφ + sψsφ ⎤
/// R = ⎢ sψcθ   sψsθsφ + cψcφ   sψsθcφ − cψsφ ⎥
///     ⎣ −sθ    cθsφ            cθcφ          ⎦
/// ```
#[must_use]
pub fn matrix_from_rpy(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> Mat3 {
    let (sp, cp) = yaw_rad.sin_cos();
    let (sa, ca) = pitch_rad.sin_cos();
    let (sb, cb) = roll_rad.sin_cos();
    [
        [cp * ca, cp * sa * sb - sp * cb, cp * sa * cb + sp * sb],
        [sp * ca, sp * sa * sb + cp * cb, sp * sa * cb - cp * sb],
        [-sa, ca * sb, ca * cb],
    ]
}

/// The unit quaternion `[w, x, y, z]` of `R_z(ψ) R_y(θ) R_x(φ)`: the Hamilton product
/// `q_z(ψ) ⊗ q_y(θ) ⊗ q_x(φ)` of the half-angle axis quaternions, expanded:
///
/// ```text
/// w = cφ cθ cψ + sφ sθ sψ,   x = sφ cθ cψ − cφ sθ sψ,
/// y = cφ sθ cψ + sφ cθ sψ,   z = cφ cθ sψ − sφ sθ cψ     (c·, s· of half angles)
/// ```
///
/// The inverse of [`roll_pitch_yaw_of`] for |θ| < 90°.
#[must_use]
pub fn quaternion_from_rpy(roll_rad: f64, pitch_rad: f64, yaw_rad: f64) -> [f64; 4] {
    let (sr, cr) = (0.5 * roll_rad).sin_cos();
    let (sp, cp) = (0.5 * pitch_rad).sin_cos();
    let (sy, cy) = (0.5 * yaw_rad).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// Roll φ, pitch θ and yaw ψ (rad) of a unit quaternion `[w, x, y, z]`, such that
/// `R(q) = R_z(ψ) R_y(θ) R_x(φ)`:
///
/// ```text
/// φ = atan2(2(wx + yz), 1 − 2(x² + y²)),  θ = asin(2(wy − zx)),  ψ = atan2(2(wz + xy), 1 − 2(y² + z²))
/// ```
///
/// φ, ψ ∈ (−π, π], θ ∈ [−π/2, π/2]; the argument of `asin` is clamped to [−1, 1], so at
/// the gimbal-lock singularity θ = ±90° the split of the remaining angle between φ and ψ
/// is arbitrary.
#[must_use]
pub fn roll_pitch_yaw_of(q: [f64; 4]) -> [f64; 3] {
    let [w, x, y, z] = q;
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll, pitch, yaw]
}

/// The Euclidean norm `√(w² + x² + y² + z²)`.
#[must_use]
pub fn quaternion_norm(q: &[f64; 4]) -> f64 {
    q.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// The Hamilton product `a ⊗ b` of `[w, x, y, z]` quaternions (rotate by `b`, then `a`):
///
/// ```text
/// (a ⊗ b).w = a.w b.w − a.v · b.v,   (a ⊗ b).v = a.w b.v + b.w a.v + a.v × b.v
/// ```
#[must_use]
pub fn quaternion_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [aw, ax, ay, az] = a;
    let [bw, bx, by, bz] = b;
    [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]
}

/// The rotation matrix of a unit quaternion `[w, x, y, z]` (the matrix in the module docs).
#[must_use]
pub fn matrix_of_quaternion(q: [f64; 4]) -> Mat3 {
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// The unit quaternion `[w, x, y, z]` of a rotation matrix, with `w ≥ 0` (of `±q`, the one
/// with the non-negative scalar). Shepperd's method: of the four candidates
/// `4w² = 1 + tr R`, `4x² = 1 + 2R₀₀ − tr R`, `4y² = 1 + 2R₁₁ − tr R`,
/// `4z² = 1 + 2R₂₂ − tr R`, the largest is taken by its square root and the other three
/// components follow from the off-diagonal sums and differences, which keeps the division
/// well conditioned; the result is divided by its norm (so a matrix orthonormal only to
/// rounding still gives a unit quaternion). A matrix with a non-finite entry gives
/// [`IDENTITY_WXYZ`].
#[must_use]
pub fn quaternion_of_matrix(r: &Mat3) -> [f64; 4] {
    if r.iter().flatten().any(|v| !v.is_finite()) {
        return IDENTITY_WXYZ;
    }
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr >= r[0][0].max(r[1][1]).max(r[2][2]) {
        let s = 2.0 * (1.0 + tr).max(0.0).sqrt();
        [
            s / 4.0,
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
        ]
    } else if r[0][0] >= r[1][1] && r[0][0] >= r[2][2] {
        let s = 2.0 * (1.0 + r[0][0] - r[1][1] - r[2][2]).max(0.0).sqrt();
        [
            (r[2][1] - r[1][2]) / s,
            s / 4.0,
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
        ]
    } else if r[1][1] >= r[2][2] {
        let s = 2.0 * (1.0 + r[1][1] - r[0][0] - r[2][2]).max(0.0).sqrt();
        [
            (r[0][2] - r[2][0]) / s,
            (r[0][1] + r[1][0]) / s,
            s / 4.0,
            (r[1][2] + r[2][1]) / s,
        ]
    } else {
        let s = 2.0 * (1.0 + r[2][2] - r[0][0] - r[1][1]).max(0.0).sqrt();
        [
            (r[1][0] - r[0][1]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            s / 4.0,
        ]
    };
    let n = quaternion_norm(&q);
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    q.map(|v| sign * v / n)
}

/// The scalar-last `[x, y, z, w]` of a `[w, x, y, z]` quaternion, for ROS messages and
/// rerun (the same rotation; only the storage order differs).
#[must_use]
pub fn to_xyzw(q_wxyz: [f64; 4]) -> [f64; 4] {
    let [w, x, y, z] = q_wxyz;
    [x, y, z, w]
}

/// The `[w, x, y, z]` of a scalar-last `[x, y, z, w]` quaternion (ROS, rerun).
#[must_use]
pub fn from_xyzw(q_xyzw: [f64; 4]) -> [f64; 4] {
    let [x, y, z, w] = q_xyzw;
    [w, x, y, z]
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact values by construction (signs, moved components)
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, PI};

    fn close(a: &Mat3, b: &Mat3, tol: f64) -> bool {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .all(|(x, y)| (x - y).abs() <= tol)
    }

    fn transpose(a: &Mat3) -> Mat3 {
        [0, 1, 2].map(|i| [0, 1, 2].map(|j| a[j][i]))
    }

    fn det(a: &Mat3) -> f64 {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    }

    /// A grid of angles covering every quadrant, including the Shepperd branches (half
    /// turns about each axis) and pitch near but not at ±90°.
    fn angles() -> Vec<[f64; 3]> {
        let vals = [-3.0, -2.1, -1.2, -0.4, 0.0, 0.3, 1.1, 1.9, PI];
        let pitches = [-1.5, -0.9, -0.2, 0.0, 0.25, 0.8, 1.45];
        let mut out = vec![];
        for &r in &vals {
            for &p in &pitches {
                for &y in &vals {
                    out.push([r, p, y]);
                }
            }
        }
        out
    }

    /// The rotation of angle `a` about the unit `axis`, by Rodrigues' formula
    /// `R = I + sin a K + (1 − cos a) K²` with `K` the cross-product matrix of `axis`.
    fn rodrigues(axis: [f64; 3], a: f64) -> Mat3 {
        let [x, y, z] = axis;
        let k = [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]];
        let k2 = mat_mul(&k, &k);
        let (s, c) = a.sin_cos();
        [0, 1, 2].map(|i| {
            [0, 1, 2].map(|j| f64::from(u8::from(i == j)) + s * k[i][j] + (1.0 - c) * k2[i][j])
        })
    }

    #[test]
    fn the_elementary_rotations_are_active_right_handed_and_match_rodrigues() {
        // Active: a quarter turn about z carries e_x to e_y, about x e_y to e_z, about y
        // e_z to e_x.
        let v = mat_vec(&rot_z(FRAC_PI_2), [1.0, 0.0, 0.0]);
        assert!((v[0]).abs() < 1e-15 && (v[1] - 1.0).abs() < 1e-15 && v[2] == 0.0);
        let v = mat_vec(&rot_x(FRAC_PI_2), [0.0, 1.0, 0.0]);
        assert!((v[2] - 1.0).abs() < 1e-15 && v[1].abs() < 1e-15);
        let v = mat_vec(&rot_y(FRAC_PI_2), [0.0, 0.0, 1.0]);
        assert!((v[0] - 1.0).abs() < 1e-15 && v[2].abs() < 1e-15);
        for a in [-2.7, -0.6, 0.4, 1.3, 3.0] {
            assert!(close(&rot_x(a), &rodrigues([1.0, 0.0, 0.0], a), 1e-15));
            assert!(close(&rot_y(a), &rodrigues([0.0, 1.0, 0.0], a), 1e-15));
            assert!(close(&rot_z(a), &rodrigues([0.0, 0.0, 1.0], a), 1e-15));
        }
    }

    #[test]
    fn the_closed_form_is_the_product_of_elementary_rotations_and_orthonormal() {
        for [r, p, y] in angles() {
            let m = matrix_from_rpy(r, p, y);
            let product = mat_mul(&rot_z(y), &mat_mul(&rot_y(p), &rot_x(r)));
            assert!(close(&m, &product, 1e-15), "{r} {p} {y}");
            let mtm = mat_mul(&transpose(&m), &m);
            let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            assert!(close(&mtm, &id, 1e-15), "{mtm:?}");
            assert!((det(&m) - 1.0).abs() < 1e-15);
            // Rᵀ undoes R.
            let v = [0.3, -1.2, 2.0];
            let back = mat_t_vec(&m, mat_vec(&m, v));
            assert!((0..3).all(|i| (back[i] - v[i]).abs() < 1e-14));
        }
        // The thrust axis of MODEL.md §2.1 at ψ = 0.
        let (phi, theta) = (0.3f64, -0.2f64);
        let m = matrix_from_rpy(phi, theta, 0.0);
        let want = [phi.cos() * theta.sin(), -phi.sin(), phi.cos() * theta.cos()];
        assert!((0..3).all(|i| (m[i][2] - want[i]).abs() < 1e-16));
    }

    #[test]
    fn the_euler_quaternion_is_the_hamilton_product_of_axis_quaternions() {
        let axis = |i: usize, a: f64| {
            let mut q = [(0.5 * a).cos(), 0.0, 0.0, 0.0];
            q[i] = (0.5 * a).sin();
            q
        };
        for [r, p, y] in angles() {
            let q = quaternion_from_rpy(r, p, y);
            let product = quaternion_mul(axis(3, y), quaternion_mul(axis(2, p), axis(1, r)));
            assert!((0..4).all(|i| (q[i] - product[i]).abs() < 1e-15), "{q:?}");
            assert!((quaternion_norm(&q) - 1.0).abs() < 1e-15);
            // Its matrix is the Euler matrix.
            let m = matrix_of_quaternion(q);
            assert!(close(&m, &matrix_from_rpy(r, p, y), 1e-15), "{r} {p} {y}");
        }
        // Hamilton's rule ij = k (not the JPL ji = k).
        let [i, j] = [[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]];
        assert_eq!(quaternion_mul(i, j), [0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn euler_angles_and_matrices_round_trip_through_the_quaternion() {
        for [r, p, y] in angles() {
            let q = quaternion_from_rpy(r, p, y);
            let [r2, p2, y2] = roll_pitch_yaw_of(q);
            // Same rotation (angles may differ by 2π at ±π).
            let m2 = matrix_from_rpy(r2, p2, y2);
            assert!(close(&m2, &matrix_from_rpy(r, p, y), 1e-13), "{r} {p} {y}");
            let wrap = |a: f64| (a + PI).rem_euclid(2.0 * PI) - PI;
            assert!((p2 - p).abs() < 1e-12, "pitch {p} → {p2}");
            assert!(wrap(r2 - r).abs() < 1e-12 && wrap(y2 - y).abs() < 1e-12);
            // Matrix → quaternion: q up to sign, with w ≥ 0.
            let m = matrix_of_quaternion(q);
            let back = quaternion_of_matrix(&m);
            let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
            assert!(back[0] >= 0.0);
            assert!(
                (0..4).all(|i| (back[i] - sign * q[i]).abs() < 1e-14),
                "{q:?} → {back:?}"
            );
        }
        // Each of Shepperd's four branches: near identity, half turns about x, y, z.
        for (m, want) in [
            (rot_z(0.1), [(0.05f64).cos(), 0.0, 0.0, (0.05f64).sin()]),
            (rot_x(PI), [0.0, 1.0, 0.0, 0.0]),
            (rot_y(PI), [0.0, 0.0, 1.0, 0.0]),
            (rot_z(PI), [0.0, 0.0, 0.0, 1.0]),
        ] {
            let q = quaternion_of_matrix(&m);
            assert!((0..4).all(|i| (q[i] - want[i]).abs() < 1e-15), "{q:?}");
        }
        assert_eq!(quaternion_of_matrix(&[[f64::NAN; 3]; 3]), IDENTITY_WXYZ);
    }

    #[test]
    fn ros_and_rerun_order_is_scalar_last() {
        // tf2's `Quaternion::setRPY(0, 0, π/2)` is (x, y, z, w) = (0, 0, √½, √½), and
        // (π/2, 0, 0) is (√½, 0, 0, √½).
        let yaw = to_xyzw(quaternion_from_rpy(0.0, 0.0, FRAC_PI_2));
        let want = [0.0, 0.0, FRAC_1_SQRT_2, FRAC_1_SQRT_2];
        assert!((0..4).all(|i| (yaw[i] - want[i]).abs() < 1e-15), "{yaw:?}");
        let roll = to_xyzw(quaternion_from_rpy(FRAC_PI_2, 0.0, 0.0));
        let want = [FRAC_1_SQRT_2, 0.0, 0.0, FRAC_1_SQRT_2];
        assert!(
            (0..4).all(|i| (roll[i] - want[i]).abs() < 1e-15),
            "{roll:?}"
        );
        let q = [0.1, 0.2, 0.3, 0.4];
        assert_eq!(from_xyzw(to_xyzw(q)), q);
        assert_eq!(to_xyzw(q), [0.2, 0.3, 0.4, 0.1]);
    }
}
