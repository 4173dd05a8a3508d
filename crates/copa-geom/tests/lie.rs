//! Property tests of `copa_geom::lie` over one set of cases: curated edge cases (identity, tiny
//! angles, the Taylor-series hand-over, half turns about axis-aligned and oblique axes) and
//! seeded random ones.
//!
//! Tolerances:
//! - algebraic identities (round trips, adjoint, `J * J^-1 = I`): `1e-12` relative to the size
//!   of the quantities involved (with a floor of 1), `1e-15` for exact hat/vee round trips;
//! - analytic Jacobians against central finite differences with step `1e-5`: `1e-8` relative to
//!   `max(1, largest entry)`; the finite-difference error itself stays below about `1e-10`.

use std::f64::consts::PI;

use copa_geom::lie::{se3, so3};
use nalgebra::{
    Isometry3, Matrix3, Matrix4, Matrix6, Point3, Quaternion, Rotation3, SMatrix, SVector,
    Translation3, Unit, UnitQuaternion, Vector3, Vector6,
};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Step of the central finite differences.
const FD_STEP: f64 = 1e-5;
/// Relative tolerance of an analytic Jacobian against finite differences.
const FD_TOL: f64 = 1e-8;
/// Relative tolerance of algebraic identities.
const ID_TOL: f64 = 1e-12;
/// Cases whose rotation angle is within this of `pi` skip finite differences of a logarithm,
/// because a step of `FD_STEP` could cross the half turn, where the logarithm jumps.
const LOG_FD_MARGIN: f64 = 1e-3;
/// Number of seeded random cases.
const RANDOM_CASES: usize = 240;

/// One test case: a tangent vector plus some auxiliary random data.
#[derive(Debug, Clone)]
struct Case {
    name: String,
    /// `(omega, v)`.
    xi: Vector6<f64>,
    /// Another pose, for adjoint and interpolation tests.
    other: Isometry3<f64>,
    /// A point, for point Jacobians.
    point: Point3<f64>,
    /// A direction, for direction Jacobians.
    dir: Vector3<f64>,
}

impl Case {
    fn omega(&self) -> Vector3<f64> {
        self.xi.fixed_rows::<3>(0).into_owned()
    }
    fn angle(&self) -> f64 {
        self.omega().norm()
    }
    /// The rotation angle is `pi` up to rounding, so both signs of the axis are valid logarithms.
    fn at_pi(&self) -> bool {
        (self.angle() - PI).abs() < 1e-12
    }
    /// Far enough from a half turn for finite differences of a logarithm.
    fn log_smooth(&self) -> bool {
        self.angle() < PI - LOG_FD_MARGIN
    }
    fn pose(&self) -> Isometry3<f64> {
        se3::exp(&self.xi)
    }
}

fn unit_vector(rng: &mut Pcg64) -> Vector3<f64> {
    let z: f64 = rng.random_range(-1.0..1.0);
    let phi: f64 = rng.random_range(0.0..2.0 * PI);
    let r = (1.0 - z * z).sqrt();
    Vector3::new(r * phi.cos(), r * phi.sin(), z)
}

fn random_vector(rng: &mut Pcg64, half_width: f64) -> Vector3<f64> {
    Vector3::new(
        rng.random_range(-half_width..half_width),
        rng.random_range(-half_width..half_width),
        rng.random_range(-half_width..half_width),
    )
}

fn random_pose(rng: &mut Pcg64) -> Isometry3<f64> {
    let axis = unit_vector(rng);
    let angle = rng.random_range(0.0..PI);
    Isometry3::from_parts(
        Translation3::from(random_vector(rng, 2.0)),
        UnitQuaternion::from_axis_angle(&Unit::new_unchecked(axis), angle),
    )
}

fn stack(w: &Vector3<f64>, v: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(w.x, w.y, w.z, v.x, v.y, v.z)
}

fn make_case(name: String, w: Vector3<f64>, v: Vector3<f64>, rng: &mut Pcg64) -> Case {
    Case {
        name,
        xi: stack(&w, &v),
        other: random_pose(rng),
        point: Point3::from(random_vector(rng, 3.0)),
        dir: random_vector(rng, 1.5),
    }
}

