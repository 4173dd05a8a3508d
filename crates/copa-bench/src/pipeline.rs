//! `pipeline`: the whole of `copa run` on the shipped captures with the recorded VLM answers
//! replayed, time per stage and in total, the model's time excluded (a replay answers at once;
//! its measured latency is subtracted anyway).
//!
//! Stages: reading the capture (`observe`), object-level segmentation and marks with the object
//! question (`grasp-object`), the part crop (`grasp-part`), grasp proposals filtered by the part
//! (`grasp-proposal`), task-part grounding (`task-parts`), part modelling, the constraint
//! question (`constraints`), the SE(3) solve and actions (`solve`), IK of every pose (`ik`) and
//! RRT-Connect with the grasped object attached, shortcutting, timing and the final check
//! (`planning`). It goes through [`copa::closed_loop::run_capture`], as `copa run` does, over
//! every camera of the capture. `--runs N` (default 20) repetitions; medians are reported. There
//! is no peer:
//! the reference implementation calls SAM, GraspNet and a hosted model at every stage and
//! publishes no timings to compare with.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::{Context, Result, anyhow};
use copa::closed_loop::run_capture;
use copa::{ExecutionSettings, PipelineSettings};
use copa_capture::ObservationOptions;
use copa_vlm::{Blocking, Replay};

use crate::common;

/// The shipped captures with their instruction and recorded transcript.
const CAPTURES: &[(&str, &str, &str)] = &[(
    "fixtures/captures/tabletop",
    "hammer the nail into the block",
    "fixtures/vlm/tabletop_pipeline.jsonl",
)];

pub fn run(args: &[String]) -> Result<()> {
    let mut runs = 20usize;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--runs" => {
                runs = it
                    .next()
                    .context("--runs needs a number")?
                    .parse()
                    .context("--runs needs a number")?;
            }
            other => anyhow::bail!("unknown flag {other:?} (known: --runs N)"),
        }
    }
    let root = common::workspace_root();
    let mut totals = Vec::new();
    let mut per_stage: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (dir, instruction, transcript) in CAPTURES {
        let settings = PipelineSettings::seeded(0);
        let transcript = root.join(transcript);
        let vlm = Blocking::new(Replay::open(&transcript).map_err(|e| anyhow!("{e}"))?)
            .map_err(|e| anyhow!("{e}"))?;
        let exec_settings = ExecutionSettings::default();
        for k in 0..runs.max(1) {
            let t = Instant::now();
            let obs = copa_capture::open(&root.join(dir), &ObservationOptions::default())
                .map_err(|e| anyhow!("{dir}: {e}"))?;
            let observe = t.elapsed().as_secs_f64();
            let done = run_capture(
                &vlm,
                instruction,
                &obs,
                None,
                &settings,
                &exec_settings,
                true,
                None,
            )
            .map_err(|f| anyhow!("{dir}: {}", f.error))?;
            let r = &done.run;
            let exec = done.execution.as_ref().context("no execution planned")?;
            let total = t.elapsed().as_secs_f64() - r.trace.vlm_time().as_secs_f64();
            totals.push(total * 1e3);
            let mut add = |stage: &str, s: f64| {
                per_stage.entry(stage.to_owned()).or_default().push(s * 1e3);
            };
            add("observe", observe);
            for (stage, d) in r.trace.stage_times() {
                add(stage.name(), d.as_secs_f64());
            }
            add("ik", exec.ik_seconds);
            add("planning", exec.plan_seconds);
            if k == 0 {
                eprintln!(
                    "{dir}: {} cameras, {} exchanges, {} trajectory points over {:.2} s",
                    obs.cameras.len(),
                    r.trace.exchanges.len(),
                    exec.trajectory.times.len(),
                    exec.trajectory.times.last().copied().unwrap_or(0.0)
                );
            }
        }
    }
    println!("{:16} {:>10} {:>10}", "stage", "median ms", "p95 ms");
    let mut stages = serde_json::Map::new();
    for (stage, xs) in &per_stage {
        println!(
            "{stage:16} {:10.2} {:10.2}",
            common::median(xs),
            common::percentile(xs, 95.0)
        );
        stages.insert(
            stage.clone(),
            serde_json::json!((common::median(xs) * 1000.0).round() / 1000.0),
        );
    }
    let total = common::median(&totals);
    println!(
        "{:16} {:10.2} {:10.2}",
        "total",
        total,
        common::percentile(&totals, 95.0)
    );
    let line = serde_json::json!({
        "bench": "pipeline",
        "captures": CAPTURES.len(),
        "runs": runs,
        "total_ms_median": (total * 1000.0).round() / 1000.0,
        "stages": stages,
    });
    println!("{line}");
    Ok(())
}
