//! The robot's collision model: a URDF chain posed by forward kinematics, with the fitted
//! collision spheres of every link (bounding sphere, coarse spheres, fine spheres) and the SRDF.

use copa_robot::{Chain, CollisionSpheres, LinkSpheres, Robot, Sphere, Srdf};
use nalgebra::{Isometry3, IsometryMatrix3, Point3};

use crate::error::{PlanError, Result};

/// The Panda's acceleration limits (rad/s^2), joints 1 to 7, from Franka's published data.
pub const PANDA_ACCELERATION_LIMITS: [f64; 7] = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];

/// The finger opening (metres per finger) used by [`RobotCollision::panda`]: fully open.
pub const PANDA_FINGER_OPENING: f64 = 0.04;

/// The Panda's finger joint that a request's start state opens (the other finger mimics it).
pub const PANDA_FINGER_JOINT: &str = "panda_finger_joint1";

/// Acceleration limit (rad/s^2 or m/s^2) assumed for robots whose limits are not given.
pub const DEFAULT_ACCELERATION_LIMIT: f64 = 10.0;

const PANDA_URDF: &str = include_str!("../../../fixtures/robots/panda/panda.urdf");
const PANDA_SRDF: &str = include_str!("../../../fixtures/robots/panda/panda.srdf");
const PANDA_SPHERES: &str = include_str!("../../../fixtures/robots/panda/collision_spheres.json");

/// Largest number of fine spheres in one group.
const MAX_GROUP: usize = 24;

/// Fine spheres of one link grouped around a coarse sphere, with a sphere bounding the group.
#[derive(Debug, Clone)]
pub(crate) struct Cluster {
    pub bound: [f32; 4],
    pub start: u32,
    pub end: u32,
}

/// One link with geometry, its spheres in the frame of the chain link that carries it.
#[derive(Debug, Clone)]
pub(crate) struct LinkGeom {
    pub name: String,
    /// Index into the chain's link poses.
    pub chain_link: usize,
    /// The link frame in the chain link's frame (identity for links on the chain).
    pub chain_from_link: Isometry3<f64>,
    pub bound: [f32; 4],
    pub clusters: Vec<Cluster>,
    pub fine: Vec<[f32; 4]>,
    /// Per chain variable, a bound (metres per radian, or per metre for a prismatic joint) on
    /// how far any fine sphere centre of this link moves when that variable moves by one unit,
    /// whatever the other joints are. Infinite when no bound is known.
    pub sweep: Vec<f64>,
    /// The same per joint of the chain's path (before summing joints driven by one variable).
    pub sweep_by_joint: Vec<f64>,
    /// The largest distance of a fine sphere centre from the bound's centre.
    pub spread: f32,
}

/// Bounds on how far points of the chain's links move when single joints move, for continuous
/// motion checks.
///
/// The velocity of a point on chain link `k` is the sum over the moving joints before it of
/// `|qdot| * (distance of the point from the joint's axis)` for revolute joints and `|qdot|` for
/// prismatic ones. The distance from joint `p`'s axis is at most the distance from the joint's
/// origin, which the triangle inequality bounds by the lengths between consecutive joint origins
/// (each constant: both ends are fixed in one body) plus the distance from the last joint's
/// origin to the point; a prismatic joint in between adds its travel.
#[derive(Debug, Clone)]
pub(crate) struct SweepModel {
    /// Chain variables driving each moving joint of the path, with `|multiplier|`, and whether
    /// the joint is prismatic; `None` for fixed joints.
    pub joints: Vec<Option<(usize, f64, bool)>>,
    /// The signed multiplier of each moving path joint (1 unless it mimics another; 0 for
    /// fixed joints): the joint moves by it times its variable's motion.
    pub signs: Vec<f64>,
    /// Unit axis of each path joint in its child link's frame (the chain link after it).
    pub axes: Vec<[f64; 3]>,
    /// Origin of each path joint (a point on its axis) in the root frame at the reference
    /// configuration.
    origins: Vec<Point3<f64>>,
    /// Travel of each path joint (upper minus lower; 0 for fixed or revolute joints).
    travel: Vec<f64>,
    dof: usize,
}

