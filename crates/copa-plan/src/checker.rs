//! The collision checker: the world, the robot, the allowed-collision matrix and attached
//! objects, with a fast conservative configuration test and motion (edge) validity.

use std::cell::RefCell;
use std::collections::BTreeSet;

use nalgebra::{Isometry3, IsometryMatrix3};
use parry3d::math::Isometry as PIso;
use parry3d::shape::{Ball, SharedShape};
use serde::Serialize;

use crate::convert::{
    Pose32, parry_from_iso, parry_from_pose32, pose32_from_iso, pose32_from_matrix,
};
use crate::error::{PlanError, Result};
use crate::kin::{Kin, LANES};
use crate::moveit::{AttachedObject, Scene};
use crate::robot::RobotCollision;
use crate::world::{BATCH, FAR, SPHERE_PAD, SphereBatch, World, point_box_dist2};

/// Default motion resolution: samples per radian of joint-space (Euclidean) distance.
pub const DEFAULT_RESOLUTION: f64 = 32.0;

/// Resolution of the final validation of every returned path (samples per radian).
pub const VALIDATION_RESOLUTION: f64 = 64.0;

/// How [`Checker::motion_valid`] tests a straight motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum MotionCheck {
    /// Proven free along the whole motion: each interval's middle is tested with spheres grown
    /// by the farthest they move within the interval (see [`Checker::motion_valid`]).
    #[default]
    Swept,
    /// Samples only ([`Checker::motion_valid_sampled`]): contacts between samples go unseen.
    Sampled,
}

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
    /// Per shape, its closed-form stand-in for the fast tests.
    fast: Vec<FastShape>,
    /// Bounding sphere in the chain link's frame.
    bound: [f32; 4],
    /// Per geometry link: may it be touched?
    touch: Vec<bool>,
    /// World objects it may touch (sorted indices).
    skip: Vec<u32>,
    /// Sweep bound of the object per chain variable (see [`crate::robot::SweepModel`]).
    sweep: Vec<f64>,
}

/// An attached shape as the fast tests see it.
#[derive(Debug, Clone, Copy)]
struct FastShape {
    /// Chain link from shape.
    local: Pose32,
    /// Bounding sphere in the chain link's frame.
    bound: [f32; 4],
    /// Half extents of a box (the held object's cells), tested in closed form; `None` for
    /// shapes left to parry.
    half: Option<[f32; 3]>,
}

/// Reusable buffers for [`Checker::is_valid_with`] (one per thread; the plain
/// [`Checker::is_valid`] keeps one per thread by itself).
#[derive(Debug, Default, Clone)]
pub struct CheckScratch {
    chain: Vec<IsometryMatrix3<f64>>,
    poses: Vec<Pose32>,
    pads: Pads,
    q: Vec<f64>,
    /// Intervals `[t0, t1]` of a motion still to be proven free, with the parts to test.
    pending: Vec<(f64, f64, Parts)>,
    /// Lists of [`Near`] shapes, one per geometry link a set: set 0 for the whole motion being
    /// tested, then one for every interval the halving split (its halves look there only).
    near: Vec<Near>,
    /// The set of lists an interval being tested hands to its halves.
    fresh: Vec<Near>,
    /// Intervals of the halving still to test: `[t0, t1]`, the parts to test and the set of
    /// [`Near`] lists to look in.
    halves: Vec<(f64, f64, Parts, u32)>,
    /// The middles of up to [`LANES`] queued intervals, variable by variable, lane by lane.
    lane_q: Vec<[f64; LANES]>,
    /// Their chain-link poses, configuration by configuration ([`Kin::poses_lanes`]).
    lane_poses: Vec<Pose32>,
    /// Batches of poses worked out lane by lane so far.
    lane_batches: u64,
    /// Every pose one configuration at a time (the reference for the lanes, in tests).
    scalar_only: bool,
    /// Where (the fractions of their motions) the last [`HINTS`] motions refused for a
    /// collision had a configuration in collision.
    refused_at: Hints,
    /// Motions refused at that place so far.
    hint_refusals: u64,
}

/// Places of collision that [`Hints`] keeps (see [`Checker::motion_valid_hinted`]).
const HINTS: usize = 4;

/// A part of the robot found in collision: a geometry link against the world, or a self pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    Link(usize),
    Pair(usize),
}

/// Where a link was found in collision: one of its fine spheres (an index into its list) and a
/// shape (hierarchy-order index) that it touched, without growth.
type Witness = Option<(u32, u32)>;

/// Fractions of a motion where earlier motions collided, the parts that did and, for a link,
/// where ([`Witness`]), the latest (or the latest to collide again) first.
#[derive(Debug, Clone, Copy)]
struct Hints {
    at: [(f64, Part, Witness); HINTS],
    n: usize,
    /// The [`Checker`] geometry the places were found with.
    geometry: u64,
}

impl Default for Hints {
    fn default() -> Self {
        Self {
            at: [(0.0, Part::Link(0), None); HINTS],
            n: 0,
            geometry: 0,
        }
    }
}

impl Hints {
    /// Puts `(t, part, witness)` first (moving it there when `(t, part)` is held already).
    fn note(&mut self, t: f64, part: Part, witness: Witness) {
        let k = self.at[..self.n]
            .iter()
            .position(|&(x, p, _)| x == t && p == part)
            .unwrap_or_else(|| {
                self.n = (self.n + 1).min(HINTS);
                self.n - 1
            });
        self.at.copy_within(..k, 1);
        self.at[0] = (t, part, witness);
    }
}

/// Most shapes kept in a [`Near`] list.
const NEAR: usize = 16;

/// The shapes (hierarchy-order indices) that a link's bound, grown by its sweep over an
/// interval of a motion, touches at the interval's middle: every sphere of the link at any point
/// of the interval, grown by the sweep of any interval inside it, lies inside that grown bound,
/// so the link's tests within the interval need no other shape. `count > NEAR` when there were
/// too many to keep.
#[derive(Debug, Clone, Copy)]
struct Near {
    count: usize,
    shapes: [u32; NEAR],
}

impl Near {
    /// No shapes.
    const EMPTY: Self = Self {
        count: 0,
        shapes: [0; NEAR],
    };

    /// The kept list, or `None` when it overflowed.
    #[inline(always)]
    fn list(&self) -> Option<&[u32]> {
        (self.count <= NEAR).then(|| &self.shapes[..self.count])
    }
}

/// How far (metres) each part may move over a whole motion, halved: sphere radii are grown by
/// these times the width of the interval (a fraction of the motion) a sample stands for.
#[derive(Debug, Default, Clone)]
struct Pads {
    /// Per geometry link, in the world frame.
    link: Vec<f32>,
    /// Per self pair: the second link relative to the first.
    pair: Vec<f32>,
    /// Per attached object, in the world frame.
    attached: Vec<f32>,
    /// The largest of them all.
    max: f32,
    /// Per moving path joint ([`Checker::axes`]), its motion over the whole motion.
    joint: Vec<f32>,
    /// Per geometry link and moving path joint, half the sweep of the link relative to that
    /// joint's child link over the whole motion (`axes.len()` values a link).
    tail: Vec<f32>,
    /// Per geometry link and moving path joint, the joint's share of the link's loose padding
    /// (the same layout).
    share: Vec<f32>,
    /// Per moving path joint, its signed motion over the whole motion (empty when a moving
    /// joint is prismatic or there are more than [`AXES_AT`]: the velocity bound is not used).
    signed: Vec<f32>,
    /// Per geometry link, half a bound on the acceleration of its points along the motion
    /// (metres per unit of the motion's parameter squared); see [`Checker::tight_pad_at`].
    accel: Vec<f32>,
}

/// A set of parts to test: bit `i` of `links` for geometry link `i`, bit `k` of `pairs` for
/// self pair `k`; parts beyond the 64th are always tested.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Parts {
    links: u64,
    pairs: u64,
}

impl Parts {
    #[inline(always)]
    fn link(self, i: usize) -> bool {
        i >= 64 || (self.links >> i) & 1 == 1
    }
    #[inline(always)]
    fn pair(self, k: usize) -> bool {
        k >= 64 || (self.pairs >> k) & 1 == 1
    }
}

/// Above this growth (metres) the motion test stops at a link's groups of spheres: a grown
/// group that touches something leaves the part to be proven on the halves of the interval,
/// where testing every fine sphere is more likely to pay off.
const COARSE_ABOVE: f32 = 0.03;

/// Moving joints whose world axes [`Checker::axes_at`] keeps.
const AXES_AT: usize = 8;

/// World directions and origins of the moving path joints at one configuration.
#[derive(Debug, Clone, Copy)]
struct AxesAt {
    /// Per coordinate, the directions lane by lane (joint `k` in lane `k`; 0 for joints that
    /// are not revolute).
    dir: [[f32; AXES_AT]; 3],
    /// Per coordinate, the origins lane by lane.
    origin: [[f32; AXES_AT]; 3],
}

/// A revolute joint's unit axis and origin in the world frame, given its child's pose.
#[inline(always)]
fn axis_in_world(p: &Pose32, j: &JointAxis) -> ([f32; 3], [f32; 3]) {
    (
        [
            p.r[0][0] * j.axis[0] + p.r[0][1] * j.axis[1] + p.r[0][2] * j.axis[2],
            p.r[1][0] * j.axis[0] + p.r[1][1] * j.axis[1] + p.r[1][2] * j.axis[2],
            p.r[2][0] * j.axis[0] + p.r[2][1] * j.axis[1] + p.r[2][2] * j.axis[2],
        ],
        p.t,
    )
}

/// Intervals of a motion are split until the largest padding is below this (metres); a motion
/// not proven free by then is refused.
const MIN_PAD: f32 = 2e-5;

/// Most intervals one motion test looks at: a motion whose proof would take more is refused,
/// which bounds the work (and the memory) of a test whatever the spheres (a sphere hundreds of
/// kilometres out, say, grows so fast that its proof would halve intervals past any count). On
/// the MotionBenchMaker Panda problems no motion comes near it.
const MAX_INTERVALS: usize = 1 << 16;

/// The halving test of a motion starts from intervals in which no part grows by more than this
/// (metres): tests with larger growth seldom prove a part free near the shapes of a scene, so
/// starting from the whole motion spent configurations on them (on the MotionBenchMaker Panda
/// problems, starting here cut the median planning time by a quarter).
const FIRST_GROWTH: f32 = 0.2;

/// Most first intervals of a motion.
const MAX_FIRST: usize = 1 << 12;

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
    /// Per self pair, the sweep bound of the second link relative to the first, per chain
    /// variable (flattened, `dof` values a pair).
    pair_sweep: Vec<f64>,
    /// Whether every sweep bound is finite, so motions can be proven free between samples.
    sweep_ok: bool,
    motion_check: MotionCheck,
    /// The moving joints of the chain's path, for the configuration-dependent growth.
    axes: Vec<JointAxis>,
    /// Forward kinematics straight into f32 poses (`None` for a chain it cannot follow).
    kin: Option<Kin>,
    /// Per geometry link, the radius of its bounding sphere.
    bound_r: Vec<f32>,
    /// Per geometry link, its first [`GROUP_LANES`] groups' bounds lane by lane.
    group_lanes: Vec<GroupLanes>,
    /// Bit `i` for each of the first 64 geometry links that moves with the chain's joints.
    moving: u64,
    /// Names this checker's geometry (a new number whenever its parts change), so that the
    /// collision places a thread's buffers keep ([`Hints`]) are used only with the parts they
    /// were found with: another checker's link or self-pair numbers may not exist here.
    geometry: u64,
}

/// The source of [`Checker`] geometry numbers.
static GEOMETRY: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