/// The curated cases followed by the random ones.
fn cases() -> Vec<Case> {
    let mut rng = Pcg64::seed_from_u64(0xC0BA_2024);
    let mut out = Vec::new();

    let axes = [
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        -Vector3::y(),
        Vector3::new(1.0, 1.0, 1.0).normalize(),
        Vector3::new(0.3, -0.5, 0.8).normalize(),
        Vector3::new(-0.7, 0.2, 0.1).normalize(),
    ];
    let angles = [
        0.0,
        1e-9,
        1e-6,
        1e-3,
        0.05,
        0.1 * (1.0 - 1e-9),
        0.1,
        0.3,
        1.0,
        PI / 2.0,
        2.5,
        PI - 1e-3,
        PI - 1e-6,
        PI - 1e-9,
        PI,
    ];
    let translations = [
        Vector3::zeros(),
        Vector3::new(0.3, -0.2, 0.5),
        Vector3::new(-1.5, 2.0, 0.7),
    ];
    for (ia, axis) in axes.iter().enumerate() {
        for &angle in &angles {
            for (it, v) in translations.iter().enumerate() {
                let name = format!("curated axis#{ia} angle={angle:e} t#{it}");
                out.push(make_case(name, axis * angle, *v, &mut rng));
            }
        }
    }
    // Pure translations.
    for (it, v) in translations.iter().enumerate().skip(1) {
        out.push(make_case(
            format!("curated pure translation t#{it}"),
            Vector3::zeros(),
            *v,
            &mut rng,
        ));
    }

    for k in 0..RANDOM_CASES {
        let axis = unit_vector(&mut rng);
        let angle = match k % 6 {
            // Log-uniform small angles, through the series range.
            0 => 10f64.powf(rng.random_range(-10.0..-0.5)),
            // Log-uniform distance below a half turn.
            1 => PI - 10f64.powf(rng.random_range(-10.0..-1.0)),
            _ => rng.random_range(0.0..PI),
        };
        let v = random_vector(&mut rng, 2.0);
        out.push(make_case(
            format!("random #{k} angle={angle:e}"),
            axis * angle,
            v,
            &mut rng,
        ));
    }
    out
}

/// Largest absolute entry.
fn max_abs<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> f64 {
    m.iter().fold(0.0, |acc, x| acc.max(x.abs()))
}

/// Largest absolute entry of `a - b`.
fn max_diff<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
    max_abs(&(a - b))
}

/// Central finite-difference Jacobian of `f` at zero.
fn fd_jacobian<const N: usize, const M: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
) -> SMatrix<f64, M, N> {
    let mut j = SMatrix::<f64, M, N>::zeros();
    for i in 0..N {
        let mut e = SVector::<f64, N>::zeros();
        e[i] = FD_STEP;
        let col = (f(&e) - f(&-e)) / (2.0 * FD_STEP);
        j.set_column(i, &col);
    }
    j
}

/// Checks an analytic Jacobian against finite differences; returns the relative error.
fn check_fd<const R: usize, const C: usize>(
    what: &str,
    case: &Case,
    analytic: &SMatrix<f64, R, C>,
    numeric: &SMatrix<f64, R, C>,
) -> f64 {
    assert!(
        analytic.iter().all(|x| x.is_finite()),
        "{what} [{}]: non-finite analytic Jacobian {analytic}",
        case.name
    );
    let scale = max_abs(analytic).max(1.0);
    let err = max_diff(analytic, numeric) / scale;
    assert!(
        err <= FD_TOL,
        "{what} [{}]: relative error {err:e} > {FD_TOL:e}\nanalytic {analytic}\nnumeric {numeric}",
        case.name
    );
    err
}

fn rot_diff(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    max_diff(a.matrix(), b.matrix())
}

fn iso_diff(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    max_diff(&a.to_homogeneous(), &b.to_homogeneous())
}

fn all_cases_count() -> usize {
    cases().len()
}

#[test]
fn case_set_is_large_and_covers_the_edges() {
    let cs = cases();
    assert!(cs.len() >= 200 + 300, "only {} cases", cs.len());
    assert!(cs.iter().filter(|c| c.at_pi()).count() >= 14);
    assert!(cs.iter().filter(|c| c.angle() == 0.0).count() >= 7);
    assert!(
        cs.iter()
            .filter(|c| c.angle() > 0.0 && c.angle() < 1e-8)
            .count()
            >= 7
    );
    assert!(
        cs.iter()
            .filter(|c| !c.at_pi() && c.angle() > PI - 1e-8)
            .count()
            >= 14
    );
    assert_eq!(
        all_cases_count(),
        cs.len(),
        "case generation is deterministic"
    );
}

