//! Time parameterisation of a piecewise-linear joint path, and the final validation.
//!
//! Each segment is a straight joint-space line run with a trapezoidal (or triangular) speed
//! profile that starts and ends at rest, as fast as the tightest joint's velocity and
//! acceleration limits allow. The robot thus follows exactly the validated segments. Samples
//! are taken every `1 / rate_hz` seconds, plus the instant each waypoint is reached.

use serde::Serialize;

use crate::checker::{Checker, distance};
use crate::error::{PlanError, Result};

/// A time-parameterised joint trajectory.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trajectory {
    /// The chain's joint names (the order of every vector).
    pub joint_names: Vec<String>,
    /// Sample times from 0 (seconds), increasing.
    pub times: Vec<f64>,
    /// Joint positions per sample.
    pub positions: Vec<Vec<f64>>,
    /// Joint velocities per sample.
    pub velocities: Vec<Vec<f64>>,
    /// Joint accelerations per sample.
    pub accelerations: Vec<Vec<f64>>,
}

impl Trajectory {
    /// The duration (seconds).
    #[must_use]
    pub fn duration(&self) -> f64 {
        self.times.last().copied().unwrap_or(0.0)
    }
}

struct Segment {
    start: f64,
    from: Vec<f64>,
    dir: Vec<f64>,
    length: f64,
    v: f64,
    a: f64,
    t_acc: f64,
    t_total: f64,
}

impl Segment {
    /// Arc length, speed and acceleration along the segment at local time `t`.
    fn at(&self, t: f64) -> (f64, f64, f64) {
        let t = t.clamp(0.0, self.t_total);
        let (a, v, ta) = (self.a, self.v, self.t_acc);
        if t < ta {
            (0.5 * a * t * t, a * t, a)
        } else if t <= self.t_total - ta {
            (0.5 * a * ta * ta + v * (t - ta), v, 0.0)
        } else {
            let r = self.t_total - t;
            (self.length - 0.5 * a * r * r, a * r, -a)
        }
    }
}

/// Times `path` within the velocity and acceleration limits (one per joint) and samples it at
/// `rate_hz`.
///
/// # Errors
/// [`PlanError::BadSetting`] for non-positive limits or rate, or lengths that do not match;
/// [`PlanError::WrongDof`] for waypoints of different lengths.
pub fn time_parameterize(
    path: &[Vec<f64>],
    joint_names: &[String],
    velocity_limits: &[f64],
    acceleration_limits: &[f64],
    rate_hz: f64,
) -> Result<Trajectory> {
    let dof = velocity_limits.len();
    let bad = |name: &'static str, message: String| PlanError::BadSetting { name, message };
    if acceleration_limits.len() != dof || joint_names.len() != dof {
        return Err(bad(
            "acceleration_limits",
            format!(
                "{} velocity, {} acceleration limits, {} joints",
                dof,
                acceleration_limits.len(),
                joint_names.len()
            ),
        ));
    }
    if !velocity_limits
        .iter()
        .chain(acceleration_limits)
        .all(|x| *x > 0.0 && !x.is_nan())
    {
        return Err(bad("limits", "every limit must be positive".into()));
    }
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(bad("rate_hz", format!("{rate_hz} is not positive")));
    }
    if let Some(w) = path.iter().find(|w| w.len() != dof) {
        return Err(PlanError::WrongDof {
            expected: dof,
            got: w.len(),
        });
    }
    let mut segments = Vec::new();
    let mut t0 = 0.0;
    for w in path.windows(2) {
        let length = distance(&w[0], &w[1]);
        if length < 1e-12 {
            continue;
        }
        let dir: Vec<f64> = w[0]
            .iter()
            .zip(&w[1])
            .map(|(a, b)| (b - a) / length)
            .collect();
        let mut v = f64::INFINITY;
        let mut a = f64::INFINITY;
        for j in 0..dof {
            let u = dir[j].abs();
            if u > 1e-15 {
                v = v.min(velocity_limits[j] / u);
                a = a.min(acceleration_limits[j] / u);
            }
        }
        let (t_acc, t_total, v) = if length >= v * v / a {
            (v / a, 2.0 * v / a + (length - v * v / a) / v, v)
        } else {
            let vp = (length * a).sqrt();
            (vp / a, 2.0 * vp / a, vp)
        };
        segments.push(Segment {
            start: t0,
            from: w[0].clone(),
            dir,
            length,
            v,
            a,
            t_acc,
            t_total,
        });
        t0 += t_total;
    }
    let mut traj = Trajectory {
        joint_names: joint_names.to_vec(),
        times: Vec::new(),
        positions: Vec::new(),
        velocities: Vec::new(),
        accelerations: Vec::new(),
    };
    let Some(first) = path.first() else {
        return Ok(traj);
    };
    let push = |traj: &mut Trajectory, t: f64, q: Vec<f64>, v: Vec<f64>, a: Vec<f64>| {
        traj.times.push(t);
        traj.positions.push(q);
        traj.velocities.push(v);
        traj.accelerations.push(a);
    };
    push(
        &mut traj,
        0.0,
        first.clone(),
        vec![0.0; dof],
        vec![0.0; dof],
    );
    let dt = 1.0 / rate_hz;
    for seg in &segments {
        let end = seg.start + seg.t_total;
        let mut k = (seg.start / dt).floor() as u64 + 1;
        loop {
            let t = k as f64 * dt;
            let last = t >= end - 1e-9;
            let t = if last { end } else { t };
            let (s, sd, sdd) = seg.at(t - seg.start);
            let q = seg
                .from
                .iter()
                .zip(&seg.dir)
                .map(|(x, u)| x + u * s)
                .collect();
            let v = seg.dir.iter().map(|u| u * sd).collect();
            let a = seg.dir.iter().map(|u| u * sdd).collect();
            push(&mut traj, t, q, v, a);
            if last {
                break;
            }
            k += 1;
        }
    }
    // End exactly on the last waypoint.
    if let (Some(last), Some(q)) = (path.last(), traj.positions.last_mut()) {
        q.clone_from(last);
    }
    Ok(traj)
}

