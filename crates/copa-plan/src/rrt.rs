//! RRT-Connect (Kuffner and LaValle, 2000): two trees, one from the start and one from every
//! goal configuration, grown towards seeded random (or Halton) samples and towards each other,
//! with a fixed step (`range`) and motion validity at a stated resolution. The trees are
//! balanced: each sample grows the smaller one.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Serialize, Serializer};

use crate::checker::{Checker, Contact, DEFAULT_RESOLUTION, Validity, distance};
use crate::error::{PlanError, Result};

/// How the planner draws samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampler {
    /// Uniform pseudo-random samples from a seeded PCG generator.
    #[default]
    Random,
    /// The Halton sequence (prime bases), shifted by a seeded random offset.
    Halton,
}

/// Settings of [`rrt_connect`] and of the rest of [`crate::plan`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannerSettings {
    /// Seed of every random choice (sampling, shortcutting).
    pub seed: u64,
    /// Longest step of a tree extension (radians of joint-space distance).
    pub range: f64,
    /// Wall-clock budget of the search.
    #[serde(serialize_with = "secs")]
    pub max_time: Duration,
    /// Iteration budget of the search (one iteration = one sample).
    pub max_iterations: usize,
    /// Motion validity resolution: samples per radian of joint-space distance.
    pub resolution: f64,
    /// The sampler.
    pub sampler: Sampler,
    /// Balanced trees: each iteration grows the smaller tree (ties alternate). `false` grows
    /// the trees in turn, as OMPL's RRTConnect does.
    pub balanced: bool,
    /// Dynamic-domain sampling (radians of joint-space distance; 0 turns it off): once a step
    /// toward a sample fails from a node, that node takes only samples within this distance of
    /// it. A sample farther from its nearest node than that node's domain is drawn again (it
    /// counts as an iteration), so nodes against obstacles stop spending collision checks on
    /// samples behind them, while nodes in free space keep taking every sample. After
    /// [`MAX_REJECTED`] samples in a row are drawn again, the next one is taken whatever its
    /// distance.
    pub domain_radius: f64,
    /// Independent searches run at once (seeds derived from `seed`); the result is that of the
    /// lowest-numbered search that succeeds, so it does not depend on the thread count as long
    /// as search 0 succeeds. 1 runs only search 0.
    pub threads: usize,
    /// Goals within this distance outside a joint limit (radians) are moved onto the limit;
    /// beyond it they are reported as [`PlanStatus::GoalOutsideLimits`]. A positive tolerance
    /// also covers a distance that exceeds it by a rounding (1e-9), so a tolerance written to a
    /// few decimals covers a distance printed to them.
    pub goal_limit_tolerance: f64,
    /// Most random shortcut attempts of [`crate::simplify()`] (it stops sooner after a run of
    /// attempts without gain).
    pub shortcut_attempts: usize,
    /// Sampling rate of the time-parameterised trajectory (Hz).
    pub rate_hz: f64,
    /// Fraction of the velocity limits used by the trajectory (0 to 1].
    pub velocity_scale: f64,
    /// Fraction of the acceleration limits used by the trajectory (0 to 1].
    pub acceleration_scale: f64,
}

impl Default for PlannerSettings {
    fn default() -> Self {
        Self {
            seed: 0,
            range: 1.0,
            max_time: Duration::from_secs(1),
            max_iterations: 100_000,
            resolution: DEFAULT_RESOLUTION,
            sampler: Sampler::Random,
            balanced: true,
            domain_radius: DEFAULT_DOMAIN_RADIUS,
            threads: 1,
            goal_limit_tolerance: 0.0,
            shortcut_attempts: 64,
            rate_hz: 100.0,
            velocity_scale: 1.0,
            acceleration_scale: 1.0,
        }
    }
}

impl PlannerSettings {
    /// Checks every value.
    ///
    /// # Errors
    /// [`PlanError::BadSetting`] naming the first unusable value.
    pub fn validate(&self) -> Result<()> {
        let bad =
            |name: &'static str, message: String| Err(PlanError::BadSetting { name, message });
        if !(self.range.is_finite() && self.range > 0.0) {
            return bad("range", format!("{} is not positive", self.range));
        }
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            return bad("resolution", format!("{} is not positive", self.resolution));
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "0".into());
        }
        if self.domain_radius.is_nan() || self.domain_radius < 0.0 {
            return bad(
                "domain_radius",
                format!("{} is not 0 or positive", self.domain_radius),
            );
        }
        if self.threads == 0 || self.threads > 256 {
            return bad("threads", format!("{} is not in 1..=256", self.threads));
        }
        if !(self.goal_limit_tolerance.is_finite() && self.goal_limit_tolerance >= 0.0) {
            return bad(
                "goal_limit_tolerance",
                format!("{} is negative", self.goal_limit_tolerance),
            );
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return bad("rate_hz", format!("{} is not positive", self.rate_hz));
        }
        for (name, v) in [
            ("velocity_scale", self.velocity_scale),
            ("acceleration_scale", self.acceleration_scale),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return bad(name, format!("{v} is not in (0, 1]"));
            }
        }
        Ok(())
    }
}

