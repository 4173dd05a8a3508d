//! # copa-perception: what copa sees in a capture
//!
//! Segmentation (objects, then parts), Set-of-Mark images for the VLM, grasp proposals filtered by
//! the chosen part, and robot-arm masks. Everything here works without learned weights; results of
//! learned models (SAM masks, GraspNet grasps) can be imported instead.
//!
//! - [`segment`]: the [`Segmenter`](segment::Segmenter) trait; [`ObjectSegmenter`](segment::ObjectSegmenter)
//!   (RANSAC table, Euclidean clustering on the pixel grid, colour split; only clusters enclosed
//!   by the table and standing on it, or resting on an object that does, are objects) and
//!   [`PartSegmenter`](segment::PartSegmenter) (locally-convex merging of grid cells, then a cut
//!   across the main axis of elongated objects whose thickness changes along it).
//! - [`import`]: label images, folders of binary masks, COCO RLE JSON as SAM writes it.
//! - [`som`]: numbered marks (largest mask = 1), tinted and outlined, numbers at the deepest point;
//!   the crop with margin of the fine stage and its mapping back; part-element annotation.
//! - [`grasp`]: the [`GraspProposer`](grasp::GraspProposer) trait, the
//!   [`AntipodalSampler`](grasp::AntipodalSampler) for the Panda hand, GraspNet `.npy` import,
//!   filtering by part mask with the dilate-and-retry rule.
//! - [`arm`]: [`ArmModel`](arm::ArmModel) places copa-robot's collision spheres at a joint state;
//!   the pixels they cover in a camera; dropping segments that are mostly arm.
//!
//! ## Conventions
//! - SI units: metres, radians. Clouds and grasps are in the world (robot base) frame, z up.
//! - Pixels `(u, v)` = (column, row) from the top-left; masks have the image's size.
//! - Hand frame: origin at the TCP between the fingertips, z = approach, y = closing. GraspNet's
//!   frame (x = approach, y = closing) is converted when imported.
//! - Randomness (RANSAC, grasp sampling) is seeded through the settings.
//!
//! ## Example
//! ```
//! use copa_geom::camera::PinholeCamera;
//! use copa_geom::cloud::OrganizedCloud;
//! use copa_geom::synthetic::{look_at, render, Object, Scene, Shape};
//! use copa_perception::segment::{ObjectSegmenter, SceneInput, Segmenter};
//! use nalgebra::{Isometry3, Point3, Unit, Vector3};
//!
//! let scene = Scene {
//!     objects: vec![
//!         Object { shape: Shape::Plane { point: Point3::origin(), normal: Unit::new_normalize(Vector3::z()) },
//!                  label: 1, colour: [120, 120, 120] },
//!         Object { shape: Shape::Cuboid { pose: Isometry3::translation(0.0, 0.0, 0.03),
//!                                         half_extents: Vector3::new(0.04, 0.03, 0.03) },
//!                  label: 2, colour: [200, 40, 40] },
//!     ],
//! };
//! let camera = PinholeCamera::new(320, 240, 300.0, 300.0, 159.5, 119.5).unwrap();
//! let pose = look_at(&Point3::new(0.0, -0.3, 0.6), &Point3::origin(), &Vector3::z());
//! let r = render(&scene, &camera, &pose);
//! let cloud = OrganizedCloud::from_depth(&r.depth, &camera, &pose).unwrap();
//! let rgb = image::RgbImage::from_fn(320, 240, |u, v| image::Rgb(r.rgb[(v * 320 + u) as usize]));
//! let input = SceneInput { rgb: &rgb, cloud: &cloud, viewpoint: Point3::new(0.0, -0.3, 0.6), region: None };
//! let objects = ObjectSegmenter::default().segment(&input).unwrap();
//! assert_eq!(objects.len(), 1);
//! ```
#![warn(missing_docs)]

pub mod arm;
mod error;
mod font;
pub mod grasp;
pub mod import;
pub mod segment;
pub mod som;

pub use error::PerceptionError;

/// Converts copa-capture's colour image to the `image` crate's.
pub fn to_rgb_image(rgb: &copa_capture::images::RgbImage) -> Option<image::RgbImage> {
    image::RgbImage::from_raw(rgb.width as u32, rgb.height as u32, rgb.data.clone())
}
