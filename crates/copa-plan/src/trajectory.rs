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

impl Segment {
    /// A trapezoidal (or triangular) profile over `length` at speed `v` and acceleration `a`.
    fn new(start: f64, from: Vec<f64>, dir: Vec<f64>, length: f64, v: f64, a: f64) -> Self {
        let (t_acc, t_total, v) = if length >= v * v / a {
            (v / a, 2.0 * v / a + (length - v * v / a) / v, v)
        } else {
            let vp = (length * a).sqrt();
            (vp / a, 2.0 * vp / a, vp)
        };
        Segment {
            start,
            from,
            dir,
            length,
            v,
            a,
            t_acc,
            t_total,
        }
    }
}

/// The speed and acceleration along the unit joint-space direction `dir` that keep every joint
/// within its limits, and within `v` and `a`.
fn speed_limits(dir: &[f64], vel: &[f64], acc: &[f64], mut v: f64, mut a: f64) -> (f64, f64) {
    for (j, u) in dir.iter().enumerate() {
        let u = u.abs();
        if u > 1e-15 {
            v = v.min(vel[j] / u);
            a = a.min(acc[j] / u);
        }
    }
    (v, a)
}

/// Checks the inputs of the timing functions; the number of joints.
fn check_timing(
    path: &[Vec<f64>],
    joint_names: &[String],
    velocity_limits: &[f64],
    acceleration_limits: &[f64],
    rate_hz: f64,
) -> Result<usize> {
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
    Ok(dof)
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
    let dof = check_timing(
        path,
        joint_names,
        velocity_limits,
        acceleration_limits,
        rate_hz,
    )?;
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
        let (v, a) = speed_limits(
            &dir,
            velocity_limits,
            acceleration_limits,
            f64::INFINITY,
            f64::INFINITY,
        );
        let seg = Segment::new(t0, w[0].clone(), dir, length, v, a);
        t0 += seg.t_total;
        segments.push(seg);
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

/// Times `path` as one motion: a single trapezoidal speed profile along its whole joint-space
/// length, at the speed and acceleration the tightest joint of any of its steps allows, so the
/// robot passes its waypoints at speed instead of stopping at each ([`time_parameterize`]). It
/// still follows the straight steps between them, with a change of direction at each waypoint:
/// meant for dense, smooth paths (IK solutions along a straight line of the hand), where those
/// changes are small. Sampled at `rate_hz`, ending exactly on the last waypoint.
///
/// # Errors
/// As [`time_parameterize`].
pub fn time_as_one_motion(
    path: &[Vec<f64>],
    joint_names: &[String],
    velocity_limits: &[f64],
    acceleration_limits: &[f64],
    rate_hz: f64,
) -> Result<Trajectory> {
    let dof = check_timing(
        path,
        joint_names,
        velocity_limits,
        acceleration_limits,
        rate_hz,
    )?;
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
    // The arc length at each waypoint and the direction of each step.
    let mut at = vec![0.0];
    let mut dirs: Vec<Vec<f64>> = Vec::new();
    let (mut v, mut a) = (f64::INFINITY, f64::INFINITY);
    for w in path.windows(2) {
        let len = distance(&w[0], &w[1]);
        let dir: Vec<f64> = if len > 1e-12 {
            w[0].iter().zip(&w[1]).map(|(p, q)| (q - p) / len).collect()
        } else {
            vec![0.0; dof]
        };
        (v, a) = speed_limits(&dir, velocity_limits, acceleration_limits, v, a);
        at.push(at[at.len() - 1] + len);
        dirs.push(dir);
    }
    let total = at[at.len() - 1];
    traj.times.push(0.0);
    traj.positions.push(first.clone());
    traj.velocities.push(vec![0.0; dof]);
    traj.accelerations.push(vec![0.0; dof]);
    if !(total > 1e-12 && v.is_finite() && a.is_finite()) {
        return Ok(traj);
    }
    let whole = Segment::new(0.0, Vec::new(), Vec::new(), total, v, a);
    let dt = 1.0 / rate_hz;
    let mut k = 0;
    for i in 1.. {
        let t = (f64::from(i) * dt).min(whole.t_total);
        let (s, sd, sdd) = whole.at(t);
        while k + 1 < dirs.len() && at[k + 1] < s {
            k += 1;
        }
        let q = path[k]
            .iter()
            .zip(&dirs[k])
            .map(|(p, u)| p + u * (s - at[k]))
            .collect();
        traj.times.push(t);
        traj.positions.push(q);
        traj.velocities
            .push(dirs[k].iter().map(|u| u * sd).collect());
        traj.accelerations
            .push(dirs[k].iter().map(|u| u * sdd).collect());
        if t >= whole.t_total {
            break;
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dense_path_is_timed_as_one_motion_within_the_limits() {
        // A bent line of three steps in two joints, then a repeated waypoint.
        let path = vec![
            vec![0.0, 0.0],
            vec![0.1, 0.02],
            vec![0.2, 0.05],
            vec![0.3, 0.09],
            vec![0.3, 0.09],
        ];
        let names = vec!["a".to_owned(), "b".to_owned()];
        let (vel, acc) = ([1.0, 0.5], [4.0, 2.0]);
        let t = time_as_one_motion(&path, &names, &vel, &acc, 200.0).expect("timed");
        assert_eq!(t.positions.first(), path.first());
        assert_eq!(t.positions.last(), path.last());
        assert!(t.times.windows(2).all(|w| w[1] > w[0]), "times increase");
        for (q, (v, a)) in t
            .positions
            .iter()
            .zip(t.velocities.iter().zip(&t.accelerations))
        {
            for j in 0..2 {
                assert!(
                    v[j].abs() <= vel[j] * (1.0 + 1e-9),
                    "{v:?} over the speed limit"
                );
                assert!(
                    a[j].abs() <= acc[j] * (1.0 + 1e-9),
                    "{a:?} over the acceleration limit"
                );
            }
            let on = path.windows(2).any(|w| {
                let d = distance(&w[0], &w[1]);
                d < 1e-12 || (distance(&w[0], q) + distance(q, &w[1]) - d).abs() < 1e-9
            });
            assert!(on, "{q:?} is off the path");
        }
        // The middle waypoint is passed at speed; stopping at each waypoint takes longer.
        let near = |p: &Vec<f64>| distance(p, &path[2]);
        let k = (0..t.positions.len())
            .min_by(|&i, &j| near(&t.positions[i]).total_cmp(&near(&t.positions[j])))
            .expect("samples");
        let speed = t.velocities[k].iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!(speed > 0.1, "it stops at a waypoint ({speed} rad/s)");
        let stops = time_parameterize(&path, &names, &vel, &acc, 200.0).expect("timed");
        assert!(t.duration() < stops.duration());
        // One point is one sample; bad limits are refused as by time_parameterize.
        let still = time_as_one_motion(&path[..1], &names, &vel, &acc, 200.0).expect("timed");
        assert_eq!(still.positions, vec![path[0].clone()]);
        assert!(time_as_one_motion(&path, &names, &[1.0, 0.0], &acc, 200.0).is_err());
    }
}