// ---------------------------------------------------------------------------------------------
// hat / vee
// ---------------------------------------------------------------------------------------------

#[test]
fn so3_hat_vee_round_trip_and_cross_product() {
    for c in cases() {
        let w = c.omega();
        let k = so3::hat(&w);
        assert_eq!(so3::vee(&k), w, "[{}]", c.name);
        assert_eq!(k.transpose(), -k, "[{}] hat is skew", c.name);
        let x = c.dir;
        let err = (k * x - w.cross(&x)).norm();
        assert!(
            err <= 1e-15 * (1.0 + w.norm() * x.norm()),
            "[{}] {err:e}",
            c.name
        );
    }
    // vee ignores a symmetric component.
    let w = Vector3::new(0.4, -1.0, 2.5);
    let sym = Matrix3::new(1.0, 2.0, 3.0, 2.0, 5.0, 6.0, 3.0, 6.0, 9.0);
    assert!((so3::vee(&(so3::hat(&w) + sym)) - w).norm() < 1e-15);
}

#[test]
fn se3_hat_vee_round_trip() {
    for c in cases() {
        let m = se3::hat(&c.xi);
        assert_eq!(se3::vee(&m), c.xi, "[{}]", c.name);
        assert_eq!(m.row(3).norm(), 0.0, "[{}] bottom row", c.name);
        // The twist matrix acts on homogeneous points as omega x p + v.
        let p = c.point.coords;
        let hp = m * p.push(1.0);
        let expected = c.omega().cross(&p) + c.xi.fixed_rows::<3>(3);
        assert!(
            (hp.fixed_rows::<3>(0) - expected).norm() < 1e-14 * (1.0 + p.norm() * c.xi.norm()),
            "[{}]",
            c.name
        );
    }
}

// ---------------------------------------------------------------------------------------------
// SO(3) exp / log
// ---------------------------------------------------------------------------------------------

#[test]
fn so3_exp_is_a_rotation_and_matches_independent_constructions() {
    for c in cases() {
        let w = c.omega();
        let r = so3::exp(&w);
        let m = r.matrix();
        let ortho = max_diff(&(m.transpose() * m), &Matrix3::identity());
        assert!(ortho < 1e-14, "[{}] orthogonality {ortho:e}", c.name);
        assert!((m.determinant() - 1.0).abs() < 1e-14, "[{}] det", c.name);
        // nalgebra's own axis-angle constructor.
        let reference = Rotation3::new(w);
        let err = rot_diff(&r, &reference);
        assert!(err < 1e-15, "[{}] vs Rotation3::new: {err:e}", c.name);
        // The matrix exponential of hat(w).
        let mexp = so3::hat(&w).exp();
        let err = max_diff(m, &mexp);
        assert!(err < 1e-13, "[{}] vs matrix exp: {err:e}", c.name);
        // The quaternion form.
        let q = so3::exp_quat(&w);
        assert!((q.as_ref().norm() - 1.0).abs() < 1e-15, "[{}] |q|", c.name);
        let err = max_diff(m, q.to_rotation_matrix().matrix());
        assert!(err < 1e-15, "[{}] exp vs exp_quat: {err:e}", c.name);
        // The rotation leaves its axis fixed.
        assert!(
            (r * w - w).norm() <= 1e-15 * w.norm().max(1.0),
            "[{}] axis",
            c.name
        );
    }
}

/// `log(exp(w)) == w`, relative to `|w|` (so tiny angles keep their digits), except at a half
/// turn where `-w` is equally valid.
fn check_so3_log_of_exp(c: &Case, log: Vector3<f64>) {
    let w = c.omega();
    let err = (log - w).norm();
    let ok = err <= ID_TOL * w.norm();
    if c.at_pi() {
        let err_alt = (log + w).norm();
        assert!(
            ok || err_alt <= ID_TOL * w.norm(),
            "[{}] half turn: log {log:?} is neither w nor -w",
            c.name
        );
        assert!((log.norm() - PI).abs() < 1e-14, "[{}] angle", c.name);
    } else {
        assert!(ok, "[{}] |log(exp w) - w| = {err:e}, log {log:?}", c.name);
    }
}

