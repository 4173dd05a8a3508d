//! # copa-geom: the geometry every part of copa stands on
//!
//! SO(3)/SE(3) Lie operations, pinhole cameras and back-projection, organised point clouds, fitting
//! (RANSAC planes, total-least-squares lines, convex hulls, minimum-area rectangles), binary-mask
//! morphology with the Euclidean distance transform, rigid registration of clouds (ICP), and
//! CoPa's part modelling (a part becomes a vector or a surface element).
//!
//! ## Conventions
//! - Scalars are `f64`; SI units everywhere: metres, radians, seconds.
//! - World frame = robot base frame, z up. Transforms are named by the frames they map:
//!   `world_from_camera` maps camera-frame points into the world (`p_world = world_from_camera * p_camera`).
//! - Camera frame = optical frame: x right, y down, z forward. Pixel `(u, v)` = (column, row), origin at
//!   the top-left corner of the image; the centre of pixel `(u, v)` is at `(u, v)` (integer coordinates).
//! - Depth is `f32` metres with NaN for "no reading".
//! - SE(3) tangent vectors are ordered `(omega, v)`: rotation first, then translation. Perturbations are
//!   applied on the left: `T <- exp(delta) * T`. Jacobians in [`lie`] follow that convention.
//! - Randomness (RANSAC) is always seeded by the caller; the same inputs and seed give the same result.
//!
//! ## Example
//! ```
//! use copa_geom::lie::se3;
//! use nalgebra::Vector6;
//!
//! let xi = Vector6::new(0.1, -0.2, 0.3, 0.5, 0.0, -0.1); // (omega, v)
//! let t = se3::exp(&xi);
//! let back = se3::log(&t);
//! assert!((back - xi).norm() < 1e-12);
//! ```
#![warn(missing_docs)]

pub mod camera;
pub mod cloud;
mod error;
pub mod fit;
pub mod hull;
pub mod lie;
pub mod mask;
pub mod part;
pub mod register;
pub mod synthetic;

pub use error::GeomError;
