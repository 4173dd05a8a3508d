//! The collision checker: the world, the robot, the allowed-collision matrix and attached
//! objects, with a fast conservative configuration test and motion (edge) validity.

use std::cell::RefCell;
use std::collections::BTreeSet;

use nalgebra::{Isometry3, IsometryMatrix3};
use parry3d::math::Isometry as PIso;
use parry3d::shape::{Ball, SharedShape};
use serde::Serialize;

use crate::convert::{Pose32, parry_from_iso, parry_from_pose32, pose32_from_matrix};
use crate::error::{PlanError, Result};
use crate::moveit::{AttachedObject, Scene};
use crate::robot::RobotCollision;
use crate::world::{SPHERE_PAD, World};

/// Default motion resolution: samples per radian of joint-space (Euclidean) distance.
pub const DEFAULT_RESOLUTION: f64 = 32.0;

/// Resolution of the final validation of every returned path (samples per radian).
pub const VALIDATION_RESOLUTION: f64 = 64.0;

/// Which kind of contact a [`Contact`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ContactKind {
    /// A robot link touches a world object.
    World,
    /// Two robot links touch.
    SelfCollision,
    /// An attached object touches a world object.
    AttachedWorld,
    /// An attached object touches a robot link it may not touch.
    AttachedRobot,
}

/// Two named things in contact: `first` is a robot link or an attached object, `second` a
/// link or a world object id.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Contact {
    /// Robot link (or attached object id).
    pub first: String,
    /// Robot link or object id.
    pub second: String,
    /// What touches what.
    pub kind: ContactKind,
}

impl std::fmt::Display for Contact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} touches {}", self.first, self.second)
    }
}

/// The outcome of a detailed configuration check.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Validity {
    /// Within limits and free of collisions.
    Valid,
    /// The configuration has the wrong number of values.
    WrongDof {
        /// The chain's degrees of freedom.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A joint is outside its limits (or not finite).
    OutsideLimits {
        /// The joint.
        joint: String,
        /// Its value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// Something is in contact.
    Collision {
        /// Every contact found, sorted.
        contacts: Vec<Contact>,
    },
}

impl Validity {
    /// Whether the configuration is valid.
    #[must_use]
    pub fn is_valid(&self) -> bool {
        matches!(self, Self::Valid)
    }
}

impl std::fmt::Display for Validity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Valid => write!(f, "valid"),
            Self::WrongDof { expected, got } => write!(f, "expected {expected} values, got {got}"),
            Self::OutsideLimits {
                joint,
                value,
                lower,
                upper,
            } => write!(f, "{joint} = {value} outside [{lower}, {upper}]"),
            Self::Collision { contacts } => {
                let parts: Vec<String> = contacts.iter().map(ToString::to_string).collect();
                write!(f, "{}", parts.join(", "))
            }
        }
    }
}

/// Pairs of names (links, world object ids, attached object ids) that may touch.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AllowedCollisions {
    pairs: BTreeSet<(String, String)>,
}

impl AllowedCollisions {
    /// No pairs.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Allows `a` and `b` to touch.
    pub fn allow(&mut self, a: &str, b: &str) {
        let (x, y) = if a <= b { (a, b) } else { (b, a) };
        self.pairs.insert((x.to_owned(), y.to_owned()));
    }

    /// Whether `a` and `b` may touch.
    #[must_use]
    pub fn is_allowed(&self, a: &str, b: &str) -> bool {
        let (x, y) = if a <= b { (a, b) } else { (b, a) };
        self.pairs.contains(&(x.to_owned(), y.to_owned()))
    }

    /// The pairs, sorted.
    pub fn pairs(&self) -> impl Iterator<Item = (&str, &str)> {
        self.pairs.iter().map(|(a, b)| (a.as_str(), b.as_str()))
    }
}

#[derive(Debug, Clone)]
struct AttachedRt {
    id: String,
    chain_link: usize,
    /// `(chain_from_shape, shape)`.
    shapes: Vec<(Isometry3<f64>, SharedShape)>,
    /// Bounding sphere in the chain link's frame.
    bound: [f32; 4],
    /// Per geometry link: may it be touched?
    touch: Vec<bool>,
    /// World objects it may touch (sorted indices).
    skip: Vec<u32>,
}

