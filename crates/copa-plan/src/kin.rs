//! Forward kinematics of the planned chain straight into the f32 poses of the hot loop.
//!
//! The products are formed in f64 (as [`copa_robot::Chain::link_poses_into`] does) and only the
//! results are rounded to f32, so the poses equal the chain's to f32 rounding; a joint about its
//! own z axis (every joint of the Panda) turns two columns only.

use copa_robot::{Chain, JointKind, Robot};

use crate::convert::Pose32;

/// How one joint of the chain's path moves its child.
#[derive(Debug, Clone, Copy)]
enum Motion {
    Fixed,
    /// About the joint frame's z axis.
    RotZ,
    /// About a unit axis of the joint frame.
    Rot([f64; 3]),
    /// Along a unit axis of the joint frame.
    Slide([f64; 3]),
}

/// The fixed rotation of a joint origin, in the form that is cheapest to apply.
#[derive(Debug, Clone, Copy)]
enum Turn {
    /// No rotation.
    Identity,
    /// A signed permutation (quarter turns about the axes): column `j` of the product is
    /// column `col[j]` of the parent times `sign[j]`.
    Quarter { col: [usize; 3], sign: [f64; 3] },
    /// Any other rotation.
    General,
}

impl Turn {
    /// The cheapest form of `r`: entries within `1e-12` of 0 or ±1 count as exact (the
    /// products then differ from the full ones by far less than f32 rounding).
    fn of(r: &[[f64; 3]; 3]) -> Self {
        const EPS: f64 = 1e-12;
        let mut col = [0usize; 3];
        let mut sign = [1.0f64; 3];
        for j in 0..3 {
            let mut found = None;
            for (k, row) in r.iter().enumerate() {
                let v = row[j];
                if (v.abs() - 1.0).abs() < EPS {
                    if found.is_some() {
                        return Self::General;
                    }
                    found = Some((k, v.signum()));
                } else if v.abs() >= EPS {
                    return Self::General;
                }
            }
            let Some((k, sg)) = found else {
                return Self::General;
            };
            col[j] = k;
            sign[j] = sg;
        }
        if col[0] == col[1] || col[1] == col[2] || col[0] == col[2] {
            return Self::General;
        }
        if col == [0, 1, 2] && sign == [1.0; 3] {
            Self::Identity
        } else {
            Self::Quarter { col, sign }
        }
    }
}

/// One joint of the path: its origin in the parent link and its motion.
#[derive(Debug, Clone, Copy)]
struct Step {
    r: [[f64; 3]; 3],
    turn: Turn,
    t: [f64; 3],
    motion: Motion,
    var: usize,
    mult: f64,
    offset: f64,
}

/// The chain's forward kinematics as a list of steps (chain link `k + 1` is the child of step
/// `k`; chain link 0, the base, is the identity).
#[derive(Debug, Clone)]
pub(crate) struct Kin {
    steps: Vec<Step>,
    dof: usize,
}

/// A rigid transform in f64, row-major rotation.
#[derive(Clone, Copy)]
struct Frame {
    r: [[f64; 3]; 3],
    t: [f64; 3],
}

