//! Levenberg-Marquardt on SE(3) and the solve report.
//!
//! The state is a rigid motion `T`, updated on the left (`T <- exp(delta) * T`). Each solve runs
//! in phases:
//! 1. least squares over every group plus a pull toward the identity, the residual
//!    `regularization * log(T)` (so that free degrees of freedom end at the smallest motion, as
//!    the reference's `0.02 * |x - identity|` does);
//! 2. the same without the pull, from where phase 1 ended, so the pull leaves no bias; damped
//!    steps are minimum-norm, so directions the constraints do not see stay put;
//! 3. when the loss is still above tolerance: more starts (the identity without the pull, then
//!    the 23 other rotations of the cube group about the moved parts' centre, with and without
//!    the pull), the best kept; then, if the
//!    set is over-constrained, iteratively reweighted least squares that minimises the paper's
//!    sum of norms itself rather than the sum of squares. Sets with inequalities that end above
//!    tolerance are first handed to the sequential-QP solver of [`crate::bounded`].
//!
//! The inner loop works on fixed-size matrices (6 x 6 normal equations, Cholesky) and does not
//! allocate.

use std::time::{Duration, Instant};

use copa_geom::lie::se3;
use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};
use serde::Serialize;

use crate::error::Error;
use crate::problem::{Group, Problem, local_log, log_and_jacobian};

/// Settings of the solvers. Build with struct-update syntax from a preset:
/// `LmSettings { max_iterations: 50, ..LmSettings::default() }`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmSettings {
    /// Iteration cap per phase and start.
    pub max_iterations: usize,
    /// A solve converges when the paper's loss is at most this (m and rad summed).
    pub tolerance: f64,
    /// Weight of the pull toward the identity in phase 1 (the reference's 0.02).
    pub regularization: f64,
    /// Try further starts when the first ends above tolerance.
    pub multi_start: bool,
    /// Minimise the paper's sum of norms (reweighted least squares) when no start reaches
    /// the tolerance.
    pub refine_infeasible: bool,
}

impl Default for LmSettings {
    fn default() -> Self {
        LmSettings {
            max_iterations: 100,
            tolerance: 1e-6,
            regularization: 0.02,
            multi_start: true,
            refine_infeasible: true,
        }
    }
}

impl LmSettings {
    /// Checks every setting.
    ///
    /// # Errors
    /// [`Error::BadSetting`] for a zero iteration cap, a non-positive tolerance or a negative or
    /// non-finite regularisation.
    pub fn validate(&self) -> Result<(), Error> {
        if self.max_iterations == 0 {
            return Err(Error::BadSetting {
                name: "max_iterations".into(),
                value: 0.0,
                reason: "at least 1".into(),
            });
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(Error::BadSetting {
                name: "tolerance".into(),
                value: self.tolerance,
                reason: "a positive finite number".into(),
            });
        }
        if !(self.regularization.is_finite() && self.regularization >= 0.0) {
            return Err(Error::BadSetting {
                name: "regularization".into(),
                value: self.regularization,
                reason: "a finite number >= 0".into(),
            });
        }
        Ok(())
    }
}

/// How a solve ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
#[non_exhaustive]
pub enum SolveStatus {
    /// The paper's loss is at most the tolerance.
    Converged,
    /// The iteration cap was hit above tolerance.
    MaxIterations {
        /// The paper's loss reached.
        loss: f64,
        /// The tolerance missed.
        tolerance: f64,
    },
    /// Every start ended at a local minimum above tolerance: the constraints contradict each
    /// other (or an inequality cannot be met).
    Infeasible {
        /// The smallest paper loss found.
        loss: f64,
        /// The tolerance missed.
        tolerance: f64,
    },
    /// Non-finite numbers appeared (or the bounded QP solver failed).
    NumericalError {
        /// What happened.
        reason: String,
    },
}

/// One constraint's residual at the solution, in its own units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConstraintResidual {
    /// Index of the constraint in the set.
    pub index: usize,
    /// The paper's loss of the constraint (unweighted).
    pub loss: f64,
    /// Position error (m), for constraints on positions.
    pub position_m: Option<f64>,
    /// Angle error (rad), for constraints on directions.
    pub angle_rad: Option<f64>,
}

