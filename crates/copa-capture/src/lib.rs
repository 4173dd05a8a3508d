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
//! - A capture folder may give each frame its own `world_from_camera` (a moving camera); MCAP
//!   poses come from the TF tree at the colour image's time, interpolated between samples
//!   (translation linearly, rotation by slerp), clamped to the nearest sample within
//!   [`ObservationOptions::tf_tolerance_s`] outside the sampled span, an error beyond it.
//! - Malformed input is a [`CaptureError`] naming the file, topic, field or byte offset, never a
//!   panic. Every MCAP record's framing and length prefixes are checked by copa before the `mcap`
//!   crate parses it, so a corrupt length is an error ([`CaptureError::McapRecord`]), not an
//!   allocation.
//!
//! [`open`] takes either kind of capture (an MCAP file, or a folder) and returns one
//! [`Observation`]; it is what commands that accept a capture call.
//!
//! ## Example
//! ```no_run
//! use copa_capture::{McapCapture, ObservationOptions};
//! // Either kind of capture, one moment of it.
//! let obs = copa_capture::open("fixtures/captures/tabletop".as_ref(), &ObservationOptions::default())?;
//! assert_eq!(obs.cameras.len(), 1);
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
mod mcap_records;
pub mod messages;
pub mod observation;
pub mod pixels;
pub mod plan;

pub use error::{CaptureError, TfGap, WireError};
pub use mcap_in::McapCapture;
pub use observation::{Observation, ObservationOptions, open};
pub use plan::Plan;