impl Frame {
    const IDENTITY: Self = Self {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    /// `self * (r, t)`.
    #[inline(always)]
    fn then(&self, r: &[[f64; 3]; 3], t: &[f64; 3]) -> Self {
        let mut out = Self::IDENTITY;
        for ((row, ot), (a, st)) in out
            .r
            .iter_mut()
            .zip(&mut out.t)
            .zip(self.r.iter().zip(&self.t))
        {
            for (j, x) in row.iter_mut().enumerate() {
                *x = a[0] * r[0][j] + a[1] * r[1][j] + a[2] * r[2][j];
            }
            *ot = a[0] * t[0] + a[1] * t[1] + a[2] * t[2] + st;
        }
        out
    }

    /// `self * (r, t)` for a rotation `r` of the given form.
    #[inline(always)]
    fn then_turn(&self, turn: Turn, r: &[[f64; 3]; 3], t: &[f64; 3]) -> Self {
        let mut out = match turn {
            Turn::General => return self.then(r, t),
            Turn::Identity => *self,
            Turn::Quarter { col, sign } => {
                let mut out = *self;
                for (o, a) in out.r.iter_mut().zip(&self.r) {
                    *o = [
                        a[col[0]] * sign[0],
                        a[col[1]] * sign[1],
                        a[col[2]] * sign[2],
                    ];
                }
                out
            }
        };
        for (ot, (a, st)) in out.t.iter_mut().zip(self.r.iter().zip(&self.t)) {
            *ot = a[0] * t[0] + a[1] * t[1] + a[2] * t[2] + st;
        }
        out
    }

    #[inline(always)]
    fn to32(&self) -> Pose32 {
        let r = &self.r;
        Pose32 {
            r: [
                [r[0][0] as f32, r[0][1] as f32, r[0][2] as f32],
                [r[1][0] as f32, r[1][1] as f32, r[1][2] as f32],
                [r[2][0] as f32, r[2][1] as f32, r[2][2] as f32],
            ],
            t: [self.t[0] as f32, self.t[1] as f32, self.t[2] as f32],
        }
    }
}

impl Kin {
    /// The steps of `chain` (base to tip) from the robot's joints; `None` when the path does
    /// not match the chain's links.
    pub(crate) fn new(robot: &Robot, chain: &Chain) -> Option<Self> {
        let base = robot.link_index(chain.base()).ok()?;
        let tip = robot.link_index(chain.tip()).ok()?;
        let path = robot.path(base, tip).ok()?;
        if path.len() + 1 != chain.link_names().len() {
            return None;
        }
        let vars = chain.joint_indices();
        let mut steps = Vec::with_capacity(path.len());
        for &j in &path {
            let joint = &robot.joints()[j];
            let m = joint.parent_from_joint.rotation.to_rotation_matrix();
            let m = m.matrix();
            let tr = joint.parent_from_joint.translation.vector;
            let a = [joint.axis.x, joint.axis.y, joint.axis.z];
            let motion = match joint.kind {
                JointKind::Fixed => Motion::Fixed,
                JointKind::Prismatic => Motion::Slide(a),
                _ if a == [0.0, 0.0, 1.0] => Motion::RotZ,
                _ => Motion::Rot(a),
            };
            let (var, mult, offset) = if joint.is_moving() {
                match joint.mimic {
                    Some(mm) => (
                        vars.iter().position(|&v| v == mm.target)?,
                        mm.multiplier,
                        mm.offset,
                    ),
                    None => (vars.iter().position(|&v| v == j)?, 1.0, 0.0),
                }
            } else {
                (0, 0.0, 0.0)
            };
            let r = [
                [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
            ];
            steps.push(Step {
                r,
                turn: Turn::of(&r),
                t: [tr.x, tr.y, tr.z],
                motion,
                var,
                mult,
                offset,
            });
        }
        Some(Self {
            steps,
            dof: chain.dof(),
        })
    }

    /// Number of chain links (poses written by [`Kin::poses`]).
    #[cfg(test)]
    pub(crate) fn links(&self) -> usize {
        self.steps.len() + 1
    }

    /// The poses of the chain links at `q` (which must have the chain's length) into `out`,
    /// base first: of the first `out.len()` links (every one when `out` has a slot for each
    /// chain link).
    #[inline]
    pub(crate) fn poses(&self, q: &[f64], out: &mut [Pose32]) {
        debug_assert_eq!(q.len(), self.dof);
        if out.is_empty() {
            return;
        }
        let steps = &self.steps[..(out.len() - 1).min(self.steps.len())];
        // Every sine first: they are independent of each other and of the products, so their
        // polynomials overlap.
        const MAX: usize = 16;
        let mut sc = [(0.0f64, 1.0f64); MAX];
        let short = steps.len() <= MAX;
        if short {
            for (slot, s) in sc.iter_mut().zip(steps) {
                if matches!(s.motion, Motion::RotZ | Motion::Rot(_)) {
                    *slot = copa_robot::sin_cos(s.mult * q[s.var] + s.offset);
                }
            }
        }
        let mut f = Frame::IDENTITY;
        out[0] = Pose32::IDENTITY;
        for (k, (s, slot)) in steps.iter().zip(&mut out[1..]).enumerate() {
            f = f.then_turn(s.turn, &s.r, &s.t);
            let v = s.mult * q[s.var] + s.offset;
            let trig = || {
                if short { sc[k] } else { copa_robot::sin_cos(v) }
            };
            match s.motion {
                Motion::Fixed => {}
                Motion::RotZ => {
                    let (sn, cs) = trig();
                    for row in &mut f.r {
                        let (x, y) = (row[0], row[1]);
                        row[0] = cs * x + sn * y;
                        row[1] = cs * y - sn * x;
                    }
                }
                Motion::Rot(a) => {
                    let (sn, cs) = trig();
                    let k = 1.0 - cs;
                    let r = [
                        [
                            cs + k * a[0] * a[0],
                            k * a[0] * a[1] - sn * a[2],
                            k * a[0] * a[2] + sn * a[1],
                        ],
                        [
                            k * a[1] * a[0] + sn * a[2],
                            cs + k * a[1] * a[1],
                            k * a[1] * a[2] - sn * a[0],
                        ],
                        [
                            k * a[2] * a[0] - sn * a[1],
                            k * a[2] * a[1] + sn * a[0],
                            cs + k * a[2] * a[2],
                        ],
                    ];
                    f = f.then(&r, &[0.0; 3]);
                }
                Motion::Slide(a) => {
                    f = f.then(&Frame::IDENTITY.r, &[a[0] * v, a[1] * v, a[2] * v]);
                }
            }
            *slot = f.to32();
        }
    }
}

/// Configurations that [`Kin::poses_lanes`] takes at once.
pub(crate) const LANES: usize = copa_robot::SIN_COS_LANES;

/// [`Frame`]s of [`LANES`] configurations, each entry lane by lane.
#[derive(Clone, Copy)]
struct Frames {
    r: [[[f64; LANES]; 3]; 3],
    t: [[f64; LANES]; 3],
}

impl Frames {
    const IDENTITY: Self = Self {
        r: [
            [[1.0; LANES], [0.0; LANES], [0.0; LANES]],
            [[0.0; LANES], [1.0; LANES], [0.0; LANES]],
            [[0.0; LANES], [0.0; LANES], [1.0; LANES]],
        ],
        t: [[0.0; LANES]; 3],
    };

