//! # copa-capture: recorded RGB-D captures in
//!
//! Reads capture folders: colour PNG/JPEG frames, depth as 16-bit PNG (with a depth scale) or `.npy`
//! (float32/float64 metres, or uint16 with the depth scale), and a `camera.json` with the intrinsics and
//! `world_from_camera`. The folder layout and the `camera.json` schema are documented in
//! [`folder`]; the layout of the gqcnn example captures is accepted as it is.
//!
//! ## Conventions
//! - Depth inside the program is `f32` metres with NaN for "no reading" (files may hold 0 for it).
//! - `world_from_camera` maps optical-frame camera points (x right, y down, z forward) into the world
//!   (robot base frame, z up): `p_world = world_from_camera * p_camera`. Quaternions in files are
//!   `x y z w`.
//! - Pixels are `(u, v)` = (column, row), origin top-left.
//!
//! ## Example
//! ```no_run
//! let capture = copa_capture::folder::CaptureFolder::open("fixtures/captures/tabletop".as_ref())?;
//! let frame = capture.load(&capture.frames()[0])?;
//! let cloud = frame.cloud()?;
//! println!("{} valid points", cloud.valid_count());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

mod error;
pub mod folder;
pub mod images;

pub use error::CaptureError;
