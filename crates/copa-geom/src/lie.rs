//! Lie-group operations on SO(3) and SE(3), in `f64`.
//!
//! ## Conventions
//! - **Tangent order.** An SE(3) tangent vector [`se3::Tangent`] is `(omega, v)`: the rotation part
//!   `omega` (axis times angle, radians) comes first, the translational part `v` second. An SO(3)
//!   tangent vector is just `omega`.
//! - **Hat.** `so3::hat(w)` is the skew matrix with `hat(w) * x = w x x` (cross product);
//!   `se3::hat((omega, v)) = [[hat(omega), v], [0, 0]]` (4 x 4). `vee` inverts `hat`.
//! - **Perturbations are on the left:** a pose is updated as `T <- exp(delta) * T`, with `delta`
//!   expressed in the frame `T` maps into (the world frame for a `world_from_x` pose). Every
//!   "Jacobian with respect to a pose" in this module ([`se3::point_jacobian`],
//!   [`se3::direction_jacobian`], [`se3::log_jacobian`]) differentiates with respect to that `delta`
//!   at `delta = 0`.
//! - **Adjoint.** For the `(omega, v)` order, `Ad_T = [[R, 0], [hat(t) R, R]]`, so that
//!   `T * exp(xi) * T^-1 = exp(Ad_T xi)`.
//!
//! ## Which Jacobian is which
//! - The **left Jacobian** `J_l(xi)` maps a small change of the tangent vector to the left increment
//!   it causes: `exp(xi + d) ~= exp(J_l(xi) d) * exp(xi)`. Equivalently its inverse gives the change of
//!   the logarithm under a left perturbation: `log(exp(delta) * exp(xi)) ~= xi + J_l(xi)^-1 delta`.
//!   In words, `J_l` is the series `I + ad/2 + ad^2/6 + ...` in powers of the adjoint `ad(xi)`.
//! - The **right Jacobian** `J_r(xi)` does the same on the right: `exp(xi + d) ~= exp(xi) *
//!   exp(J_r(xi) d)` and `log(exp(xi) * exp(delta)) ~= xi + J_r(xi)^-1 delta`. It is the left Jacobian
//!   of the negated vector, `J_r(xi) = J_l(-xi)`, and the two are related by
//!   `J_l(xi) = Ad_{exp(xi)} J_r(xi)`.
//! - On SO(3), with `theta = |omega|` and `W = hat(omega)`:
//!   - `J_l = I + (1 - cos theta) / theta^2 * W + (theta - sin theta) / theta^3 * W^2`;
//!   - `J_l^-1 = I - W / 2 + (1 / theta^2 - (1 + cos theta) / (2 theta sin theta)) * W^2`;
//!   - `J_r` and `J_r^-1` are the same with the sign of the `W` term flipped (`J_r = J_l^T`).
//! - On SE(3), with the `(omega, v)` order, `J_l = [[J_l(omega), 0], [Q(omega, v), J_l(omega)]]`,
//!   where `Q` is the coupling block (the derivative of the translation `J_l(omega) v` of `exp(xi)`
//!   with respect to `omega`, transported back to a left increment); the inverse is
//!   `[[J_l^-1, 0], [-J_l^-1 Q J_l^-1, J_l^-1]]` with the SO(3) blocks evaluated at `omega`.
//!
//! ## Numerics
//! Every coefficient that is a ratio of vanishing quantities at `theta = 0` (like
//! `(theta - sin theta) / theta^3`) is evaluated by its Taylor series in `theta^2` below
//! `theta = 0.1`, where the closed form starts losing digits, and by the closed form above; the
//! series is truncated where its remainder is far below one unit in the last place. [`so3::log`]
//! reads the rotation axis from the antisymmetric part of the matrix for angles below `pi / 2`, and
//! from the symmetric part above (where `sin theta` is small and the antisymmetric part carries no
//! reliable direction), using the antisymmetric part only to choose the sign. At an angle of exactly
//! `pi` both signs describe the same rotation; which one is returned is then unspecified.
//! Logarithms return rotation angles in `[0, pi]`. Inputs are assumed finite.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};

