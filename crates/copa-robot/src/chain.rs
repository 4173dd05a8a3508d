//! A serial kinematic chain between two links: forward kinematics and the geometric Jacobian.
//!
//! Every pose is expressed in the chain's **base link frame**. Internally each moving joint is
//! re-expressed so that it rotates about (or slides along) its own z axis: the rotation taking z to
//! the joint axis is folded into the fixed transform before the joint, and its inverse into the one
//! after. The fixed transforms between moving joints (joint origins and fixed joints) are composed
//! once, when the chain is built. Forward kinematics then costs one `sin_cos`, one 3 x 3 product
//! and a column mix per revolute joint, and allocates nothing.

use nalgebra::{
    Isometry3, IsometryMatrix3, Matrix3, Matrix6, Matrix6xX, Rotation3, Translation3, Vector3,
};

use crate::error::{Result, RobotError};
use crate::model::{JointKind, Robot};
use crate::trig::sin_cos;

/// A rigid transform as a rotation matrix and a translation (`x -> r x + t`).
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

    #[inline(always)]
    fn then(&self, other: &Self) -> Self {
        Self {
            r: self.r * other.r,
            t: self.t + self.r * other.t,
        }
    }

    fn to_isometry_matrix(self) -> IsometryMatrix3<f64> {
        IsometryMatrix3::from_parts(
            Translation3::from(self.t),
            Rotation3::from_matrix_unchecked(self.r),
        )
    }
}

/// The fixed transform before a joint, with its rotation stored as a signed permutation when it is
/// one (the common case of joint frames turned by multiples of 90 degrees), which makes applying it
/// free of multiplications.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pre {
    frame: Frame,
    /// For each column `j` of the rotation: `(k, s)` with column `j = s * e_k`.
    perm: Option<[(usize, f64); 3]>,
    /// The translation when it lies along one axis: `(k, length)` (`None` for a general one).
    axis_shift: Option<(usize, f64)>,
}

impl Pre {
    fn new(frame: Frame) -> Self {
        let mut f = frame;
        // Entries within 1e-14 of 0 or +-1 are exactly that (a quarter turn read from text).
        for x in f.r.iter_mut() {
            if x.abs() < 1e-14 {
                *x = 0.0;
            } else if (x.abs() - 1.0).abs() < 1e-14 {
                *x = x.signum();
            }
        }
        let mut perm = [(0usize, 0.0f64); 3];
        let mut is_perm = true;
        for (j, slot) in perm.iter_mut().enumerate() {
            let col = f.r.column(j);
            let nonzero: Vec<usize> = (0..3).filter(|&i| col[i] != 0.0).collect();
            if nonzero.len() == 1 && col[nonzero[0]].abs() == 1.0 {
                *slot = (nonzero[0], col[nonzero[0]]);
            } else {
                is_perm = false;
            }
        }
        let nonzero: Vec<usize> = (0..3).filter(|&i| frame.t[i] != 0.0).collect();
        let axis_shift = match nonzero[..] {
            [] => Some((0, 0.0)),
            [k] => Some((k, frame.t[k])),
            _ => None,
        };
        if is_perm {
            Self {
                frame: f,
                perm: Some(perm),
                axis_shift,
            }
        } else {
            Self {
                frame,
                perm: None,
                axis_shift,
            }
        }
    }

