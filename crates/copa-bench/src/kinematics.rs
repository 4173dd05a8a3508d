//! `kinematics`: the Panda's forward kinematics, Jacobian and IK, ours against Pinocchio (PyPI
//! `pin`) loading the same URDF (`fixtures/robots/panda/panda.urdf`), in the same run.
//!
//! All times are the measuring thread's CPU time (`CLOCK_THREAD_CPUTIME_ID` on both sides), so that
//! other work on a shared machine does not count against either side.
//!
//! - FK to the TCP (`panda_hand_tcp`) and the full 6 x 7 Jacobian at the TCP, time per call over
//!   `--configs N` (default 10,000) seeded uniform configurations within the limits, median of
//!   `--rounds R` (default 9) rounds. Pinocchio is timed from Python with one binding call per
//!   configuration; the time of a near-free binding call with the same argument and return types
//!   is subtracted to estimate its C++ cost (see the peer script's docs and the printed raw times).
//! - IK on `--ik N` (default 10,000) reachable poses (FK of seeded uniform configurations), seeded
//!   at mid-limits, 1e-5 m and 1e-5 rad, 5 ms budget each (the TRAC-IK protocol, the budget on the
//!   thread's CPU time); success rate, median and 95th percentile time per call, and a study of
//!   which poses need restarts (tries against the nearest joint limit and the manipulability).
//!   `--ik-iterations N`, `--ik-stall N` and `--ik-damping X` vary the solver's settings. No peer
//!   is run for IK (TRAC-IK's published 99.7% at 0.38 ms mean on the Panda is the reference point).

use cpu_time::ThreadTime;
use std::hint::black_box;

use anyhow::{Context, Result, bail};
use copa_robot::{Chain, IkSettings, IkSolver, Robot};
use nalgebra::Matrix6xX;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::common;

const PINS: &[&str] = &[
    "numpy==2.2.6",
    "cmeel-tinyxml2==10.0.0",
    "cmeel-urdfdom==4.0.1",
    "pin==3.7.0",
];
const TCP: &str = "panda_hand_tcp";

fn flag(args: &[String], name: &str, default: usize) -> Result<usize> {
    match args.iter().position(|a| a == name) {
        Some(i) => args
            .get(i + 1)
            .with_context(|| format!("{name} needs a value"))?
            .parse()
            .with_context(|| format!("{name} takes a whole number")),
        None => Ok(default),
    }
}

fn random_configs(chain: &Chain, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            chain
                .lower()
                .iter()
                .zip(chain.upper())
                .map(|(&lo, &hi)| rng.random_range(lo..=hi))
                .collect()
        })
        .collect()
}

/// Median over rounds of the time per call of `f` over all configurations (nanoseconds).
fn time_per_call(configs: &[Vec<f64>], rounds: usize, mut f: impl FnMut(&[f64])) -> f64 {
    // One untimed pass to warm caches and branch predictors.
    for q in configs {
        f(black_box(q));
    }
    let mut per_round = Vec::with_capacity(rounds);
    for _ in 0..rounds {
        let t0 = ThreadTime::now();
        for q in configs {
            f(black_box(q));
        }
        per_round.push(t0.elapsed().as_nanos() as f64 / configs.len() as f64);
    }
    common::median(&per_round)
}

