//! A serial kinematic chain between two links: forward kinematics and the geometric Jacobian.
//!
//! Every pose is expressed in the chain's **base link frame**. Internally each moving joint is
//! re-expressed so that it rotates about (or slides along) its own z axis: the rotation taking z to
//! the joint axis is folded into the fixed transform before the joint, and its inverse into the one
//! after. The fixed transforms between moving joints (joint origins and fixed joints) are composed
//! once, when the chain is built, and each is stored in the cheapest form that is exact for it: a
//! rotation that is a signed permutation of the axes (joint frames turned by quarter turns, as in
//! every DH-style description) picks and negates columns instead of multiplying, and a translation
//! along one axis costs one scaled column. A rotation about z at the end of the chain (the Panda's
//! hand is turned by -45 degrees) is folded into the last revolute joint's angle.
//!
//! Frames are 3 x 4 affine transforms (rotation columns and translation) held in plain arrays. All
//! sines and cosines of a call are computed together up front ([`crate::trig`], eight lanes at a
//! time) before the chain product, whose per-joint work for a z rotation is one mix of two columns.
//! Nothing allocates and nothing locks.

use nalgebra::{
    Isometry3, IsometryMatrix3, Matrix3, Matrix6, Matrix6xX, Rotation3, Translation3, Vector3,
};

use crate::error::{Result, RobotError};
use crate::model::{JointKind, Robot};
use crate::trig::{LANES, sin_cos, sin_cos_lanes};

/// A rigid transform as a rotation matrix and a translation (`x -> r x + t`), for building chains.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    r: Matrix3<f64>,
    t: Vector3<f64>,
}

impl Frame {
    const IDENTITY: Self = Self {
        r: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        t: Vector3::new(0.0, 0.0, 0.0),
    };

    fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Self {
            r: iso.rotation.to_rotation_matrix().into_inner(),
            t: iso.translation.vector,
        }
    }

    fn then(&self, other: &Self) -> Self {
        Self {
            r: self.r * other.r,
            t: self.t + self.r * other.t,
        }
    }
}

type Col = [f64; 3];

/// The hot-path frame: rotation columns `r[0..3]` and translation `t` (`x -> R x + t`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Affine {
    r: [Col; 3],
    t: Col,
}

impl Affine {
    const IDENTITY: Self = Self {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    fn from_frame(f: &Frame) -> Self {
        let c = |j: usize| [f.r[(0, j)], f.r[(1, j)], f.r[(2, j)]];
        Self {
            r: [c(0), c(1), c(2)],
            t: [f.t.x, f.t.y, f.t.z],
        }
    }

    fn rotation(&self) -> Matrix3<f64> {
        let r = &self.r;
        Matrix3::new(
            r[0][0], r[1][0], r[2][0], r[0][1], r[1][1], r[2][1], r[0][2], r[1][2], r[2][2],
        )
    }

    fn translation(&self) -> Vector3<f64> {
        Vector3::new(self.t[0], self.t[1], self.t[2])
    }

    fn to_isometry_matrix(self) -> IsometryMatrix3<f64> {
        IsometryMatrix3::from_parts(
            Translation3::from(self.translation()),
            Rotation3::from_matrix_unchecked(self.rotation()),
        )
    }
}

/// `a * s + b * t`, column by column.
#[inline(always)]
fn mix(a: &Col, s: f64, b: &Col, t: f64) -> Col {
    [
        a[0] * s + b[0] * t,
        a[1] * s + b[1] * t,
        a[2] * s + b[2] * t,
    ]
}

/// `a + b * s`.
#[inline(always)]
fn add_scaled(a: &Col, b: &Col, s: f64) -> Col {
    [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s]
}

/// A fixed rotation, stored as cheaply as is exact.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Turn {
    /// No rotation.
    Identity,
    /// A signed permutation: column `j` of the rotation is `signs[j] * e_{cols[j]}`, with `cols`
    /// given by `order`.
    Perm { order: Order, signs: [f64; 3] },
    /// Any rotation, by columns.
    General([Col; 3]),
}

/// The six orders of three columns; each is its own code path so that the columns are picked by
/// constant indices (kept in registers) rather than by indices read from memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Order {
    Xyz,
    Xzy,
    Yxz,
    Yzx,
    Zxy,
    Zyx,
}

