//! `copa run`: the whole pipeline, from an instruction and a capture to a checked trajectory,
//! with every intermediate image, the VLM transcript, `plan.json` and a Foxglove MCAP written out.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use copa::{
    Execution, ExecutionSettings, PipelineError, PipelineSettings, PoseSource, Run, View,
    plan_execution,
};
use copa_capture::mcap_out::{FoxgloveWriteOptions, FoxgloveWriter};
use copa_capture::observation::FrameSelect;
use copa_capture::plan::{JointTrajectory, Plan, TrajectoryPoint};
use copa_capture::{Observation, ObservationOptions};
use copa_plan::RobotCollision;
use copa_vlm::{Blocking, HttpSettings, Recorder};
use serde::Serialize;

use crate::exit::{bad, infeasible, provider};

/// Which of the paper's ablations to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Ablation {
    /// CoPa as published.
    None,
    /// Parts are chosen directly on the whole image, without the object stage first.
    NoCoarseToFine,
    /// The model writes the end-effector pose instead of constraints.
    NoConstraints,
    /// Rule-based post-grasp poses (no model after the grasp).
    NoFoundationModel,
}

/// Flags of `copa run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The capture: an MCAP file (ROS 2 or Foxglove) or a capture folder.
    #[arg(long, value_name = "PATH")]
    capture: PathBuf,
    /// What the robot should do, in words ("hammer the nail into the block").
    #[arg(long, short = 'i')]
    instruction: String,
    /// The vision-language model: openai:MODEL, anthropic:MODEL, gemini:MODEL,
    /// openai-compatible:URL:MODEL or replay:TRANSCRIPT.jsonl.
    #[arg(long, value_name = "SPEC")]
    vlm: String,
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR", default_value = "copa-out")]
    out: PathBuf,
    /// A second capture taken after the grasp (O1); default: the first capture with the grasp
    /// applied.
    #[arg(long, value_name = "PATH")]
    after_grasp: Option<PathBuf>,
    /// Which frame of the capture (index in time order).
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// The world (robot base) frame of an MCAP's TF tree.
    #[arg(long, value_name = "FRAME")]
    world_frame: Option<String>,
    /// Seed of every random choice (segmentation, grasp sampling, planning).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The paper's ablations.
    #[arg(long, value_enum, default_value_t = Ablation::None)]
    ablation: Ablation,
    /// Stop after the poses: no IK and no motion planning.
    #[arg(long)]
    no_motion: bool,
    /// Print the plan summary as JSON on stdout instead of text.
    #[arg(long)]
    json: bool,
    /// Print each stage as it finishes.
    #[arg(short, long)]
    verbose: bool,
}

fn classify(e: &PipelineError) -> fn(anyhow::Error) -> anyhow::Error {
    if e.is_provider() {
        provider
    } else if e.is_infeasible() {
        infeasible
    } else {
        bad
    }
}

/// The capture's observation and a view per camera (the first camera's first).
fn observe(path: &Path, args: &RunArgs) -> Result<(Observation, Vec<View>)> {
    let options = ObservationOptions {
        frame: FrameSelect::Index(args.frame),
        world_frame: args.world_frame.clone(),
        ..ObservationOptions::default()
    };
    let obs = copa_capture::open(path, &options)
        .map_err(|e| bad(anyhow::Error::new(e).context(format!("reading {}", path.display()))))?;
    if obs.cameras.is_empty() {
        return Err(bad(anyhow::anyhow!(
            "{}: the capture holds no camera with colour and depth",
            path.display()
        )));
    }
    let views = obs
        .cameras
        .iter()
        .map(|c| View::from_frame(&c.frame).map_err(|e| bad(anyhow::Error::new(e))))
        .collect::<Result<Vec<_>>>()?;
    Ok((obs, with_others(views)))
}

/// The first view with the rest as its other cameras (their points join the part models).
fn with_others(mut views: Vec<View>) -> Vec<View> {
    if views.len() > 1 {
        let rest = views[1..].to_vec();
        views[0] = views[0].clone().with_others(rest);
    }
    views
}