/// Reusable buffers for [`Checker::is_valid_with`] (one per thread; the plain
/// [`Checker::is_valid`] keeps one per thread by itself).
#[derive(Debug, Default, Clone)]
pub struct CheckScratch {
    chain: Vec<IsometryMatrix3<f64>>,
    poses: Vec<Pose32>,
}

thread_local! {
    static SCRATCH: RefCell<CheckScratch> = RefCell::new(CheckScratch::default());
}

/// A collision checker for one robot in one world.
///
/// [`Checker::is_valid`] is the fast, allocation-free test used by the planner (thread-safe:
/// each thread uses its own scratch buffers). The robot model is the fitted fine spheres of
/// every link, which contain the link meshes; tests go bounding sphere, then groups of fine
/// spheres, then fine spheres, against the world's hierarchy, with exact sphere-primitive tests
/// (parry for meshes and attached objects). [`Checker::check`] gives the same answer with every
/// contact named; [`Checker::check_exact`] is the reference that tests every fine sphere with
/// parry.
#[derive(Debug, Clone)]
pub struct Checker {
    world: World,
    robot: RobotCollision,
    allowed: AllowedCollisions,
    resolution: f64,
    attached: Vec<AttachedRt>,
    /// Index pairs into the robot's geometry links.
    self_pairs: Vec<(u16, u16)>,
    /// Per geometry link, the world objects it may touch (sorted).
    link_skip: Vec<Vec<u32>>,
    /// Per geometry link, whether its pose never changes with the chain's joints.
    is_static: Vec<bool>,
    /// A contact of a static link with the world, found once.
    static_hit: Option<(usize, u32)>,
}

#[inline(always)]
fn place(p: &Pose32, s: &[f32; 4]) -> [f32; 3] {
    p.apply([s[0], s[1], s[2]])
}

#[inline(always)]
fn spheres_touch(a: [f32; 3], ra: f32, b: [f32; 3], rb: f32) -> bool {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let r = ra + rb + SPHERE_PAD;
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= r * r
}

impl Checker {
    /// A checker with the SRDF's disabled pairs and no other allowed collisions.
    #[must_use]
    pub fn new(world: World, robot: RobotCollision) -> Self {
        let mut me = Self {
            world,
            robot,
            allowed: AllowedCollisions::new(),
            resolution: DEFAULT_RESOLUTION,
            attached: Vec::new(),
            self_pairs: Vec::new(),
            link_skip: Vec::new(),
            is_static: Vec::new(),
            static_hit: None,
        };
        me.refresh();
        me
    }

    /// A checker for a MoveIt scene: its world, its allowed-collision matrix and its attached
    /// objects.
    ///
    /// # Errors
    /// [`PlanError::BadShape`] for an unusable shape, [`PlanError::Unknown`] for an attached
    /// object on a link the robot lacks.
    pub fn from_scene(scene: &Scene, robot: RobotCollision) -> Result<Self> {
        let mut me = Self::new(World::from_scene(scene)?, robot);
        for (a, b) in &scene.allowed {
            me.allowed.allow(a, b);
        }
        for a in &scene.attached {
            me.attached.push(me.make_attached(a)?);
        }
        me.refresh();
        Ok(me)
    }

    /// Allows `a` and `b` (links, object ids, attached object ids) to touch.
    pub fn allow(&mut self, a: &str, b: &str) {
        self.allowed.allow(a, b);
        self.refresh();
    }

    /// Attaches an object to a link (its shapes are in the link frame).
    ///
    /// # Errors
    /// [`PlanError::Unknown`] for a link not carried by the chain, [`PlanError::BadShape`].
    pub fn attach(&mut self, object: &AttachedObject) -> Result<()> {
        let a = self.make_attached(object)?;
        self.attached.retain(|x| x.id != object.id);
        self.attached.push(a);
        self.refresh();
        Ok(())
    }

