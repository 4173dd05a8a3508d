//! `copa capture`: inspect and convert captures (capture folders and MCAP files).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use copa_capture::McapCapture;
use copa_capture::convert::{folder_to_mcap, mcap_to_folder};
use copa_capture::folder::CaptureFolder;
use copa_capture::mcap_in::TopicKind;
use copa_capture::mcap_out::{DepthEncoding, Ros2WriteOptions};
use copa_capture::observation::{CameraTopics, ObservationOptions};

use crate::exit::bad;
use crate::progress::Bar;

/// `copa capture` subcommands.
#[derive(Debug, Subcommand)]
pub enum CaptureCommand {
    /// Show a capture's topics, cameras, image sizes, TF frames and time span.
    Info(InfoArgs),
    /// Convert a capture folder to a ROS 2 MCAP, or an MCAP (ROS 2 or Foxglove) to capture folders.
    Convert(ConvertArgs),
    /// Print the JSON Schema of plan.json.
    PlanSchema,
}

/// Topic and frame choices shared by the subcommands that read MCAP.
#[derive(Debug, Args)]
pub struct TopicArgs {
    /// Colour image topic (repeatable, one per camera); discovered when absent.
    #[arg(long = "color-topic", value_name = "TOPIC")]
    color: Vec<String>,
    /// Depth image topic for the colour topics, in the same order.
    #[arg(long = "depth-topic", value_name = "TOPIC")]
    depth: Vec<String>,
    /// The world (robot base) frame of the TF tree; found automatically when absent.
    #[arg(long, value_name = "FRAME")]
    world_frame: Option<String>,
    /// Largest colour/depth time difference, seconds.
    #[arg(long, default_value_t = 0.05)]
    tolerance: f64,
    /// How far before the first or after the last sample of a moving TF transform its nearest
    /// sample is still used, seconds (in between, samples are interpolated).
    #[arg(long, default_value_t = 0.1)]
    tf_tolerance: f64,
}

impl TopicArgs {
    fn options(&self) -> Result<ObservationOptions> {
        if self.depth.len() > self.color.len() {
            bail!(
                "--depth-topic given {} times but --color-topic {} times",
                self.depth.len(),
                self.color.len()
            );
        }
        for (flag, value) in [
            ("--tolerance", self.tolerance),
            ("--tf-tolerance", self.tf_tolerance),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                bail!("{flag} must be a non-negative number of seconds, got {value}");
            }
        }
        Ok(ObservationOptions {
            cameras: self
                .color
                .iter()
                .enumerate()
                .map(|(i, c)| CameraTopics {
                    color: c.clone(),
                    depth: self.depth.get(i).cloned(),
                    ..CameraTopics::default()
                })
                .collect(),
            world_frame: self.world_frame.clone(),
            tolerance_s: self.tolerance,
            tf_tolerance_s: self.tf_tolerance,
            ..ObservationOptions::default()
        })
    }
}

/// Flags of `copa capture info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// An MCAP file or a capture folder.
    file: PathBuf,
    #[command(flatten)]
    topics: TopicArgs,
}

/// Flags of `copa capture convert`.
#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// A capture folder (to write an MCAP) or an MCAP file (to write a folder).
    input: PathBuf,
    /// The output MCAP file or folder.
    output: PathBuf,
    #[command(flatten)]
    topics: TopicArgs,
    /// Store depth as 16-bit millimetres (as the RealSense does) instead of exact 32-bit metres.
    #[arg(long)]
    millimetres: bool,
}

fn read_mcap(path: &Path) -> Result<McapCapture> {
    let bytes = std::fs::read(path)
        .with_context(|| format!("reading {}", path.display()))
        .map_err(bad)?;
    let bar = Bar::new("reading");
    let mut tick = |d, t| bar.update(d, t);
    McapCapture::from_bytes(path, &bytes, Some(&mut tick)).map_err(bad)
}

fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

