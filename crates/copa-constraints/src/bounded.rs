//! The bounded variant: inequalities (at least a height above the table, inside a box, at most
//! a rotation) kept as hard constraints by sequential quadratic programming.
//!
//! Every iteration linearises the equality groups into a least-squares model (with the same
//! identity pull as the Levenberg-Marquardt solver in its first phase) and every inequality
//! `g(T) <= 0` into `g + a . delta <= 0`, adds a box trust region on `delta`, and hands the QP to
//! Clarabel. A step is kept when it lowers the merit `sum of squares + rho * sum of violations`;
//! otherwise the trust region shrinks.

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use copa_geom::lie::se3;
use nalgebra::{Isometry3, Matrix6, Vector6};

use crate::problem::{Problem, local_log, log_and_jacobian};
use crate::solver::{SolveReport, SolveStatus, Solver, report};

/// Penalty of a unit of inequality violation in the merit function.
const RHO: f64 = 100.0;

fn equality_cost(p: &Problem, t: &Isometry3<f64>, reg: f64) -> f64 {
    let mut c = 0.0;
    for wt in p.terms.iter().filter(|w| !w.term.is_inequality()) {
        wt.term
            .groups(t, &mut |g| c += g.r.norm_squared() * wt.weight);
    }
    if reg > 0.0 {
        c += (local_log(t, &p.pivot) * reg).norm_squared();
    }
    c
}

fn violation(p: &Problem, t: &Isometry3<f64>) -> f64 {
    let mut v = 0.0;
    for wt in &p.terms {
        wt.term
            .inequalities(t, &mut |g, _| v += g.max(0.0) * wt.weight);
    }
    v
}

enum QpOutcome {
    Step(Vector6<f64>),
    Infeasible,
    Failed(String),
}

fn qp(h: &Matrix6<f64>, g: &Vector6<f64>, rows: &[([f64; 6], f64)], radius: f64) -> QpOutcome {
    let dense: Vec<[f64; 6]> = (0..6)
        .map(|r| {
            let mut a = [0.0; 6];
            for (c, x) in a.iter_mut().enumerate() {
                // upper triangle only
                *x = if c >= r { h[(r, c)] } else { 0.0 };
            }
            a
        })
        .collect();
    let pm = CscMatrix::from(dense.iter());
    let q: Vec<f64> = g.iter().copied().collect();
    let mut a_rows: Vec<[f64; 6]> = rows.iter().map(|(a, _)| *a).collect();
    let mut b: Vec<f64> = rows.iter().map(|(_, b)| *b).collect();
    for k in 0..6 {
        let mut e = [0.0; 6];
        e[k] = 1.0;
        a_rows.push(e);
        b.push(radius);
        e[k] = -1.0;
        a_rows.push(e);
        b.push(radius);
    }
    let am = CscMatrix::from(a_rows.iter());
    let cones = [SupportedConeT::NonnegativeConeT(b.len())];
    let Ok(settings) = DefaultSettingsBuilder::default().verbose(false).build() else {
        return QpOutcome::Failed("settings".into());
    };
    let mut solver = match DefaultSolver::new(&pm, &q, &am, &b, &cones, settings) {
        Ok(s) => s,
        Err(e) => return QpOutcome::Failed(e.to_string()),
    };
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = &solver.solution.x;
            QpOutcome::Step(Vector6::from_iterator(x.iter().copied()))
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            QpOutcome::Infeasible
        }
        s => QpOutcome::Failed(format!("{s:?}")),
    }
}