/// The outcome of a solve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SolveReport {
    /// How it ended.
    pub status: SolveStatus,
    /// The solved world-frame motion of the grasped object: `target = T * current`.
    #[serde(serialize_with = "ser_iso")]
    pub transform: Isometry3<f64>,
    /// The resulting hand pose `T * world_from_hand`.
    #[serde(serialize_with = "ser_iso")]
    pub world_from_hand: Isometry3<f64>,
    /// Iterations over every phase and start.
    pub iterations: usize,
    /// Starts tried.
    pub starts: usize,
    /// The paper's total loss (weighted sum of norms).
    pub loss: f64,
    /// Every constraint's residual.
    pub residuals: Vec<ConstraintResidual>,
    /// Wall time of the solve.
    #[serde(serialize_with = "ser_dur")]
    pub elapsed: Duration,
}

fn ser_iso<S: serde::Serializer>(t: &Isometry3<f64>, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeStruct;
    let q = t.rotation.coords;
    let mut st = s.serialize_struct("Pose", 2)?;
    st.serialize_field(
        "translation",
        &[t.translation.x, t.translation.y, t.translation.z],
    )?;
    st.serialize_field("rotation_xyzw", &[q.x, q.y, q.z, q.w])?;
    st.end()
}

fn ser_dur<S: serde::Serializer>(d: &Duration, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_f64(d.as_secs_f64())
}

impl SolveReport {
    /// True when the status is [`SolveStatus::Converged`].
    #[must_use]
    pub fn converged(&self) -> bool {
        self.status == SolveStatus::Converged
    }
}

/// Group weighting of a phase.
#[derive(Clone, Copy, PartialEq)]
enum Mode {
    /// Plain least squares with the identity pull of this weight.
    Squares(f64),
    /// Reweighted least squares for the sum of norms.
    Norms,
}

/// The Levenberg-Marquardt solver (and, via [`crate::bounded`], the bounded SQP variant).
#[derive(Debug, Clone, Copy)]
pub struct Solver {
    settings: LmSettings,
}

struct Normal {
    h: Matrix6<f64>,
    g: Vector6<f64>,
    cost: f64,
}

fn accumulate(n: &mut Normal, grp: &Group, w: f64) {
    let jt = grp.j.transpose();
    n.h += (jt * grp.j) * w;
    n.g += (jt * grp.r) * w;
    n.cost += grp.r.norm_squared() * w;
}