impl Order {
    fn of(cols: [usize; 3]) -> Option<Self> {
        Some(match cols {
            [0, 1, 2] => Self::Xyz,
            [0, 2, 1] => Self::Xzy,
            [1, 0, 2] => Self::Yxz,
            [1, 2, 0] => Self::Yzx,
            [2, 0, 1] => Self::Zxy,
            [2, 1, 0] => Self::Zyx,
            _ => return None,
        })
    }
}

/// Columns `A`, `B`, `C` of `r`, signed and mixed: the rotation columns of `r * P * Rz` for the
/// signed permutation `P` with column order `(A, B, C)`, given the signed sines and cosines.
#[inline(always)]
fn perm_rz<const A: usize, const B: usize, const C: usize>(
    r: &[Col; 3],
    (c0, s0, c1, s1, z2): (f64, f64, f64, f64, f64),
) -> [Col; 3] {
    let (a, b, z) = (&r[A], &r[B], &r[C]);
    [
        mix(a, c0, b, s1),
        mix(b, c1, a, -s0),
        [z[0] * z2, z[1] * z2, z[2] * z2],
    ]
}

/// A fixed translation (in the frame before the fixed rotation), stored as cheaply as is exact.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shift {
    /// No translation.
    Zero,
    /// Along one axis: `(axis, length)`.
    Axis(usize, f64),
    /// Any translation.
    General(Col),
}

/// A fixed transform: `shift`, then `turn`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Fixed {
    turn: Turn,
    shift: Shift,
}

impl Fixed {
    fn new(frame: &Frame) -> Self {
        // Entries within 1e-14 of 0 or +-1 are exactly that (a quarter turn read from text).
        let mut r = frame.r;
        for x in r.iter_mut() {
            if x.abs() < 1e-14 {
                *x = 0.0;
            } else if (x.abs() - 1.0).abs() < 1e-14 {
                *x = x.signum();
            }
        }
        let mut cols = [0usize; 3];
        let mut signs = [0.0f64; 3];
        let mut is_perm = true;
        for j in 0..3 {
            let col = r.column(j);
            let nonzero: Vec<usize> = (0..3).filter(|&i| col[i] != 0.0).collect();
            if nonzero.len() == 1 && col[nonzero[0]].abs() == 1.0 {
                cols[j] = nonzero[0];
                signs[j] = col[nonzero[0]];
            } else {
                is_perm = false;
            }
        }
        let order = if is_perm { Order::of(cols) } else { None };
        let turn = match order {
            None => Turn::General(Affine::from_frame(frame).r),
            Some(Order::Xyz) if signs == [1.0; 3] => Turn::Identity,
            Some(order) => Turn::Perm { order, signs },
        };
        Self {
            turn,
            shift: Self::shift_of(&frame.t),
        }
    }

    fn shift_of(t: &Vector3<f64>) -> Shift {
        let nonzero: Vec<usize> = (0..3).filter(|&i| t[i] != 0.0).collect();
        match nonzero[..] {
            [] => Shift::Zero,
            [k] => Shift::Axis(k, t[k]),
            _ => Shift::General([t.x, t.y, t.z]),
        }
    }

    /// `f <- f * (translation by shift)`.
    #[inline(always)]
    fn shift(&self, f: &mut Affine) {
        match self.shift {
            Shift::Zero => {}
            // Constant indices keep the columns in registers.
            Shift::Axis(0, d) => f.t = add_scaled(&f.t, &f.r[0], d),
            Shift::Axis(1, d) => f.t = add_scaled(&f.t, &f.r[1], d),
            Shift::Axis(_, d) => f.t = add_scaled(&f.t, &f.r[2], d),
            Shift::General(v) => {
                let r = &f.r;
                f.t = [
                    f.t[0] + r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
                    f.t[1] + r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
                    f.t[2] + r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
                ];
            }
        }
    }