/// Below this rotation angle (radians) the Jacobian coefficients use their Taylor series.
const SERIES_ANGLE: f64 = 0.1;

/// Evaluates `c[0] + c[1] x + c[2] x^2 + ...` (Horner's scheme); `x` is `theta^2` at every call.
fn poly(x: f64, c: &[f64]) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ck| acc * x + ck)
}

/// `sin(theta) / theta`.
fn sinc(theta: f64) -> f64 {
    if theta < SERIES_ANGLE {
        poly(
            theta * theta,
            &[1.0, -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362_880.0],
        )
    } else {
        theta.sin() / theta
    }
}

/// `(1 - cos theta) / theta^2`, computed as `2 sin^2(theta / 2) / theta^2` above the series range.
fn coef_a(theta: f64) -> f64 {
    if theta < SERIES_ANGLE {
        poly(
            theta * theta,
            &[
                0.5,
                -1.0 / 24.0,
                1.0 / 720.0,
                -1.0 / 40_320.0,
                1.0 / 3_628_800.0,
            ],
        )
    } else {
        let h = (0.5 * theta).sin() / theta;
        2.0 * h * h
    }
}

/// `(theta - sin theta) / theta^3`.
fn coef_b(theta: f64) -> f64 {
    if theta < SERIES_ANGLE {
        poly(
            theta * theta,
            &[
                1.0 / 6.0,
                -1.0 / 120.0,
                1.0 / 5040.0,
                -1.0 / 362_880.0,
                1.0 / 39_916_800.0,
            ],
        )
    } else {
        (theta - theta.sin()) / (theta * theta * theta)
    }
}

/// `1 / theta^2 - (1 + cos theta) / (2 theta sin theta)`, the `W^2` coefficient of `J_l^-1`.
///
/// Written as `1 / theta^2 - cot(theta / 2) / (2 theta)`, which stays finite at `theta = pi`.
fn coef_inv(theta: f64) -> f64 {
    if theta < SERIES_ANGLE {
        poly(
            theta * theta,
            &[
                1.0 / 12.0,
                1.0 / 720.0,
                1.0 / 30_240.0,
                1.0 / 1_209_600.0,
                1.0 / 47_900_160.0,
            ],
        )
    } else {
        let half = 0.5 * theta;
        1.0 / (theta * theta) - half.cos() / (2.0 * theta * half.sin())
    }
}

/// `(theta^2 + 2 cos theta - 2) / (2 theta^4)`, a coefficient of the SE(3) coupling block.
fn coef_q2(theta: f64) -> f64 {
    if theta < SERIES_ANGLE {
        poly(
            theta * theta,
            &[
                1.0 / 24.0,
                -1.0 / 720.0,
                1.0 / 40_320.0,
                -1.0 / 3_628_800.0,
                1.0 / 479_001_600.0,
            ],
        )
    } else {
        let t2 = theta * theta;
        (t2 + 2.0 * theta.cos() - 2.0) / (2.0 * t2 * t2)
    }
}

/// `(2 theta - 3 sin theta + theta cos theta) / (2 theta^5)`, a coefficient of the coupling block.
fn coef_q3(theta: f64) -> f64 {
    if theta < SERIES_ANGLE {
        poly(
            theta * theta,
            &[
                1.0 / 120.0,
                -2.0 / 5040.0,
                3.0 / 362_880.0,
                -4.0 / 39_916_800.0,
                5.0 / 6_227_020_800.0,
            ],
        )
    } else {
        let t2 = theta * theta;
        (2.0 * theta - 3.0 * theta.sin() + theta * theta.cos()) / (2.0 * t2 * t2 * theta)
    }
}

/// The rotation group SO(3): tangent vectors are `omega` = axis times angle (radians).
pub mod so3 {
    use super::*;

    /// The skew-symmetric matrix of `w`: `hat(w) * x == w.cross(&x)`.
    #[must_use]
    pub fn hat(w: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
    }

