//! `copa-bench`: benchmarks that run copa and a named peer in the same run, on the same machine, and
//! print medians, ratios and a final JSON line.
//!
//! `cargo run --release -p copa-bench -- <BENCH>`; peers written in Python run in a virtual
//! environment the benchmark sets up under `target/bench-venv` from PyPI.

use std::process::ExitCode;

mod common;
mod kinematics;
mod perception;
mod pipeline;
mod planning;
mod solver;

/// The benchmarks by name, with a one-line description.
const BENCHES: &[(&str, &str)] = &[
    (
        "perception",
        "segmentation, Set-of-Mark and grasps on the real frames vs Open3D plane + DBSCAN",
    ),
    (
        "solver",
        "SE(3) constraint solve: LM on SE(3) vs scipy trust-constr",
    ),
    (
        "kinematics",
        "Panda FK, Jacobian and IK vs Pinocchio (same URDF)",
    ),
    (
        "pipeline",
        "the whole pipeline on the shipped captures with replayed VLM answers, per stage",
    ),
    (
        "planning",
        "RRT-Connect on the 700 MotionBenchMaker Panda problems vs OMPL RRTConnect (same checker)",
    ),
];

fn run(name: &str, args: &[String]) -> anyhow::Result<()> {
    let _ = args;
    match name {
        "solver" => solver::run(args),
        "kinematics" => kinematics::run(args),
        "perception" => perception::run(args),
        "planning" => planning::run(args),
        "pipeline" => pipeline::run(args),
        _ => anyhow::bail!("unknown benchmark {name:?}; known: {}", names()),
    }
}

fn names() -> String {
    BENCHES
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(name) = args.first() else {
        eprintln!("usage: copa-bench <BENCH> [ARGS]\n");
        for (n, about) in BENCHES {
            eprintln!("  {n:12} {about}");
        }
        return ExitCode::from(2);
    };
    match run(name, &args[1..]) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