/// The capture's arm configuration, in the planned chain's joint order, when it has all joints.
fn start_configuration(obs: &Observation, robot: &RobotCollision) -> Option<Vec<f64>> {
    let js = obs.joint_state.as_ref()?;
    robot
        .chain()
        .joint_names()
        .iter()
        .map(|n| {
            js.name
                .iter()
                .position(|m| m == n)
                .and_then(|i| js.position.get(i).copied())
        })
        .collect()
}

/// The views of a capture taken after the grasp, with the robot's own pixels left out, and the
/// hand (TCP) pose and arm configuration then, when that capture has the arm's joint state.
#[allow(clippy::type_complexity)]
fn after_grasp_views(
    obs: &Observation,
    views: Vec<View>,
    robot: &RobotCollision,
) -> Result<(Vec<View>, Option<(nalgebra::Isometry3<f64>, Vec<f64>)>)> {
    let Some(q) = start_configuration(obs, robot) else {
        return Ok((views, None));
    };
    let tcp = copa_robot::Chain::new(robot.robot(), robot.chain().base(), "panda_hand_tcp")
        .and_then(|c| c.fk_isometry(&q))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let arm = copa_perception::arm::ArmModel::new(robot.robot().clone(), robot.spheres())
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let js = obs.joint_state.as_ref();
    let active = match js {
        Some(js) => {
            arm.joint_values(&js.name, &js.position)
                .map_err(|e| bad(anyhow::Error::new(e)))?
                .values
        }
        None => q.clone(),
    };
    let views = views
        .into_iter()
        .map(|mut v| {
            // The other cameras are joined again below, each with its own pixels left out.
            v.others.clear();
            let mask = arm
                .mask(&active, &v.camera, &v.world_from_camera, None, 0.0)
                .map_err(|e| bad(anyhow::Error::new(e)))?
                // A few pixels more for the rim the spheres' projection misses.
                .dilate(5);
            v.ignoring(mask).map_err(|e| bad(anyhow::Error::new(e)))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((with_others(views), Some((tcp, q))))
}

#[derive(Debug, Serialize)]
struct Summary<'a> {
    instruction: &'a str,
    object: usize,
    part: String,
    grasp_score: f64,
    constraints: Vec<String>,
    actions: Vec<String>,
    solve_loss: Option<f64>,
    poses: Vec<String>,
    ik_ms: Option<f64>,
    plan_ms: Option<f64>,
    trajectory_s: Option<f64>,
    trajectory_points: Option<usize>,
    pipeline_ms_without_vlm: f64,
    vlm_s: f64,
    out: String,
}

pub fn run(args: &RunArgs) -> Result<()> {
    let started = Instant::now();
    let say = |msg: &str| {
        if args.verbose {
            eprintln!("{msg}");
        }
    };
    let (obs, views) = observe(&args.capture, args)?;
    let view = &views[0];
    let robot = RobotCollision::panda().map_err(|e| anyhow::anyhow!("{e}"))?;
    let (after, after_state) = match &args.after_grasp {
        Some(p) => {
            let (obs1, views1) = observe(p, args)?;
            let (views1, state) = after_grasp_views(&obs1, views1, &robot)?;
            match &state {
                Some(_) => say(&format!(
                    "after the grasp: {} (the arm's pixels left out at the capture's joint state)",
                    p.display()
                )),
                None => say(&format!(
                    "after the grasp: {} has no joint state: the hand is taken to be at the grasp and the arm's pixels stay in",
                    p.display()
                )),
            }
            (Some(views1), state)
        }
        None => (None, None),
    };
    let motion_views: &[View] = after.as_deref().unwrap_or(&views);
    let motion_view = &motion_views[0];
    say(&format!(
        "capture: {} camera(s), view '{}' {}x{}",
        obs.cameras.len(),
        view.name,
        view.rgb.width(),
        view.rgb.height()
    ));
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let transcript = args.out.join("transcript.jsonl");
    if transcript.exists() {
        std::fs::remove_file(&transcript)
            .with_context(|| format!("replacing {}", transcript.display()))?;
    }
    let transcript_images = copa_vlm::transcript::images_dir(&transcript);
    if transcript_images.is_dir() {
        std::fs::remove_dir_all(&transcript_images)
            .with_context(|| format!("replacing {}", transcript_images.display()))?;
    }
    let inner = copa_vlm::open(&args.vlm, HttpSettings::default(), |k| {
        std::env::var(k).ok()
    })
    .map_err(|e| {
        if e.is_provider_failure() {
            provider(e)
        } else {
            bad(e)
        }
    })?;
    let recorder = Recorder::new(inner, &transcript).map_err(bad)?;
    let vlm = Blocking::new(recorder).map_err(bad)?;

    let (coarse_to_fine, source) = match args.ablation {
        Ablation::None => (true, PoseSource::Constraints),
        Ablation::NoCoarseToFine => (false, PoseSource::Constraints),
        Ablation::NoConstraints => (true, PoseSource::Direct),
        Ablation::NoFoundationModel => (true, PoseSource::Rules),
    };
    let settings = PipelineSettings::seeded(args.seed).with_ablation(coarse_to_fine, source);
    let images = args.out.join("images");
    let hand_after = after_state.as_ref().map(|(hand, _)| copa::After::Observed {
        world_from_hand: *hand,
    });
    let result = copa::run_after(
        &vlm,
        &args.instruction,
        view,
        motion_view,
        hand_after.as_ref(),
        &settings,
    );
    let r = match result {
        Ok(r) => r,
        Err(f) => {
            // Leave what the stages drew, so the failure can be looked at.
            let _ = f.trace.write_images(&images);
            let class = classify(&f.error);
            return Err(class(anyhow::anyhow!(
                "{} (images so far in {})",
                f.error,
                images.display()
            )));
        }
    };
    say(&format!(
        "grasp: {} ({} of {} candidates on the part)",
        r.grasp.part_name,
        r.grasp.kept,
        r.grasp.candidates.len()
    ));

    let mut trace_images = r.trace.clone();
    let mut execution: Option<Execution> = None;
    if !args.no_motion {
        let start = match &after_state {
            Some((_, q)) => Some(q.clone()),
            None => start_configuration(&obs, &robot),
        };
        let exec_settings = ExecutionSettings {
            planner: copa_plan::PlannerSettings {
                seed: args.seed,
                ..copa_plan::PlannerSettings::default()
            },
            ..ExecutionSettings::default()
        };
        let exec = plan_execution(
            motion_view,
            &motion_views[1..],
            &r,
            &robot,
            start.as_deref(),
            &exec_settings,
        )
        .map_err(|e| {
            let class = classify(&e);
            class(anyhow::Error::new(e))
        })?;
        say(&format!(
            "motion: {} poses reached, {} trajectory points over {:.2} s",
            exec.configurations.len(),
            exec.trajectory.times.len(),
            exec.trajectory.times.last().copied().unwrap_or(0.0)
        ));
        trace_images.image(
            copa::Stage::Planning,
            "trajectory.png",
            copa::draw::path(
                &copa::draw::poses(
                    &view.rgb,
                    &r.poses().iter().map(|(_, p, _)| *p).collect::<Vec<_>>(),
                    view,
                ),
                &exec.hand_path,
                view,
                [255, 60, 60],
            ),
        );
        if let Some(i) = exec.alternative {
            say(&format!(
                "the poses as solved are out of reach: using alternative {} (the same constraints, turned about the vertical)",
                i + 1
            ));
        }
        execution = Some(exec);
    } else {
        trace_images.image(
            copa::Stage::Solve,
            "poses.png",
            copa::draw::poses(
                &view.rgb,
                &r.poses().iter().map(|(_, p, _)| *p).collect::<Vec<_>>(),
                view,
            ),
        );
    }
    trace_images
        .write_images(&images)
        .map_err(|e| anyhow::anyhow!("{e}"))?;

    let mut with_images = Run {
        trace: trace_images,
        ..r.clone()
    };
    if let Some(exec) = &execution {
        // The poses as executed (an alternative when the solved ones were out of reach).
        with_images.motion.steps.clone_from(&exec.steps);
    }
    let mut plan = with_images.plan(&obs.world_frame, "images");
    if let Some(exec) = &execution {
        plan.trajectory = Some(JointTrajectory {
            joint_names: exec.joint_names.clone(),
            points: exec
                .trajectory
                .times
                .iter()
                .enumerate()
                .map(|(i, &t)| TrajectoryPoint {
                    time_s: t,
                    positions: exec.trajectory.positions[i].clone(),
                    velocities: exec.trajectory.velocities[i].clone(),
                    hand_position: exec.hand_path.get(i).map(|p| [p.x, p.y, p.z]),
                })
                .collect(),
        });
        plan.timings.push(copa_capture::plan::Timing {
            stage: "ik".into(),
            seconds: exec.ik_seconds,
        });
        plan.timings.push(copa_capture::plan::Timing {
            stage: "planning".into(),
            seconds: exec.plan_seconds,
        });
    }
    let plan_path = args.out.join("plan.json");
    plan.write(&plan_path).map_err(|e| anyhow::anyhow!("{e}"))?;
    write_mcap(&args.out.join("plan.mcap"), &obs, &plan)?;

    let total = started.elapsed().as_secs_f64();
    let vlm_s = r.trace.vlm_time().as_secs_f64();
    let summary = Summary {
        instruction: &args.instruction,
        object: r.grasp.object,
        part: r.grasp.part_name.clone(),
        grasp_score: r.grasp.grasp.score,
        constraints: r
            .motion
            .constraints
            .as_ref()
            .map(|s| s.constraints.iter().map(ToString::to_string).collect())
            .unwrap_or_default(),
        actions: r
            .motion
            .constraints
            .as_ref()
            .map(|s| s.actions.iter().map(ToString::to_string).collect())
            .unwrap_or_default(),
        solve_loss: r.motion.solve.as_ref().map(|s| s.loss),
        poses: r.poses().into_iter().map(|(n, _, _)| n).collect(),
        ik_ms: execution.as_ref().map(|e| e.ik_seconds * 1e3),
        plan_ms: execution.as_ref().map(|e| e.plan_seconds * 1e3),
        trajectory_s: execution
            .as_ref()
            .and_then(|e| e.trajectory.times.last().copied()),
        trajectory_points: execution.as_ref().map(|e| e.trajectory.times.len()),
        pipeline_ms_without_vlm: (total - vlm_s).max(0.0) * 1e3,
        vlm_s,
        out: args.out.display().to_string(),
    };
    let mut out = std::io::stdout().lock();
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&summary)?)?;
        return Ok(());
    }
    writeln!(out, "instruction   {}", summary.instruction)?;
    writeln!(
        out,
        "grasp         {} (score {:.2})",
        summary.part, summary.grasp_score
    )?;
    for (k, c) in summary.constraints.iter().enumerate() {
        writeln!(out, "constraint {}  {c}", k + 1)?;
    }
    for (k, a) in summary.actions.iter().enumerate() {
        writeln!(out, "action {}      {a}", k + 1)?;
    }
    if let Some(loss) = summary.solve_loss {
        writeln!(out, "solve         loss {loss:.2e}")?;
    }
    writeln!(out, "poses         {}", summary.poses.join(" -> "))?;
    if let (Some(ik), Some(pl), Some(d), Some(n)) = (
        summary.ik_ms,
        summary.plan_ms,
        summary.trajectory_s,
        summary.trajectory_points,
    ) {
        writeln!(
            out,
            "motion        IK {ik:.1} ms, planning {pl:.1} ms, trajectory {d:.2} s ({n} points)"
        )?;
    }
    writeln!(
        out,
        "time          {:.0} ms without the model, {:.2} s waiting for it",
        summary.pipeline_ms_without_vlm, summary.vlm_s
    )?;
    writeln!(
        out,
        "wrote         {}/plan.json, plan.mcap, transcript.jsonl, images/",
        summary.out
    )?;
    Ok(())
}

/// The Foxglove MCAP: every camera of the capture and the plan's scene.
fn write_mcap(path: &Path, obs: &Observation, plan: &Plan) -> Result<()> {
    let mut w = FoxgloveWriter::create(
        path,
        FoxgloveWriteOptions {
            world_frame: obs.world_frame.clone(),
            ..FoxgloveWriteOptions::default()
        },
    )
    .map_err(|e| anyhow::anyhow!("{e}"))?;
    for cam in &obs.cameras {
        w.write_camera(&cam.frame.name, obs.stamp_ns, &cam.frame)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    w.write_plan(obs.stamp_ns, plan)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    w.finish().map_err(|e| anyhow::anyhow!("{e}"))
}