fn secs<S: Serializer>(d: &Duration, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_f64(d.as_secs_f64())
}

/// The outcome of a search.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
#[non_exhaustive]
pub enum PlanStatus {
    /// A path was found.
    Solved,
    /// The time budget ran out.
    Timeout {
        /// Iterations done.
        iterations: usize,
        /// Nodes in both trees.
        nodes: usize,
    },
    /// The iteration budget ran out.
    IterationLimit {
        /// Iterations done.
        iterations: usize,
        /// Nodes in both trees.
        nodes: usize,
    },
    /// The start is in collision.
    StartInCollision {
        /// What touches what.
        contacts: Vec<Contact>,
    },
    /// A start joint is outside its limits.
    StartOutsideLimits {
        /// The joint.
        joint: String,
        /// Its value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// Every goal is in collision (the first one's contacts).
    GoalInCollision {
        /// Index of the goal reported.
        goal: usize,
        /// What touches what.
        contacts: Vec<Contact>,
    },
    /// Every goal is unusable and the first is outside the joint limits.
    GoalOutsideLimits {
        /// Index of the goal.
        goal: usize,
        /// The joint.
        joint: String,
        /// Its value.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// No goal was given.
    NoGoal,
}

impl std::fmt::Display for PlanStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let list = |c: &[Contact]| {
            c.iter()
                .map(ToString::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        };
        match self {
            Self::Solved => write!(f, "solved"),
            Self::Timeout { iterations, nodes } => {
                write!(f, "timeout after {iterations} iterations ({nodes} nodes)")
            }
            Self::IterationLimit { iterations, nodes } => {
                write!(f, "iteration limit {iterations} reached ({nodes} nodes)")
            }
            Self::StartInCollision { contacts } => {
                write!(f, "start in collision: {}", list(contacts))
            }
            Self::StartOutsideLimits {
                joint,
                value,
                lower,
                upper,
            } => write!(f, "start {joint} = {value} outside [{lower}, {upper}]"),
            Self::GoalInCollision { goal, contacts } => {
                write!(f, "goal {goal} in collision: {}", list(contacts))
            }
            Self::GoalOutsideLimits {
                goal,
                joint,
                value,
                lower,
                upper,
            } => {
                write!(
                    f,
                    "goal {goal}: {joint} = {value} outside [{lower}, {upper}]"
                )?;
                match self.goal_beyond_limit() {
                    Some(d) if d >= 1e-4 => write!(f, ", {d:.4} beyond"),
                    Some(d) => write!(f, ", {d:.1e} beyond"),
                    None => Ok(()),
                }
            }
            Self::NoGoal => write!(f, "no goal given"),
        }
    }
}

impl PlanStatus {
    /// For [`PlanStatus::GoalOutsideLimits`], how far (radians or metres) the goal's joint lies
    /// beyond the nearer limit: the [`PlannerSettings::goal_limit_tolerance`] that would move it
    /// onto the limit. `None` for other outcomes and for a value that is not finite.
    #[must_use]
    pub fn goal_beyond_limit(&self) -> Option<f64> {
        match self {
            Self::GoalOutsideLimits {
                value,
                lower,
                upper,
                ..
            } if value.is_finite() => Some((lower - value).max(value - upper).max(0.0)),
            _ => None,
        }
    }
}

/// What [`rrt_connect`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanReport {
    /// The outcome.
    #[serde(flatten)]
    pub status: PlanStatus,
    /// Waypoints from the start to a goal (empty unless solved); consecutive waypoints are
    /// joined by valid straight motions.
    pub path: Vec<Vec<f64>>,
    /// Iterations (samples) of the search that produced the answer.
    pub iterations: usize,
    /// Nodes in both trees of that search.
    pub nodes: usize,
    /// Straight steps of that search whose motions were tested (toward samples and toward the
    /// other tree).
    pub steps: usize,
    /// Samples of that search drawn again by dynamic-domain sampling (counted in
    /// `iterations`; see [`PlannerSettings::domain_radius`]).
    pub redrawn: usize,
    /// Wall-clock time of the whole call.
    #[serde(serialize_with = "secs", rename = "elapsed_s")]
    pub elapsed: Duration,
    /// Which goal the path reaches.
    pub goal_index: Option<usize>,
    /// Which search (0 unless threads > 1 and search 0 failed).
    pub search: usize,
}