    /// The rotation columns of `f * turn * Rz(angle)`, given `(sin, cos)` of the angle.
    #[inline(always)]
    fn turn_rz(&self, f: &mut Affine, s: f64, c: f64) {
        let r = f.r;
        let (a, b, z) = match self.turn {
            Turn::Identity => (r[0], r[1], r[2]),
            Turn::Perm { order, signs } => {
                // Signs folded into the sine and cosine: one mix per column.
                let k = (
                    c * signs[0],
                    s * signs[0],
                    c * signs[1],
                    s * signs[1],
                    signs[2],
                );
                f.r = match order {
                    Order::Xyz => perm_rz::<0, 1, 2>(&r, k),
                    Order::Xzy => perm_rz::<0, 2, 1>(&r, k),
                    Order::Yxz => perm_rz::<1, 0, 2>(&r, k),
                    Order::Yzx => perm_rz::<1, 2, 0>(&r, k),
                    Order::Zxy => perm_rz::<2, 0, 1>(&r, k),
                    Order::Zyx => perm_rz::<2, 1, 0>(&r, k),
                };
                return;
            }
            Turn::General(m) => {
                let col = |j: usize| -> Col {
                    let v = m[j];
                    [
                        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
                        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
                        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
                    ]
                };
                (col(0), col(1), col(2))
            }
        };
        f.r = [mix(&a, c, &b, s), mix(&b, c, &a, -s), z];
    }

    /// `f <- f * self`.
    #[inline(always)]
    fn apply(&self, f: &mut Affine) {
        self.shift(f);
        if self.turn != Turn::Identity {
            self.turn_rz(f, 0.0, 1.0);
        }
    }
}

/// How a chain joint moves, in its z-aligned frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Motion {
    /// Rotation about z.
    Rotate,
    /// Translation along z.
    Slide,
}

/// One moving joint of the chain.
#[derive(Debug, Clone, PartialEq)]
struct Segment {
    /// From the previous z-aligned joint frame (or the base) to this joint's z-aligned frame.
    pre: Fixed,
    motion: Motion,
    /// Which chain variable drives it, with `value = multiplier * q[var] + offset`.
    var: usize,
    multiplier: f64,
    offset: f64,
}

impl Segment {
    /// The joint's value (angle or length) at `q`.
    #[inline(always)]
    fn value(&self, q: &[f64]) -> f64 {
        self.multiplier * q[self.var] + self.offset
    }

    /// `f <- f * pre * motion`, with `(s, c)` the sine and cosine of a revolute joint's angle (and
    /// `value` the length of a prismatic one).
    #[inline(always)]
    fn advance(&self, f: &mut Affine, s: f64, c: f64, value: f64) {
        self.pre.shift(f);
        match self.motion {
            Motion::Rotate => self.pre.turn_rz(f, s, c),
            Motion::Slide => {
                if self.pre.turn != Turn::Identity {
                    self.pre.turn_rz(f, 0.0, 1.0);
                }
                f.t = add_scaled(&f.t, &f.r[2], value);
            }
        }
    }
}

/// A link frame along the chain: `after` segments have been applied, then `offset`.
#[derive(Debug, Clone, PartialEq)]
struct LinkFrame {
    link: usize,
    after: usize,
    offset: Frame,
}

/// A serial chain from a base link to a tip link of a [`Robot`], with one variable per active
/// (moving, non-mimic) joint on the path; mimic joints on the path follow their target, which must
/// be on the path too.
///
/// Poses are in the base link frame; the Jacobian's rows are `(omega, v)`: the angular velocity of
/// the tip and the linear velocity of the tip frame's origin, both in the base frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    robot_name: String,
    base: String,
    tip: String,
    segments: Vec<Segment>,
    /// From the last z-aligned joint frame to the tip, once `tip_phase` is folded in.
    tip_offset: Fixed,
    /// A rotation about z of the tip offset, moved onto the last (revolute) joint's angle in the
    /// tip computations.
    tip_phase: f64,
    /// Whether segment `k` is driven by variable `k` alone with multiplier 1 (no mimic joint), so
    /// that each Jacobian column comes from one segment.
    one_to_one: bool,
    links: Vec<LinkFrame>,
    link_names: Vec<String>,
    joint_names: Vec<String>,
    /// Index into [`Robot::joints`] of each variable.
    joint_indices: Vec<usize>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    velocity: Vec<f64>,
    continuous: Vec<bool>,
}

/// Chains with at most this many moving joints keep their sines and joint frames on the stack.
const STACK_SEGMENTS: usize = 2 * LANES;

/// The rotation taking z onto `axis`.
fn z_to(axis: &Vector3<f64>) -> Matrix3<f64> {
    let z = Vector3::z();
    Rotation3::rotation_between(&z, axis)
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI))
        .into_inner()
}