    /// Removes an attached object; whether it was there.
    pub fn detach(&mut self, id: &str) -> bool {
        let n = self.attached.len();
        self.attached.retain(|x| x.id != id);
        n != self.attached.len()
    }

    /// Sets the motion resolution (samples per radian of joint-space distance).
    ///
    /// # Errors
    /// [`PlanError::BadSetting`] unless it is finite and positive.
    pub fn set_resolution(&mut self, samples_per_radian: f64) -> Result<()> {
        if !(samples_per_radian.is_finite() && samples_per_radian > 0.0) {
            return Err(PlanError::BadSetting {
                name: "resolution",
                message: format!("{samples_per_radian} is not positive"),
            });
        }
        self.resolution = samples_per_radian;
        Ok(())
    }

    /// The motion resolution (samples per radian).
    #[must_use]
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The world.
    #[must_use]
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The robot.
    #[must_use]
    pub fn robot(&self) -> &RobotCollision {
        &self.robot
    }

    /// The allowed collisions added on top of the SRDF.
    #[must_use]
    pub fn allowed(&self) -> &AllowedCollisions {
        &self.allowed
    }

    /// Degrees of freedom.
    #[must_use]
    pub fn dof(&self) -> usize {
        self.robot.dof()
    }

    /// The link pairs checked for self-collision, by name.
    #[must_use]
    pub fn self_pairs(&self) -> Vec<(&str, &str)> {
        self.self_pairs
            .iter()
            .map(|&(a, b)| {
                (
                    self.robot.links[a as usize].name.as_str(),
                    self.robot.links[b as usize].name.as_str(),
                )
            })
            .collect()
    }

    fn make_attached(&self, object: &AttachedObject) -> Result<AttachedRt> {
        let (chain_link, chain_from_link) = self.robot.frame_of(&object.link)?;
        let mut tmp = World::new();
        let mut shapes = Vec::new();
        let mut bounds = Vec::new();
        for (link_from_shape, shape) in &object.shapes {
            // Validates the shape and builds its parry form.
            tmp.add_shape(&object.id, &Isometry3::identity(), shape)?;
            let chain_from_shape = chain_from_link * link_from_shape;
            let shared = crate::world::exact_shape(shape).ok_or_else(|| PlanError::BadShape {
                object: object.id.clone(),
                message: "unusable shape".into(),
            })?;
            let shape_pose = crate::world::exact_pose(shape, &chain_from_shape);
            let bs = shared.compute_bounding_sphere(&parry_from_iso(&shape_pose));
            bounds.push(copa_robot::Sphere {
                center: bs.center.cast::<f64>(),
                radius: f64::from(bs.radius),
            });
            shapes.push((shape_pose, shared));
        }
        let bound = copa_robot::Sphere::enclosing(&bounds).map_or([0.0; 4], |b| {
            [
                b.center.x as f32,
                b.center.y as f32,
                b.center.z as f32,
                b.radius as f32,
            ]
        });
        let touch = self
            .robot
            .links
            .iter()
            .map(|l| l.name == object.link || object.touch_links.contains(&l.name))
            .collect();
        Ok(AttachedRt {
            id: object.id.clone(),
            chain_link,
            shapes,
            bound,
            touch,
            skip: Vec::new(),
        })
    }

