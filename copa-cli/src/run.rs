//! `copa run`: the whole pipeline, from an instruction and a capture to a checked trajectory,
//! with every intermediate image, the VLM transcript, `plan.json` and a Foxglove MCAP written out.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use copa::closed_loop::run_capture;
use copa::{ExecutionSettings, PipelineError, PipelineSettings, PoseSource};
use copa_capture::observation::FrameSelect;
use copa_capture::{Observation, ObservationOptions};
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

/// Says on stderr which question the model is working on and how long it took: with a real
/// model each answer takes seconds, the rest of the pipeline milliseconds.
#[derive(Debug)]
struct Progress<V> {
    inner: V,
    show: bool,
    asked: std::sync::atomic::AtomicUsize,
}

impl<V: copa_vlm::Vlm> copa_vlm::Vlm for Progress<V> {
    fn describe(&self) -> String {
        self.inner.describe()
    }

    fn complete<'a>(&'a self, request: &'a copa_vlm::Request) -> copa_vlm::VlmFuture<'a> {
        Box::pin(async move {
            let k = self
                .asked
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
                + 1;
            let t = Instant::now();
            if self.show {
                eprint!("model: question {k} ({}) ... ", request.label);
            }
            let reply = self.inner.complete(request).await;
            if self.show {
                match &reply {
                    Ok(_) => eprintln!("answered in {:.2} s", t.elapsed().as_secs_f64()),
                    Err(_) => eprintln!("failed after {:.2} s", t.elapsed().as_secs_f64()),
                }
            }
            reply
        })
    }
}

/// The capture's observation (at least one camera with colour and depth).
fn observe(path: &Path, args: &RunArgs) -> Result<Observation> {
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
    Ok(obs)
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
    let obs = observe(&args.capture, args)?;
    let after = match &args.after_grasp {
        Some(p) => Some(observe(p, args)?),
        None => None,
    };
    let first = &obs.cameras[0].frame;
    say(&format!(
        "capture: {} camera(s), view '{}' {}x{}",
        obs.cameras.len(),
        first.name,
        first.camera.width,
        first.camera.height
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
    let show = args.verbose || std::io::IsTerminal::is_terminal(&std::io::stderr());
    let vlm = Blocking::new(Progress {
        inner: recorder,
        show,
        asked: std::sync::atomic::AtomicUsize::new(0),
    })
    .map_err(bad)?;

    let (coarse_to_fine, source) = match args.ablation {
        Ablation::None => (true, PoseSource::Constraints),
        Ablation::NoCoarseToFine => (false, PoseSource::Constraints),
        Ablation::NoConstraints => (true, PoseSource::Direct),
        Ablation::NoFoundationModel => (true, PoseSource::Rules),
    };
    let settings = PipelineSettings::seeded(args.seed).with_ablation(coarse_to_fine, source);
    let exec_settings = ExecutionSettings {
        planner: copa_plan::PlannerSettings {
            seed: args.seed,
            ..copa_plan::PlannerSettings::default()
        },
        ..ExecutionSettings::default()
    };
    let done = run_capture(
        &vlm,
        &args.instruction,
        &obs,
        after.as_ref(),
        &settings,
        &exec_settings,
        !args.no_motion,
        Some(&args.out),
    )
    .map_err(|f| {
        let class = classify(&f.error);
        class(anyhow::anyhow!(
            "{} (images so far in {})",
            f.error,
            args.out.join("images").display()
        ))
    })?;
    let r = &done.run;
    match (&args.after_grasp, done.after_grasp_state) {
        (Some(p), Some(true)) => say(&format!(
            "after the grasp: {} (the arm's pixels left out at the capture's joint state)",
            p.display()
        )),
        (Some(p), _) => say(&format!(
            "after the grasp: {} has no joint state: the hand is taken to be at the grasp and the arm's pixels stay in",
            p.display()
        )),
        _ => {}
    }
    say(&format!(
        "grasp: {} ({} of {} candidates on the part)",
        r.grasp.part_name,
        r.grasp.kept,
        r.grasp.candidates.len()
    ));
    let execution = done.execution.as_ref();
    if let Some(exec) = execution {
        say(&format!(
            "motion: {} poses reached, {} trajectory points over {:.2} s",
            exec.configurations.len(),
            exec.trajectory.times.len(),
            exec.trajectory.times.last().copied().unwrap_or(0.0)
        ));
        if let Some(i) = exec.alternative {
            say(&format!(
                "the poses as solved are out of reach: using alternative {} (the same constraints, turned about the vertical)",
                i + 1
            ));
        }
    }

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
        ik_ms: execution.map(|e| e.ik_seconds * 1e3),
        plan_ms: execution.map(|e| e.plan_seconds * 1e3),
        trajectory_s: execution.and_then(|e| e.trajectory.times.last().copied()),
        trajectory_points: execution.map(|e| e.trajectory.times.len()),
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