/// Checks every waypoint and every straight motion of `path` at `samples_per_radian`
/// (the final check uses [`crate::VALIDATION_RESOLUTION`], 64 per radian).
///
/// # Errors
/// [`PlanError::InvalidTrajectory`] naming the segment, the fraction along it and the contacts.
pub fn validate_path(checker: &Checker, path: &[Vec<f64>], samples_per_radian: f64) -> Result<()> {
    if let Some(q) = path.first()
        && !checker.is_valid(q)
    {
        return Err(PlanError::InvalidTrajectory {
            segment: 0,
            fraction: 0.0,
            detail: checker.check(q).to_string(),
        });
    }
    for (i, w) in path.windows(2).enumerate() {
        let n = ((distance(&w[0], &w[1]) * samples_per_radian).ceil() as usize).max(1);
        for k in 1..=n {
            let t = k as f64 / n as f64;
            // The end exactly (interpolation at t = 1 can round past a joint limit).
            let q: Vec<f64> = if k == n {
                w[1].clone()
            } else {
                w[0].iter()
                    .zip(&w[1])
                    .map(|(a, b)| a + (b - a) * t)
                    .collect()
            };
            if !checker.is_valid(&q) {
                return Err(PlanError::InvalidTrajectory {
                    segment: i,
                    fraction: t,
                    detail: checker.check(&q).to_string(),
                });
            }
        }
    }
    Ok(())
}

/// Checks a trajectory: every sample and the straight motion between consecutive samples at
/// `samples_per_radian`, and every velocity within the robot's limits.
///
/// # Errors
/// [`PlanError::InvalidTrajectory`] at the first failure.
pub fn validate_trajectory(
    checker: &Checker,
    trajectory: &Trajectory,
    samples_per_radian: f64,
) -> Result<()> {
    validate_path(checker, &trajectory.positions, samples_per_radian)?;
    let limits = checker.robot().velocity_limits();
    for (i, v) in trajectory.velocities.iter().enumerate() {
        for (j, (x, l)) in v.iter().zip(limits).enumerate() {
            if x.abs() > l * (1.0 + 1e-9) {
                return Err(PlanError::InvalidTrajectory {
                    segment: i,
                    fraction: 0.0,
                    detail: format!(
                        "joint {} velocity {x} beyond its limit {l}",
                        trajectory.joint_names.get(j).map_or("?", String::as_str)
                    ),
                });
            }
        }
    }
    Ok(())
}
