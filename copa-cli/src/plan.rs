//! `copa plan`: plan a collision-free trajectory for the Panda in a MoveIt planning scene.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;
use copa_plan::{
    Checker, PANDA_FINGER_JOINT as FINGER, PlannerSettings, RobotCollision, Sampler, load_request,
    load_scene, path_length,
};

use crate::exit::{bad, infeasible};
use crate::plan_mcap::PlanMcap;

/// Flags of `copa plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// MoveIt PlanningScene YAML (world objects, allowed collisions, attached objects).
    #[arg(long, value_name = "FILE")]
    scene: PathBuf,
    /// MoveIt MotionPlanRequest YAML (start state, goal joint constraints).
    #[arg(long, value_name = "FILE")]
    request: PathBuf,
    /// Print the full report and trajectory as JSON.
    #[arg(long)]
    json: bool,
    /// Seed of the planner's random choices.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write the JSON report and trajectory to this file.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Planning time budget (seconds).
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    max_time: f64,
    /// RRT-Connect step (radians of joint-space distance).
    #[arg(long, default_value_t = 1.0)]
    range: f64,
    /// Independent searches run in parallel.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Sample with the Halton sequence instead of a random generator.
    #[arg(long)]
    halton: bool,
    /// Dynamic-domain sampling: once a step from a node fails, that node takes only samples
    /// within this distance (radians of joint-space distance; 0 turns it off).
    #[arg(long, default_value_t = copa_plan::DEFAULT_DOMAIN_RADIUS, value_name = "RAD")]
    domain_radius: f64,
    /// Move goals up to this far outside a joint limit onto the limit (radians).
    #[arg(long, default_value_t = 0.0, value_name = "RAD")]
    goal_limit_tolerance: f64,
    /// Use the request's finger opening even beyond the URDF's limit, as MoveIt does
    /// (MotionBenchMaker's requests open the fingers to 0.065 m; the limit is 0.04 m).
    #[arg(long)]
    fingers_as_given: bool,
    /// Also write a Foxglove MCAP of the scene, the arm at the start and goals (its collision
    /// spheres, links in contact in red) and the planned motion.
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Plan for this robot instead of the shipped Panda (its chain from `--base` to `--tip`,
    /// collision spheres from `--spheres`).
    #[arg(long, value_name = "FILE", requires_all = ["spheres", "tip"])]
    urdf: Option<PathBuf>,
    /// The robot's collision spheres, as `copa robot fit-collision` writes them (with `--urdf`).
    #[arg(long, value_name = "FILE", requires = "urdf")]
    spheres: Option<PathBuf>,
    /// The robot's SRDF: the link pairs that never touch (with `--urdf`).
    #[arg(long, value_name = "FILE", requires = "urdf")]
    srdf: Option<PathBuf>,
    /// Base link of the planned chain (with `--urdf`; the robot's root by default).
    #[arg(long, value_name = "LINK", requires = "urdf")]
    base: Option<String>,
    /// Tip link of the planned chain (with `--urdf`).
    #[arg(long, value_name = "LINK", requires = "urdf")]
    tip: Option<String>,
    /// Acceleration limits of the chain's joints, comma separated (one value for every joint,
    /// or one per joint; rad/s^2 or m/s^2). The URDF gives no acceleration limits: the Panda's
    /// published ones are used for the Panda, 10 for a robot given with `--urdf`.
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    acceleration_limits: Vec<f64>,
    /// Trajectory sampling rate (Hz).
    #[arg(long, default_value_t = 100.0, value_name = "HZ")]
    rate: f64,
}

/// The robot to plan for: the shipped Panda, or the one `--urdf` names, with the acceleration
/// limits given.
fn load_robot(a: &PlanArgs) -> Result<RobotCollision> {
    let robot = match (&a.urdf, &a.spheres, &a.tip) {
        (Some(urdf), Some(spheres), Some(tip)) => {
            RobotCollision::from_files(urdf, a.srdf.as_deref(), spheres, a.base.as_deref(), tip)
                .map_err(bad)?
        }
        // clap requires --spheres and --tip with --urdf.
        _ => RobotCollision::panda().context("loading the shipped Panda")?,
    };
    if a.acceleration_limits.is_empty() {
        return Ok(robot);
    }
    robot
        .with_acceleration_limits(a.acceleration_limits.clone())
        .map_err(|e| bad(anyhow::anyhow!("--acceleration-limits: {e}")))
}