impl Solver {
    /// A solver with checked settings.
    ///
    /// # Errors
    /// See [`LmSettings::validate`].
    pub fn new(settings: LmSettings) -> Result<Self, Error> {
        settings.validate()?;
        Ok(Solver { settings })
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &LmSettings {
        &self.settings
    }

    fn normal(&self, p: &Problem, t: &Isometry3<f64>, mode: Mode) -> Normal {
        let mut n = Normal {
            h: Matrix6::zeros(),
            g: Vector6::zeros(),
            cost: 0.0,
        };
        for wt in &p.terms {
            wt.term.groups(t, &mut |grp| {
                let w = match mode {
                    Mode::Squares(_) => wt.weight,
                    Mode::Norms => wt.weight / grp.r.norm().max(1e-9),
                };
                accumulate(&mut n, grp, w);
            });
        }
        if let Mode::Squares(reg) = mode
            && reg > 0.0
        {
            let (xi, j) = log_and_jacobian(t, &p.pivot);
            let r = xi * reg;
            let jr = j * reg;
            n.h += jr.transpose() * jr;
            n.g += jr.transpose() * r;
            n.cost += r.norm_squared();
        }
        let ad = p.pivot_adjoint();
        n.h = ad.transpose() * n.h * ad;
        n.g = ad.transpose() * n.g;
        n
    }

    fn cost(&self, p: &Problem, t: &Isometry3<f64>, mode: Mode) -> f64 {
        match mode {
            Mode::Norms => p.paper_loss(t),
            Mode::Squares(reg) => {
                let mut c = 0.0;
                for wt in &p.terms {
                    wt.term
                        .groups(t, &mut |g| c += g.r.norm_squared() * wt.weight);
                }
                if reg > 0.0 {
                    c += (local_log(t, &p.pivot) * reg).norm_squared();
                }
                c
            }
        }
    }

    /// One LM phase from `t`; returns the end point and the iterations used.
    fn phase(
        &self,
        p: &Problem,
        mut t: Isometry3<f64>,
        mode: Mode,
    ) -> (Isometry3<f64>, usize, bool) {
        let mut lambda = 1e-4;
        let ad = p.pivot_adjoint();
        let mut n = self.normal(p, &t, mode);
        let mut cost = self.cost(p, &t, mode);
        let mut its = 0;
        let mut finite = true;
        while its < self.settings.max_iterations {
            its += 1;
            if cost < 1e-30 {
                break;
            }
            let scale = n.h.diagonal().max().max(1e-12);
            let a = n.h + Matrix6::identity() * (lambda * scale);
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                if lambda > 1e12 {
                    break;
                }
                continue;
            };
            let delta = -ch.solve(&n.g);
            if !delta.iter().all(|x| x.is_finite()) {
                finite = false;
                break;
            }
            let cand = se3::exp(&(ad * delta)) * t;
            let c = self.cost(p, &cand, mode);
            if c < cost {
                let gain = cost - c;
                t = cand;
                cost = c;
                lambda = (lambda / 4.0).max(1e-12);
                n = self.normal(p, &t, mode);
                if gain <= 1e-15 * cost.max(1e-300) || delta.norm() < 1e-13 {
                    break;
                }
            } else {
                lambda *= 4.0;
                if lambda > 1e12 || delta.norm() < 1e-14 {
                    break;
                }
            }
        }
        (t, its, finite)
    }

    fn run_start(
        &self,
        p: &Problem,
        start: Isometry3<f64>,
        pull: bool,
    ) -> (Isometry3<f64>, usize, bool) {
        let mut its = 0;
        let mut t = start;
        let mut ok = true;
        if pull && self.settings.regularization > 0.0 {
            let (t1, i1, f1) = self.phase(p, t, Mode::Squares(self.settings.regularization));
            t = t1;
            its += i1;
            ok &= f1;
        }
        let (t2, i2, f2) = self.phase(p, t, Mode::Squares(0.0));
        (t2, its + i2, ok && f2)
    }