    /// The vector of a skew-symmetric matrix, the inverse of [`hat`].
    ///
    /// It reads the antisymmetric part `(m - m^T) / 2`, so any symmetric component of `m` is
    /// ignored; `vee(&hat(&w)) == w` exactly.
    #[must_use]
    pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
        Vector3::new(
            0.5 * (m[(2, 1)] - m[(1, 2)]),
            0.5 * (m[(0, 2)] - m[(2, 0)]),
            0.5 * (m[(1, 0)] - m[(0, 1)]),
        )
    }

    /// The rotation by angle `|w|` about the axis `w / |w|` (Rodrigues' formula).
    #[must_use]
    pub fn exp(w: &Vector3<f64>) -> Rotation3<f64> {
        let theta = w.norm();
        let k = hat(w);
        let m = Matrix3::identity() + k * sinc(theta) + k * k * coef_a(theta);
        Rotation3::from_matrix_unchecked(m)
    }

    /// The same rotation as [`exp`], as a unit quaternion.
    #[must_use]
    pub fn exp_quat(w: &Vector3<f64>) -> UnitQuaternion<f64> {
        let half = 0.5 * w.norm();
        // sin(theta / 2) / theta = sinc(theta / 2) / 2.
        let imag = w * (0.5 * sinc(half));
        UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
            half.cos(),
            imag.x,
            imag.y,
            imag.z,
        ))
    }

    /// The tangent vector of a rotation: axis times angle, with the angle in `[0, pi]`.
    ///
    /// Below `pi / 2` the axis comes from the antisymmetric part of the matrix; above, from its
    /// symmetric part (the largest column of `(R + R^T) / 2 - cos(theta) I`), with the sign chosen
    /// so that it agrees with the antisymmetric part. At exactly `pi`, where the antisymmetric part
    /// vanishes, either sign may be returned; both are logarithms of `r`.
    #[must_use]
    pub fn log(r: &Rotation3<f64>) -> Vector3<f64> {
        let m = r.matrix();
        // The antisymmetric part is sin(theta) * axis.
        let s = vee(m);
        let sin = s.norm();
        let cos = (0.5 * (m.trace() - 1.0)).clamp(-1.0, 1.0);
        let theta = sin.atan2(cos);
        if cos >= 0.0 {
            // theta / sin(theta) = 1 + theta^2 / 6 + 7 theta^4 / 360 + ...
            let factor = if theta < 1e-4 {
                let t2 = theta * theta;
                1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0
            } else {
                theta / sin
            };
            s * factor
        } else {
            // (R + R^T) / 2 - cos(theta) I = (1 - cos(theta)) n n^T, with 1 - cos(theta) >= 1 here.
            let sym = (m + m.transpose()) * 0.5 - Matrix3::identity() * cos;
            let mut i = 0;
            for k in 1..3 {
                if sym[(k, k)] > sym[(i, i)] {
                    i = k;
                }
            }
            // Column i is (1 - cos) n_i n, whose norm is at least (1 - cos) / sqrt(3) >= 0.57.
            let mut axis = sym.column(i).into_owned();
            axis /= axis.norm();
            if axis.dot(&s) < 0.0 {
                axis = -axis;
            }
            axis * theta
        }
    }

    /// The tangent vector of a unit quaternion: axis times angle, with the angle in `[0, pi]`.
    ///
    /// `q` and `-q` give the same result. At an angle of exactly `pi` (scalar part zero) the sign
    /// follows the vector part of `q`, so `log_quat(&q.inverse()) == -log_quat(&q)` always holds.
    #[must_use]
    pub fn log_quat(q: &UnitQuaternion<f64>) -> Vector3<f64> {
        let (w, v) = if q.w < 0.0 {
            (-q.w, -q.imag())
        } else {
            (q.w, q.imag())
        };
        let n = v.norm();
        let factor = if n < 1e-6 {
            // 2 atan(n / w) / n = (2 / w) (1 - x^2 / 3 + ...), x = n / w, with w ~ 1 here.
            let x2 = (n / w) * (n / w);
            2.0 / w * (1.0 - x2 / 3.0)
        } else {
            2.0 * n.atan2(w) / n
        };
        v * factor
    }

    /// The left Jacobian `J_l(w) = I + (1 - cos t) / t^2 W + (t - sin t) / t^3 W^2`, `t = |w|`,
    /// `W = hat(w)`: `exp(w + d) ~= exp(J_l(w) d) * exp(w)`.
    #[must_use]
    pub fn left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
        let theta = w.norm();
        let k = hat(w);
        Matrix3::identity() + k * coef_a(theta) + k * k * coef_b(theta)
    }

    /// The inverse of [`left_jacobian`]:
    /// `I - W / 2 + (1 / t^2 - (1 + cos t) / (2 t sin t)) W^2`, finite for `|w| < 2 pi`.
    ///
    /// `log(exp(delta) * exp(w)) ~= w + J_l(w)^-1 delta` for `|w| < pi`.
    #[must_use]
    pub fn left_jacobian_inv(w: &Vector3<f64>) -> Matrix3<f64> {
        let theta = w.norm();
        let k = hat(w);
        Matrix3::identity() - k * 0.5 + k * k * coef_inv(theta)
    }

    /// The right Jacobian `J_r(w) = J_l(-w) = J_l(w)^T`: `exp(w + d) ~= exp(w) * exp(J_r(w) d)`.
    #[must_use]
    pub fn right_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
        left_jacobian(&-w)
    }

    /// The inverse of [`right_jacobian`], `J_l(-w)^-1`:
    /// `log(exp(w) * exp(delta)) ~= w + J_r(w)^-1 delta` for `|w| < pi`.
    #[must_use]
    pub fn right_jacobian_inv(w: &Vector3<f64>) -> Matrix3<f64> {
        left_jacobian_inv(&-w)
    }
}