impl PlanReport {
    /// Whether a path was found.
    #[must_use]
    pub fn solved(&self) -> bool {
        matches!(self.status, PlanStatus::Solved)
    }

    fn outcome(status: PlanStatus, started: Instant) -> Self {
        Self {
            status,
            path: Vec::new(),
            iterations: 0,
            nodes: 0,
            steps: 0,
            redrawn: 0,
            elapsed: started.elapsed(),
            goal_index: None,
            search: 0,
        }
    }
}

/// A tree stored flat: node `i` is `q[i * dof..(i + 1) * dof]`.
struct Tree {
    dof: usize,
    q: Vec<f64>,
    /// The nodes again in f32 for the nearest-neighbour scan, in blocks of [`LANES`] nodes
    /// stored joint by joint (`block[joint][node]`, joints beyond the chain's zero, nodes not
    /// yet added infinitely far); empty when the chain has more joints than [`LANES`].
    q32: Vec<[[f32; LANES]; LANES]>,
    parent: Vec<u32>,
    /// For goal trees, which goal each root is.
    root_goal: Vec<u32>,
    /// Per node, the radius of its sampling domain (infinite until a step from it fails).
    domain: Vec<f64>,
}

/// Stride of the f32 node copies (the Panda's 7 joints fit in one).
const LANES: usize = 8;

impl Tree {
    fn new(dof: usize) -> Self {
        Self {
            dof,
            q: Vec::with_capacity(dof * 256),
            q32: Vec::with_capacity(if dof <= LANES { 256 / LANES } else { 0 }),
            parent: Vec::with_capacity(256),
            root_goal: Vec::new(),
            domain: Vec::with_capacity(256),
        }
    }
    fn len(&self) -> usize {
        self.parent.len()
    }
    fn node(&self, i: usize) -> &[f64] {
        &self.q[i * self.dof..(i + 1) * self.dof]
    }
    fn push(&mut self, q: &[f64], parent: u32) -> usize {
        self.q.extend_from_slice(q);
        if self.dof <= LANES {
            let k = self.parent.len() % LANES;
            if k == 0 {
                let mut block = [[0.0f32; LANES]; LANES];
                for row in &mut block[..self.dof] {
                    *row = [f32::INFINITY; LANES];
                }
                self.q32.push(block);
            }
            if let Some(block) = self.q32.last_mut() {
                for (row, x) in block.iter_mut().zip(q) {
                    row[k] = *x as f32;
                }
            }
        }
        self.parent.push(parent);
        self.domain.push(f64::INFINITY);
        self.parent.len() - 1
    }
    /// The node closest to `x` (the first of equals): a linear scan over the f32 copies, eight
    /// nodes at a time (which the compiler vectorises), or over the f64 nodes for long chains.
    /// Each lane keeps its own best node over the blocks (no reduction across lanes inside the
    /// loop); the lanes are compared once at the end.
    fn nearest(&self, x: &[f64]) -> usize {
        let mut best = 0;
        if self.dof <= LANES {
            let mut t = [0.0f32; LANES];
            for (r, v) in t.iter_mut().zip(x) {
                *r = *v as f32;
            }
            let mut best_d = f32::INFINITY;
            let mut lane_d = [f32::INFINITY; LANES];
            let mut lane_block = [0u32; LANES];
            for (b, block) in self.q32.iter().enumerate() {
                let mut e = [[0.0f32; LANES]; LANES];
                for ((er, row), tv) in e.iter_mut().zip(block).zip(&t) {
                    for (ev, nv) in er.iter_mut().zip(row) {
                        let d = nv - tv;
                        *ev = d * d;
                    }
                }
                let mut dist = [0.0f32; LANES];
                for (k, dv) in dist.iter_mut().enumerate() {
                    *dv = (e[0][k] + e[4][k])
                        + (e[1][k] + e[5][k])
                        + ((e[2][k] + e[6][k]) + (e[3][k] + e[7][k]));
                }
                for k in 0..LANES {
                    let closer = dist[k] < lane_d[k];
                    lane_d[k] = if closer { dist[k] } else { lane_d[k] };
                    lane_block[k] = if closer { b as u32 } else { lane_block[k] };
                }
            }
            // The smallest distance; among the lanes that reach it, the first node.
            for k in 0..LANES {
                let i = lane_block[k] as usize * LANES + k;
                if lane_d[k] < best_d || (lane_d[k] == best_d && i < best) {
                    best_d = lane_d[k];
                    best = i;
                }
            }
            return best;
        }
        let mut best_d = f64::INFINITY;
        for (i, n) in self.q.chunks_exact(self.dof).enumerate() {
            let mut d = 0.0;
            for k in 0..self.dof {
                let e = n[k] - x[k];
                d += e * e;
            }
            if d < best_d {
                best_d = d;
                best = i;
            }
        }
        best
    }
    /// Node indices from node `i` up to its root.
    fn branch(&self, mut i: usize) -> Vec<usize> {
        let mut out = vec![i];
        while self.parent[i] != u32::MAX {
            i = self.parent[i] as usize;
            out.push(i);
        }
        out
    }
}