    /// The 23 rotations of the cube's symmetry group other than the identity (quarter and half
    /// turns about the faces' axes, third turns about the diagonals, half turns about the edges'
    /// axes), about the moved parts' centre: every rotation is within about 63 degrees of one.
    fn starts(p: &Problem) -> impl Iterator<Item = Isometry3<f64>> + '_ {
        use std::f64::consts::{FRAC_PI_2, PI};
        const THIRD: f64 = 2.0 * PI / 3.0;
        let f = |x: f64, y: f64, z: f64, a: f64| (Vector3::new(x, y, z), a);
        let list = [
            f(1.0, 0.0, 0.0, PI),
            f(0.0, 1.0, 0.0, PI),
            f(0.0, 0.0, 1.0, PI),
            f(1.0, 0.0, 0.0, FRAC_PI_2),
            f(1.0, 0.0, 0.0, -FRAC_PI_2),
            f(0.0, 1.0, 0.0, FRAC_PI_2),
            f(0.0, 1.0, 0.0, -FRAC_PI_2),
            f(0.0, 0.0, 1.0, FRAC_PI_2),
            f(0.0, 0.0, 1.0, -FRAC_PI_2),
            f(1.0, 1.0, 1.0, THIRD),
            f(1.0, 1.0, 1.0, -THIRD),
            f(-1.0, 1.0, 1.0, THIRD),
            f(-1.0, 1.0, 1.0, -THIRD),
            f(1.0, -1.0, 1.0, THIRD),
            f(1.0, -1.0, 1.0, -THIRD),
            f(1.0, 1.0, -1.0, THIRD),
            f(1.0, 1.0, -1.0, -THIRD),
            f(1.0, 1.0, 0.0, PI),
            f(1.0, -1.0, 0.0, PI),
            f(1.0, 0.0, 1.0, PI),
            f(1.0, 0.0, -1.0, PI),
            f(0.0, 1.0, 1.0, PI),
            f(0.0, 1.0, -1.0, PI),
        ];
        let c = p.pivot.coords;
        list.into_iter().map(move |(axis, a)| {
            let r = UnitQuaternion::from_scaled_axis(axis.normalize() * a);
            Translation3::from(c)
                * Isometry3::from_parts(Translation3::identity(), r)
                * Translation3::from(-c)
        })
    }

    /// Solves a problem from the identity. Never fails: the outcome is the report's status.
    #[must_use]
    pub fn solve(&self, p: &Problem) -> SolveReport {
        let clock = Instant::now();
        let tol = self.settings.tolerance;
        let (mut best, mut iterations, mut finite) = self.run_start(p, Isometry3::identity(), true);
        let mut best_loss = p.paper_loss(&best);
        let mut starts = 1;
        let mut capped = iterations >= 2 * self.settings.max_iterations;
        if best_loss > tol && self.settings.multi_start && !p.terms.is_empty() {
            // the pull can lead into a basin that the unpulled cost does not share: retry from the
            // identity without it, then from every cube rotation with and without it
            let starts_list = std::iter::once((Isometry3::identity(), false))
                .chain(Self::starts(p).map(|s| (s, true)))
                .chain(Self::starts(p).map(|s| (s, false)));
            for (s, pull) in starts_list {
                let (t, its, f) = self.run_start(p, s, pull);
                starts += 1;
                iterations += its;
                finite &= f;
                let l = p.paper_loss(&t);
                if l < best_loss - 1e-12 {
                    best = t;
                    best_loss = l;
                }
                if best_loss <= tol {
                    break;
                }
            }
        }
        if best_loss > tol && p.has_inequalities() {
            // hinge residuals stall damped steps at a wall; the QP sees the wall
            let (t, its, failure, _) = self.sqp(p, best, &[0.0]);
            iterations += its;
            let l = p.paper_loss(&t);
            if failure.is_none() && l < best_loss {
                best = t;
                best_loss = l;
            }
        }
        if best_loss > tol && self.settings.refine_infeasible {
            let (t, its, f) = self.phase(p, best, Mode::Norms);
            iterations += its;
            finite &= f;
            let l = p.paper_loss(&t);
            if l < best_loss {
                best = t;
                best_loss = l;
            }
            capped = false;
        }
        let status = if !finite || !best_loss.is_finite() {
            SolveStatus::NumericalError {
                reason: "non-finite step".into(),
            }
        } else if best_loss <= tol {
            SolveStatus::Converged
        } else if capped {
            SolveStatus::MaxIterations {
                loss: best_loss,
                tolerance: tol,
            }
        } else {
            SolveStatus::Infeasible {
                loss: best_loss,
                tolerance: tol,
            }
        };
        report(p, best, status, iterations, starts, clock.elapsed())
    }
}

/// Builds the report of a solution.
pub(crate) fn report(
    p: &Problem,
    t: Isometry3<f64>,
    status: SolveStatus,
    iterations: usize,
    starts: usize,
    elapsed: Duration,
) -> SolveReport {
    let mut residuals: Vec<ConstraintResidual> = (0..p.sentences.len())
        .map(|index| ConstraintResidual {
            index,
            loss: 0.0,
            position_m: None,
            angle_rad: None,
        })
        .collect();
    for wt in &p.terms {
        let Some(r) = residuals.get_mut(wt.constraint) else {
            continue;
        };
        r.loss += wt.term.paper_loss(&t);
        let (pos, ang) = wt.term.measure(&t);
        if let Some(x) = pos {
            r.position_m = Some(r.position_m.map_or(x, |y: f64| y.max(x)));
        }
        if let Some(x) = ang {
            r.angle_rad = Some(r.angle_rad.map_or(x, |y: f64| y.max(x)));
        }
    }
    SolveReport {
        status,
        transform: t,
        world_from_hand: t * p.hand,
        iterations,
        starts,
        loss: p.paper_loss(&t),
        residuals,
        elapsed,
    }
}
