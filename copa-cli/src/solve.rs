//! `copa solve`: CoPa's constraint solve on an elements file and a constraints file.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow};
use clap::{Args, ValueEnum};
use copa_constraints::{
    ConstraintSet, Elements, Gripper, LmSettings, PoseStep, Problem, SolveReport, SolveStatus,
    Solver, parse_json, parse_text, pose_sequence,
};
use copa_geom::lie::so3;
use nalgebra::Isometry3;
use serde::Serialize;

use crate::exit::{bad, infeasible};

/// Which solver to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SolverChoice {
    /// Sequential QPs when the set has inequalities, Levenberg-Marquardt otherwise.
    Auto,
    /// Levenberg-Marquardt on SE(3) (inequalities as one-sided penalties).
    Lm,
    /// Sequential QPs on Clarabel (inequalities kept hard).
    Bounded,
}

/// Flags of `copa solve`.
#[derive(Debug, Args)]
pub struct SolveArgs {
    /// Elements JSON: the parts' points, vectors and surfaces (world frame, metres), optionally
    /// the table and the current hand pose.
    #[arg(long, value_name = "FILE")]
    elements: PathBuf,
    /// Constraints: the VLM's text (`<Start Constraint>` ... blocks) or the JSON form (a `.json`
    /// file).
    #[arg(long, value_name = "FILE")]
    constraints: PathBuf,
    /// Which solver.
    #[arg(long, value_enum, default_value_t = SolverChoice::Auto)]
    solver: SolverChoice,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path)
        .with_context(|| format!("reading {}", path.display()))
        .map_err(bad)
}

fn load_constraints(path: &Path) -> Result<ConstraintSet> {
    let text = read(path)?;
    let is_json = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
        || text.trim_start().starts_with('{');
    let parsed = if is_json {
        parse_json(&text)
    } else {
        parse_text(&text)
    };
    parsed.map_err(|e| bad(anyhow!("{}: {e}", path.display())))
}

#[derive(Debug, Serialize)]
struct PoseJson {
    translation: [f64; 3],
    rotation_xyzw: [f64; 4],
}

fn pose_json(t: &Isometry3<f64>) -> PoseJson {
    let q = t.rotation.coords;
    PoseJson {
        translation: [t.translation.x, t.translation.y, t.translation.z],
        rotation_xyzw: [q.x, q.y, q.z, q.w],
    }
}

#[derive(Debug, Serialize)]
struct ResidualJson<'a> {
    constraint: &'a str,
    loss: f64,
    position_m: Option<f64>,
    angle_rad: Option<f64>,
}

#[derive(Debug, Serialize)]
struct StepJson {
    action: Option<String>,
    world_from_hand: PoseJson,
    gripper: Gripper,
}

#[derive(Debug, Serialize)]
struct SolveJson<'a> {
    elements: String,
    constraints: String,
    solver: &'static str,
    status: &'a SolveStatus,
    iterations: usize,
    starts: usize,
    loss: f64,
    elapsed_s: f64,
    transform: PoseJson,
    hand_before: PoseJson,
    hand_after: PoseJson,
    residuals: Vec<ResidualJson<'a>>,
    poses: Vec<StepJson>,
}

fn status_text(s: &SolveStatus) -> String {
    match s {
        SolveStatus::Converged => "converged".into(),
        SolveStatus::MaxIterations { loss, tolerance } => {
            format!(
                "not converged: iteration cap hit at loss {loss:.3e} (tolerance {tolerance:.0e})"
            )
        }
        SolveStatus::Infeasible { loss, tolerance } => {
            format!("infeasible: best loss {loss:.3e} is above the tolerance {tolerance:.0e}")
        }
        SolveStatus::NumericalError { reason } => format!("numerical error: {reason}"),
        other => format!("{other:?}"),
    }
}

fn fmt_pose(t: &Isometry3<f64>) -> String {
    let w = so3::log_quat(&t.rotation);
    let q = t.rotation.coords;
    format!(
        "position ({:.4}, {:.4}, {:.4}) m  rotation xyzw ({:+.4}, {:+.4}, {:+.4}, {:+.4})  ({:.2} deg)",
        t.translation.x,
        t.translation.y,
        t.translation.z,
        q.x,
        q.y,
        q.z,
        q.w,
        w.norm().to_degrees()
    )
}