    /// Recomputes the pair lists after a change of the allowed collisions or attachments.
    fn refresh(&mut self) {
        let links = &self.robot.links;
        let names: Vec<&str> = links.iter().map(|l| l.name.as_str()).collect();
        // Static links: their pose is the same at the limits and in the middle.
        let chain = self.robot.chain();
        let samples = [
            chain.lower().to_vec(),
            chain.upper().to_vec(),
            chain.mid_limits(),
        ];
        let poses: Vec<Vec<IsometryMatrix3<f64>>> = samples
            .iter()
            .map(|q| {
                let q: Vec<f64> = q.iter().map(|x| x.clamp(-10.0, 10.0)).collect();
                chain.link_poses(&q).unwrap_or_default()
            })
            .collect();
        self.is_static = links
            .iter()
            .map(|l| {
                let k = l.chain_link;
                poses.iter().all(|p| p.len() > k)
                    && poses.iter().all(|p| {
                        (p[k].to_homogeneous() - poses[0][k].to_homogeneous()).norm() < 1e-12
                    })
            })
            .collect();
        // Self pairs: copa-robot's list (SRDF and adjacency), minus allowed pairs, minus pairs
        // that never move relative to each other.
        let mut pairs = Vec::new();
        if let Ok(sc) = copa_robot::SelfCollision::new(
            self.robot.robot(),
            self.robot.spheres(),
            self.robot.srdf(),
        ) {
            for (a, b) in sc.pairs() {
                let (Some(i), Some(j)) = (
                    names.iter().position(|n| *n == a),
                    names.iter().position(|n| *n == b),
                ) else {
                    continue;
                };
                if self.allowed.is_allowed(a, b)
                    || links[i].chain_link == links[j].chain_link
                    || (self.is_static[i] && self.is_static[j])
                {
                    continue;
                }
                pairs.push((i as u16, j as u16));
            }
        }
        pairs.sort_unstable();
        self.self_pairs = pairs;
        let ids = self.world.object_ids();
        self.link_skip = names
            .iter()
            .map(|n| {
                (0..ids.len() as u32)
                    .filter(|&o| self.allowed.is_allowed(n, &ids[o as usize]))
                    .collect()
            })
            .collect();
        for a in &mut self.attached {
            a.skip = (0..ids.len() as u32)
                .filter(|&o| self.allowed.is_allowed(&a.id, &ids[o as usize]))
                .collect();
        }
        // Static links against the world, once.
        self.static_hit = None;
        if let Some(p) = poses.first() {
            let p32: Vec<Pose32> = p.iter().map(pose32_from_matrix).collect();
            for (i, l) in links.iter().enumerate() {
                if self.is_static[i]
                    && let Some(o) = self.link_world(i, &p32[l.chain_link])
                {
                    self.static_hit = Some((i, o));
                    break;
                }
            }
        }
    }

    /// Joint limits check; `None` when within.
    fn limits(&self, q: &[f64]) -> Option<Validity> {
        let chain = self.robot.chain();
        if q.len() != chain.dof() {
            return Some(Validity::WrongDof {
                expected: chain.dof(),
                got: q.len(),
            });
        }
        for (i, &v) in q.iter().enumerate() {
            let (lo, hi) = (chain.lower()[i], chain.upper()[i]);
            if !(v >= lo && v <= hi) {
                return Some(Validity::OutsideLimits {
                    joint: chain.joint_names()[i].clone(),
                    value: v,
                    lower: lo,
                    upper: hi,
                });
            }
        }
        None
    }