#[derive(PartialEq)]
enum Grow {
    Trapped,
    Advanced(usize),
    Reached(usize),
}

struct Halton {
    index: u64,
    shift: Vec<f64>,
}

const PRIMES: [u64; 32] = [
    2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71, 73, 79, 83, 89, 97,
    101, 103, 107, 109, 113, 127, 131,
];

fn radical_inverse(mut i: u64, base: u64) -> f64 {
    let inv = 1.0 / base as f64;
    let mut f = inv;
    let mut r = 0.0;
    while i > 0 {
        r += f * (i % base) as f64;
        i /= base;
        f *= inv;
    }
    r
}

struct Search<'a> {
    checker: &'a Checker,
    settings: &'a PlannerSettings,
    rng: Pcg64Mcg,
    halton: Option<Halton>,
    lower: Vec<f64>,
    span: Vec<f64>,
    scratch: Vec<f64>,
    /// Steps whose motion was tested.
    steps: usize,
}

impl Search<'_> {
    fn sample(&mut self, out: &mut [f64]) {
        if let Some(h) = &mut self.halton {
            h.index += 1;
            for (d, o) in out.iter_mut().enumerate() {
                let u = radical_inverse(h.index, PRIMES[d % PRIMES.len()]) + h.shift[d];
                *o = self.lower[d] + (u - u.floor()) * self.span[d];
            }
        } else {
            for (d, o) in out.iter_mut().enumerate() {
                *o = self.lower[d] + self.rng.random::<f64>() * self.span[d];
            }
        }
    }

    /// Extends `tree` by one step toward `target` from its nearest node, or from node `from`
    /// when given (that nearest node, found already, or the node the previous step of a
    /// connect added, which lies on the way).
    /// `target_valid` says that `target` is known to be valid (a node of the other tree), so a
    /// step that reaches it need not test it again.
    fn grow(
        &mut self,
        tree: &mut Tree,
        target: &[f64],
        from: Option<usize>,
        target_valid: bool,
    ) -> Grow {
        let n = from.unwrap_or_else(|| tree.nearest(target));
        let from = tree.node(n);
        let d = distance(from, target);
        let reach = d <= self.settings.range;
        self.scratch.clear();
        if reach {
            self.scratch.extend_from_slice(target);
        } else {
            let s = self.settings.range / d;
            self.scratch
                .extend(from.iter().zip(target).map(|(a, b)| a + (b - a) * s));
        }
        self.steps += 1;
        if !self.checker.motion_valid_at_ends(
            from,
            &self.scratch,
            self.settings.resolution,
            reach && target_valid,
        ) {
            return Grow::Trapped;
        }
        let i = tree.push(&self.scratch, n as u32);
        if reach {
            Grow::Reached(i)
        } else {
            Grow::Advanced(i)
        }
    }
}

/// Default of [`PlannerSettings::domain_radius`] (radians). On the MotionBenchMaker Panda
/// problems, where 88% of the steps toward samples fail, it cut the planning's instructions by
/// a quarter; 1 and 2 rad made the search stall in narrow places.
pub const DEFAULT_DOMAIN_RADIUS: f64 = 4.0;

/// Samples in a row that dynamic-domain sampling may draw again before one is taken whatever
/// its distance (so that a search whose nodes all have small domains still moves).
pub const MAX_REJECTED: u32 = 64;