/// The angle of `r` when it is a rotation about z (to 1e-14), else `None`.
fn z_angle(r: &Matrix3<f64>) -> Option<f64> {
    let off_axis = [r[(0, 2)], r[(1, 2)], r[(2, 0)], r[(2, 1)]];
    (off_axis.iter().all(|x| x.abs() < 1e-14) && (r[(2, 2)] - 1.0).abs() < 1e-14)
        .then(|| r[(1, 0)].atan2(r[(0, 0)]))
}

/// Splits the tail transform `tail` after a revolute joint into a phase about z and the rest.
fn fold_tail(tail: &Frame, last_rotates: bool) -> (Fixed, f64) {
    let fixed = Fixed::new(tail);
    if !last_rotates || !matches!(fixed.turn, Turn::General(_)) {
        return (fixed, 0.0);
    }
    let Some(phase) = z_angle(&tail.r) else {
        return (fixed, 0.0);
    };
    // tail = Rz(phase) * (identity, Rz(-phase) t).
    let back = Rotation3::from_axis_angle(&Vector3::z_axis(), -phase).into_inner();
    let rest = Frame {
        r: Matrix3::identity(),
        t: back * tail.t,
    };
    (Fixed::new(&rest), phase)
}

impl Chain {
    /// The chain of `robot` from link `base` to link `tip`.
    ///
    /// # Errors
    /// [`RobotError::UnknownLink`] for a name the robot lacks, [`RobotError::NotAChain`] when `tip`
    /// is not below `base`, [`RobotError::BadMimic`] when a mimic joint on the path follows a joint
    /// that is not on it.
    pub fn new(robot: &Robot, base: &str, tip: &str) -> Result<Self> {
        let b = robot.link_index(base)?;
        let t = robot.link_index(tip)?;
        let path = robot.path(b, t)?;
        let joints = robot.joints();

        let mut joint_indices = Vec::new();
        for &j in &path {
            if joints[j].is_moving() && joints[j].mimic.is_none() {
                joint_indices.push(j);
            }
        }
        let var_of = |j: usize| joint_indices.iter().position(|&k| k == j);

        let mut segments = Vec::new();
        let mut acc = Frame::IDENTITY;
        let mut links = vec![LinkFrame {
            link: b,
            after: 0,
            offset: Frame::IDENTITY,
        }];
        let mut link_names = vec![robot.links()[b].name.clone()];
        for &j in &path {
            let joint = &joints[j];
            let origin = Frame::from_isometry(&joint.parent_from_joint);
            if joint.is_moving() {
                let (var, multiplier, offset) = match joint.mimic {
                    Some(m) => {
                        let var = var_of(m.target).ok_or_else(|| RobotError::BadMimic {
                            joint: joint.name.clone(),
                            target: joints[m.target].name.clone(),
                            message: format!(
                                "the followed joint is not on the chain {base} -> {tip}"
                            ),
                        })?;
                        (var, m.multiplier, m.offset)
                    }
                    None => (
                        var_of(j).expect("active joints of the path are variables"),
                        1.0,
                        0.0,
                    ),
                };
                let align = Frame {
                    r: z_to(&joint.axis),
                    t: Vector3::zeros(),
                };
                let pre = acc.then(&origin).then(&align);
                segments.push(Segment {
                    pre: Fixed::new(&pre),
                    motion: if joint.kind == JointKind::Prismatic {
                        Motion::Slide
                    } else {
                        Motion::Rotate
                    },
                    var,
                    multiplier,
                    offset,
                });
                acc = Frame {
                    r: align.r.transpose(),
                    t: Vector3::zeros(),
                };
            } else {
                acc = acc.then(&origin);
            }
            links.push(LinkFrame {
                link: joint.child,
                after: segments.len(),
                offset: acc,
            });
            link_names.push(robot.links()[joint.child].name.clone());
        }
        let mut lower = Vec::new();
        let mut upper = Vec::new();
        let mut velocity = Vec::new();
        let mut continuous = Vec::new();
        let mut joint_names = Vec::new();
        for &j in &joint_indices {
            let joint = &joints[j];
            lower.push(joint.limits.lower);
            upper.push(joint.limits.upper);
            velocity.push(joint.limits.velocity);
            continuous.push(joint.kind == JointKind::Continuous);
            joint_names.push(joint.name.clone());
        }
        let last_rotates = segments.last().is_some_and(|s| s.motion == Motion::Rotate);
        let (tip_offset, tip_phase) = fold_tail(&acc, last_rotates);
        let one_to_one = segments.len() == joint_indices.len()
            && segments
                .iter()
                .enumerate()
                .all(|(k, s)| s.var == k && s.multiplier == 1.0);
        Ok(Self {
            robot_name: robot.name().to_owned(),
            base: base.to_owned(),
            tip: tip.to_owned(),
            segments,
            tip_offset,
            tip_phase,
            one_to_one,
            links,
            link_names,
            joint_names,
            joint_indices,
            lower,
            upper,
            velocity,
            continuous,
        })
    }