    /// Runs `f` with the f32 pose of every chain link at `q` (which must have the right length).
    #[inline]
    fn with_poses<R>(&self, q: &[f64], f: impl FnOnce(&[Pose32]) -> R) -> R {
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut guard) => self.poses_in(q, &mut guard, f),
            // Re-entered from inside a check (never in this crate): use fresh buffers.
            Err(_) => self.poses_in(q, &mut CheckScratch::default(), f),
        })
    }

    #[inline]
    fn poses_in<R>(&self, q: &[f64], s: &mut CheckScratch, f: impl FnOnce(&[Pose32]) -> R) -> R {
        {
            let n = self.robot.chain().link_names().len();
            if s.chain.len() < n {
                s.chain.resize(n, IsometryMatrix3::identity());
            }
            if s.poses.len() < n {
                s.poses.resize(n, Pose32::IDENTITY);
            }
            // The length was checked by the caller; a failure leaves identity poses, which the
            // limits check above makes unreachable.
            let _ = self.robot.chain().link_poses_into(q, &mut s.chain[..n]);
            for (p, m) in s.poses.iter_mut().zip(&s.chain[..n]) {
                *p = pose32_from_matrix(m);
            }
            f(&s.poses[..n])
        }
    }

    /// The first world object link `i` touches at chain-link pose `pose`.
    #[inline]
    fn link_world(&self, i: usize, pose: &Pose32) -> Option<u32> {
        const MAX: usize = 16;
        let l = &self.robot.links[i];
        let skip = &self.link_skip[i];
        let skip_fn = |o: u32| !skip.is_empty() && skip.binary_search(&o).is_ok();
        // One traversal for the link's bounding sphere; the groups and fine spheres are then
        // tested against the shapes it touches only (each lies inside the bound).
        let mut cands = [0u32; MAX];
        let n = self
            .world
            .collect(place(pose, &l.bound), l.bound[3], skip_fn, &mut cands);
        if n == 0 {
            return None;
        }
        if n > MAX {
            return self.link_world_deep(i, pose);
        }
        let mut sub = [0u32; MAX];
        for c in &l.clusters {
            let m = self
                .world
                .filter(&cands[..n], place(pose, &c.bound), c.bound[3], &mut sub);
            if m == 0 {
                continue;
            }
            for s in &l.fine[c.start as usize..c.end as usize] {
                if let Some(o) = self.world.hit_among(&sub[..m], place(pose, s), s[3]) {
                    return Some(o);
                }
            }
        }
        None
    }

    /// [`Checker::link_world`] by traversals of the hierarchy at every level (for links near
    /// many shapes, such as a dense voxel cloud).
    fn link_world_deep(&self, i: usize, pose: &Pose32) -> Option<u32> {
        let l = &self.robot.links[i];
        let skip = &self.link_skip[i];
        let skip_fn = |o: u32| !skip.is_empty() && skip.binary_search(&o).is_ok();
        for c in &l.clusters {
            if self
                .world
                .sphere_hit(place(pose, &c.bound), c.bound[3], skip_fn)
                .is_none()
            {
                continue;
            }
            for s in &l.fine[c.start as usize..c.end as usize] {
                if let Some(o) = self.world.sphere_hit(place(pose, s), s[3], skip_fn) {
                    return Some(o);
                }
            }
        }
        None
    }

    /// Whether links `i` and `j` touch.
    #[inline]
    fn links_touch(&self, i: usize, j: usize, poses: &[Pose32]) -> bool {
        let (a, b) = (&self.robot.links[i], &self.robot.links[j]);
        let (pa, pb) = (&poses[a.chain_link], &poses[b.chain_link]);
        let bb = place(pb, &b.bound);
        if !spheres_touch(place(pa, &a.bound), a.bound[3], bb, b.bound[3]) {
            return false;
        }
        const GROUPS: usize = 32;
        const PER_GROUP: usize = 48;
        if b.clusters.len() > GROUPS
            || b.clusters
                .iter()
                .any(|c| (c.end - c.start) as usize > PER_GROUP)
        {
            return self.links_touch_slow(a, b, pa, pb);
        }
        // b's group centres once; a group's fine centres once per overlapping group pair.
        let ab = place(pa, &a.bound);
        let mut bc = [[0.0f32; 3]; GROUPS];
        // The groups of b that a's bound reaches.
        let mut near = 0u32;
        for (k, (slot, c)) in bc.iter_mut().zip(&b.clusters).enumerate() {
            *slot = place(pb, &c.bound);
            if spheres_touch(ab, a.bound[3], *slot, c.bound[3]) {
                near |= 1 << k;
            }
        }
        if near == 0 {
            return false;
        }
        let mut bf = [[0.0f32; 3]; PER_GROUP];
        for ca in &a.clusters {
            let cac = place(pa, &ca.bound);
            if !spheres_touch(cac, ca.bound[3], bb, b.bound[3]) {
                continue;
            }
            for (k, cb) in b.clusters.iter().enumerate() {
                let cbc = bc[k];
                if near & (1 << k) == 0 || !spheres_touch(cac, ca.bound[3], cbc, cb.bound[3]) {
                    continue;
                }
                let fine_b = &b.fine[cb.start as usize..cb.end as usize];
                let mut placed = false;
                for sa in &a.fine[ca.start as usize..ca.end as usize] {
                    let sac = place(pa, sa);
                    if !spheres_touch(sac, sa[3], cbc, cb.bound[3]) {
                        continue;
                    }
                    if !placed {
                        for (slot, sb) in bf.iter_mut().zip(fine_b) {
                            *slot = place(pb, sb);
                        }
                        placed = true;
                    }
                    for (c, sb) in bf.iter().zip(fine_b) {
                        if spheres_touch(sac, sa[3], *c, sb[3]) {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }

    /// [`Checker::links_touch`] for links with more spheres than the stack buffers hold.
    fn links_touch_slow(
        &self,
        a: &crate::robot::LinkGeom,
        b: &crate::robot::LinkGeom,
        pa: &Pose32,
        pb: &Pose32,
    ) -> bool {
        for ca in &a.clusters {
            let cac = place(pa, &ca.bound);
            for cb in &b.clusters {
                let cbc = place(pb, &cb.bound);
                if !spheres_touch(cac, ca.bound[3], cbc, cb.bound[3]) {
                    continue;
                }
                for sa in &a.fine[ca.start as usize..ca.end as usize] {
                    let sac = place(pa, sa);
                    for sb in &b.fine[cb.start as usize..cb.end as usize] {
                        if spheres_touch(sac, sa[3], place(pb, sb), sb[3]) {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }

    /// The world pose of attached object `k`'s shape `s`.
    fn attached_pose(&self, k: usize, s: usize, poses: &[Pose32]) -> PIso<f32> {
        let a = &self.attached[k];
        parry_from_pose32(&poses[a.chain_link]) * parry_from_iso(&a.shapes[s].0)
    }

    /// Contacts of attached object `k`: `(other name, kind)`; stops at the first when `all` is
    /// false.
    fn attached_contacts(
        &self,
        k: usize,
        poses: &[Pose32],
        all: bool,
    ) -> Vec<(String, ContactKind)> {
        let a = &self.attached[k];
        let mut out = Vec::new();
        let pose = &poses[a.chain_link];
        let bc = place(pose, &a.bound);
        let skip_fn = |o: u32| !a.skip.is_empty() && a.skip.binary_search(&o).is_ok();
        if self.world.sphere_hit(bc, a.bound[3], skip_fn).is_some() {
            let mut seen = BTreeSet::new();
            for s in 0..a.shapes.len() {
                let sp = self.attached_pose(k, s, poses);
                if let Some(o) = self
                    .world
                    .intersects_shape_at(a.shapes[s].1.as_ref(), &sp, |o| {
                        skip_fn(o) || seen.contains(&o)
                    })
                {
                    seen.insert(o);
                    out.push((self.world.id(o).to_owned(), ContactKind::AttachedWorld));
                    if !all {
                        return out;
                    }
                }
            }
        }
        for (i, l) in self.robot.links.iter().enumerate() {
            if a.touch[i] || self.allowed.is_allowed(&a.id, &l.name) {
                continue;
            }
            let lp = &poses[l.chain_link];
            if !spheres_touch(bc, a.bound[3], place(lp, &l.bound), l.bound[3]) {
                continue;
            }
            let hit = (0..a.shapes.len()).any(|s| {
                let sp = self.attached_pose(k, s, poses);
                let shape = a.shapes[s].1.as_ref();
                l.clusters.iter().any(|c| {
                    spheres_touch(bc, a.bound[3], place(lp, &c.bound), c.bound[3])
                        && l.fine[c.start as usize..c.end as usize].iter().any(|f| {
                            let fc = place(lp, f);
                            let ball = Ball::new(f[3] + SPHERE_PAD);
                            parry3d::query::intersection_test(
                                &PIso::translation(fc[0], fc[1], fc[2]),
                                &ball,
                                &sp,
                                shape,
                            )
                            .unwrap_or(true)
                        })
                })
            });
            if hit {
                out.push((l.name.clone(), ContactKind::AttachedRobot));
                if !all {
                    return out;
                }
            }
        }
        out
    }

    /// The fast test: within limits and free of collisions. Conservative (it never says valid
    /// where [`Checker::check_exact`] finds a contact), allocation-free and thread-safe.
    #[must_use]
    pub fn is_valid(&self, q: &[f64]) -> bool {
        if self.limits(q).is_some() || self.static_hit.is_some() {
            return false;
        }
        self.with_poses(q, |poses| self.free(poses))
    }

    /// [`Checker::is_valid`] with buffers passed in (no thread-local look-up).
    #[must_use]
    pub fn is_valid_with(&self, q: &[f64], scratch: &mut CheckScratch) -> bool {
        if self.limits(q).is_some() || self.static_hit.is_some() {
            return false;
        }
        self.poses_in(q, scratch, |poses| self.free(poses))
    }

    #[inline]
    fn free(&self, poses: &[Pose32]) -> bool {
        for (i, l) in self.robot.links.iter().enumerate() {
            if !self.is_static[i] && self.link_world(i, &poses[l.chain_link]).is_some() {
                return false;
            }
        }
        for &(i, j) in &self.self_pairs {
            if self.links_touch(i as usize, j as usize, poses) {
                return false;
            }
        }
        (0..self.attached.len()).all(|k| self.attached_contacts(k, poses, false).is_empty())
    }

    /// The detailed test: the same answer as [`Checker::is_valid`], with every contact named
    /// (each link against each object it touches, each touching link pair, attached objects).
    #[must_use]
    pub fn check(&self, q: &[f64]) -> Validity {
        if let Some(v) = self.limits(q) {
            return v;
        }
        let mut contacts = self.with_poses(q, |poses| {
            let mut contacts = Vec::new();
            for (i, l) in self.robot.links.iter().enumerate() {
                let mut found: Vec<u32> = Vec::new();
                let pose = &poses[l.chain_link];
                for s in &l.fine {
                    let skip = &self.link_skip[i];
                    if let Some(o) = self.world.sphere_hit(place(pose, s), s[3], |o| {
                        skip.binary_search(&o).is_ok() || found.contains(&o)
                    }) {
                        found.push(o);
                    }
                }
                for o in found {
                    contacts.push(Contact {
                        first: l.name.clone(),
                        second: self.world.id(o).to_owned(),
                        kind: ContactKind::World,
                    });
                }
            }
            for &(i, j) in &self.self_pairs {
                if self.links_touch(i as usize, j as usize, poses) {
                    contacts.push(Contact {
                        first: self.robot.links[i as usize].name.clone(),
                        second: self.robot.links[j as usize].name.clone(),
                        kind: ContactKind::SelfCollision,
                    });
                }
            }
            for k in 0..self.attached.len() {
                for (other, kind) in self.attached_contacts(k, poses, true) {
                    contacts.push(Contact {
                        first: self.attached[k].id.clone(),
                        second: other,
                        kind,
                    });
                }
            }
            contacts
        });
        if contacts.is_empty() {
            Validity::Valid
        } else {
            contacts.sort_by(|a, b| (&a.first, &a.second).cmp(&(&b.first, &b.second)));
            contacts.dedup();
            Validity::Collision { contacts }
        }
    }

    /// The reference test: every fine sphere of every link as a parry ball (no padding) against
    /// every world shape, every checked link pair sphere by sphere in f64, attached objects with
    /// parry. Slow; for tests and diagnostics.
    #[must_use]
    pub fn check_exact(&self, q: &[f64]) -> Validity {
        if let Some(v) = self.limits(q) {
            return v;
        }
        let Ok(world_poses) = self.robot.link_poses(q) else {
            return Validity::WrongDof {
                expected: self.dof(),
                got: q.len(),
            };
        };
        let mut contacts = Vec::new();
        let mut centres: Vec<Vec<(nalgebra::Point3<f64>, f64)>> = Vec::new();
        for (i, l) in self.robot.links.iter().enumerate() {
            let pose = world_poses[i].1;
            let spheres: Vec<(nalgebra::Point3<f64>, f64)> = self
                .robot
                .link_spheres(&l.name)
                .map(|ls| {
                    ls.spheres
                        .iter()
                        .map(|s| (pose * s.center, s.radius))
                        .collect()
                })
                .unwrap_or_default();
            let skip = &self.link_skip[i];
            let mut found = BTreeSet::new();
            for (c, r) in &spheres {
                let c32 = [c.x as f32, c.y as f32, c.z as f32];
                if let Some(o) = self.world.ball_exact(c32, *r as f32, |o| {
                    skip.binary_search(&o).is_ok() || found.contains(&o)
                }) {
                    found.insert(o);
                }
            }
            for o in found {
                contacts.push(Contact {
                    first: l.name.clone(),
                    second: self.world.id(o).to_owned(),
                    kind: ContactKind::World,
                });
            }
            centres.push(spheres);
        }
        for &(i, j) in &self.self_pairs {
            let touch = centres[i as usize].iter().any(|(a, ra)| {
                centres[j as usize]
                    .iter()
                    .any(|(b, rb)| (a - b).norm() <= ra + rb)
            });
            if touch {
                contacts.push(Contact {
                    first: self.robot.links[i as usize].name.clone(),
                    second: self.robot.links[j as usize].name.clone(),
                    kind: ContactKind::SelfCollision,
                });
            }
        }
        let attached = self.with_poses(q, |poses| {
            let mut v = Vec::new();
            for k in 0..self.attached.len() {
                for (other, kind) in self.attached_contacts(k, poses, true) {
                    v.push(Contact {
                        first: self.attached[k].id.clone(),
                        second: other,
                        kind,
                    });
                }
            }
            v
        });
        contacts.extend(attached);
        if contacts.is_empty() {
            Validity::Valid
        } else {
            contacts.sort_by(|a, b| (&a.first, &a.second).cmp(&(&b.first, &b.second)));
            contacts.dedup();
            Validity::Collision { contacts }
        }
    }

    /// Whether the straight joint-space motion from `a` to `b` is valid at the checker's
    /// resolution ([`DEFAULT_RESOLUTION`] unless set). `a` is assumed valid; `b` and
    /// `ceil(|b - a| * resolution) - 1` interior states are tested, in bisection order (the
    /// middle first), stopping at the first invalid state.
    #[must_use]
    pub fn motion_valid(&self, a: &[f64], b: &[f64]) -> bool {
        self.motion_valid_at(a, b, self.resolution)
    }

    /// [`Checker::motion_valid`] at a given resolution (samples per radian).
    #[must_use]
    pub fn motion_valid_at(&self, a: &[f64], b: &[f64], samples_per_radian: f64) -> bool {
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut guard) => self.motion_valid_with(a, b, samples_per_radian, &mut guard),
            Err(_) => {
                self.motion_valid_with(a, b, samples_per_radian, &mut CheckScratch::default())
            }
        })
    }

    /// [`Checker::motion_valid_at`] with buffers passed in.
    #[must_use]
    pub fn motion_valid_with(
        &self,
        a: &[f64],
        b: &[f64],
        samples_per_radian: f64,
        scratch: &mut CheckScratch,
    ) -> bool {
        let dof = self.dof();
        if a.len() != dof || b.len() != dof || !self.is_valid_with(b, scratch) {
            return false;
        }
        let dist = distance(a, b);
        let n = ((dist * samples_per_radian).ceil() as usize).max(1);
        if n <= 1 {
            return true;
        }
        let mut q = [0.0f64; 32];
        let mut heap = Vec::new();
        let q: &mut [f64] = if dof <= q.len() {
            &mut q[..dof]
        } else {
            heap.resize(dof, 0.0);
            &mut heap
        };
        // Bit-reversed order over the next power of two visits 1..n in bisection order.
        let bits = usize::BITS - (n - 1).leading_zeros();
        let size = 1usize << bits;
        for i in 1..size {
            let k = i.reverse_bits() >> (usize::BITS - bits);
            if k == 0 || k >= n {
                continue;
            }
            let t = k as f64 / n as f64;
            for d in 0..dof {
                q[d] = a[d] + (b[d] - a[d]) * t;
            }
            if !self.is_valid_with(q, scratch) {
                return false;
            }
        }
        true
    }
}

/// Euclidean joint-space distance.
#[must_use]
pub fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}
