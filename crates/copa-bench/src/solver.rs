//! `solver`: CoPa's SE(3) constraint solve, ours (Levenberg-Marquardt on SE(3)) against the
//! reference approach (scipy `minimize(method='trust-constr')` over quaternion + translation with
//! the paper's absolute-value losses, the 0.02 regulariser and an identity start), on the same
//! seeded problems in the same run.
//!
//! Problems: `--problems N` (default 1000) feasible by construction: a random true transform, 2-6
//! constraints of every type whose static elements are placed so that the true transform satisfies
//! them; plus N/10 over-constrained ones (a feasible set and two different heights for one point).
//! `solved` = fraction of the feasible problems with paper loss below 1e-4; `not_worse` = fraction
//! of all problems where our paper loss is at most the peer's + 1e-6 (both losses evaluated by
//! copa at each solver's answer).

use std::time::Instant;

use anyhow::{Context, Result, bail};
use copa_constraints::{
    Constraint, ConstraintKind, ConstraintSet, Element, ElementRef, Elements, LmSettings, Owner,
    Pointing, Problem, RefKind, Solver,
};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::common;

const SOLVED: f64 = 1e-4;
const PINS: &[&str] = &["numpy==2.2.6", "scipy==1.15.3"];

fn unit(rng: &mut Pcg64) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

fn perpendicular(rng: &mut Pcg64, u: &Vector3<f64>) -> Vector3<f64> {
    loop {
        let v = unit(rng);
        let p = v - u * u.dot(&v);
        if p.norm() > 0.1 {
            return p.normalize();
        }
    }
}

fn workspace_point(rng: &mut Pcg64) -> Point3<f64> {
    Point3::new(
        rng.random_range(0.3..0.7),
        rng.random_range(-0.3..0.3),
        rng.random_range(0.1..0.4),
    )
}

/// Builds one problem: elements and constraints, all made true by `truth`.
struct Builder<'a> {
    rng: &'a mut Pcg64,
    truth: Isometry3<f64>,
    elements: Vec<Element>,
    constraints: Vec<Constraint>,
}