    /// `self.t += self.r * t` lane by lane (the arithmetic of [`Frame::then`]).
    #[inline(always)]
    fn shift(&mut self, t: &[f64; 3]) {
        let Self { r, t: ft } = self;
        for (ot, row) in ft.iter_mut().zip(r.iter()) {
            for l in 0..LANES {
                // `ot + x` is `x + ot`, the order of `Frame::then`: addition commutes exactly.
                ot[l] += row[0][l] * t[0] + row[1][l] * t[1] + row[2][l] * t[2];
            }
        }
    }

    /// [`Frame::then_turn`] lane by lane (the same arithmetic, so the same results).
    #[inline(always)]
    fn then_turn(&mut self, turn: Turn, r: &[[f64; 3]; 3], t: &[f64; 3]) {
        // The translation first: it uses the rotation before the turn.
        self.shift(t);
        match turn {
            Turn::Identity => {}
            Turn::Quarter { col, sign } => {
                // Column j becomes column col[j]: a swap of two columns when two are exchanged
                // (the only kind the Panda has), else through a copy.
                let fixed = (0..3).filter(|&j| col[j] == j).count();
                for row in &mut self.r {
                    match fixed {
                        3 => {}
                        1 => {
                            let j = (0..3).find(|&j| col[j] != j).unwrap_or(0);
                            row.swap(j, col[j]);
                        }
                        _ => {
                            let old = *row;
                            for j in 0..3 {
                                row[j] = old[col[j]];
                            }
                        }
                    }
                    for j in 0..3 {
                        if sign[j] != 1.0 {
                            for x in &mut row[j] {
                                *x *= sign[j];
                            }
                        }
                    }
                }
            }
            Turn::General => {
                for row in &mut self.r {
                    let old = *row;
                    for j in 0..3 {
                        for l in 0..LANES {
                            row[j][l] =
                                old[0][l] * r[0][j] + old[1][l] * r[1][j] + old[2][l] * r[2][j];
                        }
                    }
                }
            }
        }
    }

    /// `self * r` for a rotation given lane by lane (the arithmetic of [`Frame::then`] with
    /// no translation).
    #[inline(always)]
    fn rotate(&mut self, r: &[[[f64; LANES]; 3]; 3]) {
        self.shift(&[0.0; 3]);
        for row in &mut self.r {
            let old = *row;
            for j in 0..3 {
                for l in 0..LANES {
                    row[j][l] =
                        old[0][l] * r[0][j][l] + old[1][l] * r[1][j][l] + old[2][l] * r[2][j][l];
                }
            }
        }
    }