impl SweepModel {
    fn new(robot: &Robot, chain: &Chain, fixed: &[f64]) -> Option<Self> {
        let base = robot.link_index(chain.base()).ok()?;
        let tip = robot.link_index(chain.tip()).ok()?;
        let path = robot.path(base, tip).ok()?;
        let poses = robot.link_poses(fixed).ok()?;
        let vars = chain.joint_indices();
        let mut joints = Vec::new();
        let mut origins = Vec::new();
        let mut travel = Vec::new();
        let mut axes = Vec::new();
        let mut signs = Vec::new();
        for &j in &path {
            let joint = &robot.joints()[j];
            axes.push([joint.axis.x, joint.axis.y, joint.axis.z]);
            let origin =
                poses[joint.parent] * Point3::from(joint.parent_from_joint.translation.vector);
            origins.push(origin);
            let prismatic = joint.kind == copa_robot::JointKind::Prismatic;
            if !joint.is_moving() {
                joints.push(None);
                travel.push(0.0);
                signs.push(0.0);
                continue;
            }
            let (target, mult) = match joint.mimic {
                Some(m) => (m.target, m.multiplier.abs()),
                None => (j, 1.0),
            };
            signs.push(joint.mimic.map_or(1.0, |m| m.multiplier));
            let var = vars.iter().position(|&v| v == target)?;
            joints.push(Some((var, mult, prismatic)));
            travel.push(if prismatic {
                (joint.limits.upper - joint.limits.lower).abs() * mult
            } else {
                0.0
            });
        }
        Some(Self {
            joints,
            signs,
            axes,
            origins,
            travel,
            dof: chain.dof(),
        })
    }

    /// Per joint of the path, the bound (including the mimic multiplier) for points
    /// `world_points` (at the reference configuration) of chain link `chain_link` (which comes
    /// after the first `chain_link` path joints), each point grown by `grow` metres.
    fn bound(&self, chain_link: usize, world_points: &[Point3<f64>], grow: f64) -> Vec<f64> {
        let mut out = vec![0.0; self.joints.len()];
        let n = chain_link.min(self.joints.len());
        let moving: Vec<usize> = (0..n).filter(|&p| self.joints[p].is_some()).collect();
        let Some(&last) = moving.last() else {
            return out;
        };
        // reach[i]: distance bound from moving joint i's origin to the last one's.
        let mut reach = vec![0.0; moving.len()];
        for i in (0..moving.len().saturating_sub(1)).rev() {
            let (p, q) = (moving[i], moving[i + 1]);
            reach[i] = reach[i + 1] + (self.origins[q] - self.origins[p]).norm() + self.travel[p];
        }
        let far = world_points
            .iter()
            .map(|c| (c - self.origins[last]).norm() + self.travel[last] + grow)
            .fold(0.0f64, f64::max);
        for (i, &p) in moving.iter().enumerate() {
            if let Some((_, mult, prismatic)) = self.joints[p] {
                out[p] = mult * if prismatic { 1.0 } else { reach[i] + far };
            }
        }
        out
    }

    /// Sums per-joint bounds of [`SweepModel::bound`] per chain variable, over the path joints
    /// from position `from` on: 0 keeps all of them, `k` those that move chain link `k`'s
    /// successors relative to it (chain link `k` comes after path joints `0..k`).
    pub(crate) fn per_var(&self, by_joint: &[f64], from: usize) -> Vec<f64> {
        let mut out = vec![0.0; self.dof];
        for (j, c) in self.joints.iter().zip(by_joint).skip(from) {
            if let Some((var, _, _)) = j {
                out[*var] += c;
            }
        }
        out
    }
}

/// A robot arm for collision checking: the chain that is planned, the links with collision
/// spheres (those on the chain and those carried by it, such as fingers, at fixed joint values),
/// the SRDF, and joint velocity and acceleration limits.
#[derive(Debug, Clone)]
pub struct RobotCollision {
    robot: Robot,
    chain: Chain,
    srdf: Option<Srdf>,
    spheres: CollisionSpheres,
    /// One value per active joint of the robot (the chain's entries are unused).
    fixed: Vec<f64>,
    pub(crate) links: Vec<LinkGeom>,
    pub(crate) sweep: Option<SweepModel>,
    acceleration: Vec<f64>,
}