/// Runs the benchmark.
pub fn run(args: &[String]) -> Result<()> {
    let n_configs = flag(args, "--configs", 10_000)?;
    let rounds = flag(args, "--rounds", 9)?.max(1);
    let n_ik = flag(args, "--ik", 10_000)?;
    let root = common::workspace_root();
    let urdf = root.join("fixtures/robots/panda/panda.urdf");
    let robot = Robot::from_urdf_file(&urdf)?;
    let chain = Chain::new(&robot, "panda_link0", TCP)?;
    let configs = random_configs(&chain, n_configs.max(1), 1);

    // Ours: FK and Jacobian. A round of ours lasts a few milliseconds against the peer's hundreds,
    // so ours takes five times the rounds: the median then spans a similar stretch of time and
    // a burst of load from other processes does not decide it.
    let our_rounds = rounds * 5;
    let fk_ns = time_per_call(&configs, our_rounds, |q| {
        black_box(chain.fk(q).expect("7 values"));
    });
    let mut jac = Matrix6xX::zeros(chain.dof());
    let jac_ns = time_per_call(&configs, our_rounds, |q| {
        black_box(chain.jacobian_into(q, &mut jac).expect("7 values"));
        black_box(&jac);
    });
    println!("ours      FK to the TCP {fk_ns:8.1} ns/call   Jacobian 6x7 {jac_ns:8.1} ns/call");

    // Pinocchio on the same configurations.
    let qfile = root.join("target/bench-kinematics-configs.txt");
    let text: String = configs
        .iter()
        .map(|q| {
            q.iter()
                .map(|x| format!("{x:.17e}"))
                .collect::<Vec<_>>()
                .join(" ")
                + "\n"
        })
        .collect();
    std::fs::write(&qfile, text).with_context(|| format!("writing {}", qfile.display()))?;
    let python = common::python_env(PINS)?;
    let script = root.join("crates/copa-bench/peers/pinocchio_kinematics.py");
    let out = common::run_python(
        &python,
        &script,
        &[
            &urdf.display().to_string(),
            &qfile.display().to_string(),
            TCP,
            &rounds.to_string(),
        ],
    )?;
    let peer: serde_json::Value =
        serde_json::from_str(out.trim()).context("parsing the peer's JSON")?;
    let num = |k: &str| peer[k].as_f64().with_context(|| format!("peer field {k}"));
    let (peer_fk_ns, peer_jac_ns) = (num("fk_ns")?, num("jac_ns")?);
    // Both sides must compute the same thing.
    let mut worst = 0.0f64;
    for (q, pose) in configs
        .iter()
        .zip(peer["tcp_poses"].as_array().context("tcp_poses")?)
    {
        let t = chain.fk(q)?;
        let vals: Vec<f64> = pose
            .as_array()
            .context("pose")?
            .iter()
            .filter_map(serde_json::Value::as_f64)
            .collect();
        if vals.len() != 12 {
            bail!("the peer's pose has {} numbers", vals.len());
        }
        let r = t.rotation.matrix();
        for i in 0..3 {
            for j in 0..3 {
                worst = worst.max((r[(i, j)] - vals[3 * i + j]).abs());
            }
            worst = worst.max((t.translation.vector[i] - vals[9 + i]).abs());
        }
    }
    if worst > 1e-9 {
        bail!("Pinocchio and copa disagree on the TCP pose by {worst:e}");
    }
    println!(
        "pinocchio {} (Python loop of one call per configuration; empty loop {:.1} ns)",
        peer["pinocchio_version"].as_str().unwrap_or("?"),
        num("empty_loop_ns")?
    );
    println!(
        "          forwardKinematics {:8.1} ns/call raw, minus {} {:.1} ns = {peer_fk_ns:.1} ns (joint placements; TCP frame not included)",
        num("fk_raw_ns")?,
        peer["fk_baseline"].as_str().unwrap_or("?"),
        num("fk_baseline_ns")?
    );
    println!(
        "          computeFrameJacobian {:8.1} ns/call raw, minus getFrameJacobian {:.1} ns = {peer_jac_ns:.1} ns",
        num("jac_raw_ns")?,
        num("jac_baseline_ns")?
    );
    println!("          TCP poses agree with ours to {worst:.1e} on 100 configurations");
    let fk_ratio = fk_ns / peer_fk_ns;
    let jac_ratio = jac_ns / peer_jac_ns;
    println!(
        "ratio     FK {fk_ratio:.3}   Jacobian {jac_ratio:.3}   (ours / Pinocchio; below 1 = faster)"
    );

    // IK, TRAC-IK protocol.
    let truths = random_configs(&chain, n_ik.max(1), 2);
    let targets: Vec<_> = truths
        .iter()
        .map(|q| chain.fk(q))
        .collect::<std::result::Result<_, _>>()?;
    let mid = chain.mid_limits();
    // `--ik-iterations`, `--ik-stall` and `--ik-damping` vary the solver's settings for studies.
    let protocol = IkSettings::trac_ik_protocol();
    let settings = IkSettings {
        max_iterations: flag(args, "--ik-iterations", protocol.max_iterations)?.max(1),
        stall_iterations: flag(args, "--ik-stall", protocol.stall_iterations)?.max(1),
        initial_damping: match args.iter().position(|a| a == "--ik-damping") {
            Some(i) => args
                .get(i + 1)
                .and_then(|v| v.parse().ok())
                .context("--ik-damping takes a number")?,
            None => protocol.initial_damping,
        },
        ..protocol
    };
    let mut solver = IkSolver::new(chain.clone(), settings)?;
    let mut times_us = Vec::with_capacity(targets.len());
    let mut successes = 0usize;
    let mut restarts = 0usize;
    let mut tries_of = Vec::with_capacity(targets.len());
    for t in &targets {
        let t0 = ThreadTime::now();
        let report = solver.solve(t, &mid)?;
        times_us.push(t0.elapsed().as_secs_f64() * 1e6);
        restarts += report.tries - 1;
        tries_of.push((report.tries, report.converged()));
        if report.converged() {
            if !chain.within_limits(&report.q) {
                bail!(
                    "IK returned a configuration outside the limits: {:?}",
                    report.q
                );
            }
            successes += 1;
        }
    }
    let ik_success = successes as f64 / targets.len() as f64;
    let ik_median_us = common::median(&times_us);
    let ik_p95_us = common::percentile(&times_us, 95.0);
    println!(
        "IK        {} poses: success {:.4}  median {ik_median_us:.1} us  p95 {ik_p95_us:.1} us  mean {:.1} us  ({} restarts in all)",
        targets.len(),
        ik_success,
        common::mean(&times_us),
        restarts
    );

    ik_study(&chain, &truths, &tries_of)?;

    // Written by hand to keep the field order of the benchmark's specification.
    println!(
        "{{\"bench\":\"kinematics\",\"fk_ns\":{fk_ns:.1},\"peer\":\"pinocchio\",\"peer_fk_ns\":{peer_fk_ns:.1},\"fk_ratio\":{fk_ratio:.3},\"jac_ns\":{jac_ns:.1},\"peer_jac_ns\":{peer_jac_ns:.1},\"ik_success\":{ik_success:.4},\"ik_median_us\":{ik_median_us:.2},\"ik_p95_us\":{ik_p95_us:.2}}}"
    );
    Ok(())
}