/// Runs `copa plan`.
pub fn run(a: &PlanArgs) -> Result<()> {
    let scene = load_scene(&a.scene).map_err(bad)?;
    let request = load_request(&a.request).map_err(bad)?;
    if !(a.max_time.is_finite() && a.max_time > 0.0 && a.max_time < 1e6) {
        return Err(bad(anyhow::anyhow!("--max-time must be positive")));
    }
    let mut robot = load_robot(a)?;
    if let Some(f) = request
        .start_value(FINGER)
        .filter(|_| robot.joint_value(FINGER).is_some())
    {
        robot = if a.fingers_as_given {
            robot.with_joint_value_unclamped(FINGER, f)
        } else {
            robot.with_joint_value(FINGER, f)
        }
        .map_err(bad)?;
        if let Some(held) = robot.joint_value(FINGER).filter(|&h| h != f) {
            // MotionBenchMaker's requests open the fingers beyond their limit: say so, since a
            // goal between the fingers may then collide where MoveIt would find it free.
            eprintln!(
                "note: {}: start_state sets {FINGER} to {f} m, outside its limits; planning with {held} m (--fingers-as-given keeps {f} m, as MoveIt does)",
                a.request.display()
            );
        }
    }
    let chain = robot.chain().clone();
    let unlimited: Vec<&str> = chain
        .joint_names()
        .iter()
        .zip(robot.velocity_limits())
        .filter(|(_, v)| !v.is_finite())
        .map(|(n, _)| n.as_str())
        .collect();
    if !unlimited.is_empty() {
        // The URDF's velocity 0 (or none) reads as no limit.
        eprintln!(
            "note: no velocity limit for {} in the URDF: the trajectory is timed by the acceleration limits alone there",
            unlimited.join(", ")
        );
    }
    let start = request.start_arm(&chain).map_err(bad)?;
    let goals = request.goal_configs(&chain).map_err(bad)?;
    let checker = Checker::from_scene(&scene, robot).map_err(bad)?;
    let settings = PlannerSettings {
        seed: a.seed,
        range: a.range,
        domain_radius: a.domain_radius,
        max_time: Duration::from_secs_f64(a.max_time),
        threads: a.threads,
        sampler: if a.halton {
            Sampler::Halton
        } else {
            Sampler::Random
        },
        goal_limit_tolerance: a.goal_limit_tolerance,
        rate_hz: a.rate,
        ..PlannerSettings::default()
    };
    settings.validate().map_err(bad)?;
    let mcap = a
        .mcap
        .as_deref()
        .map(PlanMcap::create)
        .transpose()
        .map_err(bad)?;
    let plan = copa_plan::plan(&checker, &start, &goals, &settings)?;
    let json = serde_json::json!({
        "scene": a.scene.display().to_string(),
        "request": a.request.display().to_string(),
        "joints": chain.joint_names(),
        "seed": a.seed,
        "plan": plan,
    });
    if let Some(out) = &a.out {
        std::fs::write(out, format!("{json}\n"))
            .with_context(|| format!("writing {}", out.display()))?;
    }
    if let Some(m) = mcap {
        m.write(&scene, checker.robot(), &start, &goals, &plan)?;
    }
    let mut o = std::io::stdout().lock();
    if a.json {
        writeln!(o, "{json}")?;
    } else {
        let r = &plan.report;
        writeln!(o, "status       {}", r.status)?;
        writeln!(
            o,
            "search       {} iterations ({} samples drawn again), {} nodes, {} steps tested, {:.3} ms",
            r.iterations,
            r.redrawn,
            r.nodes,
            r.steps,
            r.elapsed.as_secs_f64() * 1e3
        )?;
        if let (Some(s), Some(t)) = (&plan.simplify, &plan.trajectory) {
            writeln!(
                o,
                "path         length {:.3} rad -> {:.3} rad, waypoints {} -> {} (simplified in {:.3} ms)",
                path_length(&r.path),
                s.length_after,
                s.waypoints_before,
                s.waypoints_after,
                s.elapsed.as_secs_f64() * 1e3
            )?;
            writeln!(
                o,
                "trajectory   {:.3} s, {} samples at {} Hz, validated at 64 samples/rad",
                t.duration(),
                t.times.len(),
                a.rate
            )?;
            if let Some(g) = r.goal_index {
                writeln!(o, "goal         {g} of {}", goals.len())?;
            }
        }
    }
    if let Some(d) = plan.report.status.goal_beyond_limit() {
        // A goal just past a limit (MotionBenchMaker has goals 0.002 rad beyond joint 4's) can
        // be planned to the limit instead: say how, with the distance rounded up to 1e-4 (the
        // planner's comparison allows for the rounding of the decimal).
        let tol = (d * 1e4 - 1e-6).ceil().max(1.0) / 1e4;
        eprintln!(
            "note: --goal-limit-tolerance {tol:.4} moves goals up to {tol:.4} outside a limit onto it (the trajectory then ends up to that far from the requested goal)"
        );
    }
    if !plan.report.solved() {
        return Err(infeasible(anyhow::anyhow!(
            "no plan: {}",
            plan.report.status
        )));
    }
    Ok(())
}
