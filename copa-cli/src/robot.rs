//! `copa robot ...`: robot-model tools (collision fitting, forward and inverse kinematics).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use copa_robot::fit::{FitSettings, FitStep, fit_robot_with};
use copa_robot::{Chain, IkMode, IkSettings, IkSolver, Robot};
use nalgebra::{IsometryMatrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::exit::{bad, infeasible};
use crate::progress::Bar;

/// The robot-model subcommands.
#[derive(Debug, Subcommand)]
pub enum RobotCommand {
    /// Fit conservative collision spheres to a URDF's collision geometry and write them as JSON.
    FitCollision(FitArgs),
    /// Forward kinematics: the tip pose of a chain at a joint configuration.
    Fk(FkArgs),
    /// Inverse kinematics: a joint configuration that puts the tip at a pose.
    Ik(IkArgs),
}

/// Flags of `copa robot fit-collision`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// The URDF file.
    urdf: PathBuf,
    /// Where to write the spheres (JSON).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// How far the fine spheres may reach beyond the mesh surface (metres).
    #[arg(long, default_value_t = 0.005, value_name = "M")]
    tolerance: f64,
    /// The same for the coarse level (metres).
    #[arg(long, default_value_t = 0.025, value_name = "M")]
    coarse_tolerance: f64,
    /// Extra folders to look for mesh files in (by trailing path, down to the bare file name).
    #[arg(long = "mesh-dir", value_name = "DIR")]
    mesh_dirs: Vec<PathBuf>,
}

/// Which chain of which robot.
#[derive(Debug, Args)]
pub struct ChainArgs {
    /// The URDF file.
    urdf: PathBuf,
    /// Base link of the chain (the robot's root by default).
    #[arg(long)]
    base: Option<String>,
    /// Tip link of the chain.
    #[arg(long)]
    tip: String,
}

/// Flags of `copa robot fk`.
#[derive(Debug, Args)]
pub struct FkArgs {
    #[command(flatten)]
    chain: ChainArgs,
    /// Joint values, comma separated (radians or metres), base first.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    q: Vec<f64>,
}

/// Flags of `copa robot ik`.
#[derive(Debug, Args)]
pub struct IkArgs {
    #[command(flatten)]
    chain: ChainArgs,
    /// Target position x,y,z (metres, base frame).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    position: Vec<f64>,
    /// Target orientation as a quaternion x,y,z,w.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    quaternion: Vec<f64>,
    /// Seed configuration, comma separated (the middle of the limits by default).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    seed: Vec<f64>,
    /// Tries (the seeded one and random restarts).
    #[arg(long, default_value_t = 200)]
    tries: usize,
    /// Seed of the restart generator.
    #[arg(long, default_value_t = 0)]
    rng_seed: u64,
    /// Search all tries and return the solution nearest the seed.
    #[arg(long)]
    nearest: bool,
}

/// Runs a robot subcommand.
pub fn run(cmd: &RobotCommand) -> Result<()> {
    match cmd {
        RobotCommand::FitCollision(a) => fit(a),
        RobotCommand::Fk(a) => fk(a),
        RobotCommand::Ik(a) => ik(a),
    }
}

fn fit(a: &FitArgs) -> Result<()> {
    let robot = Robot::from_urdf_file(&a.urdf).map_err(bad)?;
    let settings = FitSettings {
        tolerance: a.tolerance,
        coarse_tolerance: a.coarse_tolerance,
        ..FitSettings::default()
    };
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "robot {}  tolerance {:.4} m",
        robot.name(),
        settings.tolerance
    )?;
    // Each link's row as soon as it is fitted, under a bar for the link in hand.
    let bar = Bar::new("fitting");
    let mut printed = Ok(());
    let spheres = fit_robot_with(
        &robot,
        a.urdf.parent(),
        &a.mesh_dirs,
        &settings,
        &mut |step| match step {
            FitStep::Begin { link, index, links } => {
                bar.message(&format!("fitting {link}"));
                bar.update(index as u64, Some(links as u64));
            }
            FitStep::Done { spheres: l, .. } => {
                let row = bar.suspend(|| {
                    writeln!(
                        out,
                        "{:24} {:4} spheres  excess {:.4} m (bound {:.4})   coarse {:2} spheres  excess {:.4} m (bound {:.4})  ({} mesh vertices covered)",
                        l.link,
                        l.spheres.len(),
                        l.worst_excess,
                        l.excess_bound,
                        l.coarse.len(),
                        l.coarse_excess,
                        l.coarse_excess_bound,
                        l.mesh_vertices
                    )
                });
                if printed.is_ok() {
                    printed = row;
                }
            }
        },
    )
    .map_err(bad)?;
    drop(bar);
    printed?;
    std::fs::write(&a.out, spheres.to_json_string() + "\n")
        .with_context(|| format!("writing {}", a.out.display()))?;
    let worst = spheres
        .links
        .iter()
        .map(|l| l.worst_excess)
        .fold(0.0, f64::max);
    let coarse: usize = spheres.links.iter().map(|l| l.coarse.len()).sum();
    writeln!(
        out,
        "total {} fine spheres (worst excess {:.4} m) and {coarse} coarse on {} links; wrote {}",
        spheres.sphere_count(),
        worst,
        spheres.links.len(),
        a.out.display()
    )?;
    Ok(())
}