    /// The robot's name.
    #[must_use]
    pub fn robot_name(&self) -> &str {
        &self.robot_name
    }

    /// The base link's name.
    #[must_use]
    pub fn base(&self) -> &str {
        &self.base
    }

    /// The tip link's name.
    #[must_use]
    pub fn tip(&self) -> &str {
        &self.tip
    }

    /// The number of variables (degrees of freedom).
    #[must_use]
    pub fn dof(&self) -> usize {
        self.joint_names.len()
    }

    /// The names of the variable joints, base first.
    #[must_use]
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    /// Indices into [`Robot::joints`] of the variable joints, base first.
    #[must_use]
    pub fn joint_indices(&self) -> &[usize] {
        &self.joint_indices
    }

    /// Names of the links on the chain, base first (including links behind fixed joints).
    #[must_use]
    pub fn link_names(&self) -> &[String] {
        &self.link_names
    }

    /// Indices into [`Robot::links`] of the links on the chain, in the order of
    /// [`Chain::link_names`].
    #[must_use]
    pub fn link_indices(&self) -> Vec<usize> {
        self.links.iter().map(|l| l.link).collect()
    }

    /// Lower position limits (`-inf` for continuous joints).
    #[must_use]
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper position limits (`+inf` for continuous joints).
    #[must_use]
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Velocity limits (rad/s or m/s).
    #[must_use]
    pub fn velocity_limits(&self) -> &[f64] {
        &self.velocity
    }

    /// Whether each variable is a continuous (unlimited) joint.
    #[must_use]
    pub fn continuous(&self) -> &[bool] {
        &self.continuous
    }

    /// A configuration drawn uniformly within the joint limits from `rng` (a joint without
    /// finite limits within half a turn of its mid value, 0).
    pub fn random_configuration<R: rand::Rng + ?Sized>(&self, rng: &mut R) -> Vec<f64> {
        let mut out = vec![0.0; self.lower.len()];
        crate::sample::configuration(rng, &self.lower, &self.upper, &self.mid_limits(), &mut out);
        out
    }