#[test]
fn so3_log_inverts_exp() {
    for c in cases() {
        let w = c.omega();
        check_so3_log_of_exp(&c, so3::log(&so3::exp(&w)));
        check_so3_log_of_exp(&c, so3::log_quat(&so3::exp_quat(&w)));
        // From nalgebra's constructions too, so the test does not rely on our exp alone.
        check_so3_log_of_exp(&c, so3::log(&Rotation3::new(w)));
        check_so3_log_of_exp(&c, so3::log_quat(&UnitQuaternion::new(w)));
    }
}

#[test]
fn so3_exp_inverts_log_and_log_is_in_range() {
    let mut rng = Pcg64::seed_from_u64(7);
    let mut rotations: Vec<Rotation3<f64>> = cases().iter().map(|c| so3::exp(&c.omega())).collect();
    for _ in 0..100 {
        rotations.push(random_pose(&mut rng).rotation.to_rotation_matrix());
    }
    for r in rotations {
        let w = so3::log(&r);
        assert!(w.norm() <= PI + 1e-15, "angle {} out of range", w.norm());
        let err = rot_diff(&so3::exp(&w), &r);
        assert!(err < 1e-14, "exp(log R) != R: {err:e}");
        let q = UnitQuaternion::from_rotation_matrix(&r);
        let wq = so3::log_quat(&q);
        assert!(wq.norm() <= PI + 1e-15);
        // The quaternion and matrix logarithms agree (up to the sign at a half turn).
        if (w.norm() - PI).abs() > 1e-12 {
            assert!((wq - w).norm() < 1e-12, "log_quat {wq:?} vs log {w:?}");
        }
        // -q is the same rotation.
        let neg = UnitQuaternion::new_unchecked(-q.into_inner());
        assert!((so3::log_quat(&neg) - wq).norm() < 1e-15);
    }
}

#[test]
fn so3_log_of_inverse_is_negated() {
    for c in cases() {
        let w = c.omega();
        let r = so3::exp(&w);
        let a = so3::log(&r);
        let b = so3::log(&r.inverse());
        let err = (a + b).norm();
        if c.at_pi() {
            // log(R^T) is +-log(R); both are half turns about the same axis.
            assert!(err < 1e-12 || (a - b).norm() < 1e-12, "[{}]", c.name);
        } else {
            assert!(err <= ID_TOL * w.norm(), "[{}] {err:e}", c.name);
        }
        // The quaternion logarithm is exactly odd, even at a half turn.
        let q = so3::exp_quat(&w);
        assert_eq!(
            so3::log_quat(&q.inverse()),
            -so3::log_quat(&q),
            "[{}]",
            c.name
        );
    }
}

/// Small rotations keep full relative precision through the series hand-overs of both
/// logarithms (the quaternion one switches at a half-angle sine of `1e-6`).
#[test]
fn so3_log_of_small_rotations_is_relatively_exact() {
    let mut rng = Pcg64::seed_from_u64(5);
    for k in 0..400 {
        let angle = 10f64.powf(-9.0 + 8.0 * k as f64 / 400.0);
        let w = unit_vector(&mut rng) * angle;
        let err_q = (so3::log_quat(&UnitQuaternion::new(w)) - w).norm() / angle;
        assert!(
            err_q < 1e-15,
            "log_quat at angle {angle:e}: relative error {err_q:e}"
        );
        let err_m = (so3::log(&Rotation3::new(w)) - w).norm() / angle;
        assert!(
            err_m < 1e-15,
            "log at angle {angle:e}: relative error {err_m:e}"
        );
    }
}

/// Half turns built directly as `2 n n^T - I` (exactly symmetric, no antisymmetric part) and
/// as quaternions with a zero scalar part.
#[test]
fn so3_log_of_exact_half_turns() {
    let axes = [
        Vector3::x(),
        Vector3::y(),
        Vector3::z(),
        Vector3::new(1.0, 1.0, 1.0).normalize(),
        Vector3::new(0.3, -0.5, 0.8).normalize(),
        Vector3::new(-0.7, 0.2, 0.1).normalize(),
        Vector3::new(1.0, -1.0, 0.0).normalize(),
        Vector3::new(1e-9, 1.0, -1e-9).normalize(),
    ];
    for n in axes {
        let r = Rotation3::from_matrix_unchecked(n * n.transpose() * 2.0 - Matrix3::identity());
        let w = so3::log(&r);
        assert!(
            (w.norm() - PI).abs() < 1e-15,
            "axis {n:?}: angle {}",
            w.norm()
        );
        let axis = w / PI;
        assert!(
            (axis - n).norm() < 1e-15 || (axis + n).norm() < 1e-15,
            "axis {n:?}: got {axis:?}"
        );
        assert!(rot_diff(&so3::exp(&w), &r) < 1e-15);

        let q = UnitQuaternion::new_unchecked(Quaternion::new(0.0, n.x, n.y, n.z));
        let wq = so3::log_quat(&q);
        assert!((wq - n * PI).norm() < 1e-15, "quat axis {n:?}: got {wq:?}");
    }
}