/// Derives the seed of search `k`.
fn search_seed(seed: u64, k: usize) -> u64 {
    if k == 0 {
        return seed;
    }
    // splitmix64
    let mut z = seed.wrapping_add((k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

struct SearchResult {
    path: Option<(Vec<Vec<f64>>, usize)>,
    iterations: usize,
    nodes: usize,
    steps: usize,
    redrawn: usize,
    timed_out: bool,
}

/// Seed, deadline and the stop signal of one search.
#[derive(Clone, Copy)]
struct SearchControl<'a> {
    seed: u64,
    deadline: Instant,
    /// The lowest search number that has succeeded (searches above it stop).
    stop: &'a AtomicUsize,
    me: usize,
}

fn run_search(
    checker: &Checker,
    start: &[f64],
    goals: &[(usize, Vec<f64>)],
    settings: &PlannerSettings,
    ctl: &SearchControl<'_>,
) -> SearchResult {
    let SearchControl {
        seed,
        deadline,
        stop,
        me,
    } = *ctl;
    let dof = start.len();
    let chain = checker.robot().chain();
    let lower: Vec<f64> = chain
        .lower()
        .iter()
        .map(|x| x.max(-std::f64::consts::PI * 4.0))
        .collect();
    let span: Vec<f64> = chain
        .upper()
        .iter()
        .zip(&lower)
        .map(|(u, l)| u.min(std::f64::consts::PI * 4.0) - l)
        .collect();
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let halton = (settings.sampler == Sampler::Halton).then(|| Halton {
        index: 0,
        shift: (0..dof).map(|_| rng.random::<f64>()).collect(),
    });
    let mut s = Search {
        checker,
        settings,
        rng,
        halton,
        lower,
        span,
        scratch: Vec::with_capacity(dof),
        steps: 0,
    };
    let mut ta = Tree::new(dof);
    ta.push(start, u32::MAX);
    let mut tb = Tree::new(dof);
    for (g, q) in goals {
        tb.push(q, u32::MAX);
        tb.root_goal.push(*g as u32);
    }
    let mut a_is_start = true;
    let mut sample = vec![0.0; dof];
    let mut target = vec![0.0; dof];
    let mut iterations = 0;
    // Samples drawn again in a row (see `PlannerSettings::domain_radius`).
    let mut rejected = 0;
    let mut redrawn = 0;
    let mut timed_out = false;
    let mut found = None;
    while iterations < settings.max_iterations {
        if iterations % 32 == 0 && (Instant::now() >= deadline || stop.load(Ordering::Relaxed) < me)
        {
            timed_out = true;
            break;
        }
        iterations += 1;
        s.sample(&mut sample);
        let near = ta.nearest(&sample);
        if rejected < MAX_REJECTED
            && ta.domain[near].is_finite()
            && distance(ta.node(near), &sample) > ta.domain[near]
        {
            rejected += 1;
            redrawn += 1;
            continue;
        }
        rejected = 0;
        let new = match s.grow(&mut ta, &sample, Some(near), false) {
            Grow::Trapped => {
                if settings.domain_radius > 0.0 {
                    ta.domain[near] = settings.domain_radius;
                }
                None
            }
            Grow::Advanced(i) | Grow::Reached(i) => Some(i),
        };
        if let Some(ia) = new {
            target.copy_from_slice(ta.node(ia));
            // Connect: the first step from the nearest node, the next ones straight on from the
            // node just added.
            let mut from = None;
            loop {
                match s.grow(&mut tb, &target, from, true) {
                    Grow::Trapped => break,
                    Grow::Advanced(i) => from = Some(i),
                    Grow::Reached(ib) => {
                        found = Some(if a_is_start { (ia, ib) } else { (ib, ia) });
                        break;
                    }
                }
            }
        }
        if let Some((is, ig)) = found {
            let (ts, tg) = if a_is_start { (&ta, &tb) } else { (&tb, &ta) };
            let mut path: Vec<Vec<f64>> = ts
                .branch(is)
                .into_iter()
                .rev()
                .map(|i| ts.node(i).to_vec())
                .collect();
            let goal_branch = tg.branch(ig);
            let root = *goal_branch.last().unwrap_or(&0);
            // The connecting node is in both trees: skip its copy in the goal tree.
            path.extend(goal_branch.into_iter().skip(1).map(|i| tg.node(i).to_vec()));
            let goal = tg.root_goal.get(root).map_or(0, |&g| g as usize);
            return SearchResult {
                path: Some((path, goal)),
                iterations,
                nodes: ta.len() + tb.len(),
                steps: s.steps,
                redrawn,
                timed_out: false,
            };
        }
        // Balanced trees: the smaller tree grows next (the larger one again only when the
        // other has caught up). A tree rooted in a narrow place, like a goal between shelves,
        // grows slowly, and alternating would let the other tree fill the free space instead.
        if !settings.balanced || tb.len() <= ta.len() {
            std::mem::swap(&mut ta, &mut tb);
            a_is_start = !a_is_start;
        }
    }
    SearchResult {
        path: None,
        iterations,
        nodes: ta.len() + tb.len(),
        steps: s.steps,
        redrawn,
        timed_out,
    }
}

/// Configurations of the straight motion from the start to a goal that are tested before it is
/// proven free (at the eighths of the motion, the middle first): that motion usually meets
/// something, and a configuration in collision refuses it without the proof's paddings and
/// intervals. On the MotionBenchMaker Panda problems, where 27 of 696 goals are reached
/// straight, this cut the median planning time by 1 to 2% (paired runs) and the instructions
/// by 0.6%, with the same paths.
const STRAIGHT_SAMPLES: [usize; 7] = [4, 2, 6, 1, 3, 5, 7];

/// Whether every configuration of [`STRAIGHT_SAMPLES`] on the motion from `a` to `b` is valid
/// (when one is not, neither is the motion).
fn straight_samples_clear(checker: &Checker, a: &[f64], b: &[f64]) -> bool {
    let mut q = a.to_vec();
    STRAIGHT_SAMPLES.iter().all(|&k| {
        crate::simplify::lerp_into(&mut q, a, b, k as f64 / 8.0);
        checker.is_valid(&q)
    })
}

/// Plans a path from `start` to any of `goals` (chain joint order) with RRT-Connect.
///
/// The start must be valid; goals outside the limits (beyond `goal_limit_tolerance`) or in
/// collision are dropped, and the outcome names them when none is left. A goal reachable by one
/// straight valid motion is returned at once.
///
/// # Errors
/// [`PlanError::BadSetting`] for unusable settings, [`PlanError::WrongDof`] for a start or goal
/// of the wrong length. Every planning outcome is a [`PlanStatus`].
pub fn rrt_connect(
    checker: &Checker,
    start: &[f64],
    goals: &[Vec<f64>],
    settings: &PlannerSettings,
) -> Result<PlanReport> {
    let started = Instant::now();
    settings.validate()?;
    let dof = checker.dof();
    for q in std::iter::once(start).chain(goals.iter().map(Vec::as_slice)) {
        if q.len() != dof {
            return Err(PlanError::WrongDof {
                expected: dof,
                got: q.len(),
            });
        }
    }
    let start_validity = if checker.is_valid(start) {
        Validity::Valid
    } else {
        checker.check(start)
    };
    match start_validity {
        Validity::Valid => {}
        Validity::OutsideLimits {
            joint,
            value,
            lower,
            upper,
        } => {
            return Ok(PlanReport::outcome(
                PlanStatus::StartOutsideLimits {
                    joint,
                    value,
                    lower,
                    upper,
                },
                started,
            ));
        }
        Validity::Collision { contacts } => {
            return Ok(PlanReport::outcome(
                PlanStatus::StartInCollision { contacts },
                started,
            ));
        }
        Validity::WrongDof { expected, got } => return Err(PlanError::WrongDof { expected, got }),
    }
    if goals.is_empty() {
        return Ok(PlanReport::outcome(PlanStatus::NoGoal, started));
    }
    let chain = checker.robot().chain();
    let mut usable = Vec::new();
    let mut first_problem: Option<PlanStatus> = None;
    for (g, goal) in goals.iter().enumerate() {
        let mut q = goal.clone();
        for (i, v) in q.iter_mut().enumerate() {
            let (lo, hi) = (chain.lower()[i], chain.upper()[i]);
            // Rounding slack: see `goal_limit_tolerance`.
            let tol = settings.goal_limit_tolerance;
            let within = |excess: f64| tol > 0.0 && excess <= tol + 1e-9;
            if *v < lo && within(lo - *v) {
                *v = lo;
            } else if *v > hi && within(*v - hi) {
                *v = hi;
            }
        }
        let validity = if checker.is_valid(&q) {
            Validity::Valid
        } else {
            checker.check(&q)
        };
        match validity {
            Validity::Valid => usable.push((g, q)),
            Validity::OutsideLimits {
                joint,
                value,
                lower,
                upper,
            } => {
                first_problem.get_or_insert(PlanStatus::GoalOutsideLimits {
                    goal: g,
                    joint,
                    value,
                    lower,
                    upper,
                });
            }
            Validity::Collision { contacts } => {
                first_problem.get_or_insert(PlanStatus::GoalInCollision { goal: g, contacts });
            }
            Validity::WrongDof { expected, got } => {
                return Err(PlanError::WrongDof { expected, got });
            }
        }
    }
    if usable.is_empty() {
        return Ok(PlanReport::outcome(
            first_problem.unwrap_or(PlanStatus::NoGoal),
            started,
        ));
    }
    for (g, q) in &usable {
        if !straight_samples_clear(checker, start, q)
            || !checker.motion_valid_at_ends(start, q, settings.resolution, true)
        {
            continue;
        }
        return Ok(PlanReport {
            status: PlanStatus::Solved,
            path: vec![start.to_vec(), q.clone()],
            iterations: 0,
            nodes: 1 + usable.len(),
            steps: 1,
            redrawn: 0,
            elapsed: started.elapsed(),
            goal_index: Some(*g),
            search: 0,
        });
    }

    let deadline = started + settings.max_time;
    let stop = AtomicUsize::new(usize::MAX);
    let results: Vec<SearchResult> = if settings.threads == 1 {
        vec![run_search(
            checker,
            start,
            &usable,
            settings,
            &SearchControl {
                seed: settings.seed,
                deadline,
                stop: &stop,
                me: 0,
            },
        )]
    } else {
        std::thread::scope(|scope| {
            let handles: Vec<_> = (0..settings.threads)
                .map(|k| {
                    let stop = &stop;
                    let usable = &usable;
                    scope.spawn(move || {
                        let r = run_search(
                            checker,
                            start,
                            usable,
                            settings,
                            &SearchControl {
                                seed: search_seed(settings.seed, k),
                                deadline,
                                stop,
                                me: k,
                            },
                        );
                        if r.path.is_some() {
                            stop.fetch_min(k, Ordering::Relaxed);
                        }
                        r
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or(SearchResult {
                        path: None,
                        iterations: 0,
                        nodes: 0,
                        steps: 0,
                        redrawn: 0,
                        timed_out: false,
                    })
                })
                .collect()
        })
    };

    let winner = results.iter().position(|r| r.path.is_some());
    let elapsed = started.elapsed();
    if let Some(k) = winner {
        let r = &results[k];
        let (path, goal) = r.path.clone().unwrap_or_default();
        return Ok(PlanReport {
            status: PlanStatus::Solved,
            path,
            iterations: r.iterations,
            nodes: r.nodes,
            steps: r.steps,
            redrawn: r.redrawn,
            elapsed,
            goal_index: Some(goal),
            search: k,
        });
    }
    let r = &results[0];
    let status = if r.timed_out {
        PlanStatus::Timeout {
            iterations: r.iterations,
            nodes: r.nodes,
        }
    } else {
        PlanStatus::IterationLimit {
            iterations: r.iterations,
            nodes: r.nodes,
        }
    };
    Ok(PlanReport {
        status,
        path: Vec::new(),
        iterations: r.iterations,
        nodes: r.nodes,
        steps: r.steps,
        redrawn: r.redrawn,
        elapsed,
        goal_index: None,
        search: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_samples_refuse_a_motion_through_a_wall_and_clear_a_free_one() {
        let mut world = crate::World::new();
        world
            .add_box(
                "wall",
                &nalgebra::Isometry3::translation(0.45, 0.0, 0.4),
                nalgebra::Vector3::new(0.02, 0.12, 0.4),
            )
            .expect("box");
        let checker = Checker::new(world, crate::RobotCollision::panda().expect("panda"));
        let a = [-0.9, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785];
        let through = [0.9, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785];
        let aside = [-0.9, 0.5, 0.0, -1.9, 0.3, 2.3, 0.0];
        assert!(checker.is_valid(&a) && checker.is_valid(&through) && checker.is_valid(&aside));
        // Through the wall: a sample collides, and the motion is not valid either.
        assert!(!straight_samples_clear(&checker, &a, &through));
        assert!(!checker.motion_valid(&a, &through));
        // Away from it: every sample is free, and so is the motion, which is planned straight.
        assert!(straight_samples_clear(&checker, &a, &aside));
        assert!(checker.motion_valid(&a, &aside));
        let report = rrt_connect(&checker, &a, &[aside.to_vec()], &PlannerSettings::default())
            .expect("plan");
        assert_eq!((report.iterations, report.path.len()), (0, 2));
    }

    /// A wall between the start and the goal, and a shelf board above the arm: most steps
    /// toward random samples meet one of them.
    fn walled() -> (Checker, Vec<f64>, Vec<f64>) {
        let mut world = crate::World::new();
        world
            .add_box(
                "wall",
                &nalgebra::Isometry3::translation(0.5, 0.0, 0.45),
                nalgebra::Vector3::new(0.02, 0.25, 0.45),
            )
            .expect("wall");
        world
            .add_box(
                "board",
                &nalgebra::Isometry3::translation(0.0, 0.0, 1.05),
                nalgebra::Vector3::new(0.6, 0.6, 0.02),
            )
            .expect("board");
        let checker = Checker::new(world, crate::RobotCollision::panda().expect("panda"));
        let start = vec![-0.9, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785];
        let goal = vec![0.9, 0.5, 0.0, -1.6, 0.0, 2.1, 0.785];
        assert!(checker.is_valid(&start) && checker.is_valid(&goal));
        assert!(!checker.motion_valid(&start, &goal));
        (checker, start, goal)
    }

    /// One search (number 0) from `start` to `goal` with `settings` and `seed`.
    fn search_once(
        checker: &Checker,
        start: &[f64],
        goal: &[f64],
        settings: &PlannerSettings,
        seed: u64,
    ) -> SearchResult {
        let stop = AtomicUsize::new(usize::MAX);
        let ctl = SearchControl {
            seed,
            deadline: Instant::now() + Duration::from_secs(30),
            stop: &stop,
            me: 0,
        };
        run_search(checker, start, &[(0, goal.to_vec())], settings, &ctl)
    }

    #[test]
    fn dynamic_domains_draw_samples_again_only_when_on_and_paths_stay_valid() {
        let (checker, start, goal) = walled();
        let mut redrawn = [0usize; 2];
        for seed in 0..12 {
            for (k, radius) in [0.0, DEFAULT_DOMAIN_RADIUS].into_iter().enumerate() {
                let settings = PlannerSettings {
                    domain_radius: radius,
                    ..PlannerSettings::default()
                };
                let r = search_once(&checker, &start, &goal, &settings, seed);
                let (path, _) = r.path.expect("solved");
                assert_eq!(path.first(), Some(&start));
                assert_eq!(path.last(), Some(&goal));
                assert!(path.windows(2).all(|w| checker.motion_valid(&w[0], &w[1])));
                assert!(r.redrawn < r.iterations);
                redrawn[k] += r.redrawn;
            }
        }
        assert_eq!(redrawn[0], 0, "no sample is drawn again with domains off");
        assert!(redrawn[1] > 0, "no sample was drawn again with domains on");
    }

    #[test]
    fn a_search_whose_domains_all_refuse_still_takes_samples() {
        // A domain far smaller than any step: nearly every sample lies outside it, so only
        // the cap on samples drawn again in a row lets the search go on.
        let (checker, start, goal) = walled();
        let settings = PlannerSettings {
            domain_radius: 1e-6,
            ..PlannerSettings::default()
        };
        let r = search_once(&checker, &start, &goal, &settings, 3);
        assert!(
            r.path.is_some(),
            "not solved in {} iterations",
            r.iterations
        );
        assert!(r.redrawn > 0);
        assert!(r.redrawn <= MAX_REJECTED as usize * (r.iterations - r.redrawn));
    }

    #[test]
    fn a_domain_radius_must_be_zero_or_positive() {
        let (checker, start, goal) = walled();
        for radius in [-1.0, f64::NAN] {
            let settings = PlannerSettings {
                domain_radius: radius,
                ..PlannerSettings::default()
            };
            let err = rrt_connect(&checker, &start, std::slice::from_ref(&goal), &settings)
                .expect_err("a bad radius is refused");
            assert!(
                matches!(
                    err,
                    PlanError::BadSetting {
                        name: "domain_radius",
                        ..
                    }
                ),
                "{err}"
            );
        }
    }

    #[test]
    fn nearest_is_the_first_closest_node() {
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        for (dof, nodes) in [(7, 1), (7, 5), (7, 8), (7, 203), (3, 40), (12, 30)] {
            let mut tree = Tree::new(dof);
            let mut all: Vec<Vec<f64>> = Vec::new();
            for i in 0..nodes {
                // Some nodes repeat an earlier one, so that ties occur.
                let q: Vec<f64> = if i > 2 && rng.random::<f64>() < 0.2 {
                    all[rng.random_range(0..all.len())].clone()
                } else {
                    (0..dof).map(|_| rng.random_range(-3.0..3.0)).collect()
                };
                tree.push(&q, 0);
                all.push(q);
            }
            for _ in 0..300 {
                let x: Vec<f64> = if rng.random::<f64>() < 0.3 {
                    all[rng.random_range(0..all.len())].clone()
                } else {
                    (0..dof).map(|_| rng.random_range(-3.5..3.5)).collect()
                };
                let got = tree.nearest(&x);
                let d = |q: &[f64]| distance(q, &x);
                let best = all.iter().map(|q| d(q)).fold(f64::INFINITY, f64::min);
                // The f32 scan may pick another node only within f32 rounding of the best, and
                // never a later one of exact equals.
                assert!(
                    d(&all[got]) <= best + 1e-5,
                    "dof {dof}: node {got} is not closest"
                );
                let first_equal = all.iter().position(|q| *q == all[got]).expect("node");
                assert_eq!(
                    got, first_equal,
                    "a later copy of node {first_equal} was chosen"
                );
            }
        }
    }
}