fn s4(s: &Sphere, pose: &Isometry3<f64>) -> [f32; 4] {
    let c = pose * s.center;
    [c.x as f32, c.y as f32, c.z as f32, s.radius as f32]
}

impl RobotCollision {
    /// The project's Franka Panda (shipped with the crate): chain `panda_link0` to `panda_hand`,
    /// fingers open at [`PANDA_FINGER_OPENING`], the fitted collision spheres, the SRDF and
    /// [`PANDA_ACCELERATION_LIMITS`].
    ///
    /// # Errors
    /// Only if the shipped description were broken (the test suite loads it).
    pub fn panda() -> Result<Self> {
        let robot = Robot::from_urdf_str(PANDA_URDF, "panda.urdf")?;
        let srdf = Srdf::from_str(PANDA_SRDF, "panda.srdf")?;
        let spheres = CollisionSpheres::from_json_str(PANDA_SPHERES, "collision_spheres.json")?;
        let chain = Chain::new(&robot, "panda_link0", "panda_hand")?;
        Self::new(robot, chain, spheres, Some(srdf))?
            .with_joint_value(PANDA_FINGER_JOINT, PANDA_FINGER_OPENING)?
            .with_acceleration_limits(PANDA_ACCELERATION_LIMITS.to_vec())
    }

    /// A robot from its parts. Joints off the chain start at 0 clamped to their limits (set them
    /// with [`RobotCollision::with_joint_value`]); acceleration limits start at
    /// [`DEFAULT_ACCELERATION_LIMIT`].
    ///
    /// # Errors
    /// [`PlanError::Unknown`] when the spheres name a link the robot lacks or one not carried by
    /// the chain.
    pub fn new(
        robot: Robot,
        chain: Chain,
        spheres: CollisionSpheres,
        srdf: Option<Srdf>,
    ) -> Result<Self> {
        let fixed = robot
            .active_joints()
            .iter()
            .map(|&j| {
                let l = robot.joints()[j].limits;
                0.0f64.clamp(l.lower.min(l.upper), l.upper.max(l.lower))
            })
            .collect();
        let dof = chain.dof();
        let mut me = Self {
            robot,
            chain,
            srdf,
            spheres,
            fixed,
            links: Vec::new(),
            sweep: None,
            acceleration: vec![DEFAULT_ACCELERATION_LIMIT; dof],
        };
        me.rebuild()?;
        Ok(me)
    }

    /// Reads a robot from URDF, SRDF and sphere files, planning the chain `base` (the URDF's
    /// root when `None`) to `tip`.
    ///
    /// # Errors
    /// As the readers of copa-robot and [`RobotCollision::new`].
    pub fn from_files(
        urdf: &std::path::Path,
        srdf: Option<&std::path::Path>,
        spheres: &std::path::Path,
        base: Option<&str>,
        tip: &str,
    ) -> Result<Self> {
        let robot = Robot::from_urdf_file(urdf)?;
        let srdf = srdf.map(Srdf::from_file).transpose()?;
        let spheres = CollisionSpheres::from_file(spheres)?;
        let root = robot.links()[robot.root()].name.clone();
        let chain = Chain::new(&robot, base.unwrap_or(&root), tip)?;
        Self::new(robot, chain, spheres, srdf)
    }

    /// Sets a joint that is not on the chain (a finger) to a fixed value, clamped to its limits.
    ///
    /// # Errors
    /// [`PlanError::Unknown`] for a joint that is not an active joint off the chain.
    pub fn with_joint_value(self, joint: &str, value: f64) -> Result<Self> {
        self.set_joint(joint, value, true)
    }

    /// Like [`RobotCollision::with_joint_value`] but keeps a value outside the joint's limits,
    /// as MoveIt does with a request's start state (MotionBenchMaker opens the Panda's fingers
    /// to 0.065 m, beyond their 0.04 m limit). Geometry checked this way is not the real
    /// robot's when the value is out of reach.
    ///
    /// # Errors
    /// [`PlanError::Unknown`] for a joint that is not an active joint off the chain.
    pub fn with_joint_value_unclamped(self, joint: &str, value: f64) -> Result<Self> {
        self.set_joint(joint, value, false)
    }

