//! Path simplification: vertex reduction (each waypoint joined straight to the farthest later
//! waypoint it can reach, farthest first) and a bounded number of seeded random partial
//! shortcuts between points inside two segments, which also smooth the path's corners.
//! Shortcutting stops after a run of attempts without gain, candidates that would save less
//! than a centiradian are not checked, and the final reduction runs only when a shortcut
//! changed the path. Every change keeps valid motions only.

use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Serialize, Serializer};

use crate::checker::{Checker, distance};
use crate::rrt::PlannerSettings;

/// What [`simplify`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimplifyReport {
    /// Joint-space length before (radians).
    pub length_before: f64,
    /// Joint-space length after (radians).
    pub length_after: f64,
    /// Waypoints before.
    pub waypoints_before: usize,
    /// Waypoints after.
    pub waypoints_after: usize,
    /// Shortcuts accepted.
    pub shortcuts: usize,
    /// Time spent.
    #[serde(serialize_with = "secs", rename = "elapsed_s")]
    pub elapsed: Duration,
}

fn secs<S: Serializer>(d: &Duration, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_f64(d.as_secs_f64())
}

/// `out[k]`: the length of the path from waypoint 0 to waypoint `k`.
fn cumulative(path: &[Vec<f64>]) -> Vec<f64> {
    let mut out = Vec::with_capacity(path.len());
    let mut acc = 0.0;
    out.push(0.0);
    for w in path.windows(2) {
        acc += distance(&w[0], &w[1]);
        out.push(acc);
    }
    out
}

/// The joint-space length of a path (radians).
#[must_use]
pub fn path_length(path: &[Vec<f64>]) -> f64 {
    path.windows(2).map(|w| distance(&w[0], &w[1])).sum()
}

/// Consecutive random shortcut attempts without a gain after which shortcutting stops.
const PATIENCE: usize = 12;

/// Shortcuts that shorten the path by less than this (radians) are not worth their check: on
/// the MotionBenchMaker Panda problems those below a centiradian were four in ten of the
/// accepted shortcuts and of their checking time, for 2.5% of the length they saved.
const MIN_GAIN: f64 = 1e-2;

/// Vertex reduction: joins each waypoint to the farthest later one reachable in a straight
/// valid motion (the farthest is tried first). Returns the number of removed waypoints.
fn reduce(checker: &Checker, path: &mut Vec<Vec<f64>>, resolution: f64) -> usize {
    let before = path.len();
    let mut i = 0;
    while i + 2 < path.len() {
        let mut j = path.len() - 1;
        while j > i + 1 {
            if checker.motion_valid_at_ends(&path[i], &path[j], resolution, true) {
                path.drain(i + 1..j);
                break;
            }
            j -= 1;
        }
        i += 1;
    }
    before - path.len()
}

/// Writes into `out` the configuration a fraction `t` of the way from `a` to `b`.
pub(crate) fn lerp_into(out: &mut [f64], a: &[f64], b: &[f64], t: f64) {
    for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
        *o = x + (y - x) * t;
    }
}

/// Shortens a valid path; the result starts and ends at the same configurations and every
/// straight motion in it is valid at `settings.resolution`. Seeded by `settings.seed`.
#[must_use]
pub fn simplify(
    checker: &Checker,
    path: &[Vec<f64>],
    settings: &PlannerSettings,
) -> (Vec<Vec<f64>>, SimplifyReport) {
    let started = Instant::now();
    let length_before = path_length(path);
    let mut p = path.to_vec();
    let res = settings.resolution;
    let mut shortcuts = 0;
    if p.len() > 2 {
        shortcuts += reduce(checker, &mut p, res);
        let mut rng = Pcg64Mcg::seed_from_u64(settings.seed ^ 0x5348_4f52_5443_5554);
        let dof = p[0].len();
        let mut a = vec![0.0; dof];
        let mut b = vec![0.0; dof];
        // Prefix sums of segment lengths: the length between two waypoints in O(1).
        let mut cum = cumulative(&p);
        let mut idle = 0;
        let mut random_hits = 0;
        for _ in 0..settings.shortcut_attempts {
            if p.len() < 3 || idle >= PATIENCE {
                break;
            }
            idle += 1;
            let segs = p.len() - 1;
            let s1 = rng.random_range(0..segs);
            let s2 = rng.random_range(0..segs);
            let (s1, s2) = if s1 <= s2 { (s1, s2) } else { (s2, s1) };
            if s2 - s1 < 1 {
                continue;
            }
            let t1: f64 = rng.random();
            let t2: f64 = rng.random();
            lerp_into(&mut a, &p[s1], &p[s1 + 1], t1);
            lerp_into(&mut b, &p[s2], &p[s2 + 1], t2);
            let old = distance(&a, &p[s1 + 1]) + (cum[s2] - cum[s1 + 1]) + distance(&p[s2], &b);
            if distance(&a, &b) + MIN_GAIN >= old {
                continue;
            }
            if checker.motion_valid_at_ends(&a, &b, res, true) {
                // p[s1 + 1..=s2] becomes [a, b].
                p.splice(s1 + 1..=s2, [a.clone(), b.clone()]);
                cum = cumulative(&p);
                shortcuts += 1;
                random_hits += 1;
                idle = 0;
            }
        }
        if random_hits > 0 {
            shortcuts += reduce(checker, &mut p, res);
        }
        // Drop repeated waypoints left by shortcuts at segment ends.
        p.dedup_by(|b, a| distance(a, b) < 1e-12);
    }
    let report = SimplifyReport {
        length_before,
        length_after: path_length(&p),
        waypoints_before: path.len(),
        waypoints_after: p.len(),
        shortcuts,
        elapsed: started.elapsed(),
    };
    (p, report)
}
