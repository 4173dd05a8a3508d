//! `copa vlm check` and `copa vlm replay-info`: try a VLM provider, summarise a transcript.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use clap::{Args, Subcommand};
use copa_vlm::transcript::summarize;
use copa_vlm::{HttpSettings, Request, RetrySettings, StopReason, VlmError};
use serde::Serialize;
use serde_json::json;

use crate::exit::{bad, provider};

/// The `copa vlm` subcommands.
#[derive(Debug, Subcommand)]
pub enum VlmCommand {
    /// Send one tiny request and report latency and structured-output support.
    Check(CheckArgs),
    /// Summarise a recorded transcript (exchanges, labels, models, latency, images).
    ReplayInfo(ReplayInfoArgs),
}

/// Flags of `copa vlm check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The VLM: openai:MODEL, anthropic:MODEL, gemini:MODEL, openai-compatible:URL:MODEL or
    /// replay:FILE. Keys come from OPENAI_API_KEY, ANTHROPIC_API_KEY, GEMINI_API_KEY /
    /// GOOGLE_API_KEY, OPENAI_COMPATIBLE_API_KEY.
    #[arg(long, value_name = "SPEC")]
    vlm: String,
    /// Time limit of one attempt, seconds.
    #[arg(long, default_value_t = 30.0)]
    timeout: f64,
    /// Attempts in total (retries on timeouts, connection errors, 429 and 5xx).
    #[arg(long, default_value_t = 2)]
    attempts: u32,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Flags of `copa vlm replay-info`.
#[derive(Debug, Args)]
pub struct ReplayInfoArgs {
    /// The transcript (JSON lines; images in the `<stem>.images` folder beside it).
    #[arg(value_name = "FILE")]
    file: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs a `copa vlm` subcommand.
pub fn run(cmd: &VlmCommand) -> Result<()> {
    match cmd {
        VlmCommand::Check(a) => check(a),
        VlmCommand::ReplayInfo(a) => replay_info(a),
    }
}

fn classify(e: VlmError) -> anyhow::Error {
    if e.is_provider_failure() {
        provider(e)
    } else {
        bad(e)
    }
}

#[derive(Debug, Serialize)]
struct CheckReport {
    vlm: String,
    model: String,
    latency_s: f64,
    structured_output: &'static str,
    answer_ok: bool,
    answer: String,
    retries: usize,
}

fn check(a: &CheckArgs) -> Result<()> {
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        return Err(bad(anyhow::anyhow!(
            "--timeout must be a positive number of seconds"
        )));
    }
    let settings = HttpSettings {
        timeout: Duration::from_secs_f64(a.timeout.min(3600.0)),
        retry: RetrySettings {
            max_attempts: a.attempts,
            ..RetrySettings::default()
        },
        ..HttpSettings::default()
    };
    let vlm = copa_vlm::open(&a.vlm, settings, |k| std::env::var(k).ok()).map_err(classify)?;
    let schema = json!({
        "type": "object",
        "properties": {"ok": {"type": "boolean"}},
        "required": ["ok"],
        "additionalProperties": false,
    });
    let mut request = Request::new(
        "check",
        "",
        "This is a connection test. Reply with the JSON object {\"ok\": true} and nothing else.",
        &[],
    )
    .with_schema("check", schema);
    request.max_tokens = 64;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let reply = runtime.block_on(vlm.complete(&request)).map_err(classify)?;
    if let StopReason::Refused { reason } = &reply.stop {
        return Err(provider(anyhow::anyhow!(
            "the model refused the check request: {reason}"
        )));
    }
    let answer_ok = copa_vlm::answers::extract_json(&reply.text)
        .and_then(|v| v.get("ok").and_then(serde_json::Value::as_bool))
        == Some(true);
    let report = CheckReport {
        vlm: vlm.describe(),
        model: reply.model.clone(),
        latency_s: reply.latency_s,
        structured_output: if reply.structured {
            "accepted"
        } else if vlm.describe().starts_with("replay:") {
            "not asked (replay)"
        } else {
            "not accepted (answered without a schema)"
        },
        answer_ok,
        answer: reply.text.chars().take(200).collect(),
        retries: reply.retries.len(),
    };
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", serde_json::to_string(&report)?)?;
    } else {
        writeln!(out, "vlm                {}", report.vlm)?;
        writeln!(out, "model              {}", report.model)?;
        writeln!(out, "latency            {:.3} s", report.latency_s)?;
        writeln!(out, "structured output  {}", report.structured_output)?;
        writeln!(
            out,
            "answer             {} ({})",
            if answer_ok { "ok" } else { "unexpected" },
            report.answer.trim()
        )?;
        if report.retries > 0 {
            writeln!(out, "retries            {}", report.retries)?;
        }
    }
    Ok(())
}

fn replay_info(a: &ReplayInfoArgs) -> Result<()> {
    let s = summarize(&a.file).map_err(bad)?;
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{}", serde_json::to_string(&s)?)?;
        return Ok(());
    }
    writeln!(out, "transcript         {}", s.path.display())?;
    writeln!(
        out,
        "exchanges          {} ({} answered, {} failed, {} distinct requests)",
        s.exchanges, s.answered, s.failed, s.distinct_requests
    )?;
    let join = |v: &[(String, usize)]| {
        v.iter()
            .map(|(k, n)| format!("{k} x{n}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    writeln!(out, "labels             {}", join(&s.labels))?;
    writeln!(out, "clients            {}", join(&s.clients))?;
    writeln!(out, "models             {}", join(&s.models))?;
    writeln!(out, "structured         {} of {}", s.structured, s.answered)?;
    writeln!(out, "retries            {}", s.retries)?;
    match s.median_latency_s {
        Some(m) => writeln!(
            out,
            "latency            median {m:.3} s, total {:.3} s",
            s.total_latency_s
        )?,
        None => writeln!(out, "latency            -")?,
    }
    writeln!(
        out,
        "images             {} ({} missing)",
        s.images,
        s.missing_images.len()
    )?;
    for m in &s.missing_images {
        writeln!(out, "  missing image    {m}")?;
    }
    Ok(())
}