    fn set_joint(mut self, joint: &str, value: f64, clamp: bool) -> Result<Self> {
        let unknown = || PlanError::Unknown {
            kind: "joint",
            name: joint.to_owned(),
        };
        let j = self.robot.joint_index(joint).ok_or_else(unknown)?;
        let a = self
            .robot
            .active_joints()
            .iter()
            .position(|&x| x == j)
            .ok_or_else(unknown)?;
        if self.chain.joint_indices().contains(&j) || !value.is_finite() {
            return Err(unknown());
        }
        let l = self.robot.joints()[j].limits;
        self.fixed[a] = if clamp {
            value.clamp(l.lower.min(l.upper), l.upper.max(l.lower))
        } else {
            value
        };
        self.rebuild()?;
        Ok(self)
    }

    /// Replaces the acceleration limits: one positive value per chain joint, or one for all.
    ///
    /// # Errors
    /// [`PlanError::BadSetting`] for another count or a value that is not positive.
    pub fn with_acceleration_limits(mut self, limits: Vec<f64>) -> Result<Self> {
        let dof = self.chain.dof();
        let limits = match limits[..] {
            [one] => vec![one; dof],
            _ => limits,
        };
        if limits.len() != dof || !limits.iter().all(|a| a.is_finite() && *a > 0.0) {
            return Err(PlanError::BadSetting {
                name: "acceleration_limits",
                message: format!(
                    "give one positive value for every joint, or one for each of the {dof} joints; got {limits:?}"
                ),
            });
        }
        self.acceleration = limits;
        Ok(self)
    }

    /// The value a joint off the chain is held at (a finger, say); `None` for a joint the robot
    /// lacks, a joint on the chain or a joint that does not move.
    #[must_use]
    pub fn joint_value(&self, joint: &str) -> Option<f64> {
        let j = self.robot.joint_index(joint)?;
        if self.chain.joint_indices().contains(&j) {
            return None;
        }
        let a = self.robot.active_joints().iter().position(|&x| x == j)?;
        Some(self.fixed[a])
    }

    /// The planned chain.
    #[must_use]
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The robot description.
    #[must_use]
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The SRDF, when given.
    #[must_use]
    pub fn srdf(&self) -> Option<&Srdf> {
        self.srdf.as_ref()
    }

    /// The collision spheres.
    #[must_use]
    pub fn spheres(&self) -> &CollisionSpheres {
        &self.spheres
    }

    /// Degrees of freedom of the chain.
    #[must_use]
    pub fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// Velocity limits of the chain's joints (from the URDF).
    #[must_use]
    pub fn velocity_limits(&self) -> &[f64] {
        self.chain.velocity_limits()
    }

    /// Acceleration limits of the chain's joints.
    #[must_use]
    pub fn acceleration_limits(&self) -> &[f64] {
        &self.acceleration
    }

    /// Names of the links with collision geometry, in checking order.
    #[must_use]
    pub fn geometry_links(&self) -> Vec<&str> {
        self.links.iter().map(|l| l.name.as_str()).collect()
    }

    /// The spheres of one link (in the link's frame), as fitted.
    #[must_use]
    pub fn link_spheres(&self, link: &str) -> Option<&LinkSpheres> {
        self.spheres.link(link)
    }

    /// `world_from_link` of every link with geometry at chain configuration `q` (for checks of
    /// other geometry, such as the official meshes, against the world).
    ///
    /// # Errors
    /// [`PlanError::WrongDof`] for a wrong length of `q`.
    pub fn link_poses(&self, q: &[f64]) -> Result<Vec<(String, Isometry3<f64>)>> {
        let chain_poses = self.chain_poses(q)?;
        Ok(self
            .links
            .iter()
            .map(|l| {
                let m = chain_poses[l.chain_link];
                let world_from_chain = Isometry3::from_parts(
                    m.translation,
                    nalgebra::UnitQuaternion::from_rotation_matrix(&m.rotation),
                );
                (l.name.clone(), world_from_chain * l.chain_from_link)
            })
            .collect())
    }