impl Builder<'_> {
    fn id(&self) -> String {
        format!("{}", self.elements.len() + 1)
    }

    /// A grasped vector whose moved direction is `u` and moved tip `q`.
    fn grasped_vector(&mut self, u: Vector3<f64>, q: Point3<f64>) -> ElementRef {
        let inv = self.truth.inverse();
        let tip = inv * q;
        let dir = inv.rotation * u;
        let tail = tip - dir * 0.12;
        let id = self.id();
        self.elements.push(
            Element::vector(&id, tail.coords.into(), tip.coords.into())
                .expect("generated")
                .owned_by(Owner::Grasped),
        );
        ElementRef::new(RefKind::Vector, &id)
    }

    fn grasped_point(&mut self, q: Point3<f64>) -> ElementRef {
        let p = self.truth.inverse() * q;
        let id = self.id();
        self.elements.push(
            Element::point(&id, p.coords.into())
                .expect("generated")
                .owned_by(Owner::Grasped),
        );
        ElementRef::new(RefKind::Point, &id)
    }

    fn grasped_surface(&mut self, n: Vector3<f64>, q: Point3<f64>) -> ElementRef {
        let inv = self.truth.inverse();
        let id = self.id();
        self.elements.push(
            Element::surface(&id, (inv * q).coords.into(), (inv.rotation * n).into())
                .expect("generated")
                .owned_by(Owner::Grasped),
        );
        ElementRef::new(RefKind::Surface, &id)
    }

    fn static_vector(&mut self, dir: Vector3<f64>, tip: Point3<f64>) -> ElementRef {
        let id = self.id();
        self.elements.push(
            Element::vector(&id, (tip - dir * 0.1).coords.into(), tip.coords.into())
                .expect("generated")
                .owned_by(Owner::Scene),
        );
        ElementRef::new(RefKind::Vector, &id)
    }

    fn static_point(&mut self, p: Point3<f64>) -> ElementRef {
        let id = self.id();
        self.elements.push(
            Element::point(&id, p.coords.into())
                .expect("generated")
                .owned_by(Owner::Scene),
        );
        ElementRef::new(RefKind::Point, &id)
    }

    fn static_surface(&mut self, n: Vector3<f64>, c: Point3<f64>) -> ElementRef {
        let id = self.id();
        self.elements.push(
            Element::surface(&id, c.coords.into(), n.into())
                .expect("generated")
                .owned_by(Owner::Scene),
        );
        ElementRef::new(RefKind::Surface, &id)
    }

    fn push(&mut self, kind: ConstraintKind) {
        self.constraints.push(Constraint::new(kind));
    }

    /// Adds a constraint of type `which` (0..16) that the truth satisfies.
    fn add(&mut self, which: usize) {
        use ConstraintKind as K;
        let table_z = 0.07;
        let q = workspace_point(self.rng);
        match which {
            0 | 1 => {
                let u = unit(self.rng);
                let a = self.grasped_vector(u, q);
                let s = if which == 0 { 1.0 } else { -1.0 };
                let along = self.rng.random_range(-0.2..0.2);
                let b = self.static_vector(u * s, q + u * along);
                self.push(K::SameLine {
                    a,
                    b,
                    same_direction: which == 0,
                });
            }
            2 => {
                let vb = unit(self.rng);
                let d = self.rng.random_range(-0.1..0.15);
                let a = self.grasped_point(q);
                let far = workspace_point(self.rng);
                let b = self.static_vector(vb, far);
                let c = self.static_point(q - vb * d);
                self.push(K::AlongVector {
                    a,
                    b,
                    c,
                    distance: d,
                });
            }
            3 => {
                let u = perpendicular(self.rng, &Vector3::z());
                let a = self.grasped_vector(u, q);
                self.push(K::VectorParallelToTable { a });
            }
            4 => {
                let n = if self.rng.random_bool(0.5) {
                    Vector3::z()
                } else {
                    -Vector3::z()
                };
                let a = self.grasped_surface(n, q);
                self.push(K::SurfaceParallelToTable { a });
            }
            5..=7 => {
                let (u, pointing) = match which {
                    5 => (
                        if self.rng.random_bool(0.5) {
                            Vector3::z()
                        } else {
                            -Vector3::z()
                        },
                        Pointing::Any,
                    ),
                    6 => (Vector3::z(), Pointing::Up),
                    _ => (-Vector3::z(), Pointing::Down),
                };
                let a = self.grasped_vector(u, q);
                self.push(K::VectorPerpendicularToTable { a, pointing });
            }
            8 => {
                let a = self.grasped_point(q);
                self.push(K::AboveTable {
                    a,
                    height: q.z - table_z,
                });
            }
            9 => {
                let a = self.grasped_point(q);
                let margin = self.rng.random_range(0.0..0.05);
                self.push(K::AtLeastAboveTable {
                    a,
                    height: q.z - table_z - margin,
                });
            }
            10..=12 => {
                let u = unit(self.rng);
                let a = self.grasped_vector(u, q);
                let far = workspace_point(self.rng);
                match which {
                    10 => {
                        let s = if self.rng.random_bool(0.5) { 1.0 } else { -1.0 };
                        let b = self.static_vector(u * s, far);
                        self.push(K::VectorsParallel { a, b });
                    }
                    11 => {
                        let w = perpendicular(self.rng, &u);
                        let b = self.static_vector(w, far);
                        self.push(K::VectorsPerpendicular { a, b });
                    }
                    _ => {
                        let angle = self
                            .rng
                            .random_range(10f64.to_radians()..170f64.to_radians());
                        let axis = perpendicular(self.rng, &u);
                        let w = UnitQuaternion::from_scaled_axis(axis * angle) * u;
                        let b = self.static_vector(w, far);
                        self.push(K::VectorsAngle { a, b, angle });
                    }
                }
            }
            13 => {
                let d = self.rng.random_range(0.02..0.2);
                let dir = unit(self.rng);
                let a = self.grasped_point(q);
                let b = self.static_point(q + dir * d);
                self.push(K::PointDistance { a, b, distance: d });
            }
            14 => {
                let n = unit(self.rng);
                let off = perpendicular(self.rng, &n) * self.rng.random_range(0.0..0.1);
                let a = self.grasped_point(q);
                let b = self.static_surface(n, q + off);
                self.push(K::PointOnPlane { a, b });
            }
            15 => {
                let a = self.grasped_point(q);
                let mut min = [0.0; 3];
                let mut max = [0.0; 3];
                for k in 0..3 {
                    min[k] = q[k] - self.rng.random_range(0.01..0.1);
                    max[k] = q[k] + self.rng.random_range(0.01..0.1);
                }
                self.push(K::PointInBox { a, min, max });
            }
            16 => self.push(K::KeepOrientation),
            _ => {
                let angle = self.truth.rotation.angle() + self.rng.random_range(0.05..0.5);
                self.push(K::MaxRotation { angle });
            }
        }
    }
}

const KINDS: usize = 18;