/// A [`Checker`] geometry number not given before.
fn new_geometry() -> u64 {
    GEOMETRY.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// Most groups of a link that [`GroupLanes`] holds (the most [`Checker::group_masks`] takes).
const GROUP_LANES: usize = 32;

/// A link's group bounds in its chain link's frame, coordinate by coordinate, lane by lane, so
/// that placing them all is a few vector operations.
#[derive(Debug, Clone)]
struct GroupLanes {
    /// Per coordinate, the centres (0 past the link's groups).
    c: [[f32; GROUP_LANES]; 3],
    /// The radii (0 past the link's groups).
    r: [f32; GROUP_LANES],
    /// How many groups are held.
    n: usize,
}

impl GroupLanes {
    fn of(l: &crate::robot::LinkGeom) -> Self {
        let mut g = Self {
            c: [[0.0; GROUP_LANES]; 3],
            r: [0.0; GROUP_LANES],
            n: l.clusters.len().min(GROUP_LANES),
        };
        for (k, c) in l.clusters.iter().take(GROUP_LANES).enumerate() {
            for a in 0..3 {
                g.c[a][k] = c.bound[a];
            }
            g.r[k] = c.bound[3];
        }
        g
    }

    /// The first `L` (at most [`GROUP_LANES`]) group bounds placed at `pose` (the arithmetic of
    /// [`Pose32::apply`], so the same centres), radii grown by `pad`; lanes past the groups are
    /// points of radius 0 far from every shape.
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn placed<const L: usize>(
        &self,
        pose: &Pose32,
        pad: f32,
    ) -> ([f32; L], [f32; L], [f32; L], [f32; L]) {
        let (mut x, mut y, mut z, mut r) = ([0.0f32; L], [0.0f32; L], [0.0f32; L], [0.0f32; L]);
        let (cx, cy, cz, cr) = (
            &self.c[0][..L],
            &self.c[1][..L],
            &self.c[2][..L],
            &self.r[..L],
        );
        let (m, t) = (&pose.r, &pose.t);
        for k in 0..L {
            let (a, b, c) = (cx[k], cy[k], cz[k]);
            x[k] = m[0][0] * a + m[0][1] * b + m[0][2] * c + t[0];
            y[k] = m[1][0] * a + m[1][1] * b + m[1][2] * c + t[1];
            z[k] = m[2][0] * a + m[2][1] * b + m[2][2] * c + t[2];
            r[k] = cr[k] + pad;
        }
        for k in self.n.min(L)..L {
            (x[k], y[k], z[k], r[k]) = (FAR, FAR, FAR, 0.0);
        }
        (x, y, z, r)
    }
}

/// Geometry links whose bound centres [`Checker::bound_centres`] keeps.
const BOUNDS: usize = 32;

/// A moving joint of the chain's path as the growth bound needs it.
#[derive(Debug, Clone, Copy)]
struct JointAxis {
    /// Position on the path (chain link `path + 1` is its child).
    path: usize,
    /// Unit axis in the child link's frame.
    axis: [f32; 3],
    var: usize,
    mult: f32,
    /// The signed multiplier (`mult` is its magnitude).
    sign: f32,
    revolute: bool,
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
            pair_sweep: Vec::new(),
            sweep_ok: false,
            motion_check: MotionCheck::Swept,
            axes: Vec::new(),
            kin: None,
            bound_r: Vec::new(),
            group_lanes: Vec::new(),
            moving: 0,
            geometry: 0,
        };
        me.kin = Kin::new(me.robot.robot(), me.robot.chain());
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
        if n == self.attached.len() {
            return false;
        }
        self.geometry = new_geometry();
        true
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

    /// Chooses how motions are tested ([`MotionCheck::Swept`] unless set).
    pub fn set_motion_check(&mut self, check: MotionCheck) {
        self.motion_check = check;
    }

    /// How motions are tested. [`MotionCheck::Swept`] falls back to sampling for a robot whose
    /// motion bounds are unknown (see [`Checker::motion_is_proven`]).
    #[must_use]
    pub fn motion_check(&self) -> MotionCheck {
        self.motion_check
    }

    /// Whether [`Checker::motion_valid`] proves motions free between its samples (the swept
    /// test is chosen and the robot's motion bounds are known).
    #[must_use]
    pub fn motion_is_proven(&self) -> bool {
        self.sweep_ok && self.motion_check == MotionCheck::Swept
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
        let mut fast = Vec::new();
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
            fast.push(FastShape {
                local: pose32_from_iso(&shape_pose),
                bound: [bs.center.x, bs.center.y, bs.center.z, bs.radius],
                half: match shape {
                    crate::moveit::ShapeSpec::Box { half_extents } => Some([
                        half_extents.x as f32,
                        half_extents.y as f32,
                        half_extents.z as f32,
                    ]),
                    _ => None,
                },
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
        let sweep = self.robot.sweep_of(chain_link, &bound);
        Ok(AttachedRt {
            sweep,
            id: object.id.clone(),
            chain_link,
            shapes,
            fast,
            bound,
            touch,
            skip: Vec::new(),
        })
    }

    /// Recomputes the pair lists after a change of the allowed collisions or attachments.
    fn refresh(&mut self) {
        self.geometry = new_geometry();
        let links = &self.robot.links;
        self.bound_r = links.iter().map(|l| l.bound[3]).collect();
        self.group_lanes = links.iter().map(GroupLanes::of).collect();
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
        self.moving = self
            .is_static
            .iter()
            .take(64)
            .enumerate()
            .filter(|(_, s)| !**s)
            .fold(0, |m, (i, _)| m | 1 << i);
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
        let dof = self.robot.dof();
        self.pair_sweep.clear();
        for &(i, j) in &self.self_pairs {
            let (a, b) = (&links[i as usize], &links[j as usize]);
            let (up, down) = if a.chain_link <= b.chain_link {
                (a, b)
            } else {
                (b, a)
            };
            let rel = self.robot.relative_sweep(down, up.chain_link);
            self.pair_sweep
                .extend((0..dof).map(|v| rel.get(v).copied().unwrap_or(f64::INFINITY)));
        }
        self.axes = self.robot.sweep.as_ref().map_or_else(Vec::new, |m| {
            m.joints
                .iter()
                .zip(&m.axes)
                .enumerate()
                .filter_map(|(path, (j, a))| {
                    j.map(|(var, mult, prismatic)| JointAxis {
                        path,
                        axis: [a[0] as f32, a[1] as f32, a[2] as f32],
                        var,
                        mult: mult as f32,
                        sign: m.signs.get(path).copied().unwrap_or(0.0) as f32,
                        revolute: !prismatic,
                    })
                })
                .collect()
        });
        let moving = |i: usize| !self.is_static[i];
        self.sweep_ok = self.robot.sweep.is_some()
            && links
                .iter()
                .enumerate()
                .filter(|(i, _)| moving(*i))
                .all(|(_, l)| l.sweep.iter().all(|c| c.is_finite()))
            && self.pair_sweep.iter().all(|c| c.is_finite())
            && self
                .attached
                .iter()
                .all(|a| a.sweep.iter().all(|c| c.is_finite()));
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
                    && let Some(o) = self.link_world(i, &p32[l.chain_link], 0.0)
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
            Ok(mut guard) => {
                let CheckScratch { chain, poses, .. } = &mut *guard;
                self.poses_in(q, chain, poses, f)
            }
            // Re-entered from inside a check (never in this crate): use fresh buffers.
            Err(_) => self.poses_in(q, &mut Vec::new(), &mut Vec::new(), f),
        })
    }

    #[inline]
    fn poses_in<R>(
        &self,
        q: &[f64],
        chain: &mut Vec<IsometryMatrix3<f64>>,
        poses: &mut Vec<Pose32>,
        f: impl FnOnce(&[Pose32]) -> R,
    ) -> R {
        self.poses_upto(q, usize::MAX, chain, poses, f)
    }

    /// [`Checker::poses_in`] that may stop after the first `upto` chain links (`f` then gets
    /// only those).
    #[inline]
    fn poses_upto<R>(
        &self,
        q: &[f64],
        upto: usize,
        chain: &mut Vec<IsometryMatrix3<f64>>,
        poses: &mut Vec<Pose32>,
        f: impl FnOnce(&[Pose32]) -> R,
    ) -> R {
        let n = self.robot.chain().link_names().len();
        if let Some(kin) = self.kin.as_ref().filter(|_| q.len() == self.dof()) {
            if poses.len() < n {
                poses.resize(n, Pose32::IDENTITY);
            }
            let n = n.min(upto);
            kin.poses(q, &mut poses[..n]);
            return f(&poses[..n]);
        }
        if chain.len() < n {
            chain.resize(n, IsometryMatrix3::identity());
        }
        if poses.len() < n {
            poses.resize(n, Pose32::IDENTITY);
        }
        // The length was checked by the caller; a failure leaves identity poses, which the
        // limits check makes unreachable.
        let _ = self.robot.chain().link_poses_into(q, &mut chain[..n]);
        for (p, m) in poses.iter_mut().zip(&chain[..n]) {
            *p = pose32_from_matrix(m);
        }
        f(&poses[..n])
    }

    /// The first world object link `i` touches at chain-link pose `pose`, every sphere grown
    /// by `pad` metres.
    #[inline]
    fn link_world(&self, i: usize, pose: &Pose32, pad: f32) -> Option<u32> {
        self.link_world_tight(i, pose, pad, || pad)
    }

    /// [`Checker::link_world`] with the bound grown by `loose` and, once the bound is near a
    /// shape, every sphere grown by `tight()` (which must not exceed `loose`).
    #[inline]
    fn link_world_tight(
        &self,
        i: usize,
        pose: &Pose32,
        loose: f32,
        tight: impl FnOnce() -> f32,
    ) -> Option<u32> {
        self.link_world_upto(i, pose, loose, tight, f32::INFINITY, None, None)
    }

    /// [`Checker::link_world_tight`] that stops at the groups when the growth exceeds
    /// `coarse_above` (a group that touches a shape counts as a contact of its object, so the
    /// answer is still conservative), among the shapes `near` when given (a superset of those
    /// the grown bound can touch) instead of the whole world. When `keep` is given it receives
    /// the shapes the bound grown by `loose` touches (its count exceeds [`NEAR`] when they were
    /// too many to list; it is left unset when that bound touches nothing).
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn link_world_upto(
        &self,
        i: usize,
        pose: &Pose32,
        loose: f32,
        tight: impl FnOnce() -> f32,
        coarse_above: f32,
        near: Option<&[u32]>,
        keep: Option<&mut Near>,
    ) -> Option<u32> {
        let pad = loose;
        const MAX: usize = NEAR;
        let l = &self.robot.links[i];
        let skip = &self.link_skip[i];
        let skip_fn = |o: u32| !skip.is_empty() && skip.binary_search(&o).is_ok();
        // One traversal for the link's bounding sphere; the groups and fine spheres are then
        // tested against the shapes it touches only (each lies inside the bound).
        let mut cands = [0u32; MAX];
        let bc = place(pose, &l.bound);
        let mut n = match near {
            Some(list) => self.world.filter(list, bc, l.bound[3] + pad, &mut cands),
            None => self
                .world
                .collect(bc, l.bound[3] + pad, skip_fn, &mut cands),
        };
        if n == 0 {
            return None;
        }
        if let Some(k) = keep {
            k.count = n;
            if n <= MAX {
                k.shapes[..n].copy_from_slice(&cands[..n]);
            }
        }
        let tight = tight();
        let pad = if tight < pad {
            if n <= MAX {
                // The bound grown by the tighter growth only.
                let mut kept = [0u32; MAX];
                n = self
                    .world
                    .filter(&cands[..n], bc, l.bound[3] + tight, &mut kept);
                if n == 0 {
                    return None;
                }
                cands = kept;
            }
            tight
        } else {
            pad
        };
        if n > MAX {
            return self.link_world_deep(i, pose, pad);
        }
        let coarse = pad > coarse_above;
        let mut sub = [0u32; MAX];
        // Per candidate, the groups it touches, all groups at once.
        let mut masks = [0u64; MAX];
        let masks = &mut masks[..n];
        let groups = l.clusters.len();
        let g = &self.group_lanes[i];
        if groups <= 4 {
            self.group_masks::<4>(l, g, pose, pad, &cands[..n], masks);
        } else if groups <= 8 {
            self.group_masks::<8>(l, g, pose, pad, &cands[..n], masks);
        } else if groups <= 12 {
            self.group_masks::<12>(l, g, pose, pad, &cands[..n], masks);
        } else if groups <= 16 {
            self.group_masks::<16>(l, g, pose, pad, &cands[..n], masks);
        } else if groups <= 20 {
            self.group_masks::<20>(l, g, pose, pad, &cands[..n], masks);
        } else if groups <= 24 {
            self.group_masks::<24>(l, g, pose, pad, &cands[..n], masks);
        } else if groups <= GROUP_LANES {
            self.group_masks::<GROUP_LANES>(l, g, pose, pad, &cands[..n], masks);
        } else {
            return self.link_world_groups(i, pose, pad, coarse, &cands[..n]);
        }
        let mut todo = masks.iter().fold(0u64, |a, m| a | m);
        while todo != 0 {
            let k = todo.trailing_zeros() as usize;
            todo &= todo - 1;
            let mut m = 0;
            for (&o, mask) in cands[..n].iter().zip(masks.iter()) {
                if (mask >> k) & 1 == 1 {
                    sub[m] = o;
                    m += 1;
                }
            }
            let c = &l.clusters[k];
            if coarse {
                return Some(self.world.object_of(sub[0]));
            }
            if let Some(o) = self.fine_hit(l, c, pose, pad, &sub[..m]) {
                return Some(o);
            }
        }
        None
    }

    /// The fine spheres of group `c` of link `l` at `pose`, grown by `pad`, against the shapes
    /// `sub` its bound touches: the object of the first one hit.
    #[inline(never)]
    fn fine_hit(
        &self,
        l: &crate::robot::LinkGeom,
        c: &crate::robot::Cluster,
        pose: &Pose32,
        pad: f32,
        sub: &[u32],
    ) -> Option<u32> {
        let fine = &l.fine[c.start as usize..c.end as usize];
        if fine.len() <= BATCH {
            let batch = SphereBatch::place(pose, fine, pad);
            return self.world.batch_hit_among(sub, &batch);
        }
        fine.iter()
            .find_map(|s| self.world.hit_among(sub, place(pose, s), s[3] + pad))
    }

    /// For link `l` (at most `L` groups) at chain-link pose `pose`, every group's bound grown
    /// by `pad` against each candidate shape at once: `masks[j]` gets bit `k` when group `k`
    /// touches `cands[j]` (the test [`World::filter`] makes).
    #[inline(never)]
    fn group_masks<const L: usize>(
        &self,
        l: &crate::robot::LinkGeom,
        g: &GroupLanes,
        pose: &Pose32,
        pad: f32,
        cands: &[u32],
        masks: &mut [u64],
    ) {
        let (x, y, z, r) = g.placed::<L>(pose, pad);
        let used = if l.clusters.len() >= 64 {
            u64::MAX
        } else {
            (1u64 << l.clusters.len()) - 1
        };
        for (&o, m) in cands.iter().zip(masks.iter_mut()) {
            *m = self.world.lanes_touching(o, &x, &y, &z, &r) & used;
        }
    }

    /// The group and fine-sphere stage of [`Checker::link_world_upto`] one group at a time
    /// (links with more groups than [`Checker::group_masks`] holds).
    fn link_world_groups(
        &self,
        i: usize,
        pose: &Pose32,
        pad: f32,
        coarse: bool,
        cands: &[u32],
    ) -> Option<u32> {
        let l = &self.robot.links[i];
        let mut sub = [0u32; NEAR];
        for c in &l.clusters {
            let m = self
                .world
                .filter(cands, place(pose, &c.bound), c.bound[3] + pad, &mut sub);
            if m == 0 {
                continue;
            }
            if coarse {
                return Some(self.world.object_of(sub[0]));
            }
            if let Some(o) = self.fine_hit(l, c, pose, pad, &sub[..m]) {
                return Some(o);
            }
        }
        None
    }

    /// [`Checker::link_world`] by traversals of the hierarchy at every level (for links near
    /// many shapes, such as a dense voxel cloud).
    fn link_world_deep(&self, i: usize, pose: &Pose32, pad: f32) -> Option<u32> {
        let l = &self.robot.links[i];
        let skip = &self.link_skip[i];
        let skip_fn = |o: u32| !skip.is_empty() && skip.binary_search(&o).is_ok();
        for c in &l.clusters {
            if self
                .world
                .sphere_hit(place(pose, &c.bound), c.bound[3] + pad, skip_fn)
                .is_none()
            {
                continue;
            }
            for s in &l.fine[c.start as usize..c.end as usize] {
                if let Some(o) = self.world.sphere_hit(place(pose, s), s[3] + pad, skip_fn) {
                    return Some(o);
                }
            }
        }
        None
    }

    /// The world centres of the first [`BOUNDS`] geometry links' bounding spheres at chain-link
    /// poses `poses`.
    #[inline(always)]
    fn bound_centres(&self, poses: &[Pose32]) -> [[f32; 3]; BOUNDS] {
        let mut out = [[0.0; 3]; BOUNDS];
        for (o, l) in out.iter_mut().zip(&self.robot.links) {
            *o = place(&poses[l.chain_link], &l.bound);
        }
        out
    }

    /// Whether the bounding spheres of links `i` and `j` (centres from
    /// [`Checker::bound_centres`]), `j`'s grown by `pad`, are apart, so the links cannot touch:
    /// the first test of [`Checker::links_touch_upto`]. False for links beyond [`BOUNDS`].
    #[inline(always)]
    fn bounds_apart(&self, centres: &[[f32; 3]; BOUNDS], i: usize, j: usize, pad: f32) -> bool {
        match (
            centres.get(i),
            centres.get(j),
            self.bound_r.get(i),
            self.bound_r.get(j),
        ) {
            (Some(&a), Some(&b), Some(&ra), Some(&rb)) => !spheres_touch(a, ra, b, rb + pad),
            _ => false,
        }
    }

    /// Whether links `i` and `j` touch, the spheres of `j` grown by `pad` metres.
    #[inline]
    fn links_touch(&self, i: usize, j: usize, poses: &[Pose32], pad: f32) -> bool {
        self.links_touch_upto(i, j, poses, pad, || pad, f32::INFINITY)
    }

    /// [`Checker::links_touch`] with the bounds grown by `loose` and, once they touch, the
    /// spheres by `tight()` (which must not exceed `loose`); it stops at the groups when the
    /// growth exceeds `coarse_above` (touching groups count as a contact).
    #[inline]
    fn links_touch_upto(
        &self,
        i: usize,
        j: usize,
        poses: &[Pose32],
        loose: f32,
        tight: impl FnOnce() -> f32,
        coarse_above: f32,
    ) -> bool {
        let (a, b) = (&self.robot.links[i], &self.robot.links[j]);
        let (pa, pb) = (&poses[a.chain_link], &poses[b.chain_link]);
        let bb = place(pb, &b.bound);
        if !spheres_touch(place(pa, &a.bound), a.bound[3], bb, b.bound[3] + loose) {
            return false;
        }
        let pad = tight().min(loose);
        if pad < loose && !spheres_touch(place(pa, &a.bound), a.bound[3], bb, b.bound[3] + pad) {
            return false;
        }
        let coarse = pad > coarse_above;
        const GROUPS: usize = 32;
        const PER_GROUP: usize = 48;
        if b.clusters.len() > GROUPS
            || b.clusters
                .iter()
                .any(|c| (c.end - c.start) as usize > PER_GROUP)
        {
            return self.links_touch_slow(a, b, pa, pb, pad);
        }
        // b's group centres once; a group's fine centres once per overlapping group pair.
        let ab = place(pa, &a.bound);
        let mut bc = [[0.0f32; 3]; GROUPS];
        // The groups of b that a's bound reaches.
        let mut near = 0u32;
        for (k, (slot, c)) in bc.iter_mut().zip(&b.clusters).enumerate() {
            *slot = place(pb, &c.bound);
            if spheres_touch(ab, a.bound[3], *slot, c.bound[3] + pad) {
                near |= 1 << k;
            }
        }
        if near == 0 {
            return false;
        }
        let mut bf = [[0.0f32; 3]; PER_GROUP];
        for ca in &a.clusters {
            let cac = place(pa, &ca.bound);
            if !spheres_touch(cac, ca.bound[3], bb, b.bound[3] + pad) {
                continue;
            }
            for (k, cb) in b.clusters.iter().enumerate() {
                let cbc = bc[k];
                if near & (1 << k) == 0 || !spheres_touch(cac, ca.bound[3], cbc, cb.bound[3] + pad)
                {
                    continue;
                }
                if coarse {
                    return true;
                }
                let fine_b = &b.fine[cb.start as usize..cb.end as usize];
                let mut placed = None;
                let mut placed_b = false;
                for sa in &a.fine[ca.start as usize..ca.end as usize] {
                    let sac = place(pa, sa);
                    if !spheres_touch(sac, sa[3], cbc, cb.bound[3] + pad) {
                        continue;
                    }
                    if fine_b.len() <= BATCH {
                        // b's group placed once, tested against each sphere of a in one pass.
                        let batch =
                            placed.get_or_insert_with(|| SphereBatch::place(pb, fine_b, pad));
                        if batch.touches(sac, sa[3]) {
                            return true;
                        }
                        continue;
                    }
                    if !placed_b {
                        for (slot, sb) in bf.iter_mut().zip(fine_b) {
                            *slot = place(pb, sb);
                        }
                        placed_b = true;
                    }
                    for (c, sb) in bf.iter().zip(fine_b) {
                        if spheres_touch(sac, sa[3], *c, sb[3] + pad) {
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
        pad: f32,
    ) -> bool {
        for ca in &a.clusters {
            let cac = place(pa, &ca.bound);
            for cb in &b.clusters {
                let cbc = place(pb, &cb.bound);
                if !spheres_touch(cac, ca.bound[3], cbc, cb.bound[3] + pad) {
                    continue;
                }
                for sa in &a.fine[ca.start as usize..ca.end as usize] {
                    let sac = place(pa, sa);
                    for sb in &b.fine[cb.start as usize..cb.end as usize] {
                        if spheres_touch(sac, sa[3], place(pb, sb), sb[3] + pad) {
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
    /// false. The object is grown by `pad` metres and link `i` by `link_pads[i]` (0 when the
    /// slice is shorter). Boxes are tested in closed form, unless `reference` asks for parry
    /// on every shape.
    fn attached_contacts(
        &self,
        k: usize,
        poses: &[Pose32],
        all: bool,
        pad: f32,
        link_pads: &[f32],
        reference: bool,
    ) -> Vec<(String, ContactKind)> {
        let a = &self.attached[k];
        let mut out = Vec::new();
        let pose = &poses[a.chain_link];
        let bc = place(pose, &a.bound);
        let skip_fn = |o: u32| !a.skip.is_empty() && a.skip.binary_search(&o).is_ok();
        if self
            .world
            .sphere_hit(bc, a.bound[3] + pad, skip_fn)
            .is_some()
        {
            let mut seen = BTreeSet::new();
            for s in 0..a.shapes.len() {
                let f = &a.fast[s];
                let shape = a.shapes[s].1.as_ref();
                let skip_seen = |o: u32| skip_fn(o) || seen.contains(&o);
                let hit = match f.half {
                    Some(half) if !reference => self.world.box_hit(
                        &pose.compose(&f.local),
                        half,
                        pad,
                        shape,
                        || self.attached_pose(k, s, poses),
                        skip_seen,
                    ),
                    _ => {
                        let sp = self.attached_pose(k, s, poses);
                        self.world
                            .intersects_shape_within(shape, &sp, pad, skip_seen)
                    }
                };
                if let Some(o) = hit {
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
            let grow = pad + link_pads.get(i).copied().unwrap_or(0.0);
            if !spheres_touch(bc, a.bound[3] + grow, place(lp, &l.bound), l.bound[3]) {
                continue;
            }
            let hit = (0..a.shapes.len()).any(|s| {
                let f = &a.fast[s];
                if let (Some(half), false) = (f.half, reference) {
                    let sc = place(pose, &f.bound);
                    let inv = pose.compose(&f.local).inverse();
                    return l.clusters.iter().any(|c| {
                        spheres_touch(sc, f.bound[3] + grow, place(lp, &c.bound), c.bound[3])
                            && l.fine[c.start as usize..c.end as usize].iter().any(|fs| {
                                let p = inv.apply(place(lp, fs));
                                let r = fs[3] + SPHERE_PAD + grow;
                                point_box_dist2(p, half) <= r * r
                            })
                    });
                }
                let sp = self.attached_pose(k, s, poses);
                let shape = a.shapes[s].1.as_ref();
                l.clusters.iter().any(|c| {
                    spheres_touch(bc, a.bound[3] + grow, place(lp, &c.bound), c.bound[3])
                        && l.fine[c.start as usize..c.end as usize].iter().any(|f| {
                            let fc = place(lp, f);
                            let ball = Ball::new(f[3] + SPHERE_PAD + grow);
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
        let CheckScratch { chain, poses, .. } = scratch;
        self.poses_in(q, chain, poses, |poses| self.free(poses))
    }

    /// The grown test of [`Checker::free`] with a third answer: `Some(true)` free even grown,
    /// `Some(false)` in collision without growth, `None` free only without growth. A part
    /// whose grown test hits is tested again ungrown at once, and the other parts are still
    /// tested, so that a real collision anywhere ends the motion.
    #[inline]
    fn free_grown(&self, poses: &[Pose32], pads: &Pads, w: f32, on: Parts) -> Option<bool> {
        let mut sure = true;
        for (i, l) in self.robot.links.iter().enumerate() {
            if self.is_static[i] || !on.link(i) {
                continue;
            }
            let pose = &poses[l.chain_link];
            let pad = if sure {
                pads.link.get(i).map_or(0.0, |p| p * w)
            } else {
                0.0
            };
            let hit = if pad > 0.0 && pads.tail.len() == self.axes.len() * self.robot.links.len() {
                self.link_world_tight(i, pose, pad, || self.tight_pad(i, poses, pads, w))
            } else {
                self.link_world(i, pose, pad)
            };
            if hit.is_some() {
                if pad == 0.0 {
                    return Some(false);
                }
                if self.link_world(i, pose, 0.0).is_some() {
                    return Some(false);
                }
                sure = false;
            }
        }
        for (k, &(i, j)) in self.self_pairs.iter().enumerate() {
            if !on.pair(k) {
                continue;
            }
            let pad = if sure {
                pads.pair.get(k).map_or(0.0, |p| p * w)
            } else {
                0.0
            };
            let (i, j) = (i as usize, j as usize);
            let hit = if pad > 0.0 && pads.tail.len() == self.axes.len() * self.robot.links.len() {
                let (ci, cj) = (
                    self.robot.links[i].chain_link,
                    self.robot.links[j].chain_link,
                );
                let (up, down) = if ci <= cj { (ci, j) } else { (cj, i) };
                self.links_touch_upto(
                    i,
                    j,
                    poses,
                    pad,
                    || self.tight_pad_from(down, poses, pads, w, up),
                    f32::INFINITY,
                )
            } else {
                self.links_touch(i, j, poses, pad)
            };
            if hit {
                if pad == 0.0 {
                    return Some(false);
                }
                if self.links_touch(i, j, poses, 0.0) {
                    return Some(false);
                }
                sure = false;
            }
        }
        if !self.attached.is_empty() {
            let scaled: Vec<f32> = pads.link.iter().map(|p| p * w).collect();
            for k in 0..self.attached.len() {
                let pad = pads.attached.get(k).map_or(0.0, |p| p * w);
                if !self
                    .attached_contacts(k, poses, false, pad, &scaled, false)
                    .is_empty()
                {
                    if !self
                        .attached_contacts(k, poses, false, 0.0, &[], false)
                        .is_empty()
                    {
                        return Some(false);
                    }
                    sure = false;
                }
            }
        }
        sure.then_some(true)
    }

    /// Whether the configuration with chain-link poses `poses` is free (within the limits).
    #[inline]
    fn free(&self, poses: &[Pose32]) -> bool {
        for (i, l) in self.robot.links.iter().enumerate() {
            if !self.is_static[i] && self.link_world(i, &poses[l.chain_link], 0.0).is_some() {
                return false;
            }
        }
        let centres = self.bound_centres(poses);
        for &(i, j) in &self.self_pairs {
            let (i, j) = (i as usize, j as usize);
            if !self.bounds_apart(&centres, i, j, 0.0) && self.links_touch(i, j, poses, 0.0) {
                return false;
            }
        }
        (0..self.attached.len()).all(|k| {
            self.attached_contacts(k, poses, false, 0.0, &[], false)
                .is_empty()
        })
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
                if self.links_touch(i as usize, j as usize, poses, 0.0) {
                    contacts.push(Contact {
                        first: self.robot.links[i as usize].name.clone(),
                        second: self.robot.links[j as usize].name.clone(),
                        kind: ContactKind::SelfCollision,
                    });
                }
            }
            for k in 0..self.attached.len() {
                for (other, kind) in self.attached_contacts(k, poses, true, 0.0, &[], false) {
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
                for (other, kind) in self.attached_contacts(k, poses, true, 0.0, &[], true) {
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

    /// Whether the straight joint-space motion from `a` to `b` is valid: proven free along its
    /// whole length, not only at samples (so it passes a sampled check at any resolution, the
    /// checker's included).
    ///
    /// An interval of the motion is tested once, at its middle, with every sphere grown by the
    /// farthest its centre can move within the interval (from the joint-space step and bounds on
    /// each link's distance from each joint axis; self pairs by their relative motion), so a free
    /// grown middle proves the whole interval free. `b` is tested first; then the motion is cut
    /// into the fewest equal intervals (a power of two) in which no part grows by more than 20 cm,
    /// tested middle first in bisection order, and intervals are halved breadth first, and each
    /// part (a link against the world, or a self pair) is dropped from an interval's halves once
    /// it is proven free over the interval: parts far from everything are proven by a few
    /// configurations, parts near a shape by as many as their clearance needs. A part that is in
    /// collision at a middle refuses the motion at once, and one still unproven when the growth
    /// is below 20 um is refused too. Before the halving, the shapes each link's bound can reach
    /// anywhere on the motion are collected once; every later test of that link looks at those
    /// only. While the growth exceeds 3 cm a link's test stops at its groups of spheres (a group
    /// that touches a shape leaves the part to the halves). With attached objects, or more than
    /// 64 links or self pairs, the motion is cut into `ceil(|b - a| * resolution)` equal
    /// intervals instead, split further where needed. Every configuration on an accepted motion
    /// passes [`Checker::is_valid`]. For robots without such bounds (an unlimited prismatic
    /// joint) it falls back to [`Checker::motion_valid_sampled`] at the resolution
    /// ([`DEFAULT_RESOLUTION`] unless set).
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

    /// [`Checker::motion_valid_at`], or [`Checker::motion_valid_hinted`] when `b_valid`, on
    /// the thread's own buffers (shared by the planner's searches and the simplification that
    /// follows, so it starts from the places where the search's last motions collided), with
    /// those places tested first (see [`Checker::motion_valid_hinted`]; the same answers).
    pub(crate) fn motion_valid_at_ends(
        &self,
        a: &[f64],
        b: &[f64],
        samples_per_radian: f64,
        b_valid: bool,
    ) -> bool {
        if !self.motion_is_proven() {
            return self.motion_valid_at(a, b, samples_per_radian);
        }
        let test = |scratch: &mut CheckScratch| {
            if b_valid {
                self.motion_valid_hinted(a, b, samples_per_radian, scratch)
            } else {
                self.motion_swept(a, b, samples_per_radian, scratch, true, false, true)
            }
        };
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut guard) => test(&mut guard),
            Err(_) => test(&mut CheckScratch::default()),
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
        if !self.motion_is_proven() {
            return self.motion_valid_sampled_with(a, b, samples_per_radian, scratch);
        }
        self.motion_swept(a, b, samples_per_radian, scratch, true, false, false)
    }

    /// [`Checker::motion_valid_with`] for a motion whose end `b` is known to pass
    /// [`Checker::is_valid`] (a waypoint of a valid path, a point on one of its motions, a node
    /// of a tree), with the same answer: the swept test skips its first, ungrown test of `b`
    /// (the halving proves `b` free with the rest of the motion), and first tests, at the
    /// fractions of the motion where the last [`HINTS`] motions refused with these buffers had a
    /// configuration in collision, the part (a link against the world, or a self pair) that
    /// collided there, and for a link first the fine sphere and shape that touched (motions
    /// tried one after another often collide at the same place; a motion with a configuration
    /// in collision is never accepted). On the MotionBenchMaker Panda problems four places saved
    /// the most (two and six less, eight lesser still).
    #[must_use]
    pub(crate) fn motion_valid_hinted(
        &self,
        a: &[f64],
        b: &[f64],
        samples_per_radian: f64,
        scratch: &mut CheckScratch,
    ) -> bool {
        if !self.motion_is_proven() {
            return self.motion_valid_sampled_with(a, b, samples_per_radian, scratch);
        }
        self.motion_swept(a, b, samples_per_radian, scratch, true, true, true)
    }

    /// The swept test of [`Checker::motion_valid_with`]; `halving` chooses intervals halved
    /// from the whole motion down (used whenever every part fits a [`Parts`] set and nothing is
    /// attached) over the uniform intervals of the resolution, split further where needed;
    /// `b_valid` skips the first test of `b` (which the caller knows to pass); `hinted` tests
    /// the configurations where the last refused motions collided first.
    #[allow(clippy::too_many_arguments)]
    fn motion_swept(
        &self,
        a: &[f64],
        b: &[f64],
        samples_per_radian: f64,
        scratch: &mut CheckScratch,
        halving: bool,
        b_valid: bool,
        hinted: bool,
    ) -> bool {
        let dof = self.dof();
        if a.len() != dof
            || b.len() != dof
            || self.static_hit.is_some()
            || self.limits(a).is_some()
            || self.limits(b).is_some()
        {
            return false;
        }
        if samples_per_radian.is_nan() || samples_per_radian <= 0.0 {
            return false;
        }
        let n = ((distance(a, b) * samples_per_radian).ceil() as usize).max(1);
        let CheckScratch {
            chain,
            poses,
            pads,
            q,
            pending,
            near,
            fresh,
            halves,
            lane_q,
            lane_poses,
            lane_batches,
            scalar_only,
            refused_at,
            hint_refusals,
        } = scratch;
        let lerp = |q: &mut Vec<f64>, t: f64| {
            for d in 0..dof {
                q[d] = a[d] + (b[d] - a[d]) * t;
            }
        };
        q.resize(dof, 0.0);
        if refused_at.geometry != self.geometry {
            // Found with another checker's parts (one thread's buffers serve every checker it
            // uses): forgotten.
            *refused_at = Hints {
                geometry: self.geometry,
                ..Hints::default()
            };
        }
        // Where the last refused motions collided, the part that collided there, without
        // growth: a configuration of the motion in collision refuses it (no proof covers one).
        // Only the chain links up to the part are posed.
        for k in 0..refused_at.n {
            let (t, part, witness) = refused_at.at[k];
            if !(hinted && t > 0.0 && t < 1.0) {
                continue;
            }
            lerp(q, t);
            let upto = match part {
                Part::Link(i) => self.robot.links[i].chain_link,
                Part::Pair(k) => {
                    let (i, j) = self.self_pairs[k];
                    let l = &self.robot.links;
                    l[i as usize].chain_link.max(l[j as usize].chain_link)
                }
            } + 1;
            if self.poses_upto(q, upto, chain, poses, |p| self.hint_hits(p, part, witness)) {
                refused_at.note(t, part, witness);
                *hint_refusals += 1;
                return false;
            }
        }
        // The end first, without growth (where a step most often fails), before the motion's
        // paddings are worked out.
        if !b_valid && !self.poses_in(b, chain, poses, |p| self.free(p)) {
            return false;
        }
        self.motion_pads(a, b, pads);
        pending.clear();
        let all = Parts {
            links: u64::MAX,
            pairs: u64::MAX,
        };
        if halving
            && self.attached.is_empty()
            && self.robot.links.len() <= 64
            && self.self_pairs.len() <= 64
        {
            // The shapes each link can reach anywhere on the motion, from its middle.
            lerp(q, 0.5);
            self.poses_in(q, chain, poses, |p| self.near_shapes(p, pads, near));
            // First intervals: the fewest (an odd number) in which no part grows by more than
            // FIRST_GROWTH; then intervals are halved, breadth first, each with the parts not
            // yet proven free over it. With an odd count the middle interval is centred on the
            // motion's middle, whose poses are at hand: it goes first, then the others in
            // bisection order over the next power of two (positions past the last one skipped).
            let first = ((pads.max / FIRST_GROWTH).ceil().max(1.0) as usize).min(MAX_FIRST) | 1;
            halves.clear();
            let n = first as f64;
            let mid = first / 2;
            halves.push((mid as f64 / n, (mid + 1) as f64 / n, all, 0));
            let size = first.next_power_of_two();
            let bits = size.trailing_zeros();
            for i in (0..size).filter(|_| bits > 0) {
                let k = ((i.reverse_bits() >> (usize::BITS - bits)) + size / 2) % size;
                if k < first && k != mid {
                    halves.push((k as f64 / n, (k + 1) as f64 / n, all, 0));
                }
            }
            // An interval's halves look only at the shapes its links' grown bounds touched.
            let nl = self.robot.links.len();
            fresh.clear();
            fresh.resize(nl, Near::EMPTY);
            let mut head = 0;
            let links = self.robot.chain().link_names().len();
            // The intervals `batch..batch + batched` of `halves` whose middles' poses are in
            // `lane_poses`.
            let (mut batch, mut batched) = (0, 0);
            lane_q.resize(dof, [0.0; LANES]);
            lane_poses.resize(LANES * links, Pose32::IDENTITY);
            while let Some(&(t0, t1, on, set)) = halves.get(head) {
                let h = head;
                head += 1;
                let tm = 0.5 * (t0 + t1);
                let w = width(t0, t1);
                let lists = &near[set as usize * nl..(set as usize + 1) * nl];
                let in_batch = h >= batch && h < batch + batched;
                let outcome = if head == 1 && poses.len() >= links {
                    // The middle interval: `poses` still holds the motion's middle.
                    self.prove_parts(&poses[..links], pads, w, on, lists, fresh)
                } else if let Some(kin) = self
                    .kin
                    .as_ref()
                    .filter(|_| in_batch || (!*scalar_only && halves.len() - h >= LANES))
                {
                    // The middles of the next LANES queued intervals (this one and those after
                    // it) at once, when that many are queued (fewer do not repay the lanes'
                    // cost); the intervals are the same whichever order they are tested in, and
                    // so is the answer.
                    if !in_batch {
                        (batch, batched) = (h, LANES);
                        for (l, &(u0, u1, _, _)) in halves[h..h + batched].iter().enumerate() {
                            let t = 0.5 * (u0 + u1);
                            for (d, lanes) in lane_q.iter_mut().enumerate() {
                                lanes[l] = a[d] + (b[d] - a[d]) * t;
                            }
                        }
                        kin.poses_lanes(lane_q, lane_poses);
                        *lane_batches += 1;
                    }
                    let l = h - batch;
                    self.prove_parts(
                        &lane_poses[l * links..(l + 1) * links],
                        pads,
                        w,
                        on,
                        lists,
                        fresh,
                    )
                } else {
                    lerp(q, tm);
                    self.poses_in(q, chain, poses, |p| {
                        self.prove_parts(p, pads, w, on, lists, fresh)
                    })
                };
                match outcome {
                    Err((part, witness)) => {
                        refused_at.note(tm, part, witness);
                        return false;
                    }
                    Ok(left) if left.links == 0 && left.pairs == 0 => {}
                    Ok(left) => {
                        if pads.max * w <= MIN_PAD || halves.len() >= MAX_INTERVALS {
                            return false;
                        }
                        let child = if left.links == 0 {
                            set
                        } else {
                            let k = (near.len() / nl) as u32;
                            near.extend_from_slice(fresh);
                            k
                        };
                        halves.push((t0, tm, left, child));
                        halves.push((tm, t1, left, child));
                    }
                }
            }
            return true;
        }
        // Ranges `lo..hi` of the n intervals, breadth first (so the motion is visited in
        // bisection order), with the parts that may touch something within them: a range's
        // middle is tested (without growth) and its parts culled by their bounds grown by the
        // range's sweep; a range that culls nothing is split into its intervals at once.
        let mut ranges = std::collections::VecDeque::new();
        ranges.push_back((0usize, n, all));
        let nf = n as f64;
        while let Some((lo, hi, on)) = ranges.pop_front() {
            let (t0, t1) = (lo as f64 / nf, hi as f64 / nf);
            let w = (t1 - t0) as f32;
            lerp(q, 0.5 * (t0 + t1));
            if hi - lo == 1 {
                match self.poses_in(q, chain, poses, |p| self.free_grown(p, pads, w, on)) {
                    Some(true) => {}
                    Some(false) => return false,
                    None => pending.push((t0, t1, on)),
                }
                continue;
            }
            let (free, kept) = self.poses_in(q, chain, poses, |p| {
                (self.free_grown(p, pads, 0.0, on), self.cull(p, pads, w, on))
            });
            if free != Some(true) {
                return false;
            }
            if self.nothing_on(kept) {
                continue;
            }
            if kept == on && hi - lo > 2 {
                // Nothing culled: the intervals, in bisection order (the middle one first).
                let len = hi - lo;
                let bits = usize::BITS - (len - 1).leading_zeros();
                let size = 1usize << bits;
                for i in 0..size {
                    let k = ((i.reverse_bits() >> (usize::BITS - bits)) + size / 2) % size;
                    if k < len {
                        ranges.push_back((lo + k, lo + k + 1, kept));
                    }
                }
            } else {
                let m = (lo + hi) / 2;
                ranges.push_back((lo, m, kept));
                ranges.push_back((m, hi, kept));
            }
        }
        let mut tested = n;
        while let Some((t0, t1, on)) = pending.pop() {
            tested += 2;
            if pads.max * (t1 - t0) as f32 <= MIN_PAD || tested > MAX_INTERVALS {
                return false;
            }
            let tm = 0.5 * (t0 + t1);
            for (u0, u1) in [(t0, tm), (tm, t1)] {
                lerp(q, 0.5 * (u0 + u1));
                let w = (u1 - u0) as f32;
                match self.poses_in(q, chain, poses, |p| self.free_grown(p, pads, w, on)) {
                    Some(true) => {}
                    Some(false) => return false,
                    None => pending.push((u0, u1, on)),
                }
            }
        }
        true
    }

    /// Fills `near` for the motion whose middle has poses `poses` (see [`Near`]).
    fn near_shapes(&self, poses: &[Pose32], pads: &Pads, near: &mut Vec<Near>) {
        near.clear();
        for (i, l) in self.robot.links.iter().enumerate() {
            let skip = &self.link_skip[i];
            let skip_fn = |o: u32| !skip.is_empty() && skip.binary_search(&o).is_ok();
            let mut n = Near {
                count: 0,
                shapes: [0; NEAR],
            };
            let grow = pads.link.get(i).copied().unwrap_or(f32::INFINITY);
            n.count = if grow.is_finite() {
                self.world.collect(
                    place(&poses[l.chain_link], &l.bound),
                    l.bound[3] + grow,
                    skip_fn,
                    &mut n.shapes,
                )
            } else {
                NEAR + 1
            };
            near.push(n);
        }
    }

    /// Tests the parts `on` (at most 64 links and 64 pairs, no attached objects; the bits of
    /// parts beyond them are ignored) at the middle
    /// of an interval of width `w` whose poses are `poses`: `None` when one of them is in
    /// collision there, else the parts not proven free over the whole interval (their spheres,
    /// grown by how far they move within it, touch something).
    fn prove_parts(
        &self,
        poses: &[Pose32],
        pads: &Pads,
        w: f32,
        on: Parts,
        near: &[Near],
        fresh: &mut [Near],
    ) -> std::result::Result<Parts, (Part, Witness)> {
        let tight_ok = pads.tail.len() == self.axes.len() * self.robot.links.len();
        let coarse_above = COARSE_ABOVE;
        let ax = std::cell::OnceCell::new();
        let ax = || ax.get_or_init(|| self.axes_at(poses));
        let mut left = Parts { links: 0, pairs: 0 };
        // The moving links of `on`, in order.
        let mut todo = on.links & self.moving;
        while todo != 0 {
            let i = todo.trailing_zeros() as usize;
            todo &= todo - 1;
            let l = &self.robot.links[i];
            let pose = &poses[l.chain_link];
            let loose = pads.link.get(i).map_or(f32::INFINITY, |p| p * w);
            let list = near.get(i).and_then(Near::list);
            let mut keep = Near::EMPTY;
            let hit = if tight_ok {
                self.link_world_upto(
                    i,
                    pose,
                    loose,
                    || self.tight_pad_at(i, poses, pads, w, 0, ax()),
                    coarse_above,
                    list,
                    Some(&mut keep),
                )
            } else {
                self.link_world_upto(
                    i,
                    pose,
                    loose,
                    || loose,
                    coarse_above,
                    list,
                    Some(&mut keep),
                )
            };
            if hit.is_some() {
                // A hit means the loose bound touched something, so `keep` was set.
                if let Some(slot) = fresh.get_mut(i) {
                    *slot = keep;
                }
                // Ungrown, among the shapes the grown bound touched (a superset of those the
                // ungrown bound touches) when they were few enough to keep.
                let among = keep.list().or(list);
                if self
                    .link_world_upto(i, pose, 0.0, || 0.0, f32::INFINITY, among, None)
                    .is_some()
                {
                    return Err((Part::Link(i), self.witness(i, pose, among)));
                }
                left.links |= 1 << i;
            }
        }
        // The self pairs of `on`, in order (the bound centres only when there are some).
        let np = self.self_pairs.len();
        let mut todo = on.pairs & if np >= 64 { u64::MAX } else { (1u64 << np) - 1 };
        let centres = if todo == 0 {
            [[0.0; 3]; BOUNDS]
        } else {
            self.bound_centres(poses)
        };
        while todo != 0 {
            let k = todo.trailing_zeros() as usize;
            todo &= todo - 1;
            let (i, j) = self.self_pairs[k];
            let (i, j) = (i as usize, j as usize);
            let loose = pads.pair.get(k).map_or(f32::INFINITY, |p| p * w);
            if self.bounds_apart(&centres, i, j, loose) {
                continue;
            }
            let hit = if tight_ok {
                let (ci, cj) = (
                    self.robot.links[i].chain_link,
                    self.robot.links[j].chain_link,
                );
                let (up, down) = if ci <= cj { (ci, j) } else { (cj, i) };
                self.links_touch_upto(
                    i,
                    j,
                    poses,
                    loose,
                    || self.tight_pad_at(down, poses, pads, w, up, ax()),
                    coarse_above,
                )
            } else {
                self.links_touch_upto(i, j, poses, loose, || loose, coarse_above)
            };
            if hit {
                if self.links_touch(i, j, poses, 0.0) {
                    return Err((Part::Pair(k), None));
                }
                left.pairs |= 1 << k;
            }
        }
        Ok(left)
    }

    /// Whether a remembered collision is found again at chain-link poses `poses`: the answer of
    /// [`Checker::part_hits`], found sooner for a link whose [`Witness`] still holds (that
    /// sphere touching that shape is a contact; only when it does not is the link tested
    /// whole).
    #[inline]
    fn hint_hits(&self, poses: &[Pose32], part: Part, witness: Witness) -> bool {
        match (part, witness) {
            (Part::Link(i), Some((sphere, shape))) => {
                let l = &self.robot.links[i];
                l.fine.get(sphere as usize).is_some_and(|s| {
                    self.world
                        .hit_among(&[shape], place(&poses[l.chain_link], s), s[3])
                        .is_some()
                }) || self.part_hits(poses, part)
            }
            _ => self.part_hits(poses, part),
        }
    }

    /// Where link `i`, at chain-link pose `pose` and without growth, touches a shape: the
    /// first fine sphere, group by group, that touches one of the shapes its group's bound
    /// touches (among `among` when given, else the whole world, both without the shapes the
    /// link may touch), and that shape; `None` when it touches nothing (or too many shapes to
    /// list).
    fn witness(&self, i: usize, pose: &Pose32, among: Option<&[u32]>) -> Witness {
        let l = &self.robot.links[i];
        let skip = &self.link_skip[i];
        let skip_fn = |o: u32| !skip.is_empty() && skip.binary_search(&o).is_ok();
        let mut cands = [0u32; NEAR];
        let bc = place(pose, &l.bound);
        let n = match among {
            Some(list) => self.world.filter(list, bc, l.bound[3], &mut cands),
            None => self.world.collect(bc, l.bound[3], skip_fn, &mut cands),
        };
        if n > NEAR {
            return None;
        }
        let mut sub = [0u32; NEAR];
        for c in &l.clusters {
            let m = self
                .world
                .filter(&cands[..n], place(pose, &c.bound), c.bound[3], &mut sub);
            for k in c.start..c.end {
                let s = &l.fine[k as usize];
                if let Some(&o) = sub[..m]
                    .iter()
                    .find(|&&o| self.world.hit_among(&[o], place(pose, s), s[3]).is_some())
                {
                    return Some((k, o));
                }
            }
        }
        None
    }

    /// Whether `part` is in collision (ungrown) at chain-link poses `poses`: the test
    /// [`Checker::free`] makes of it, so a hit means the configuration is not free.
    fn part_hits(&self, poses: &[Pose32], part: Part) -> bool {
        match part {
            Part::Link(i) => self
                .link_world(i, &poses[self.robot.links[i].chain_link], 0.0)
                .is_some(),
            Part::Pair(k) => {
                let (i, j) = self.self_pairs[k];
                self.links_touch(i as usize, j as usize, poses, 0.0)
            }
        }
    }

    /// Whether `on` holds no part to test (attached objects are always tested).
    fn nothing_on(&self, on: Parts) -> bool {
        let nl = self.robot.links.len();
        let np = self.self_pairs.len();
        self.attached.is_empty()
            && nl <= 64
            && np <= 64
            && (0..nl).all(|i| self.is_static[i] || !on.link(i))
            && (0..np).all(|k| !on.pair(k))
    }

    /// The parts of `on` that may touch something within the interval of width `w` whose
    /// middle has poses `poses` (their bounds, grown by the interval's sweep, touch something).
    fn cull(&self, poses: &[Pose32], pads: &Pads, w: f32, on: Parts) -> Parts {
        let tight_ok = pads.tail.len() == self.axes.len() * self.robot.links.len();
        let mut out = on;
        for (i, l) in self.robot.links.iter().enumerate().take(64) {
            if !on.link(i) {
                continue;
            }
            let mut pad = pads.link.get(i).copied().unwrap_or(f32::INFINITY) * w;
            if tight_ok {
                pad = pad.min(self.tight_pad(i, poses, pads, w));
            }
            let skip = &self.link_skip[i];
            let near = self
                .world
                .sphere_hit(
                    place(&poses[l.chain_link], &l.bound),
                    l.bound[3] + pad,
                    |o| !skip.is_empty() && skip.binary_search(&o).is_ok(),
                )
                .is_some();
            if !near {
                out.links &= !(1u64 << i);
            }
        }
        for (k, &(i, j)) in self.self_pairs.iter().enumerate().take(64) {
            if !on.pair(k) {
                continue;
            }
            let (a, b) = (&self.robot.links[i as usize], &self.robot.links[j as usize]);
            let pad = pads.pair.get(k).copied().unwrap_or(f32::INFINITY) * w;
            if !spheres_touch(
                place(&poses[a.chain_link], &a.bound),
                a.bound[3],
                place(&poses[b.chain_link], &b.bound),
                b.bound[3] + pad,
            ) {
                out.pairs &= !(1u64 << k);
            }
        }
        out
    }

    /// The paddings of the motion `a` to `b` (per unit of interval width).
    fn motion_pads(&self, a: &[f64], b: &[f64], pads: &mut Pads) {
        const DQ: usize = 16;
        let mut dq_stack = [0.0f64; DQ];
        let mut dq_heap = Vec::new();
        let dq: &mut [f64] = if a.len() <= DQ {
            &mut dq_stack[..a.len()]
        } else {
            dq_heap.resize(a.len(), 0.0);
            &mut dq_heap
        };
        for ((d, x), y) in dq.iter_mut().zip(a).zip(b) {
            *d = (y - x).abs();
        }
        let dq: &[f64] = dq;
        // Half the motion (a middle stands for half an interval on either side), rounded up
        // when it becomes f32.
        let half = |coef: &[f64]| -> f32 {
            let m: f64 = coef.iter().zip(dq).map(|(c, d)| c * d).sum::<f64>() * 0.5;
            (m as f32) * (1.0 + 1e-6) + 1e-9
        };
        pads.link.clear();
        pads.link
            .extend(self.robot.links.iter().map(|l| half(&l.sweep)));
        let dof = self.dof();
        pads.pair.clear();
        pads.pair
            .extend(self.pair_sweep.chunks_exact(dof.max(1)).map(half));
        pads.attached.clear();
        pads.attached
            .extend(self.attached.iter().map(|x| half(&x.sweep)));
        let na = self.axes.len();
        pads.joint.clear();
        pads.joint
            .extend(self.axes.iter().map(|j| (dq[j.var] as f32) * j.mult));
        pads.tail.clear();
        pads.share.clear();
        pads.tail.resize(na * self.robot.links.len(), 0.0);
        pads.share.resize(na * self.robot.links.len(), 0.0);
        for (l, (share, tail)) in self.robot.links.iter().zip(
            pads.share
                .chunks_exact_mut(na.max(1))
                .zip(pads.tail.chunks_exact_mut(na.max(1))),
        ) {
            // The sweeps of the joints after each joint, summed from the tip down.
            let mut after = 0.0f64;
            for (k, j) in self.axes.iter().enumerate().rev() {
                let by = l
                    .sweep_by_joint
                    .get(j.path)
                    .copied()
                    .unwrap_or(f64::INFINITY)
                    * dq[j.var];
                share[k] = by as f32;
                tail[k] = (0.5 * after) as f32;
                after += by;
            }
        }
        debug_assert_eq!(pads.tail.len(), na * self.robot.links.len());
        pads.signed.clear();
        pads.accel.clear();
        if na <= AXES_AT && self.axes.iter().all(|j| j.revolute) {
            pads.signed.extend(
                self.axes
                    .iter()
                    .map(|j| ((b[j.var] - a[j.var]) as f32) * j.sign),
            );
            // With the joints moving at constant rates, a point p of a link (within `R_k` of
            // joint k's origin o_k) has velocity v = sum_k dq_k z_k x (p - o_k) and
            // acceleration sum_j dq_j (z_j' x (p - o_j) + z_j x (v - o_j')), where
            // |z_j'| <= S_j (the sum of |dq_k| over the joints before j) and
            // |v - o_j'| <= S_j R_j + sum_{k >= j} |dq_k| R_k.
            // Per joint: its motion and, for each link, R (the link's bound by joint, which
            // carries the joint's multiplier, divided by it).
            let mut d = [0.0f64; AXES_AT];
            for (dk, j) in d.iter_mut().zip(&self.axes) {
                *dk = (b[j.var] - a[j.var]).abs() * f64::from(j.mult);
            }
            for l in &self.robot.links {
                let mut r = [f64::INFINITY; AXES_AT];
                let mut n = 0;
                for (rk, j) in r.iter_mut().zip(&self.axes) {
                    if j.path >= l.chain_link {
                        break;
                    }
                    let m = f64::from(j.mult);
                    if let Some(&by) = l.sweep_by_joint.get(j.path).filter(|_| m > 0.0) {
                        *rk = by / m;
                    }
                    n += 1;
                }
                // acc = sum_k d_k (2 S_k R_k + sum_{m >= k} d_m R_m), summed from the tip down.
                let mut before = [0.0f64; AXES_AT];
                for k in 1..n {
                    before[k] = before[k - 1] + d[k - 1];
                }
                let (mut after, mut acc) = (0.0f64, 0.0f64);
                for k in (0..n).rev() {
                    after += d[k] * r[k];
                    acc += d[k] * (2.0 * before[k] * r[k] + after);
                }
                // An unknown R (infinite, or 0 times infinity) leaves the bound by joints.
                let acc = if acc.is_nan() { f64::INFINITY } else { acc };
                pads.accel.push(((0.5 * acc) as f32) * (1.0 + 1e-5) + 1e-9);
            }
        }
        pads.max = pads
            .link
            .iter()
            .chain(&pads.pair)
            .chain(&pads.attached)
            .fold(0.0f32, |m, p| m.max(*p));
    }

    /// The growth of link `i` for an interval of width `w` whose middle has chain-link poses
    /// `poses`: from the link's velocity there when the chain's moving joints are all revolute
    /// (see the crate docs), never more than the loose bound; otherwise per joint, the link's
    /// distance from the joint's axis here (bound centre plus spread) plus how far it can move
    /// relative to the joint within half the interval, never more than the loose bound's share.
    fn tight_pad(&self, i: usize, poses: &[Pose32], pads: &Pads, w: f32) -> f32 {
        self.tight_pad_from(i, poses, pads, w, 0)
    }

    /// [`Checker::tight_pad`] counting only the path joints from position `from` on: the growth
    /// of link `i` relative to chain link `from`.
    fn tight_pad_from(&self, i: usize, poses: &[Pose32], pads: &Pads, w: f32, from: usize) -> f32 {
        self.tight_pad_at(i, poses, pads, w, from, &self.axes_at(poses))
    }

    /// The moving path joints' axes in the world frame at chain-link poses `poses` (the first
    /// [`AXES_AT`]).
    #[inline]
    fn axes_at(&self, poses: &[Pose32]) -> AxesAt {
        let mut out = AxesAt {
            dir: [[0.0; AXES_AT]; 3],
            origin: [[0.0; AXES_AT]; 3],
        };
        for (k, j) in self.axes.iter().enumerate().take(AXES_AT) {
            if j.revolute {
                let (d, o) = axis_in_world(&poses[j.path + 1], j);
                for a in 0..3 {
                    (out.dir[a][k], out.origin[a][k]) = (d[a], o[a]);
                }
            }
        }
        out
    }

    /// [`Checker::tight_pad_from`] with the axes of [`Checker::axes_at`] for these poses (the
    /// velocity bound only when `from` is 0: it is the growth in the world frame).
    #[inline]
    fn tight_pad_at(
        &self,
        i: usize,
        poses: &[Pose32],
        pads: &Pads,
        w: f32,
        from: usize,
        ax: &AxesAt,
    ) -> f32 {
        let l = &self.robot.links[i];
        let c = place(&poses[l.chain_link], &l.bound);
        let na = self.axes.len();
        let (share, tail) = (&pads.share[i * na..], &pads.tail[i * na..]);
        // The bound centre's distance from every kept axis at once, lane by lane (the same
        // arithmetic as one axis at a time).
        let axis_dist = |a: [f32; 3], o: [f32; 3]| {
            let v = [c[0] - o[0], c[1] - o[1], c[2] - o[2]];
            let along = v[0] * a[0] + v[1] * a[1] + v[2] * a[2];
            (v[0] * v[0] + v[1] * v[1] + v[2] * v[2] - along * along)
                .max(0.0)
                .sqrt()
        };
        // The velocity bound (links against the world): the bound centre's velocity and the
        // link's angular velocity at the middle, per unit of the motion's parameter, lane by lane.
        let vector = from == 0
            && pads.signed.len() == na
            && pads.accel.get(i).is_some_and(|a| a.is_finite());
        if vector {
            let (mut v, mut om) = ([0.0f32; 3], [0.0f32; 3]);
            for (k, j) in self.axes.iter().enumerate() {
                if j.path >= l.chain_link {
                    break;
                }
                let s = pads.signed[k];
                let z = [ax.dir[0][k], ax.dir[1][k], ax.dir[2][k]];
                let r = [
                    c[0] - ax.origin[0][k],
                    c[1] - ax.origin[1][k],
                    c[2] - ax.origin[2][k],
                ];
                v[0] += s * (z[1] * r[2] - z[2] * r[1]);
                v[1] += s * (z[2] * r[0] - z[0] * r[2]);
                v[2] += s * (z[0] * r[1] - z[1] * r[0]);
                for a in 0..3 {
                    om[a] += s * z[a];
                }
            }
            // Over half the interval, h, a point moves by at most h |v_p| + h^2 / 2 max|a|,
            // with |v_p| <= |v| + |om| spread (rounding covered by the relative and absolute
            // margins); never more than the loose bound.
            let norm = |x: [f32; 3]| (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
            let h = 0.5 * w;
            let speed = (norm(v) + norm(om) * l.spread) * (1.0 + 1e-4) + 1e-5;
            let by_velocity = (h * speed + h * h * pads.accel[i]) * (1.0 + 1e-5) + 1e-7;
            return by_velocity.min(pads.link.get(i).map_or(f32::INFINITY, |p| p * w));
        }
        // Otherwise per joint: the link's distance from the joint's axis, its spread and how far
        // it moves relative to the joint within the interval, summed over the joints.
        let mut dist = [0.0f32; AXES_AT];
        for (k, d) in dist.iter_mut().enumerate() {
            let (a, o) = (&ax.dir, &ax.origin);
            *d = axis_dist([a[0][k], a[1][k], a[2][k]], [o[0][k], o[1][k], o[2][k]]);
        }
        let mut sum = 0.0f32;
        for (k, j) in self.axes.iter().enumerate() {
            if j.path >= l.chain_link {
                break;
            }
            let e = pads.joint[k];
            if e == 0.0 || j.path < from {
                continue;
            }
            let here = if j.revolute {
                let d = match dist.get(k) {
                    Some(&d) => d,
                    None => {
                        let (a, o) = axis_in_world(&poses[j.path + 1], j);
                        axis_dist(a, o)
                    }
                };
                e * (d * (1.0 + 1e-5) + 1e-6 + l.spread + w * tail[k])
            } else {
                e
            };
            sum += here.min(share[k]);
        }
        0.5 * w * sum * (1.0 + 1e-5) + 1e-7
    }

    /// The sampled motion test (the behaviour of earlier versions): `b` and
    /// `ceil(|b - a| * resolution) - 1` interior states, in bisection order, stopping at the
    /// first invalid state; `a` is assumed valid. Contacts between samples go unseen.
    #[must_use]
    pub fn motion_valid_sampled(&self, a: &[f64], b: &[f64], samples_per_radian: f64) -> bool {
        SCRATCH.with(|cell| match cell.try_borrow_mut() {
            Ok(mut guard) => self.motion_valid_sampled_with(a, b, samples_per_radian, &mut guard),
            Err(_) => self.motion_valid_sampled_with(
                a,
                b,
                samples_per_radian,
                &mut CheckScratch::default(),
            ),
        })
    }

    /// [`Checker::motion_valid_sampled`] with buffers passed in.
    #[must_use]
    pub fn motion_valid_sampled_with(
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

/// The width `t1 - t0` of an interval as an f32 that is not smaller (so the growth it gives
/// covers the interval even where the width has no exact f32 form).
#[inline(always)]
fn width(t0: f64, t1: f64) -> f32 {
    let d = t1 - t0;
    let w = d as f32;
    if f64::from(w) < d { w.next_up() } else { w }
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Sphere centres of every geometry link at `q`, in the world frame.
    fn centres(c: &Checker, q: &[f64]) -> Vec<Vec<nalgebra::Point3<f64>>> {
        c.robot
            .links
            .iter()
            .map(|l| {
                c.robot
                    .world_spheres(&l.name, q)
                    .expect("spheres")
                    .into_iter()
                    .map(|(p, _)| p)
                    .collect()
            })
            .collect()
    }

    /// A random configuration and one moved from it by up to `size / 2` per joint (limits
    /// ignored), with `size` log-uniform between `10^from` and `10^(from + span)`.
    fn random_step(
        chain: &copa_robot::Chain,
        from: f64,
        span: f64,
        rng: &mut rand_pcg::Pcg64Mcg,
    ) -> (Vec<f64>, Vec<f64>) {
        let a: Vec<f64> = chain.random_configuration(rng);
        let size = 10f64.powf(from + span * rng.random::<f64>());
        let b = a
            .iter()
            .map(|x| x + size * (rng.random::<f64>() - 0.5))
            .collect();
        (a, b)
    }

    fn lerp(a: &[f64], b: &[f64], t: f64) -> Vec<f64> {
        a.iter().zip(b).map(|(x, y)| x + (y - x) * t).collect()
    }

    /// Boxes, a sphere, a cylinder and a capsule around the arm's reach.
    fn cluttered() -> World {
        use nalgebra::{Isometry3, Point3, Vector3};
        let mut w = World::new();
        let boxes = [
            ("table", [0.5, 0.0, -0.05], [0.4, 0.6, 0.05]),
            ("shelf", [0.55, 0.0, 0.45], [0.2, 0.4, 0.01]),
            ("wall", [0.0, -0.55, 0.5], [0.6, 0.02, 0.5]),
            ("post", [-0.35, 0.35, 0.4], [0.03, 0.03, 0.4]),
        ];
        for (id, c, h) in boxes {
            w.add_box(
                id,
                &Isometry3::translation(c[0], c[1], c[2]),
                Vector3::new(h[0], h[1], h[2]),
            )
            .expect("box");
        }
        w.add_sphere("ball", Point3::new(0.3, 0.4, 0.6), 0.08)
            .expect("sphere");
        w.add_cylinder("can", &Isometry3::translation(0.45, -0.25, 0.1), 0.04, 0.1)
            .expect("cylinder");
        w.add_capsule(
            "bar",
            &Isometry3::new(Vector3::new(0.2, 0.0, 0.9), Vector3::new(1.2, 0.0, 0.0)),
            0.02,
            0.3,
        )
        .expect("capsule");
        w
    }

    /// `a` moved by up to `size / 2` per joint, uniformly, within the joint limits.
    fn nearby(
        chain: &copa_robot::Chain,
        a: &[f64],
        size: f64,
        rng: &mut rand_pcg::Pcg64Mcg,
    ) -> Vec<f64> {
        a.iter()
            .zip(chain.lower().iter().zip(chain.upper()))
            .map(|(x, (l, u))| (x + size * (rng.random::<f64>() - 0.5)).clamp(*l, *u))
            .collect()
    }

    #[test]
    fn halved_motion_tests_agree_with_uniform_intervals_and_hold_between_samples() {
        let c = Checker::new(cluttered(), RobotCollision::panda().expect("panda"));
        assert!(c.motion_is_proven());
        let chain = c.robot.chain().clone();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(17);
        let mut scratch = CheckScratch::default();
        let (mut agree, mut accepted, mut refused, mut total) = (0, 0, 0, 0);
        while total < 400 {
            let a: Vec<f64> = chain.random_configuration(&mut rng);
            if !c.is_valid(&a) {
                continue;
            }
            total += 1;
            let size = 0.05 + 1.2 * rng.random::<f64>();
            let b = nearby(&chain, &a, size, &mut rng);
            let halved = c.motion_swept(&a, &b, 32.0, &mut scratch, true, false, false);
            let uniform = c.motion_swept(&a, &b, 32.0, &mut scratch, false, false, false);
            agree += usize::from(halved == uniform);
            if halved {
                accepted += 1;
                // Proven motions pass a much finer sampled check.
                assert!(
                    c.motion_valid_sampled_with(&a, &b, 1024.0, &mut scratch),
                    "{a:?} -> {b:?} accepted with a contact between samples"
                );
            } else {
                refused += 1;
            }
        }
        // Both answers occur, and the two ways of cutting the motion almost always agree (they
        // may differ only where a motion grazes a shape within the smallest growth).
        assert!(accepted > 50 && refused > 50, "{accepted} / {refused}");
        assert!(agree * 100 >= total * 98, "{agree} of {total}");
    }

    #[test]
    fn group_bounds_placed_in_lanes_are_those_placed_one_at_a_time() {
        let c = Checker::new(World::new(), RobotCollision::panda().expect("panda"));
        let chain = c.robot.chain().clone();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(29);
        let (mut groups, mut tested) = (0, 0);
        for _ in 0..50 {
            let q: Vec<f64> = chain.random_configuration(&mut rng);
            let pad = rng.random::<f32>() * 0.1;
            c.with_poses(&q, |poses| {
                for (l, g) in c.robot.links.iter().zip(&c.group_lanes) {
                    if l.clusters.len() > GROUP_LANES {
                        continue;
                    }
                    groups = groups.max(l.clusters.len());
                    let pose = &poses[l.chain_link];
                    let (x, y, z, r) = g.placed::<GROUP_LANES>(pose, pad);
                    for k in 0..GROUP_LANES {
                        let (want, rw) = match l.clusters.get(k) {
                            Some(cl) => (place(pose, &cl.bound), cl.bound[3] + pad),
                            None => ([FAR; 3], 0.0),
                        };
                        assert_eq!([x[k], y[k], z[k], r[k]], [want[0], want[1], want[2], rw]);
                        tested += 1;
                    }
                }
            });
        }
        assert!(groups > 8 && tested > 1000, "{groups} {tested}");
    }

    #[test]
    fn motions_tested_with_poses_in_lanes_agree_with_one_pose_at_a_time() {
        let c = Checker::new(cluttered(), RobotCollision::panda().expect("panda"));
        let chain = c.robot.chain().clone();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(23);
        let mut lanes = CheckScratch::default();
        let mut one = CheckScratch {
            scalar_only: true,
            ..CheckScratch::default()
        };
        let (mut accepted, mut refused) = (0, 0);
        let mut total = 0;
        while total < 900 {
            let a: Vec<f64> = chain.random_configuration(&mut rng);
            if !c.is_valid(&a) {
                continue;
            }
            total += 1;
            let size = 0.05 + 2.5 * rng.random::<f64>();
            let b = nearby(&chain, &a, size, &mut rng);
            let got = c.motion_valid_with(&a, &b, 32.0, &mut lanes);
            let want = c.motion_valid_with(&a, &b, 32.0, &mut one);
            assert_eq!(got, want, "{a:?} -> {b:?}");
            if got {
                accepted += 1;
                assert!(c.motion_valid_sampled_with(&a, &b, 1024.0, &mut one));
            } else {
                refused += 1;
            }
        }
        assert_eq!(one.lane_batches, 0);
        assert!(lanes.lane_batches > 100, "{}", lanes.lane_batches);
        assert!(accepted > 50 && refused > 50, "{accepted} / {refused}");
    }

    #[test]
    fn collision_places_found_with_one_checker_are_not_used_by_another() {
        // One thread's buffers serve every checker it uses. A self pair numbered past the end
        // of another checker's pairs (here the last pair, gone once every other pair is allowed)
        // must not be looked up there.
        let a = Checker::new(World::new(), RobotCollision::panda().expect("panda"));
        let last = a.self_pairs.len() - 1;
        let mut b = a.clone();
        for &(i, j) in &a.self_pairs[..last] {
            let (ni, nj) = (
                a.robot.links[i as usize].name.clone(),
                a.robot.links[j as usize].name.clone(),
            );
            b.allow(&ni, &nj);
        }
        assert_eq!(b.self_pairs.len(), 1);
        let chain = a.robot.chain().clone();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        let mut scratch = CheckScratch::default();
        // A motion checker `a` refuses for a self contact of a pair `b` no longer has.
        let mut found = false;
        for _ in 0..20_000 {
            let (p, q) = (
                chain.random_configuration(&mut rng),
                chain.random_configuration(&mut rng),
            );
            if !(a.is_valid(&p) && a.is_valid(&q))
                || a.motion_valid_hinted(&p, &q, 32.0, &mut scratch)
            {
                continue;
            }
            if let (Part::Pair(k), true) = (scratch.refused_at.at[0].1, scratch.refused_at.n > 0)
                && k >= b.self_pairs.len()
            {
                found = true;
                break;
            }
        }
        assert!(found, "no motion refused for a self contact");
        // Checker `b` tests motions with these buffers: the same answers as with fresh ones.
        for _ in 0..200 {
            let (p, q) = (
                chain.random_configuration(&mut rng),
                chain.random_configuration(&mut rng),
            );
            if !(b.is_valid(&p) && b.is_valid(&q)) {
                continue;
            }
            let want = b.motion_valid_hinted(&p, &q, 32.0, &mut CheckScratch::default());
            assert_eq!(b.motion_valid_hinted(&p, &q, 32.0, &mut scratch), want);
        }
    }

    #[test]
    fn a_link_in_collision_has_a_witness_that_touches_and_a_free_one_has_none() {
        let c = Checker::new(cluttered(), RobotCollision::panda().expect("panda"));
        let chain = c.robot.chain().clone();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..3000 {
            let q: Vec<f64> = chain.random_configuration(&mut rng);
            c.with_poses(&q, |poses| {
                for (i, l) in c.robot.links.iter().enumerate() {
                    let pose = &poses[l.chain_link];
                    let hit = c.link_world(i, pose, 0.0).is_some();
                    let w = c.witness(i, pose, None);
                    assert_eq!(w.is_some(), hit, "link {i} at {q:?}");
                    // Any witness, stale or not: the answer is the link's own test.
                    for stale in [(0, 0), (1, 3), (5, 1), (100_000, 0)] {
                        assert_eq!(c.hint_hits(poses, Part::Link(i), Some(stale)), hit);
                    }
                    let Some((k, o)) = w else {
                        misses += 1;
                        continue;
                    };
                    hits += 1;
                    // The witness's sphere touches its shape, and the shape may be touched.
                    let s = &l.fine[k as usize];
                    assert!(c.world.hit_among(&[o], place(pose, s), s[3]).is_some());
                    assert!(c.link_skip[i].binary_search(&c.world.object_of(o)).is_err());
                    assert!(c.hint_hits(poses, Part::Link(i), w));
                }
            });
        }
        assert!(hits > 200 && misses > 200, "{hits} {misses}");
    }

    #[test]
    fn motions_tested_where_the_last_one_collided_first_get_the_same_answers() {
        let c = Checker::new(cluttered(), RobotCollision::panda().expect("panda"));
        let chain = c.robot.chain().clone();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(31);
        let mut hinted = CheckScratch::default();
        let mut plain = CheckScratch::default();
        let (mut accepted, mut refused) = (0, 0);
        let mut a: Vec<f64> = chain.random_configuration(&mut rng);
        let mut total = 0;
        while total < 800 {
            // Motions from nearby starts, as a search or a simplifier tries them.
            if !c.is_valid(&a) || rng.random::<f64>() < 0.1 {
                a = chain.random_configuration(&mut rng);
                continue;
            }
            let size = 0.3 + 3.0 * rng.random::<f64>();
            let b = nearby(&chain, &a, size, &mut rng);
            if !c.is_valid(&b) {
                continue;
            }
            total += 1;
            let got = c.motion_valid_hinted(&a, &b, 32.0, &mut hinted);
            let want = c.motion_swept(&a, &b, 32.0, &mut plain, true, false, false);
            assert_eq!(got, want, "{a:?} -> {b:?}");
            if got {
                accepted += 1;
                a = b;
            } else {
                refused += 1;
            }
        }
        assert_eq!(plain.hint_refusals, 0);
        assert!(hinted.hint_refusals > 20, "{}", hinted.hint_refusals);
        assert!(accepted > 50 && refused > 50, "{accepted} / {refused}");
    }

    #[test]
    fn growth_bounds_cover_how_far_spheres_move() {
        let c = Checker::new(World::new(), RobotCollision::panda().expect("panda"));
        assert!(c.motion_is_proven());
        let chain = c.robot.chain().clone();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut pads = Pads::default();
        let mut scratch = CheckScratch::default();
        let (mut tightest, mut tight_gain) = (0.0f64, 0.0f64);
        for trial in 0..150 {
            // Steps from a milliradian to most of a radian.
            let (a, b) = random_step(&chain, -3.0, 2.8, &mut rng);
            c.motion_pads(&a, &b, &mut pads);
            let mid = lerp(&a, &b, 0.5);
            let at_mid = centres(&c, &mid);
            let poses_mid = c.robot.link_poses(&mid).expect("poses");
            let mut chain_mid = Vec::new();
            let mut p32 = Vec::new();
            let (tight, tight_pairs): (Vec<f32>, Vec<f32>) =
                c.poses_in(&mid, &mut chain_mid, &mut p32, |p| {
                    let links = (0..c.robot.links.len())
                        .map(|i| c.tight_pad(i, p, &pads, 1.0))
                        .collect();
                    let pairs = c
                        .self_pairs
                        .iter()
                        .map(|&(i, j)| {
                            let (i, j) = (i as usize, j as usize);
                            let (ci, cj) =
                                (c.robot.links[i].chain_link, c.robot.links[j].chain_link);
                            let (up, down) = if ci <= cj { (ci, j) } else { (cj, i) };
                            c.tight_pad_from(down, p, &pads, 1.0, up)
                        })
                        .collect();
                    (links, pairs)
                });
            for k in 0..=16 {
                let t = f64::from(k) / 16.0;
                let q = lerp(&a, &b, t);
                let here = centres(&c, &q);
                let poses = c.robot.link_poses(&q).expect("poses");
                for (i, l) in c.robot.links.iter().enumerate() {
                    let moved = here[i]
                        .iter()
                        .zip(&at_mid[i])
                        .map(|(x, y)| (x - y).norm())
                        .fold(0.0, f64::max);
                    let loose = f64::from(pads.link[i]);
                    assert!(
                        moved <= loose + 1e-9,
                        "trial {trial} {}: {moved} > {loose}",
                        l.name
                    );
                    if !c.is_static[i] {
                        let t = f64::from(tight[i]);
                        assert!(
                            moved <= t + 1e-7,
                            "trial {trial} {}: {moved} > tight {t}",
                            l.name
                        );
                        assert!(t <= loose * (1.0 + 1e-4) + 1e-6);
                        tightest = tightest.max(moved / t);
                        if loose > 0.0 {
                            tight_gain = tight_gain.max(loose / t);
                        }
                    }
                }
                // Self pairs: the second link's spheres seen from the first link's frame.
                for (k, &(i, j)) in c.self_pairs.iter().enumerate() {
                    let (i, j) = (i as usize, j as usize);
                    let frame = |poses: &[(String, nalgebra::Isometry3<f64>)], n: usize| poses[n].1;
                    let rel = |pts: &[nalgebra::Point3<f64>], f: nalgebra::Isometry3<f64>| {
                        pts.iter().map(|p| f.inverse() * p).collect::<Vec<_>>()
                    };
                    for (x, y) in [(i, j), (j, i)] {
                        let now = rel(&here[y], frame(&poses, x));
                        let then = rel(&at_mid[y], frame(&poses_mid, x));
                        let moved = now
                            .iter()
                            .zip(&then)
                            .map(|(p, q)| (p - q).norm())
                            .fold(0.0, f64::max);
                        // One side's relative motion is bounded by the pair's growth.
                        if c.robot.links[x].chain_link <= c.robot.links[y].chain_link {
                            let pad = f64::from(pads.pair[k]);
                            assert!(moved <= pad + 1e-9, "pair {k}: {moved} > {pad}");
                            let t = f64::from(tight_pairs[k]);
                            assert!(moved <= t + 1e-7, "pair {k}: {moved} > tight {t}");
                        }
                    }
                }
            }
            // Proven motions pass a much finer sampled check.
            if c.motion_valid_with(&a, &b, 32.0, &mut scratch) {
                assert!(c.motion_valid_sampled_with(&a, &b, 512.0, &mut scratch));
            }
        }
        // The bounds are not vacuous: the tight one is reached within a factor of 10 and
        // improves on the loose one.
        assert!(tightest > 0.1, "{tightest}");
        assert!(tight_gain > 1.2, "{tight_gain}");
    }

    #[test]
    fn velocity_growth_bounds_cover_how_far_spheres_move_within_intervals() {
        let c = Checker::new(World::new(), RobotCollision::panda().expect("panda"));
        let chain = c.robot.chain().clone();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(41);
        let (mut pads, mut by_joints) = (Pads::default(), Pads::default());
        let (mut tested, mut won, mut tightest, mut best_gain) = (0, 0, 0.0f64, 0.0f64);
        for trial in 0..300 {
            let (a, b) = random_step(&chain, -2.0, 2.4, &mut rng);
            c.motion_pads(&a, &b, &mut pads);
            assert_eq!(pads.signed.len(), c.axes.len());
            // The same pads without the velocity bound: the bound by joints alone.
            by_joints.clone_from(&pads);
            by_joints.signed.clear();
            // An interval from the whole motion down to a thousandth of it.
            let w = 10f64.powf(-3.0 * rng.random::<f64>());
            let t0 = (1.0 - w) * rng.random::<f64>();
            let (t1, tm) = (t0 + w, t0 + 0.5 * w);
            let wf = width(t0, t1);
            let mid = lerp(&a, &b, tm);
            let at_mid = centres(&c, &mid);
            let (mut chain_mid, mut p32) = (Vec::new(), Vec::new());
            let (pad, plain): (Vec<f32>, Vec<f32>) =
                c.poses_in(&mid, &mut chain_mid, &mut p32, |p| {
                    let ax = c.axes_at(p);
                    (0..c.robot.links.len())
                        .map(|i| {
                            (
                                c.tight_pad_at(i, p, &pads, wf, 0, &ax),
                                c.tight_pad_at(i, p, &by_joints, wf, 0, &ax),
                            )
                        })
                        .unzip()
                });
            for k in 0..=16 {
                let q = lerp(&a, &b, t0 + w * f64::from(k) / 16.0);
                let here = centres(&c, &q);
                for (i, l) in c.robot.links.iter().enumerate() {
                    if c.is_static[i] {
                        continue;
                    }
                    let moved = here[i]
                        .iter()
                        .zip(&at_mid[i])
                        .map(|(x, y)| (x - y).norm())
                        .fold(0.0, f64::max);
                    let (g, j) = (f64::from(pad[i]), f64::from(plain[i]));
                    assert!(moved <= g, "trial {trial} {}: {moved} > {g}", l.name);
                    if k == 0 {
                        tested += 1;
                        if g < j {
                            won += 1;
                        }
                        best_gain = best_gain.max(j / g);
                    }
                    tightest = tightest.max(moved / g);
                }
            }
        }
        // The velocity bound is tighter than the bound by joints for most links, by a factor of
        // two or more somewhere, and is reached within a factor of two.
        assert!(won * 2 > tested, "{won} of {tested}");
        assert!(best_gain > 2.0, "{best_gain}");
        assert!(tightest > 0.5, "{tightest}");
    }
}

#[cfg(test)]
mod odd_spheres {
    use super::*;
    use nalgebra::{Isometry3, Vector3};

    /// The shipped Panda with its spheres file edited by `edit`.
    fn panda_with(edit: impl FnOnce(&mut copa_robot::CollisionSpheres)) -> RobotCollision {
        let panda = RobotCollision::panda().expect("panda");
        let mut spheres = panda.spheres().clone();
        edit(&mut spheres);
        RobotCollision::new(
            panda.robot().clone(),
            panda.chain().clone(),
            spheres,
            panda.srdf().cloned(),
        )
        .expect("robot")
    }

    fn link<'a>(s: &'a mut copa_robot::CollisionSpheres, name: &str) -> &'a mut LinkSpheres {
        s.links
            .iter_mut()
            .find(|l| l.link == name)
            .expect("the link")
    }

    use copa_robot::LinkSpheres;

    const READY: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

    /// A small box inside the hand's housing at [`READY`], clear of the fingers (their joints
    /// are 5.84 cm out along the hand's z).
    fn box_in_the_hand(robot: &RobotCollision) -> World {
        let hand = robot.frame_pose("panda_hand", &READY).expect("hand");
        let mut w = World::new();
        let at = hand * Isometry3::translation(0.0, 0.0, 0.03);
        w.add_box("box", &at, Vector3::new(0.02, 0.02, 0.01))
            .expect("box");
        w
    }

    #[test]
    fn a_link_bound_that_leaves_out_some_of_its_spheres_is_not_trusted() {
        // The file's bound of the hand shrunk to a point far from its spheres.
        let robot = panda_with(|s| {
            let hand = link(s, "panda_hand");
            hand.bound.center.x += 1.0;
            hand.bound.radius = 0.001;
        });
        let c = Checker::new(box_in_the_hand(&robot), robot);
        let v = c.check(&READY);
        let Validity::Collision { contacts } = &v else {
            panic!("the hand is in the box: {v}");
        };
        assert!(contacts.iter().all(|k| k.first == "panda_hand"), "{v}");
        assert!(!c.is_valid(&READY), "the hand is in the box");
        let mut b = READY.to_vec();
        b[0] += 0.5;
        assert!(!c.motion_valid(&READY, &b));
    }

    #[test]
    fn a_motion_whose_proof_needs_too_many_intervals_is_refused() {
        // One fine sphere of link 5 hundreds of kilometres out: it grows so fast over any
        // interval that its proof would halve intervals without end.
        let robot = panda_with(|s| {
            link(s, "panda_link5").spheres[0].center.x = 840_509.8;
        });
        let mut w = World::new();
        w.add_box(
            "table",
            &Isometry3::translation(0.5, 0.0, -0.05),
            Vector3::new(0.4, 0.6, 0.05),
        )
        .expect("table");
        let c = Checker::new(w, robot);
        let a = READY.to_vec();
        let mut b = a.clone();
        b[0] += 1.0;
        assert!(c.is_valid(&a) && c.is_valid(&b));
        // Refused: the proof gives up at its budget (without it, this test runs out of memory).
        assert!(!c.motion_valid(&a, &b));
    }
}