fn load_chain(a: &ChainArgs) -> Result<Chain> {
    let robot = Robot::from_urdf_file(&a.urdf).map_err(bad)?;
    let base = a
        .base
        .clone()
        .unwrap_or_else(|| robot.links()[robot.root()].name.clone());
    Chain::new(&robot, &base, &a.tip).map_err(bad)
}

#[derive(Debug, Serialize)]
struct PoseOut {
    position: [f64; 3],
    quaternion_xyzw: [f64; 4],
}

fn pose_out(t: &IsometryMatrix3<f64>) -> PoseOut {
    let q = UnitQuaternion::from_rotation_matrix(&t.rotation);
    let v = t.translation.vector;
    PoseOut {
        position: [v.x, v.y, v.z],
        quaternion_xyzw: [q.i, q.j, q.k, q.w],
    }
}

fn fk(a: &FkArgs) -> Result<()> {
    let chain = load_chain(&a.chain)?;
    let t = chain.fk(&a.q).map_err(bad)?;
    let out = serde_json::json!({
        "base": chain.base(),
        "tip": chain.tip(),
        "joints": chain.joint_names(),
        "q": a.q,
        "pose": pose_out(&t),
        "manipulability": chain.manipulability(&a.q).map_err(bad)?,
    });
    writeln!(std::io::stdout().lock(), "{out}")?;
    Ok(())
}

fn ik(a: &IkArgs) -> Result<()> {
    let chain = load_chain(&a.chain)?;
    let [x, y, z] = a.position[..] else {
        return Err(bad(anyhow::anyhow!("--position takes three numbers x,y,z")));
    };
    let [qx, qy, qz, qw] = a.quaternion[..] else {
        return Err(bad(anyhow::anyhow!(
            "--quaternion takes four numbers x,y,z,w"
        )));
    };
    let quat = nalgebra::Quaternion::new(qw, qx, qy, qz);
    if quat.norm().is_nan() || quat.norm() <= 1e-9 {
        return Err(bad(anyhow::anyhow!("--quaternion must not be zero")));
    }
    let rot: Rotation3<f64> = UnitQuaternion::from_quaternion(quat).to_rotation_matrix();
    let target = IsometryMatrix3::from_parts(Translation3::from(Vector3::new(x, y, z)), rot);
    let seed = if a.seed.is_empty() {
        chain.mid_limits()
    } else {
        a.seed.clone()
    };
    let settings = IkSettings {
        seed: a.rng_seed,
        mode: if a.nearest {
            IkMode::NearestToSeed
        } else {
            IkMode::FirstFound
        },
        ..IkSettings::tries(a.tries.max(1))
    };
    let mut solver = IkSolver::new(chain, settings).map_err(bad)?;
    let report = solver.solve(&target, &seed).map_err(bad)?;
    let out = serde_json::json!({
        "converged": report.converged(),
        "q": report.q,
        "position_error": report.position_error,
        "rotation_error": report.rotation_error,
        "iterations": report.iterations,
        "tries": report.tries,
        "solutions": report.solutions.len(),
    });
    writeln!(std::io::stdout().lock(), "{out}")?;
    report.solution().map_err(infeasible)?;
    Ok(())
}