    #[inline(always)]
    fn to32(&self, l: usize) -> Pose32 {
        let r = &self.r;
        let t = &self.t;
        Pose32 {
            r: [
                [r[0][0][l] as f32, r[0][1][l] as f32, r[0][2][l] as f32],
                [r[1][0][l] as f32, r[1][1][l] as f32, r[1][2][l] as f32],
                [r[2][0][l] as f32, r[2][1][l] as f32, r[2][2][l] as f32],
            ],
            t: [t[0][l] as f32, t[1][l] as f32, t[2][l] as f32],
        }
    }
}

impl Kin {
    /// [`Kin::poses`] of [`LANES`] configurations at once, the same poses lane by lane:
    /// `q[v][l]` is variable `v` of configuration `l` (`q` has the chain's length), and the
    /// poses of configuration `l` go to `out[l * links..(l + 1) * links]` (`links`: the
    /// number of chain links; `out` holds at least `LANES * links`).
    pub(crate) fn poses_lanes(&self, q: &[[f64; LANES]], out: &mut [Pose32]) {
        debug_assert_eq!(q.len(), self.dof);
        let links = self.steps.len() + 1;
        debug_assert!(out.len() >= LANES * links);
        let mut f = Frames::IDENTITY;
        for l in 0..LANES {
            out[l * links] = Pose32::IDENTITY;
        }
        for (k, s) in self.steps.iter().enumerate() {
            f.then_turn(s.turn, &s.r, &s.t);
            let value = || {
                let mut v = [0.0f64; LANES];
                for (x, qv) in v.iter_mut().zip(&q[s.var]) {
                    *x = s.mult * qv + s.offset;
                }
                v
            };
            match s.motion {
                Motion::Fixed => {}
                Motion::RotZ => {
                    let (mut sn, mut cs) = ([0.0; LANES], [0.0; LANES]);
                    copa_robot::sin_cos_lanes(&value(), &mut sn, &mut cs);
                    for row in &mut f.r {
                        let (x, y) = (row[0], row[1]);
                        for l in 0..LANES {
                            row[0][l] = cs[l] * x[l] + sn[l] * y[l];
                            row[1][l] = cs[l] * y[l] - sn[l] * x[l];
                        }
                    }
                }
                Motion::Rot(a) => {
                    let (mut sn, mut cs) = ([0.0; LANES], [0.0; LANES]);
                    copa_robot::sin_cos_lanes(&value(), &mut sn, &mut cs);
                    let mut r = [[[0.0f64; LANES]; 3]; 3];
                    for l in 0..LANES {
                        let (sn, cs) = (sn[l], cs[l]);
                        let k = 1.0 - cs;
                        let m = [
                            [
                                cs + k * a[0] * a[0],
                                k * a[0] * a[1] - sn * a[2],
                                k * a[0] * a[2] + sn * a[1],
                            ],
                            [
                                k * a[1] * a[0] + sn * a[2],
                                cs + k * a[1] * a[1],
                                k * a[1] * a[2] - sn * a[0],
                            ],
                            [
                                k * a[2] * a[0] - sn * a[1],
                                k * a[2] * a[1] + sn * a[0],
                                cs + k * a[2] * a[2],
                            ],
                        ];
                        for i in 0..3 {
                            for j in 0..3 {
                                r[i][j][l] = m[i][j];
                            }
                        }
                    }
                    f.rotate(&r);
                }
                Motion::Slide(a) => {
                    let v = value();
                    for (ot, row) in f.t.iter_mut().zip(&f.r) {
                        for l in 0..LANES {
                            let d = [a[0] * v[l], a[1] * v[l], a[2] * v[l]];
                            ot[l] += row[0][l] * d[0] + row[1][l] * d[1] + row[2][l] * d[2];
                        }
                    }
                }
            }
            for l in 0..LANES {
                out[l * links + k + 1] = f.to32(l);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::convert::pose32_from_matrix;
    use rand::{Rng, SeedableRng};

    #[test]
    fn poses_match_the_chain() {
        let robot = crate::RobotCollision::panda().expect("panda");
        let chain = robot.chain();
        let kin = Kin::new(robot.robot(), chain).expect("kin");
        assert_eq!(kin.links(), chain.link_names().len());
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        let mut out = vec![Pose32::IDENTITY; kin.links()];
        let mut worst = 0.0f32;
        for _ in 0..500 {
            let q: Vec<f64> = chain.random_configuration(&mut rng);
            kin.poses(&q, &mut out);
            let want = chain.link_poses(&q).expect("poses");
            for (a, m) in out.iter().zip(&want) {
                let b = pose32_from_matrix(m);
                for i in 0..3 {
                    worst = worst.max((a.t[i] - b.t[i]).abs());
                    for j in 0..3 {
                        worst = worst.max((a.r[i][j] - b.r[i][j]).abs());
                    }
                }
            }
        }
        // Both are f64 products rounded once to f32.
        assert!(worst < 1e-6, "{worst}");
    }

    #[test]
    fn the_first_links_alone_get_the_poses_of_the_whole_chain_and_nothing_past_them_is_written() {
        let robot = crate::RobotCollision::panda().expect("panda");
        let chain = robot.chain();
        let kin = Kin::new(robot.robot(), chain).expect("kin");
        let n = kin.links();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
        let mut all = vec![Pose32::IDENTITY; n];
        for _ in 0..50 {
            let q: Vec<f64> = chain.random_configuration(&mut rng);
            kin.poses(&q, &mut all);
            for upto in 0..=n {
                let mut some = vec![Pose32::IDENTITY; n];
                kin.poses(&q, &mut some[..upto]);
                for (k, (a, b)) in some.iter().zip(&all).enumerate() {
                    if k < upto {
                        assert_eq!((a.r, a.t), (b.r, b.t), "link {k} of {upto}");
                    } else {
                        assert_eq!((a.r, a.t), (Pose32::IDENTITY.r, Pose32::IDENTITY.t));
                    }
                }
            }
        }
    }

    #[test]
    fn lanes_give_the_poses_of_one_at_a_time() {
        let robot = crate::RobotCollision::panda().expect("panda");
        let chain = robot.chain();
        let kin = Kin::new(robot.robot(), chain).expect("kin");
        let n = kin.links();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        let mut one = vec![Pose32::IDENTITY; n];
        let mut all = vec![Pose32::IDENTITY; LANES * n];
        for _ in 0..100 {
            let qs: Vec<Vec<f64>> = (0..LANES)
                .map(|_| chain.random_configuration(&mut rng))
                .collect();
            let mut q = vec![[0.0; LANES]; kin.dof];
            for (l, c) in qs.iter().enumerate() {
                for (v, x) in c.iter().enumerate() {
                    q[v][l] = *x;
                }
            }
            kin.poses_lanes(&q, &mut all);
            for (l, c) in qs.iter().enumerate() {
                kin.poses(c, &mut one);
                for (a, b) in one.iter().zip(&all[l * n..(l + 1) * n]) {
                    // Bit for bit.
                    assert_eq!(a.r, b.r);
                    assert_eq!(a.t, b.t);
                }
            }
        }
    }

    #[test]
    fn quarter_turns_are_applied_as_the_full_product() {
        let robot = crate::RobotCollision::panda().expect("panda");
        let kin = Kin::new(robot.robot(), robot.chain()).expect("kin");
        // The Panda's joints 2 to 7 turn by quarter turns about x; the hand by -45 degrees.
        let quarters = kin
            .steps
            .iter()
            .filter(|s| matches!(s.turn, Turn::Quarter { .. }))
            .count();
        assert_eq!(quarters, 6);
        assert!(kin.steps.iter().any(|s| matches!(s.turn, Turn::General)));
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        for s in &kin.steps {
            for _ in 0..50 {
                let mut f = Frame::IDENTITY;
                let (sn, cs) = rng.random::<f64>().sin_cos();
                f.r = [[cs, -sn, 0.0], [sn, cs, 0.0], [0.0, 0.0, 1.0]];
                f = f.then(&s.r, &[0.0; 3]);
                f.t = [rng.random(), rng.random(), rng.random()];
                let (a, b) = (f.then(&s.r, &s.t), f.then_turn(s.turn, &s.r, &s.t));
                for i in 0..3 {
                    assert!((a.t[i] - b.t[i]).abs() < 1e-12);
                    for j in 0..3 {
                        assert!((a.r[i][j] - b.r[i][j]).abs() < 1e-12);
                    }
                }
            }
        }
    }
}