/// Just below a half turn the sign must follow the (tiny) antisymmetric part.
#[test]
fn so3_log_just_below_half_turn_keeps_the_axis_sign() {
    let mut rng = Pcg64::seed_from_u64(99);
    for k in 0..200 {
        let n = unit_vector(&mut rng);
        let gap = [1e-9, 1e-8, 1e-7, 1e-6, 1e-4][k % 5];
        let angle = PI - gap;
        let r = Rotation3::from_axis_angle(&Unit::new_unchecked(n), angle);
        let w = so3::log(&r);
        let err = (w - n * angle).norm();
        assert!(err < 1e-13, "gap {gap:e}, axis {n:?}: error {err:e}");
        assert!(
            (w.norm() - angle).abs() < 1e-14,
            "gap {gap:e}: angle {}",
            w.norm()
        );
    }
}

// ---------------------------------------------------------------------------------------------
// SE(3) exp / log
// ---------------------------------------------------------------------------------------------

#[test]
fn se3_exp_matches_the_matrix_exponential() {
    for c in cases() {
        let t = c.pose();
        let mexp: Matrix4<f64> = se3::hat(&c.xi).exp();
        let err = max_diff(&t.to_homogeneous(), &mexp);
        assert!(err < 1e-13 * (1.0 + c.xi.norm()), "[{}] {err:e}", c.name);
    }
}

/// The other logarithm of a half turn: `(-omega, J_l(-omega)^-1 t)`.
fn se3_alt_log(c: &Case) -> Vector6<f64> {
    let w = -c.omega();
    let t = c.pose().translation.vector;
    stack(&w, &(so3::left_jacobian_inv(&w) * t))
}

#[test]
fn se3_log_inverts_exp() {
    for c in cases() {
        let l = se3::log(&c.pose());
        let tol = ID_TOL * c.xi.norm();
        let err = (l - c.xi).norm();
        if c.at_pi() {
            let err_alt = (l - se3_alt_log(&c)).norm();
            assert!(
                err <= tol || err_alt <= tol,
                "[{}] half turn: {l:?}",
                c.name
            );
        } else {
            assert!(err <= tol, "[{}] |log(exp xi) - xi| = {err:e}", c.name);
        }
    }
}

#[test]
fn se3_exp_inverts_log() {
    let mut rng = Pcg64::seed_from_u64(11);
    let mut poses: Vec<Isometry3<f64>> = cases().iter().map(Case::pose).collect();
    poses.extend(cases().iter().map(|c| c.other));
    for _ in 0..100 {
        poses.push(random_pose(&mut rng));
    }
    for t in poses {
        let xi = se3::log(&t);
        assert!(xi.fixed_rows::<3>(0).norm() <= PI + 1e-15);
        let err = iso_diff(&se3::exp(&xi), &t);
        assert!(
            err < 1e-14 * (1.0 + t.translation.vector.norm()),
            "{err:e} for {t}"
        );
    }
}