    /// `world_from_frame` of any link carried by the chain (for example a tool frame).
    ///
    /// # Errors
    /// [`PlanError::Unknown`] for a link not on or below the chain, [`PlanError::WrongDof`].
    pub fn frame_pose(&self, link: &str, q: &[f64]) -> Result<Isometry3<f64>> {
        let (k, chain_from_frame) = self.frame_of(link)?;
        let m = self.chain_poses(q)?[k];
        Ok(Isometry3::from_parts(
            m.translation,
            nalgebra::UnitQuaternion::from_rotation_matrix(&m.rotation),
        ) * chain_from_frame)
    }

    fn chain_poses(&self, q: &[f64]) -> Result<Vec<IsometryMatrix3<f64>>> {
        if q.len() != self.chain.dof() {
            return Err(PlanError::WrongDof {
                expected: self.chain.dof(),
                got: q.len(),
            });
        }
        Ok(self.chain.link_poses(q)?)
    }

    /// The chain link carrying `link` and the link's frame in that chain link's frame.
    pub(crate) fn frame_of(&self, link: &str) -> Result<(usize, Isometry3<f64>)> {
        let unknown = || PlanError::Unknown {
            kind: "link",
            name: link.to_owned(),
        };
        let idx = self.robot.link_index(link).map_err(|_| unknown())?;
        let names = self.chain.link_names();
        let mut l = idx;
        let ancestor = loop {
            let name = &self.robot.links()[l].name;
            if let Some(k) = names.iter().position(|n| n == name) {
                break k;
            }
            match self.robot.links()[l].parent_joint {
                Some(j) if !self.chain.joint_indices().contains(&j) => {
                    l = self.robot.joints()[j].parent;
                }
                _ => return Err(unknown()),
            }
        };
        let poses = self.robot.link_poses(&self.fixed)?;
        let anc = self
            .robot
            .link_index(&names[ancestor])
            .map_err(|_| unknown())?;
        Ok((ancestor, poses[anc].inverse() * poses[idx]))
    }

    /// Per chain variable, the sweep bound of link `down` relative to chain link `up_link`'s
    /// frame (only the joints after that link count); infinite when unknown.
    pub(crate) fn relative_sweep(&self, down: &LinkGeom, up_link: usize) -> Vec<f64> {
        match &self.sweep {
            Some(m) if down.sweep_by_joint.iter().all(|c| c.is_finite()) => {
                m.per_var(&down.sweep_by_joint, up_link)
            }
            _ => vec![f64::INFINITY; self.dof()],
        }
    }

    /// The sweep bound (per chain variable) of a sphere given in chain link `chain_link`'s frame.
    pub(crate) fn sweep_of(&self, chain_link: usize, chain_from_sphere: &[f32; 4]) -> Vec<f64> {
        let unknown = || vec![f64::INFINITY; self.dof()];
        let Some(model) = &self.sweep else {
            return unknown();
        };
        let Ok(poses) = self.robot.link_poses(&self.fixed) else {
            return unknown();
        };
        let Some(pose) = self
            .chain
            .link_names()
            .get(chain_link)
            .and_then(|n| self.robot.link_index(n).ok())
            .and_then(|i| poses.get(i))
        else {
            return unknown();
        };
        let c = pose
            * Point3::new(
                f64::from(chain_from_sphere[0]),
                f64::from(chain_from_sphere[1]),
                f64::from(chain_from_sphere[2]),
            );
        model.per_var(
            &model.bound(chain_link, &[c], f64::from(chain_from_sphere[3])),
            0,
        )
    }