    /// The middle of every joint's range (0 for continuous joints).
    #[must_use]
    pub fn mid_limits(&self) -> Vec<f64> {
        self.lower
            .iter()
            .zip(&self.upper)
            .map(|(&lo, &hi)| {
                if lo.is_finite() && hi.is_finite() {
                    0.5 * (lo + hi)
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// Whether every value is finite and within its limits.
    #[must_use]
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(self.lower.iter().zip(&self.upper))
                .all(|(&x, (&lo, &hi))| x.is_finite() && x >= lo && x <= hi)
    }

    /// Clamps every value into its limits in place (values of continuous joints are kept).
    pub fn clamp(&self, q: &mut [f64]) {
        for (x, (&lo, &hi)) in q.iter_mut().zip(self.lower.iter().zip(&self.upper)) {
            *x = x.clamp(lo, hi);
        }
    }

    fn check(&self, q: &[f64]) -> Result<()> {
        if q.len() == self.dof() {
            Ok(())
        } else {
            Err(RobotError::WrongDof {
                expected: self.dof(),
                got: q.len(),
            })
        }
    }

    /// Applies every segment in turn, calling `visit(k, frame)` after segment `k`; with
    /// `tip_phase` the last joint's angle includes the folded tip rotation (for tip poses only).
    #[inline(always)]
    fn walk(&self, q: &[f64], tip_phase: bool, mut visit: impl FnMut(usize, &Affine)) -> Affine {
        let n = self.segments.len();
        let phase = if tip_phase { self.tip_phase } else { 0.0 };
        let mut f = Affine::IDENTITY;
        if n <= STACK_SEGMENTS {
            // Every angle first: the sines are independent of each other and of the product.
            let mut x = [[0.0; LANES]; 2];
            let flat = x.as_flattened_mut();
            for (slot, seg) in flat.iter_mut().zip(&self.segments) {
                if seg.motion == Motion::Rotate {
                    *slot = seg.value(q);
                }
            }
            if let Some(last) = n.checked_sub(1) {
                flat[last] += phase;
            }
            let mut s = [[0.0; LANES]; 2];
            let mut c = [[1.0; LANES]; 2];
            sin_cos_lanes(&x[0], &mut s[0], &mut c[0]);
            if n > LANES {
                sin_cos_lanes(&x[1], &mut s[1], &mut c[1]);
            }
            let (s, c) = (s.as_flattened(), c.as_flattened());
            for (k, seg) in self.segments.iter().enumerate() {
                let value = match seg.motion {
                    Motion::Rotate => 0.0,
                    Motion::Slide => seg.value(q),
                };
                seg.advance(&mut f, s[k], c[k], value);
                visit(k, &f);
            }
        } else {
            for (k, seg) in self.segments.iter().enumerate() {
                let mut value = seg.value(q);
                if k + 1 == n {
                    value += phase;
                }
                let (s, c) = match seg.motion {
                    Motion::Rotate => sin_cos(value),
                    Motion::Slide => (0.0, 1.0),
                };
                seg.advance(&mut f, s, c, value);
                visit(k, &f);
            }
        }
        f
    }

    /// Forward kinematics to the tip without the length check (`q.len() == dof` is the caller's
    /// duty).
    #[inline(always)]
    fn fk_affine(&self, q: &[f64]) -> Affine {
        let mut f = self.walk(q, true, |_, _| {});
        self.tip_offset.apply(&mut f);
        f
    }

    /// Forward kinematics without the length check (`q.len() == dof` is the caller's duty).
    #[inline]
    pub(crate) fn fk_frame(&self, q: &[f64]) -> (Matrix3<f64>, Vector3<f64>) {
        let f = self.fk_affine(q);
        (f.rotation(), f.translation())
    }

    /// The tip pose in the base frame, `base_from_tip`, with a rotation matrix.
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `q` has the wrong length.
    #[inline]
    pub fn fk(&self, q: &[f64]) -> Result<IsometryMatrix3<f64>> {
        self.check(q)?;
        Ok(self.fk_affine(q).to_isometry_matrix())
    }

    /// The tip pose in the base frame, `base_from_tip`, as an [`Isometry3`] (unit quaternion).
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `q` has the wrong length.
    pub fn fk_isometry(&self, q: &[f64]) -> Result<Isometry3<f64>> {
        let m = self.fk(q)?;
        Ok(Isometry3::from_parts(
            m.translation,
            nalgebra::UnitQuaternion::from_rotation_matrix(&m.rotation),
        ))
    }

    /// The pose of every link of the chain in the base frame, in the order of
    /// [`Chain::link_names`], written into `out` (which must be at least that long).
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `q` has the wrong length or `out` is too short.
    pub fn link_poses_into(&self, q: &[f64], out: &mut [IsometryMatrix3<f64>]) -> Result<()> {
        self.check(q)?;
        if out.len() < self.links.len() {
            return Err(RobotError::WrongDof {
                expected: self.links.len(),
                got: out.len(),
            });
        }
        let pose = |f: &Affine, offset: &Frame| -> IsometryMatrix3<f64> {
            let frame = Frame {
                r: f.rotation(),
                t: f.translation(),
            }
            .then(offset);
            IsometryMatrix3::from_parts(
                Translation3::from(frame.t),
                Rotation3::from_matrix_unchecked(frame.r),
            )
        };
        let mut next = 0;
        let mut emit = |applied: usize, f: &Affine| {
            while next < self.links.len() && self.links[next].after == applied {
                out[next] = pose(f, &self.links[next].offset);
                next += 1;
            }
        };
        emit(0, &Affine::IDENTITY);
        self.walk(q, false, |k, f| emit(k + 1, f));
        Ok(())
    }

    /// The pose of every link of the chain in the base frame (allocating).
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `q` has the wrong length.
    pub fn link_poses(&self, q: &[f64]) -> Result<Vec<IsometryMatrix3<f64>>> {
        let mut out = vec![IsometryMatrix3::identity(); self.links.len()];
        self.link_poses_into(q, &mut out)?;
        Ok(out)
    }

    /// Adds joint `seg`'s column to `col` (six entries) given its axis `z` and origin `o` and the
    /// tip position `p`.
    #[inline(always)]
    fn add_column(col: &mut [f64], seg: &Segment, z: &Col, o: &Col, p: &Col) {
        let m = seg.multiplier;
        match seg.motion {
            Motion::Rotate => {
                let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
                let v = [
                    z[1] * d[2] - z[2] * d[1],
                    z[2] * d[0] - z[0] * d[2],
                    z[0] * d[1] - z[1] * d[0],
                ];
                for i in 0..3 {
                    col[i] += m * z[i];
                    col[i + 3] += m * v[i];
                }
            }
            Motion::Slide => {
                for i in 0..3 {
                    col[i + 3] += m * z[i];
                }
            }
        }
    }

    /// The geometric Jacobian at the tip without checks; `jac` must be `6 x dof`.
    pub(crate) fn jacobian_frame(
        &self,
        q: &[f64],
        jac: &mut Matrix6xX<f64>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        let data = jac.as_mut_slice();
        if self.one_to_one {
            // Column k holds joint k's axis and origin until the tip is known.
            let mut f = self.walk(q, true, |k, f| {
                let col = &mut data[6 * k..6 * k + 6];
                col[..3].copy_from_slice(&f.r[2]);
                col[3..].copy_from_slice(&f.t);
            });
            self.tip_offset.apply(&mut f);
            let p = f.t;
            for (col, seg) in data.chunks_exact_mut(6).zip(&self.segments) {
                let z = [col[0], col[1], col[2]];
                let o = [col[3], col[4], col[5]];
                col.fill(0.0);
                Self::add_column(col, seg, &z, &o, &p);
            }
            return (f.rotation(), f.translation());
        }
        data.fill(0.0);
        if self.segments.len() <= STACK_SEGMENTS {
            // One pass, keeping the joint axes and origins on the stack.
            let mut axes = [[0.0; 3]; STACK_SEGMENTS];
            let mut origins = [[0.0; 3]; STACK_SEGMENTS];
            let mut f = self.walk(q, true, |k, f| {
                axes[k] = f.r[2];
                origins[k] = f.t;
            });
            self.tip_offset.apply(&mut f);
            for (k, seg) in self.segments.iter().enumerate() {
                let col = &mut data[6 * seg.var..6 * seg.var + 6];
                Self::add_column(col, seg, &axes[k], &origins[k], &f.t);
            }
            return (f.rotation(), f.translation());
        }
        // Long chains: the joint frames are recomputed in a second pass once the tip is known,
        // which keeps this free of scratch storage.
        let tip = self.fk_affine(q);
        self.walk(q, true, |k, f| {
            let seg = &self.segments[k];
            let col = &mut data[6 * seg.var..6 * seg.var + 6];
            Self::add_column(col, seg, &f.r[2], &f.t, &tip.t);
        });
        (tip.rotation(), tip.translation())
    }

    /// The geometric Jacobian of the tip, written into `jac` (resized to `6 x dof` if needed), and
    /// the tip pose. Column `i` is the tip's twist `(omega, v)` per unit velocity of joint `i`, in
    /// the base frame, with `v` the velocity of the tip frame's origin.
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `q` has the wrong length.
    pub fn jacobian_into(
        &self,
        q: &[f64],
        jac: &mut Matrix6xX<f64>,
    ) -> Result<IsometryMatrix3<f64>> {
        self.check(q)?;
        if jac.ncols() != self.dof() {
            *jac = Matrix6xX::zeros(self.dof());
        }
        let (r, t) = self.jacobian_frame(q, jac);
        Ok(IsometryMatrix3::from_parts(
            Translation3::from(t),
            Rotation3::from_matrix_unchecked(r),
        ))
    }

    /// The geometric Jacobian of the tip (allocating); see [`Chain::jacobian_into`].
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `q` has the wrong length.
    pub fn jacobian(&self, q: &[f64]) -> Result<Matrix6xX<f64>> {
        let mut jac = Matrix6xX::zeros(self.dof());
        self.jacobian_into(q, &mut jac)?;
        Ok(jac)
    }

    /// Yoshikawa's manipulability `sqrt(det(J J^T))` of the full 6 x dof Jacobian (0 at a
    /// singularity, and for chains with fewer than six variables).
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `q` has the wrong length.
    pub fn manipulability(&self, q: &[f64]) -> Result<f64> {
        let j = self.jacobian(q)?;
        let jjt: Matrix6<f64> = &j * j.transpose();
        Ok(jjt.determinant().max(0.0).sqrt())
    }
}