/// The rigid-motion group SE(3), with tangent vectors ordered `(omega, v)`.
pub mod se3 {
    use super::*;
    use nalgebra::{Matrix3x6, Matrix4, Matrix6, Translation3, Vector6};

    /// An SE(3) tangent vector `(omega, v)`: rows 0..3 are the rotation, rows 3..6 the translation.
    pub type Tangent = Vector6<f64>;

    /// The rotational part `omega` of a tangent vector.
    fn omega(xi: &Tangent) -> Vector3<f64> {
        xi.fixed_rows::<3>(0).into_owned()
    }

    /// The translational part `v` of a tangent vector.
    fn vel(xi: &Tangent) -> Vector3<f64> {
        xi.fixed_rows::<3>(3).into_owned()
    }

    /// Stacks `(omega, v)` into a tangent vector.
    fn tangent(w: &Vector3<f64>, v: &Vector3<f64>) -> Tangent {
        Tangent::new(w.x, w.y, w.z, v.x, v.y, v.z)
    }

    /// The 6 x 6 matrix `[[a, 0], [c, d]]` of 3 x 3 blocks.
    fn lower_blocks(a: &Matrix3<f64>, c: &Matrix3<f64>, d: &Matrix3<f64>) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(c);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(d);
        m
    }

    /// The 4 x 4 matrix `[[hat(omega), v], [0, 0]]` of `xi = (omega, v)`.
    #[must_use]
    pub fn hat(xi: &Tangent) -> Matrix4<f64> {
        let mut m = Matrix4::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&so3::hat(&omega(xi)));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&vel(xi));
        m
    }

    /// The tangent vector of a 4 x 4 twist matrix, the inverse of [`hat`].
    ///
    /// `omega` is read from the antisymmetric part of the top-left block (see [`so3::vee`]), `v`
    /// from the top three entries of the last column; the bottom row is ignored.
    #[must_use]
    pub fn vee(m: &Matrix4<f64>) -> Tangent {
        let w = so3::vee(&m.fixed_view::<3, 3>(0, 0).into_owned());
        let v = m.fixed_view::<3, 1>(0, 3).into_owned();
        tangent(&w, &v)
    }

    /// The rigid motion `exp(xi)`: rotation `so3::exp(omega)`, translation `J_l(omega) v`.
    #[must_use]
    pub fn exp(xi: &Tangent) -> Isometry3<f64> {
        let w = omega(xi);
        let t = so3::left_jacobian(&w) * vel(xi);
        Isometry3::from_parts(Translation3::from(t), so3::exp_quat(&w))
    }

    /// The tangent vector of a rigid motion: `omega = log(R)` (angle in `[0, pi]`),
    /// `v = J_l(omega)^-1 t`.
    ///
    /// The rotation is read from the isometry's quaternion (see [`so3::log_quat`]), so
    /// `log(&t.inverse()) == -log(&t)` holds even at a rotation angle of exactly `pi`.
    #[must_use]
    pub fn log(t: &Isometry3<f64>) -> Tangent {
        let w = so3::log_quat(&t.rotation);
        let v = so3::left_jacobian_inv(&w) * t.translation.vector;
        tangent(&w, &v)
    }

    /// The adjoint `Ad_T = [[R, 0], [hat(t) R, R]]`: `T * exp(xi) * T^-1 == exp(Ad_T xi)`.
    #[must_use]
    pub fn adjoint(t: &Isometry3<f64>) -> Matrix6<f64> {
        let r = t.rotation.to_rotation_matrix().into_inner();
        lower_blocks(&r, &(so3::hat(&t.translation.vector) * r), &r)
    }

    /// The coupling block `Q(omega, v)` of the SE(3) left Jacobian (lower left in `(omega, v)`
    /// order).
    fn coupling(w: &Vector3<f64>, v: &Vector3<f64>) -> Matrix3<f64> {
        let theta = w.norm();
        let ww = so3::hat(w);
        let vv = so3::hat(v);
        let wv = ww * vv;
        let vw = vv * ww;
        let wvw = wv * ww;
        vv * 0.5
            + (wv + vw + wvw) * coef_b(theta)
            + (ww * wv + vw * ww - wvw * 3.0) * coef_q2(theta)
            + (wvw * ww + ww * wvw) * coef_q3(theta)
    }

    /// The left Jacobian `[[J_l(omega), 0], [Q(omega, v), J_l(omega)]]`:
    /// `exp(xi + d) ~= exp(J_l(xi) d) * exp(xi)`.
    #[must_use]
    pub fn left_jacobian(xi: &Tangent) -> Matrix6<f64> {
        let w = omega(xi);
        let j = so3::left_jacobian(&w);
        lower_blocks(&j, &coupling(&w, &vel(xi)), &j)
    }

    /// The inverse of [`left_jacobian`], `[[J^-1, 0], [-J^-1 Q J^-1, J^-1]]`:
    /// `log(exp(delta) * exp(xi)) ~= xi + J_l(xi)^-1 delta` for `|omega| < pi`.
    #[must_use]
    pub fn left_jacobian_inv(xi: &Tangent) -> Matrix6<f64> {
        let w = omega(xi);
        let ji = so3::left_jacobian_inv(&w);
        let c = -(ji * coupling(&w, &vel(xi)) * ji);
        lower_blocks(&ji, &c, &ji)
    }

    /// The right Jacobian `J_r(xi) = J_l(-xi)`: `exp(xi + d) ~= exp(xi) * exp(J_r(xi) d)`.
    #[must_use]
    pub fn right_jacobian(xi: &Tangent) -> Matrix6<f64> {
        left_jacobian(&-xi)
    }

    /// The inverse of [`right_jacobian`], `J_l(-xi)^-1`:
    /// `log(exp(xi) * exp(delta)) ~= xi + J_r(xi)^-1 delta` for `|omega| < pi`.
    #[must_use]
    pub fn right_jacobian_inv(xi: &Tangent) -> Matrix6<f64> {
        left_jacobian_inv(&-xi)
    }

    /// `d/d delta [(exp(delta) * t) * p]` at `delta = 0`, which is `[-hat(t * p), I]`.
    #[must_use]
    pub fn point_jacobian(t: &Isometry3<f64>, p: &Point3<f64>) -> Matrix3x6<f64> {
        let q = (t * p).coords;
        let mut j = Matrix3x6::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&-so3::hat(&q));
        j.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&Matrix3::identity());
        j
    }

    /// `d/d delta [(exp(delta) * t) * d]` at `delta = 0` for a direction `d` (rotated, not
    /// translated), which is `[-hat(R d), 0]`.
    #[must_use]
    pub fn direction_jacobian(t: &Isometry3<f64>, d: &Vector3<f64>) -> Matrix3x6<f64> {
        let rd = t.rotation * d;
        let mut j = Matrix3x6::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&-so3::hat(&rd));
        j
    }

    /// `d/d delta log(exp(delta) * t)` at `delta = 0`, which is `J_l(log t)^-1`.
    ///
    /// Meaningful while the rotation angle of `t` is below `pi`, where the logarithm is smooth.
    #[must_use]
    pub fn log_jacobian(t: &Isometry3<f64>) -> Matrix6<f64> {
        left_jacobian_inv(&log(t))
    }

    /// The point at parameter `s` on the geodesic (constant-twist screw motion) from `a` (`s = 0`)
    /// to `b` (`s = 1`): `a * exp(s * log(a^-1 * b))`, which equals `exp(s * log(b * a^-1)) * a`.
    ///
    /// Values of `s` outside `[0, 1]` extrapolate along the same screw. When the relative rotation
    /// is exactly a half turn the screw direction is one of the two equivalent choices.
    #[must_use]
    pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
        let d = log(&(a.inverse() * b));
        a * exp(&(d * s))
    }

    /// The separation of two poses as `(rotation angle in radians, translation distance in
    /// metres)`: the angle of the relative rotation `R_a^T R_b`, in `[0, pi]`, and `|t_b - t_a|`.
    #[must_use]
    pub fn distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
        let angle = so3::log_quat(&(a.rotation.inverse() * b.rotation)).norm();
        let dist = (b.translation.vector - a.translation.vector).norm();
        (angle, dist)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The series and closed forms agree where they hand over, so the switch leaves no step.
    #[test]
    fn series_and_closed_forms_meet_at_the_threshold() {
        type Coef = fn(f64) -> f64;
        let closed: [(&str, Coef, Coef); 6] = [
            ("sinc", sinc, |t| t.sin() / t),
            ("a", coef_a, |t| (1.0 - t.cos()) / (t * t)),
            ("b", coef_b, |t| (t - t.sin()) / (t * t * t)),
            ("inv", coef_inv, |t| {
                1.0 / (t * t) - (1.0 + t.cos()) / (2.0 * t * t.sin())
            }),
            ("q2", coef_q2, |t| {
                (t * t + 2.0 * t.cos() - 2.0) / (2.0 * t.powi(4))
            }),
            ("q3", coef_q3, |t| {
                (2.0 * t - 3.0 * t.sin() + t * t.cos()) / (2.0 * t.powi(5))
            }),
        ];
        for (name, f, g) in closed {
            let below = f(SERIES_ANGLE * (1.0 - 1e-12));
            let above = g(SERIES_ANGLE);
            // The closed form of q3 loses about eps / theta^4 relative at theta = 0.1.
            assert!(
                (below - above).abs() <= 1e-10 * above.abs(),
                "{name}: series {below} vs closed {above}"
            );
        }
    }

    /// The limits at zero are the known leading coefficients.
    #[test]
    fn coefficients_at_zero() {
        assert_eq!(sinc(0.0), 1.0);
        assert_eq!(coef_a(0.0), 0.5);
        assert_eq!(coef_b(0.0), 1.0 / 6.0);
        assert_eq!(coef_inv(0.0), 1.0 / 12.0);
        assert_eq!(coef_q2(0.0), 1.0 / 24.0);
        assert_eq!(coef_q3(0.0), 1.0 / 120.0);
    }

    /// At a half turn the `W^2` coefficient of `J_l^-1` is exactly `1 / pi^2` (finite).
    #[test]
    fn inverse_coefficient_is_finite_at_pi() {
        let c = coef_inv(std::f64::consts::PI);
        let expected = 1.0 / (std::f64::consts::PI * std::f64::consts::PI);
        assert!((c - expected).abs() < 1e-15, "{c} vs {expected}");
    }
}