/// Which poses need restarts: tries against how near the generating configuration is to a joint
/// limit (smallest margin as a fraction of the joint's range) and how well-conditioned it is.
fn ik_study(chain: &Chain, truths: &[Vec<f64>], tries_of: &[(usize, bool)]) -> Result<()> {
    let margin = |q: &[f64]| {
        q.iter()
            .zip(chain.lower().iter().zip(chain.upper()))
            .map(|(&x, (&lo, &hi))| ((x - lo).min(hi - x)) / (hi - lo))
            .fold(f64::INFINITY, f64::min)
    };
    let buckets: [(&str, usize, usize); 4] = [
        ("1 try", 1, 1),
        ("2-5 tries", 2, 5),
        ("6-50 tries", 6, 50),
        (">50 tries", 51, usize::MAX),
    ];
    println!(
        "IK study (tries per pose; margin = nearest limit as a fraction of the range; m = manipulability):"
    );
    for (name, lo, hi) in buckets {
        let mut n = 0usize;
        let (mut m_sum, mut w_sum, mut near) = (0.0, 0.0, 0usize);
        for ((q, &(t, _)), _) in truths.iter().zip(tries_of).zip(0..) {
            if t < lo || t > hi {
                continue;
            }
            n += 1;
            let mg = margin(q);
            m_sum += mg;
            near += usize::from(mg < 0.05);
            w_sum += chain.manipulability(q)?;
        }
        if n > 0 {
            println!(
                "          {name:11} {n:5} poses  mean margin {:.3}  within 5% of a limit {:5.1}%  mean m {:.4}",
                m_sum / n as f64,
                100.0 * near as f64 / n as f64,
                w_sum / n as f64
            );
        }
    }
    let failed: Vec<usize> = (0..tries_of.len()).filter(|&i| !tries_of[i].1).collect();
    for &i in failed.iter().take(10) {
        println!(
            "          failed pose {i}: tries {} margin {:.4} m {:.4} q {:?}",
            tries_of[i].0,
            margin(&truths[i]),
            chain.manipulability(&truths[i])?,
            truths[i]
        );
    }
    Ok(())
}