fn info_mcap(args: &InfoArgs, out: &mut impl Write) -> Result<()> {
    let capture = read_mcap(&args.file)?;
    writeln!(out, "{}: MCAP", args.file.display())?;
    match capture.time_span() {
        Some((a, b)) => writeln!(
            out,
            "time span {:.3} s .. {:.3} s ({:.3} s)",
            seconds(a),
            seconds(b),
            seconds(b - a)
        )?,
        None => writeln!(out, "no messages")?,
    }
    writeln!(out, "topics:")?;
    for t in capture.topics() {
        let mut extra = String::new();
        if let Some((w, h)) = t.size {
            extra += &format!("  {w}x{h}");
        }
        if let Some(p) = &t.pixel_format {
            extra += &format!(" {p}");
        }
        if let Some(f) = &t.frame_id {
            extra += &format!("  frame {f}");
        }
        if t.kind == TopicKind::Other {
            extra += "  (not used)";
        }
        writeln!(
            out,
            "  {}  {} [{}]  {} messages{extra}",
            t.topic,
            if t.schema.is_empty() { "-" } else { &t.schema },
            t.encoding,
            t.count
        )?;
    }
    let options = args.topics.options().map_err(bad)?;
    let cameras = capture.cameras_for(&options);
    writeln!(out, "cameras:")?;
    if cameras.is_empty() {
        writeln!(out, "  none")?;
    }
    let none = "-".to_string();
    for c in &cameras {
        writeln!(
            out,
            "  {}: colour {}  depth {}  info {}  depth info {}  ({} frames)",
            c.name,
            c.color,
            c.depth.as_ref().unwrap_or(&none),
            c.color_info.as_ref().unwrap_or(&none),
            c.depth_info.as_ref().unwrap_or(&none),
            capture.color_stamps(c).len()
        )?;
    }
    writeln!(out, "tf frames: {}", capture.tf().describe())?;
    if let Some((topic, list)) = capture.joint_states().iter().next() {
        let names = list.first().map(|j| j.name.join(", ")).unwrap_or_default();
        writeln!(
            out,
            "joint states: {topic} ({} messages: {names})",
            list.len()
        )?;
    }
    if !cameras.is_empty() {
        match capture.observation(&options) {
            Ok(obs) => {
                writeln!(
                    out,
                    "first observation at {:.3} s, world frame {}:",
                    seconds(obs.stamp_ns),
                    obs.world_frame
                )?;
                for c in &obs.cameras {
                    let t = c.frame.world_from_camera.translation.vector;
                    let valid = c.frame.depth.iter().filter(|d| d.is_finite()).count();
                    writeln!(
                        out,
                        "  {}: {}x{} fx {:.2} fy {:.2} cx {:.2} cy {:.2}, camera at ({:.3}, {:.3}, {:.3}), {valid} depth readings",
                        c.topics.name,
                        c.frame.camera.width,
                        c.frame.camera.height,
                        c.frame.camera.fx,
                        c.frame.camera.fy,
                        c.frame.camera.cx,
                        c.frame.camera.cy,
                        t.x,
                        t.y,
                        t.z
                    )?;
                }
            }
            Err(e) => writeln!(out, "no observation: {e}")?,
        }
    }
    Ok(())
}

fn info_folder(path: &Path, out: &mut impl Write) -> Result<()> {
    let folder = CaptureFolder::open(path).map_err(bad)?;
    let c = folder.camera();
    let t = folder.world_from_camera().translation.vector;
    writeln!(out, "{}: capture folder", path.display())?;
    writeln!(out, "frames: {}", folder.frames().join(", "))?;
    writeln!(
        out,
        "camera: {}x{} fx {:.2} fy {:.2} cx {:.2} cy {:.2}, at ({:.3}, {:.3}, {:.3}) in the world",
        c.width, c.height, c.fx, c.fy, c.cx, c.cy, t.x, t.y, t.z
    )?;
    let moving = folder
        .frames()
        .iter()
        .any(|f| folder.frame_pose(f) != folder.world_from_camera());
    if moving {
        writeln!(out, "the camera moves; per frame:")?;
        for f in folder.frames() {
            let t = folder.frame_pose(f).translation.vector;
            writeln!(out, "  {f}: at ({:.3}, {:.3}, {:.3})", t.x, t.y, t.z)?;
        }
    }
    Ok(())
}

/// Runs a `copa capture` subcommand.
pub fn run(cmd: &CaptureCommand) -> Result<()> {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    match cmd {
        CaptureCommand::Info(args) => {
            if args.file.is_dir() {
                info_folder(&args.file, &mut out)
            } else {
                info_mcap(args, &mut out)
            }
        }
        CaptureCommand::Convert(args) => {
            if args.input.is_dir() {
                let folder = CaptureFolder::open(&args.input).map_err(bad)?;
                let options = Ros2WriteOptions {
                    world_frame: args
                        .topics
                        .world_frame
                        .clone()
                        .unwrap_or_else(|| "world".into()),
                    depth: if args.millimetres {
                        DepthEncoding::Millimetres16
                    } else {
                        DepthEncoding::Float32
                    },
                };
                let bar = Bar::new("writing");
                let mut tick = |d, t| bar.update(d, t);
                let n =
                    folder_to_mcap(&folder, &args.output, options, Some(&mut tick)).map_err(bad)?;
                drop(bar);
                writeln!(out, "wrote {} frames to {}", n, args.output.display())?;
            } else {
                let capture = read_mcap(&args.input)?;
                let options = args.topics.options().map_err(bad)?;
                let bar = Bar::new("converting");
                let mut tick = |d, t| bar.update(d, t);
                let written = mcap_to_folder(&capture, &args.output, &options, Some(&mut tick))
                    .map_err(bad)?;
                drop(bar);
                for (dir, n) in written {
                    writeln!(out, "wrote {n} frames to {}", dir.display())?;
                }
            }
            Ok(())
        }
        CaptureCommand::PlanSchema => {
            write!(out, "{}", copa_capture::plan::plan_json_schema())?;
            Ok(())
        }
    }
}