/// One seeded problem; `over` adds a contradiction.
fn problem(rng: &mut Pcg64, over: bool) -> Result<Problem> {
    let k = rng.random_range(2..=6);
    let picks: Vec<usize> = (0..k).map(|_| rng.random_range(0..KINDS)).collect();
    let angle = if picks.contains(&16) {
        0.0
    } else {
        rng.random_range(0.0..2.0)
    };
    let axis = unit(rng);
    let shift = Vector3::new(
        rng.random_range(-0.2..0.2),
        rng.random_range(-0.2..0.2),
        rng.random_range(-0.2..0.2),
    );
    let truth = Isometry3::from_parts(
        Translation3::from(shift),
        UnitQuaternion::from_scaled_axis(axis * angle),
    );
    let mut b = Builder {
        rng,
        truth,
        elements: Vec::new(),
        constraints: Vec::new(),
    };
    for w in picks {
        b.add(w);
    }
    if over {
        let q = workspace_point(b.rng);
        let a = b.grasped_point(q);
        let gap = b.rng.random_range(0.03..0.10);
        b.push(ConstraintKind::AboveTable {
            a: a.clone(),
            height: q.z - 0.07,
        });
        b.push(ConstraintKind::AboveTable {
            a,
            height: q.z - 0.07 + gap,
        });
    }
    let set = ConstraintSet {
        constraints: b.constraints,
        actions: Vec::new(),
    };
    let elements = Elements::new(b.elements)?;
    let p = Problem::new(&set, &elements)?;
    if !over && p.paper_loss(&truth) > 1e-9 {
        bail!(
            "generated problem is not feasible: loss {} at the truth",
            p.paper_loss(&truth)
        );
    }
    Ok(p)
}

#[derive(serde::Deserialize)]
struct PeerResult {
    seconds: f64,
    x: Vec<f64>,
    loss: f64,
    #[allow(dead_code)]
    nit: u64,
}

#[derive(serde::Deserialize)]
struct PeerOut {
    results: Vec<PeerResult>,
}