impl Solver {
    /// Solves with the inequalities as hard constraints (sequential QPs on Clarabel), from the
    /// identity. Equality terms are treated as in [`Solver::solve`]. Never fails: the outcome is
    /// the report's status ([`SolveStatus::NumericalError`] when Clarabel cannot solve a QP).
    #[must_use]
    pub fn solve_bounded(&self, p: &Problem) -> SolveReport {
        let clock = Instant::now();
        let s = *self.settings();
        let (t, iterations, failure, capped) =
            self.sqp(p, Isometry3::identity(), &[s.regularization, 0.0]);
        let loss = p.paper_loss(&t);
        let status = if let Some(reason) = failure {
            SolveStatus::NumericalError { reason }
        } else if loss <= s.tolerance {
            SolveStatus::Converged
        } else if capped {
            SolveStatus::MaxIterations {
                loss,
                tolerance: s.tolerance,
            }
        } else {
            SolveStatus::Infeasible {
                loss,
                tolerance: s.tolerance,
            }
        };
        report(p, t, status, iterations, 1, clock.elapsed())
    }

    /// Sequential QPs from `start`, one pass per identity-pull weight in `pulls`; returns the end
    /// point, the iterations, a QP failure if any, and whether the last pass hit the cap.
    pub(crate) fn sqp(
        &self,
        p: &Problem,
        start: Isometry3<f64>,
        pulls: &[f64],
    ) -> (Isometry3<f64>, usize, Option<String>, bool) {
        let s = *self.settings();
        let mut t = start;
        let mut iterations = 0;
        let mut failure: Option<String> = None;
        let mut capped = false;
        let ad = p.pivot_adjoint();
        for &reg in pulls {
            let mut radius: f64 = 0.5;
            let mut its = 0;
            let merit = |t: &Isometry3<f64>| equality_cost(p, t, reg) + RHO * violation(p, t);
            let mut m = merit(&t);
            while its < s.max_iterations {
                its += 1;
                let mut h = Matrix6::zeros();
                let mut g = Vector6::zeros();
                for wt in p.terms.iter().filter(|w| !w.term.is_inequality()) {
                    wt.term.groups(&t, &mut |grp| {
                        let jt = grp.j.transpose();
                        h += (jt * grp.j) * wt.weight;
                        g += (jt * grp.r) * wt.weight;
                    });
                }
                if reg > 0.0 {
                    let (xi, j) = log_and_jacobian(&t, &p.pivot);
                    h += j.transpose() * j * (reg * reg);
                    g += j.transpose() * xi * (reg * reg);
                }
                // steps in pivot-centred coordinates (see Problem::pivot_adjoint)
                h = ad.transpose() * h * ad;
                g = ad.transpose() * g;
                h += Matrix6::identity() * (1e-9 * h.diagonal().max().max(1e-9));
                let mut rows = Vec::new();
                for wt in &p.terms {
                    wt.term.inequalities(&t, &mut |gv, a| {
                        let mut b = [0.0; 6];
                        for (k, x) in b.iter_mut().enumerate() {
                            *x = (0..6).map(|i| a[i] * ad[(i, k)]).sum();
                        }
                        rows.push((b, -gv));
                    });
                }
                let delta = match qp(&h, &g, &rows, radius) {
                    QpOutcome::Step(d) => d,
                    QpOutcome::Infeasible => {
                        // the linearised inequalities do not fit the trust region: widen it
                        radius *= 2.0;
                        if radius > 10.0 {
                            break;
                        }
                        continue;
                    }
                    QpOutcome::Failed(e) => {
                        failure = Some(e);
                        break;
                    }
                };
                if !delta.iter().all(|x| x.is_finite()) {
                    failure = Some("non-finite QP step".into());
                    break;
                }
                let cand = se3::exp(&(ad * delta)) * t;
                let mc = merit(&cand);
                if mc < m {
                    let gain = m - mc;
                    t = cand;
                    m = mc;
                    radius = (radius * 2.0).min(2.0);
                    if delta.norm() < 1e-12 || gain <= 1e-16 * m.max(1e-300) {
                        break;
                    }
                } else {
                    radius *= 0.25;
                    if radius < 1e-12 {
                        break;
                    }
                }
            }
            iterations += its;
            capped = its >= s.max_iterations;
            if failure.is_some() {
                break;
            }
        }
        (t, iterations, failure, capped)
    }
}