    /// `f <- f * self`.
    #[inline(always)]
    fn apply(&self, f: &mut Frame) {
        match self.axis_shift {
            Some((k, d)) => {
                if d != 0.0 {
                    f.t += f.r.column(k) * d;
                }
            }
            None => f.t += f.r * self.frame.t,
        }
        match &self.perm {
            Some(p) => {
                let r = f.r;
                for (j, &(k, s)) in p.iter().enumerate() {
                    f.r.set_column(j, &(r.column(k) * s));
                }
            }
            None => f.r *= self.frame.r,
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
    pre: Pre,
    motion: Motion,
    /// Which chain variable drives it, with `value = multiplier * q[var] + offset`.
    var: usize,
    multiplier: f64,
    offset: f64,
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
    /// From the last z-aligned joint frame to the tip.
    tip_offset: Frame,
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

/// Chains with at most this many moving joints compute the Jacobian in one pass on the stack.
const STACK_SEGMENTS: usize = 16;

/// The rotation taking z onto `axis`.
fn z_to(axis: &Vector3<f64>) -> Matrix3<f64> {
    let z = Vector3::z();
    Rotation3::rotation_between(&z, axis)
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI))
        .into_inner()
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
                    pre: Pre::new(pre),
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
        Ok(Self {
            robot_name: robot.name().to_owned(),
            base: base.to_owned(),
            tip: tip.to_owned(),
            segments,
            tip_offset: acc,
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

    /// Applies one segment to `f` in place.
    #[inline(always)]
    fn advance(f: &mut Frame, seg: &Segment, q: &[f64]) {
        seg.pre.apply(f);
        Self::apply_motion(f, seg, q);
    }

    /// `(sin, cos)` of every revolute joint's value (and `(value, 0)` for prismatic ones), computed
    /// up front: the evaluations are independent, so they overlap in the pipeline instead of
    /// waiting on the chain product.
    #[inline(always)]
    fn sines(&self, q: &[f64]) -> [(f64, f64); STACK_SEGMENTS] {
        let mut sc = [(0.0, 1.0); STACK_SEGMENTS];
        for (slot, seg) in sc.iter_mut().zip(&self.segments) {
            let value = seg.multiplier * q[seg.var] + seg.offset;
            *slot = match seg.motion {
                Motion::Rotate => sin_cos(value),
                Motion::Slide => (value, 0.0),
            };
        }
        sc
    }

    /// Applies one segment's motion given its precomputed `(sin, cos)` (or `(value, 0)`).
    #[inline(always)]
    fn apply_sincos(f: &mut Frame, seg: &Segment, s: f64, c: f64) {
        match seg.motion {
            Motion::Rotate => {
                let x = f.r.column(0).into_owned();
                let y = f.r.column(1).into_owned();
                f.r.set_column(0, &(x * c + y * s));
                f.r.set_column(1, &(y * c - x * s));
            }
            Motion::Slide => {
                f.t += f.r.column(2) * s;
            }
        }
    }

    /// Applies one segment's motion (after its fixed transform) to `f` in place.
    #[inline(always)]
    fn apply_motion(f: &mut Frame, seg: &Segment, q: &[f64]) {
        let value = seg.multiplier * q[seg.var] + seg.offset;
        match seg.motion {
            Motion::Rotate => {
                let (s, c) = sin_cos(value);
                let x = f.r.column(0).into_owned();
                let y = f.r.column(1).into_owned();
                f.r.set_column(0, &(x * c + y * s));
                f.r.set_column(1, &(y * c - x * s));
            }
            Motion::Slide => {
                f.t += f.r.column(2) * value;
            }
        }
    }

    /// Forward kinematics without the length check (`q.len() == dof` is the caller's duty).
    #[inline]
    pub(crate) fn fk_frame(&self, q: &[f64]) -> (Matrix3<f64>, Vector3<f64>) {
        if self.segments.len() <= STACK_SEGMENTS {
            let sc = self.sines(q);
            let mut f = Frame::IDENTITY;
            for (seg, &(s, c)) in self.segments.iter().zip(&sc) {
                seg.pre.apply(&mut f);
                Self::apply_sincos(&mut f, seg, s, c);
            }
            let f = f.then(&self.tip_offset);
            return (f.r, f.t);
        }
        let mut f = Frame::IDENTITY;
        for seg in &self.segments {
            Self::advance(&mut f, seg, q);
        }
        let f = f.then(&self.tip_offset);
        (f.r, f.t)
    }

    /// The tip pose in the base frame, `base_from_tip`, with a rotation matrix.
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `q` has the wrong length.
    pub fn fk(&self, q: &[f64]) -> Result<IsometryMatrix3<f64>> {
        self.check(q)?;
        let (r, t) = self.fk_frame(q);
        Ok(Frame { r, t }.to_isometry_matrix())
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
        let mut f = Frame::IDENTITY;
        let mut applied = 0;
        for (slot, lf) in out.iter_mut().zip(&self.links) {
            while applied < lf.after {
                Self::advance(&mut f, &self.segments[applied], q);
                applied += 1;
            }
            *slot = f.then(&lf.offset).to_isometry_matrix();
        }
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

    /// The geometric Jacobian at the tip without checks; `jac` must be `6 x dof`.
    pub(crate) fn jacobian_frame(
        &self,
        q: &[f64],
        jac: &mut Matrix6xX<f64>,
    ) -> (Matrix3<f64>, Vector3<f64>) {
        jac.fill(0.0);
        if self.segments.len() <= STACK_SEGMENTS {
            // One pass, keeping the joint axes and origins on the stack.
            let mut axes = [Vector3::zeros(); STACK_SEGMENTS];
            let mut origins = [Vector3::zeros(); STACK_SEGMENTS];
            let sc = self.sines(q);
            let mut f = Frame::IDENTITY;
            for (k, seg) in self.segments.iter().enumerate() {
                seg.pre.apply(&mut f);
                axes[k] = f.r.column(2).into_owned();
                origins[k] = f.t;
                Self::apply_sincos(&mut f, seg, sc[k].0, sc[k].1);
            }
            let f = f.then(&self.tip_offset);
            for (k, seg) in self.segments.iter().enumerate() {
                let (z, m) = (axes[k], seg.multiplier);
                let mut col = jac.column_mut(seg.var);
                match seg.motion {
                    Motion::Rotate => {
                        let v = z.cross(&(f.t - origins[k]));
                        col[0] += m * z.x;
                        col[1] += m * z.y;
                        col[2] += m * z.z;
                        col[3] += m * v.x;
                        col[4] += m * v.y;
                        col[5] += m * v.z;
                    }
                    Motion::Slide => {
                        col[3] += m * z.x;
                        col[4] += m * z.y;
                        col[5] += m * z.z;
                    }
                }
            }
            return (f.r, f.t);
        }
        // Long chains: the joint frames are recomputed in a second pass once the tip is known,
        // which keeps this free of scratch storage.
        let (r_tip, p_tip) = self.fk_frame(q);
        let mut f = Frame::IDENTITY;
        for seg in &self.segments {
            seg.pre.apply(&mut f);
            let z = f.r.column(2).into_owned();
            let m = seg.multiplier;
            let mut col = jac.column_mut(seg.var);
            match seg.motion {
                Motion::Rotate => {
                    let v = z.cross(&(p_tip - f.t));
                    col[0] += m * z.x;
                    col[1] += m * z.y;
                    col[2] += m * z.z;
                    col[3] += m * v.x;
                    col[4] += m * v.y;
                    col[5] += m * v.z;
                    let (s, c) = sin_cos(m * q[seg.var] + seg.offset);
                    let x = f.r.column(0).into_owned();
                    let y = f.r.column(1).into_owned();
                    f.r.set_column(0, &(x * c + y * s));
                    f.r.set_column(1, &(y * c - x * s));
                }
                Motion::Slide => {
                    col[3] += m * z.x;
                    col[4] += m * z.y;
                    col[5] += m * z.z;
                    f.t += z * (m * q[seg.var] + seg.offset);
                }
            }
        }
        (r_tip, p_tip)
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
        Ok(Frame { r, t }.to_isometry_matrix())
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