fn print_text(
    out: &mut impl Write,
    args: &SolveArgs,
    set: &ConstraintSet,
    problem: &Problem,
    r: &SolveReport,
    steps: &[PoseStep],
    solver: &str,
) -> std::io::Result<()> {
    writeln!(
        out,
        "elements {}  constraints {}: {} constraints, {} subsequent actions",
        args.elements.display(),
        args.constraints.display(),
        set.constraints.len(),
        set.actions.len()
    )?;
    writeln!(
        out,
        "{solver}: {} after {} iterations ({} starts), paper loss {:.3e}, {:.1} us",
        status_text(&r.status),
        r.iterations,
        r.starts,
        r.loss,
        r.elapsed.as_secs_f64() * 1e6
    )?;
    let w = so3::log_quat(&r.transform.rotation);
    writeln!(
        out,
        "transform (world frame)  translation ({:+.4}, {:+.4}, {:+.4}) m  rotation vector ({:+.4}, {:+.4}, {:+.4}) rad ({:.2} deg)",
        r.transform.translation.x,
        r.transform.translation.y,
        r.transform.translation.z,
        w.x,
        w.y,
        w.z,
        w.norm().to_degrees()
    )?;
    let hand = r.transform.inverse() * r.world_from_hand;
    writeln!(out, "hand before  {}", fmt_pose(&hand))?;
    writeln!(out, "hand after   {}", fmt_pose(&r.world_from_hand))?;
    writeln!(out, "residuals")?;
    for (i, res) in r.residuals.iter().enumerate() {
        let sentence = problem.sentences.get(i).map_or("", String::as_str);
        let mut parts = vec![format!("loss {:.2e}", res.loss)];
        if let Some(p) = res.position_m {
            parts.push(format!("position {:.3} mm", p * 1e3));
        }
        if let Some(a) = res.angle_rad {
            parts.push(format!("angle {:.3} deg", a.to_degrees()));
        }
        writeln!(out, "  {:2}. {sentence}  {}", i + 1, parts.join("  "))?;
    }
    writeln!(out, "poses")?;
    for (i, s) in steps.iter().enumerate() {
        let what = s
            .action
            .as_ref()
            .map_or_else(|| "solved pose".to_string(), ToString::to_string);
        writeln!(
            out,
            "  P{}  {}  gripper {}  ({what})",
            i + 1,
            fmt_pose(&s.world_from_hand),
            match s.gripper {
                Gripper::Open => "open",
                Gripper::Closed => "closed",
            }
        )?;
    }
    Ok(())
}

/// Runs `copa solve`.
pub fn run(args: &SolveArgs) -> Result<()> {
    let elements = Elements::from_json(&read(&args.elements)?)
        .map_err(|e| bad(anyhow!("{}: {e}", args.elements.display())))?;
    let set = load_constraints(&args.constraints)?;
    let problem = Problem::new(&set, &elements)
        .map_err(|e| bad(anyhow!("{}: {e}", args.constraints.display())))?;
    let solver = Solver::new(LmSettings::default())?;
    let bounded = match args.solver {
        SolverChoice::Auto => problem.has_inequalities(),
        SolverChoice::Lm => false,
        SolverChoice::Bounded => true,
    };
    let report = if bounded {
        solver.solve_bounded(&problem)
    } else {
        solver.solve(&problem)
    };
    let solver_name = if bounded {
        "sequential QP (Clarabel)"
    } else {
        "Levenberg-Marquardt on SE(3)"
    };
    let steps = pose_sequence(&report.world_from_hand, &set.actions);
    let mut out = std::io::stdout().lock();
    if args.json {
        let doc = SolveJson {
            elements: args.elements.display().to_string(),
            constraints: args.constraints.display().to_string(),
            solver: if bounded { "bounded" } else { "lm" },
            status: &report.status,
            iterations: report.iterations,
            starts: report.starts,
            loss: report.loss,
            elapsed_s: report.elapsed.as_secs_f64(),
            transform: pose_json(&report.transform),
            hand_before: pose_json(&elements.hand),
            hand_after: pose_json(&report.world_from_hand),
            residuals: report
                .residuals
                .iter()
                .enumerate()
                .map(|(i, r)| ResidualJson {
                    constraint: problem.sentences.get(i).map_or("", String::as_str),
                    loss: r.loss,
                    position_m: r.position_m,
                    angle_rad: r.angle_rad,
                })
                .collect(),
            poses: steps
                .iter()
                .map(|s| StepJson {
                    action: s.action.as_ref().map(ToString::to_string),
                    world_from_hand: pose_json(&s.world_from_hand),
                    gripper: s.gripper,
                })
                .collect(),
        };
        serde_json::to_writer_pretty(&mut out, &doc)?;
        writeln!(out)?;
    } else {
        print_text(&mut out, args, &set, &problem, &report, &steps, solver_name)?;
    }
    out.flush()?;
    if report.converged() {
        Ok(())
    } else {
        Err(infeasible(anyhow!(
            "{}: the constraints are not met ({})",
            args.constraints.display(),
            status_text(&report.status)
        )))
    }
}