/// Runs the benchmark.
pub fn run(args: &[String]) -> Result<()> {
    let mut n = 1000usize;
    let mut seed = 2024u64;
    let mut no_peer = false;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--problems" => {
                n = it
                    .next()
                    .context("--problems N")?
                    .parse()
                    .context("--problems N")?
            }
            "--seed" => seed = it.next().context("--seed S")?.parse().context("--seed S")?,
            "--no-peer" => no_peer = true,
            other => bail!("unknown flag {other:?} (known: --problems N, --seed S, --no-peer)"),
        }
    }
    if n == 0 {
        bail!("--problems must be at least 1");
    }
    let over = n.div_ceil(10);
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut problems = Vec::with_capacity(n + over);
    for i in 0..n + over {
        problems.push(problem(&mut rng, i >= n)?);
    }
    let feasible = |i: usize| i < n;
    eprintln!(
        "{} problems ({n} feasible, {over} over-constrained), seed {seed}",
        problems.len()
    );

    // ours
    let solver = Solver::new(LmSettings::default())?;
    let reps = 5;
    let mut ours_us = Vec::with_capacity(problems.len());
    let mut ours_loss = Vec::with_capacity(problems.len());
    for p in &problems {
        let first = solver.solve(p);
        ours_loss.push(first.loss);
        let mut t = Vec::with_capacity(reps);
        for _ in 0..reps {
            let clock = Instant::now();
            let r = solver.solve(p);
            t.push(clock.elapsed().as_secs_f64() * 1e6);
            std::hint::black_box(r);
        }
        ours_us.push(common::median(&t));
    }
    eprintln!("ours: median {:.2} us", common::median(&ours_us));
    if no_peer {
        let solved = (0..n).filter(|&i| ours_loss[i] < SOLVED).count();
        for i in (0..n).filter(|&i| ours_loss[i] >= SOLVED) {
            let r = solver.solve(&problems[i]);
            println!(
                "unsolved problem {i}: loss {:.3e}, status {:?}, {} iterations, {} starts",
                ours_loss[i], r.status, r.iterations, r.starts
            );
            for (s, res) in problems[i].sentences.iter().zip(&r.residuals) {
                println!("  {s}  loss {:.3e}", res.loss);
            }
        }
        println!(
            "ours only: median {:.2} us, p95 {:.2} us, solved {solved}/{n}",
            common::median(&ours_us),
            common::percentile(&ours_us, 95.0)
        );
        return Ok(());
    }

    // the peer, on the same problems
    let dir = common::workspace_root().join("target/bench-solver");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let input = dir.join("problems.json");
    let output = dir.join("scipy_results.json");
    let doc = serde_json::json!({
        "problems": problems.iter().map(|p| serde_json::json!({"terms": p.terms})).collect::<Vec<_>>()
    });
    std::fs::write(&input, serde_json::to_vec(&doc)?)
        .with_context(|| format!("writing {}", input.display()))?;
    let python = common::python_env(PINS)?;
    let script = common::workspace_root().join("crates/copa-bench/peers/scipy_solver.py");
    eprintln!(
        "scipy trust-constr on {} problems (about 0.1-0.4 s each) ...",
        problems.len()
    );
    common::run_python(
        &python,
        &script,
        &[&input.to_string_lossy(), &output.to_string_lossy()],
    )?;
    let peer: PeerOut = serde_json::from_slice(
        &std::fs::read(&output).with_context(|| format!("reading {}", output.display()))?,
    )?;
    if peer.results.len() != problems.len() {
        bail!(
            "peer returned {} results for {} problems",
            peer.results.len(),
            problems.len()
        );
    }
    let mut peer_us = Vec::with_capacity(problems.len());
    let mut peer_loss = Vec::with_capacity(problems.len());
    let mut loss_mismatch: f64 = 0.0;
    for (p, r) in problems.iter().zip(&peer.results) {
        if r.x.len() != 7 {
            bail!("peer returned {} variables", r.x.len());
        }
        let q = UnitQuaternion::from_quaternion(Quaternion::new(r.x[3], r.x[0], r.x[1], r.x[2]));
        let t = Isometry3::from_parts(Translation3::new(r.x[4], r.x[5], r.x[6]), q);
        let l = p.paper_loss(&t);
        loss_mismatch = loss_mismatch.max((l - r.loss).abs());
        peer_loss.push(l);
        peer_us.push(r.seconds * 1e6);
    }

    let feasible_idx: Vec<usize> = (0..problems.len()).filter(|&i| feasible(i)).collect();
    let frac = |f: &dyn Fn(usize) -> bool, idx: &[usize]| {
        idx.iter().filter(|&&i| f(i)).count() as f64 / idx.len() as f64
    };
    let ours_solved = frac(&|i| ours_loss[i] < SOLVED, &feasible_idx);
    let peer_solved = frac(&|i| peer_loss[i] < SOLVED, &feasible_idx);
    let all: Vec<usize> = (0..problems.len()).collect();
    let not_worse = frac(&|i| ours_loss[i] <= peer_loss[i] + 1e-6, &all);
    let over_idx: Vec<usize> = (n..problems.len()).collect();
    let over_not_worse = frac(&|i| ours_loss[i] <= peer_loss[i] + 1e-6, &over_idx);
    let ours_med = common::median(&ours_us);
    let ours_p95 = common::percentile(&ours_us, 95.0);
    let peer_med = common::median(&peer_us);
    let speedup = peer_med / ours_med;

    println!(
        "solver: {} problems ({n} feasible + {over} over-constrained), seed {seed}",
        problems.len()
    );
    println!(
        "  ours  (LM on SE(3))        median {ours_med:10.2} us  p95 {ours_p95:10.2} us  solved {:.4}",
        ours_solved
    );
    println!(
        "  scipy (trust-constr)       median {peer_med:10.2} us  p95 {:10.2} us  solved {:.4}",
        common::percentile(&peer_us, 95.0),
        peer_solved
    );
    println!("  speedup (median / median)  {speedup:.0}x");
    println!(
        "  our loss <= peer's + 1e-6: {:.4} of all, {:.4} of the over-constrained",
        not_worse, over_not_worse
    );
    println!(
        "  median paper loss on the over-constrained: ours {:.6}, peer {:.6}",
        common::median(&over_idx.iter().map(|&i| ours_loss[i]).collect::<Vec<_>>()),
        common::median(&over_idx.iter().map(|&i| peer_loss[i]).collect::<Vec<_>>())
    );
    println!(
        "  largest gap between the peer's own loss and copa's evaluation of it: {loss_mismatch:.2e}"
    );
    // keys in the order the benchmark's contract names them
    let line = format!(
        "{{\"bench\":\"solver\",\"problems\":{},\"ours_median_us\":{},\"ours_p95_us\":{},\"peer\":\"scipy-trust-constr\",\"peer_median_us\":{},\"speedup_median\":{},\"ours_solved\":{},\"peer_solved\":{},\"ours_not_worse\":{}}}",
        problems.len(),
        round(ours_med, 3),
        round(ours_p95, 3),
        round(peer_med, 1),
        round(speedup, 1),
        round(ours_solved, 4),
        round(peer_solved, 4),
        round(not_worse, 4),
    );
    println!("{line}");
    Ok(())
}

fn round(x: f64, digits: i32) -> f64 {
    let s = 10f64.powi(digits);
    (x * s).round() / s
}