#[test]
fn se3_log_of_inverse_is_negated() {
    for c in cases() {
        for t in [c.pose(), c.other] {
            let a = se3::log(&t);
            let b = se3::log(&t.inverse());
            let err = (a + b).norm();
            assert!(err <= ID_TOL * a.norm().max(1.0), "[{}] {err:e}", c.name);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Adjoint
// ---------------------------------------------------------------------------------------------

#[test]
fn adjoint_conjugates_exponentials() {
    for c in cases() {
        let t = c.other;
        let ad = se3::adjoint(&t);
        let lhs = t * se3::exp(&c.xi) * t.inverse();
        let rhs = se3::exp(&(ad * c.xi));
        let scale = 1.0 + c.xi.norm() + t.translation.vector.norm();
        let err = iso_diff(&lhs, &rhs);
        assert!(err < ID_TOL * scale * scale, "[{}] {err:e}", c.name);

        // Ad is a homomorphism and Ad(T^-1) = Ad(T)^-1.
        let s = c.pose();
        let err = max_diff(&se3::adjoint(&(t * s)), &(ad * se3::adjoint(&s)));
        assert!(err < ID_TOL * scale * scale, "[{}] {err:e}", c.name);
        let err = max_diff(&(se3::adjoint(&t.inverse()) * ad), &Matrix6::identity());
        assert!(err < ID_TOL * scale * scale, "[{}] {err:e}", c.name);
        // Its linearisation: Ad_T (hat xi) = T hat(xi) T^-1.
        let h = t.to_homogeneous() * se3::hat(&c.xi) * t.inverse().to_homogeneous();
        let err = (se3::vee(&h) - ad * c.xi).norm();
        assert!(err < ID_TOL * scale * scale, "[{}] {err:e}", c.name);
    }
}

// ---------------------------------------------------------------------------------------------
// Jacobians against finite differences
// ---------------------------------------------------------------------------------------------

/// The worst relative error seen, printed with `--nocapture` to show the margin.
fn report(what: &str, worst: f64) {
    eprintln!("{what}: worst relative error {worst:e} (tolerance {FD_TOL:e})");
}

#[test]
fn so3_left_and_right_jacobians_match_finite_differences() {
    let (mut worst_l, mut worst_r) = (0.0f64, 0.0f64);
    for c in cases() {
        let w = c.omega();
        let r = so3::exp(&w);
        // exp(w + d) exp(w)^-1 = exp(J_l d).
        let fd_l = fd_jacobian(|d: &Vector3<f64>| so3::log(&(so3::exp(&(w + d)) * r.inverse())));
        worst_l = worst_l.max(check_fd("so3 J_l", &c, &so3::left_jacobian(&w), &fd_l));
        // exp(w)^-1 exp(w + d) = exp(J_r d).
        let fd_r = fd_jacobian(|d: &Vector3<f64>| so3::log(&(r.inverse() * so3::exp(&(w + d)))));
        worst_r = worst_r.max(check_fd("so3 J_r", &c, &so3::right_jacobian(&w), &fd_r));
    }
    report("so3 J_l", worst_l);
    report("so3 J_r", worst_r);
}

#[test]
fn so3_inverse_jacobians_match_finite_differences() {
    let (mut worst_l, mut worst_r, mut n) = (0.0f64, 0.0f64, 0);
    for c in cases().into_iter().filter(Case::log_smooth) {
        let w = c.omega();
        let r = so3::exp(&w);
        let fd_l = fd_jacobian(|d: &Vector3<f64>| so3::log(&(so3::exp(d) * r)));
        worst_l = worst_l.max(check_fd(
            "so3 J_l^-1",
            &c,
            &so3::left_jacobian_inv(&w),
            &fd_l,
        ));
        let fd_r = fd_jacobian(|d: &Vector3<f64>| so3::log(&(r * so3::exp(d))));
        worst_r = worst_r.max(check_fd(
            "so3 J_r^-1",
            &c,
            &so3::right_jacobian_inv(&w),
            &fd_r,
        ));
        n += 1;
    }
    assert!(n >= 300, "only {n} cases away from a half turn");
    report("so3 J_l^-1", worst_l);
    report("so3 J_r^-1", worst_r);
}

#[test]
fn so3_jacobian_identities() {
    for c in cases() {
        let w = c.omega();
        let scale = 1.0 + w.norm();
        let (jl, jli) = (so3::left_jacobian(&w), so3::left_jacobian_inv(&w));
        let (jr, jri) = (so3::right_jacobian(&w), so3::right_jacobian_inv(&w));
        let eye = Matrix3::identity();
        for (what, m) in [
            ("J_l J_l^-1", jl * jli),
            ("J_l^-1 J_l", jli * jl),
            ("J_r J_r^-1", jr * jri),
            ("J_r^-1 J_r", jri * jr),
        ] {
            let err = max_diff(&m, &eye);
            assert!(err < ID_TOL * scale, "[{}] {what}: {err:e}", c.name);
        }
        assert!(
            max_diff(&jr, &jl.transpose()) < 1e-15,
            "[{}] J_r = J_l^T",
            c.name
        );
        // J_l = R J_r.
        let err = max_diff(&jl, &(so3::exp(&w).matrix() * jr));
        assert!(err < ID_TOL * scale, "[{}] J_l = R J_r: {err:e}", c.name);
    }
}

#[test]
fn se3_left_and_right_jacobians_match_finite_differences() {
    let (mut worst_l, mut worst_r) = (0.0f64, 0.0f64);
    for c in cases() {
        let t = c.pose();
        let ti = t.inverse();
        let xi = c.xi;
        let fd_l = fd_jacobian(|d: &Vector6<f64>| se3::log(&(se3::exp(&(xi + d)) * ti)));
        worst_l = worst_l.max(check_fd("se3 J_l", &c, &se3::left_jacobian(&xi), &fd_l));
        let fd_r = fd_jacobian(|d: &Vector6<f64>| se3::log(&(ti * se3::exp(&(xi + d)))));
        worst_r = worst_r.max(check_fd("se3 J_r", &c, &se3::right_jacobian(&xi), &fd_r));
    }
    report("se3 J_l", worst_l);
    report("se3 J_r", worst_r);
}

#[test]
fn se3_inverse_jacobians_match_finite_differences() {
    let (mut worst_l, mut worst_r, mut n) = (0.0f64, 0.0f64, 0);
    for c in cases().into_iter().filter(Case::log_smooth) {
        let t = c.pose();
        let xi = c.xi;
        let fd_l = fd_jacobian(|d: &Vector6<f64>| se3::log(&(se3::exp(d) * t)));
        worst_l = worst_l.max(check_fd(
            "se3 J_l^-1",
            &c,
            &se3::left_jacobian_inv(&xi),
            &fd_l,
        ));
        let fd_r = fd_jacobian(|d: &Vector6<f64>| se3::log(&(t * se3::exp(d))));
        worst_r = worst_r.max(check_fd(
            "se3 J_r^-1",
            &c,
            &se3::right_jacobian_inv(&xi),
            &fd_r,
        ));
        n += 1;
    }
    assert!(n >= 300, "only {n} cases away from a half turn");
    report("se3 J_l^-1", worst_l);
    report("se3 J_r^-1", worst_r);
}

#[test]
fn se3_jacobian_identities() {
    for c in cases() {
        let xi = c.xi;
        let scale = (1.0 + xi.norm()).powi(2);
        let (jl, jli) = (se3::left_jacobian(&xi), se3::left_jacobian_inv(&xi));
        let (jr, jri) = (se3::right_jacobian(&xi), se3::right_jacobian_inv(&xi));
        let eye = Matrix6::identity();
        for (what, m) in [
            ("J_l J_l^-1", jl * jli),
            ("J_l^-1 J_l", jli * jl),
            ("J_r J_r^-1", jr * jri),
            ("J_r^-1 J_r", jri * jr),
        ] {
            let err = max_diff(&m, &eye);
            assert!(err < ID_TOL * scale, "[{}] {what}: {err:e}", c.name);
        }
        // J_l = Ad_{exp xi} J_r.
        let err = max_diff(&jl, &(se3::adjoint(&c.pose()) * jr));
        assert!(err < ID_TOL * scale, "[{}] J_l = Ad J_r: {err:e}", c.name);
        // J_l(xi) xi = xi (the generator commutes with itself).
        let err = (jl * xi - xi).norm();
        assert!(err < ID_TOL * scale, "[{}] J_l xi = xi: {err:e}", c.name);
        // The rotation blocks are the SO(3) Jacobians and the upper-right block is zero.
        let w = c.omega();
        assert!(
            max_diff(
                &jl.fixed_view::<3, 3>(0, 0).into_owned(),
                &so3::left_jacobian(&w)
            ) == 0.0
        );
        assert!(max_abs(&jl.fixed_view::<3, 3>(0, 3).into_owned()) == 0.0);
    }
}

#[test]
fn point_and_direction_jacobians_match_finite_differences() {
    let (mut worst_p, mut worst_d) = (0.0f64, 0.0f64);
    for c in cases() {
        for t in [c.pose(), c.other] {
            let p = c.point;
            let fd_p = fd_jacobian(|d: &Vector6<f64>| (se3::exp(d) * t * p).coords);
            worst_p = worst_p.max(check_fd("point", &c, &se3::point_jacobian(&t, &p), &fd_p));
            let dir = c.dir;
            let fd_d = fd_jacobian(|d: &Vector6<f64>| se3::exp(d) * t * dir);
            worst_d = worst_d.max(check_fd(
                "direction",
                &c,
                &se3::direction_jacobian(&t, &dir),
                &fd_d,
            ));
        }
    }
    report("point", worst_p);
    report("direction", worst_d);
}

#[test]
fn log_jacobian_matches_finite_differences() {
    let mut worst = 0.0f64;
    let mut n = 0;
    for c in cases() {
        let mut poses = vec![c.other];
        if c.log_smooth() {
            poses.push(c.pose());
        }
        for t in poses {
            let fd = fd_jacobian(|d: &Vector6<f64>| se3::log(&(se3::exp(d) * t)));
            worst = worst.max(check_fd("log", &c, &se3::log_jacobian(&t), &fd));
            n += 1;
        }
    }
    assert!(n >= 600, "only {n} poses");
    report("log", worst);
}

// ---------------------------------------------------------------------------------------------
// Interpolation and distance
// ---------------------------------------------------------------------------------------------

#[test]
fn interpolation_follows_the_screw_geodesic() {
    for c in cases() {
        let (a, b) = (c.other, c.other * c.pose());
        let scale = 1.0 + c.xi.norm() + a.translation.vector.norm();
        assert!(
            iso_diff(&se3::interpolate(&a, &b, 0.0), &a) < 1e-15 * scale,
            "[{}]",
            c.name
        );
        let err = iso_diff(&se3::interpolate(&a, &b, 1.0), &b);
        assert!(err < ID_TOL * scale, "[{}] s = 1: {err:e}", c.name);
        if c.at_pi() {
            continue;
        }
        let d = se3::log(&(a.inverse() * b));
        let angle_ab = d.fixed_rows::<3>(0).norm();
        for s in [0.25f64, 0.5, 0.8, -0.3, 1.5] {
            if s.abs() * angle_ab > PI - LOG_FD_MARGIN {
                // Extrapolated past a half turn: the logarithm below would wrap.
                continue;
            }
            let m = se3::interpolate(&a, &b, s);
            // Constant twist: the relative motion from a is s times the full one.
            let err = (se3::log(&(a.inverse() * m)) - d * s).norm();
            assert!(err < ID_TOL * scale, "[{}] s = {s}: {err:e}", c.name);
            // The same curve written with the right-invariant form.
            let other = se3::exp(&(se3::log(&(b * a.inverse())) * s)) * a;
            let err = iso_diff(&m, &other);
            assert!(
                err < ID_TOL * scale * scale,
                "[{}] s = {s}: {err:e}",
                c.name
            );
            // The rotation angle grows linearly.
            if (0.0..=1.0).contains(&s) {
                let (angle, _) = se3::distance(&a, &m);
                let total = se3::distance(&a, &b).0;
                assert!((angle - s * total).abs() < 1e-12, "[{}] s = {s}", c.name);
            }
        }
        // The midpoint is equidistant from both ends.
        let m = se3::interpolate(&a, &b, 0.5);
        let err = (se3::log(&(a.inverse() * m)) - se3::log(&(m.inverse() * b))).norm();
        assert!(err < ID_TOL * scale, "[{}] midpoint: {err:e}", c.name);
    }
}

#[test]
fn distance_measures_angle_and_translation() {
    let a = Isometry3::from_parts(
        Translation3::new(1.0, 2.0, 3.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.2),
    );
    let b = Isometry3::from_parts(
        Translation3::new(4.0, 6.0, 3.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5),
    );
    let (angle, dist) = se3::distance(&a, &b);
    assert!((angle - 0.3).abs() < 1e-15, "{angle}");
    assert!((dist - 5.0).abs() < 1e-15, "{dist}");
    for c in cases() {
        let (a, b) = (c.other, c.pose());
        let (angle, dist) = se3::distance(&a, &b);
        let (angle2, dist2) = se3::distance(&b, &a);
        assert!(
            (angle - angle2).abs() < 1e-14 && (dist - dist2).abs() < 1e-15,
            "[{}]",
            c.name
        );
        assert!((0.0..=PI).contains(&angle), "[{}] {angle}", c.name);
        let (zero_a, zero_d) = se3::distance(&a, &a);
        assert!(zero_a < 1e-15 && zero_d == 0.0, "[{}]", c.name);
        // Distance from the identity: the angle of the case and its translation.
        let (angle, dist) = se3::distance(&Isometry3::identity(), &b);
        let expected = if c.at_pi() { PI } else { c.angle() };
        assert!(
            (angle - expected).abs() < 1e-12 * expected.max(1e-3),
            "[{}] {angle}",
            c.name
        );
        assert!(
            (dist - b.translation.vector.norm()).abs() < 1e-15,
            "[{}]",
            c.name
        );
    }
}