    fn rebuild(&mut self) -> Result<()> {
        let mut links = Vec::new();
        self.sweep = SweepModel::new(&self.robot, &self.chain, &self.fixed);
        let world_poses = self.robot.link_poses(&self.fixed)?;
        for ls in &self.spheres.links {
            let (chain_link, chain_from_link) = self.frame_of(&ls.link)?;
            let p = &chain_from_link;
            // Group the fine spheres by their nearest coarse sphere; each group gets a bound.
            let mut groups: Vec<Vec<Sphere>> = vec![Vec::new(); ls.coarse.len().max(1)];
            for s in &ls.spheres {
                let g = ls
                    .coarse
                    .iter()
                    .enumerate()
                    .map(|(i, c)| (i, (c.center - s.center).norm() - c.radius))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map_or(0, |(i, _)| i);
                groups[g].push(*s);
            }
            // Split large groups at the median of their longest axis, so every group is small
            // and tight whatever the fit's coarse level looks like.
            let mut small = Vec::new();
            while let Some(mut g) = groups.pop() {
                if g.len() <= MAX_GROUP {
                    small.push(g);
                    continue;
                }
                let (mut lo, mut hi) = (g[0].center, g[0].center);
                for s in &g {
                    lo = lo.inf(&s.center);
                    hi = hi.sup(&s.center);
                }
                let ext = hi - lo;
                let axis = ext.imax();
                g.sort_by(|a, b| a.center[axis].total_cmp(&b.center[axis]));
                let rest = g.split_off(g.len() / 2);
                groups.push(g);
                groups.push(rest);
            }
            small.reverse();
            let groups = small;
            let mut fine = Vec::new();
            let mut clusters = Vec::new();
            for g in groups.iter().filter(|g| !g.is_empty()) {
                let Some(b) = Sphere::enclosing(g) else {
                    continue;
                };
                let start = fine.len() as u32;
                fine.extend(g.iter().map(|s| s4(s, p)));
                clusters.push(Cluster {
                    bound: s4(&b, p),
                    start,
                    end: fine.len() as u32,
                });
            }
            // The bound must contain the fine and coarse spheres as placed here: the file's
            // when it does and is the smaller, else one around them all (a file's bound that
            // leaves a sphere out would let the tests below it miss that sphere's contacts).
            let all: Vec<Sphere> = ls.spheres.iter().chain(&ls.coarse).copied().collect();
            let holds = |b: &Sphere| {
                all.iter()
                    .all(|s| (s.center - b.center).norm() + s.radius <= b.radius + 1e-9)
            };
            let bound = match Sphere::enclosing(&all) {
                Some(b) if !(holds(&ls.bound) && ls.bound.radius <= b.radius) => s4(&b, p),
                _ => s4(&ls.bound, p),
            };
            let link_pose = self
                .robot
                .link_index(&ls.link)
                .ok()
                .and_then(|i| world_poses.get(i));
            let (sweep, sweep_by_joint) = match (&self.sweep, link_pose) {
                (Some(model), Some(pose)) => {
                    let centres: Vec<Point3<f64>> =
                        ls.spheres.iter().map(|s| pose * s.center).collect();
                    let by_joint = model.bound(chain_link, &centres, 0.0);
                    (model.per_var(&by_joint, 0), by_joint)
                }
                _ => (vec![f64::INFINITY; self.chain.dof()], Vec::new()),
            };
            let spread = fine
                .iter()
                .map(|f| {
                    let d = [f[0] - bound[0], f[1] - bound[1], f[2] - bound[2]];
                    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
                })
                .fold(0.0f32, f32::max)
                * (1.0 + 1e-5);
            links.push(LinkGeom {
                spread,
                name: ls.link.clone(),
                chain_link,
                chain_from_link,
                bound,
                clusters,
                fine,
                sweep,
                sweep_by_joint,
            });
        }
        // Links far along the chain move most and meet obstacles first: check them first.
        links.sort_by_key(|l| std::cmp::Reverse(l.chain_link));
        self.links = links;
        Ok(())
    }

    /// The fine spheres of link `name` in world frame at `q` (centre, radius), for tests and
    /// drawing.
    ///
    /// # Errors
    /// [`PlanError::Unknown`] or [`PlanError::WrongDof`].
    pub fn world_spheres(&self, name: &str, q: &[f64]) -> Result<Vec<(Point3<f64>, f64)>> {
        let l = self
            .links
            .iter()
            .find(|l| l.name == name)
            .ok_or_else(|| PlanError::Unknown {
                kind: "link",
                name: name.to_owned(),
            })?;
        let poses = self.chain_poses(q)?;
        let m = poses[l.chain_link];
        let ls = self.spheres.link(name).ok_or_else(|| PlanError::Unknown {
            kind: "link",
            name: name.to_owned(),
        })?;
        let world_from_chain = Isometry3::from_parts(
            m.translation,
            nalgebra::UnitQuaternion::from_rotation_matrix(&m.rotation),
        );
        let pose = world_from_chain * l.chain_from_link;
        Ok(ls
            .spheres
            .iter()
            .map(|s| (pose * s.center, s.radius))
            .collect())
    }
}
