//! # copa-capture: recorded RGB-D captures in, plans out
//!
//! Inputs, all read into one [`Observation`] (per camera: colour, depth in metres, intrinsics and
//! `world_from_camera`; plus the joint state):
//! - capture folders ([`folder`]): colour PNG/JPEG, depth as 16-bit PNG (with a depth scale) or
//!   `.npy`, and a `camera.json` whose schema is documented there;
//! - MCAP files ([`mcap_in`], [`observation`]): ROS 2 bags in CDR ([`cdr`]) and Foxglove schemas in
//!   JSON or protobuf ([`foxglove`]), with RealSense topic discovery, time pairing, depth
//!   registration and the TF tree.
//!
//! Outputs: `plan.json` ([`plan`], versioned, with a JSON Schema), MCAP files ([`mcap_out`]: ROS 2
//! captures, and Foxglove scenes of a plan), and annotated PNGs ([`annotate`]).
//!
//! ## Conventions
//! - Depth inside the program is `f32` metres with NaN for "no reading" (files may hold 0 for it,
//!   or 16-bit millimetres).
//! - `world_from_camera` maps optical-frame camera points (x right, y down, z forward) into the world
//!   (robot base frame, z up): `p_world = world_from_camera * p_camera`. Quaternions in files and
//!   messages are `x y z w`.
//! - Pixels are `(u, v)` = (column, row), origin top-left. Times are nanoseconds in messages and
//!   seconds in settings and plans.
//! - Malformed input is a [`CaptureError`] naming the file, topic, field or byte offset, never a
//!   panic.
//!
//! ## Example
//! ```no_run
//! use copa_capture::{McapCapture, ObservationOptions};
//! let capture = McapCapture::read("recording.mcap".as_ref())?;
//! let obs = capture.observation(&ObservationOptions {
//!     world_frame: Some("panda_link0".into()),
//!     ..ObservationOptions::default()
//! })?;
//! for cam in &obs.cameras {
//!     let cloud = cam.frame.cloud()?;
//!     println!("{}: {} points in {}", cam.topics.name, cloud.valid_count(), obs.world_frame);
//! }
//! let folder = copa_capture::folder::CaptureFolder::open("fixtures/captures/tabletop".as_ref())?;
//! let frame = folder.load(&folder.frames()[0])?;
//! println!("{} valid depth pixels", frame.depth.iter().filter(|d| d.is_finite()).count());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

pub mod annotate;
pub mod cdr;
pub mod convert;
mod error;
pub mod folder;
pub mod foxglove;
pub mod images;
pub mod mcap_in;
pub mod mcap_out;
pub mod messages;
pub mod observation;
pub mod pixels;
pub mod plan;

pub use error::{CaptureError, WireError};
pub use mcap_in::McapCapture;
pub use observation::{Observation, ObservationOptions};
pub use plan::Plan;
