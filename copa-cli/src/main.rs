//! `copa`: language-guided manipulation from recorded RGB-D captures.
//!
//! The binary is thin: flags become settings here and all the work happens in the library crates.
//! Exit codes: 0 success, 1 internal error, 2 bad input, 3 no feasible answer, 4 provider failure.

use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};

mod capture;
mod exit;
mod parts;
mod perceive;
mod plan;
mod plan_mcap;
mod progress;
mod robot;
mod run;
mod solve;
mod vlm;

#[derive(Debug, Parser)]
#[command(
    name = "copa",
    version,
    about = "Language-guided robot manipulation from RGB-D captures (CoPa)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run CoPa end to end: grasp, post-grasp poses and a checked joint trajectory for an
    /// instruction on a capture, with every intermediate result written out.
    Run(run::RunArgs),
    /// Model task-relevant parts of a capture as vectors or surfaces (CoPa part modelling), and
    /// estimate the table plane.
    ModelParts(parts::ModelPartsArgs),
    /// Segment objects and parts, draw Set-of-Mark images and propose grasps for a capture frame.
    Perceive(perceive::PerceiveArgs),
    /// Solve CoPa spatial constraints for the grasped object's motion and the resulting hand poses.
    Solve(solve::SolveArgs),
    /// Plan a collision-free joint trajectory for the Panda (or another URDF arm, with --urdf) in
    /// a MoveIt scene (RRT-Connect).
    Plan(plan::PlanArgs),
    /// Robot-model tools: fit collision spheres, forward and inverse kinematics.
    #[command(subcommand)]
    Robot(robot::RobotCommand),
    /// Capture tools: inspect MCAP files and capture folders, convert between them.
    #[command(subcommand)]
    Capture(capture::CaptureCommand),
    /// VLM tools: check a provider, summarise a recorded transcript.
    #[command(subcommand)]
    Vlm(vlm::VlmCommand),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let broken_pipe = e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            });
            if broken_pipe {
                return ExitCode::SUCCESS;
            }
            eprintln!("error: {}", exit::message(&e));
            ExitCode::from(exit::code(&e))
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run(args) => run::run(&args),
        Command::ModelParts(args) => parts::run(&args),
        Command::Perceive(args) => perceive::run(&args),
        Command::Solve(args) => solve::run(&args),
        Command::Plan(args) => plan::run(&args),
        Command::Robot(cmd) => robot::run(&cmd),
        Command::Capture(cmd) => capture::run(&cmd),
        Command::Vlm(cmd) => vlm::run(&cmd),
    }
}
