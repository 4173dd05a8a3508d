//! Robot-arm masks: the pixels a robot's collision spheres cover in a camera, and dropping the
//! segments that are mostly arm (marks on the arm confuse the VLM).
//!
//! The spheres come from the robot model at the captured joint state (copa-robot's per-link
//! collision spheres placed by forward kinematics), in the world frame.

use copa_geom::camera::PinholeCamera;
use copa_geom::mask::Mask;
use nalgebra::{Isometry3, Point2, Point3};

use crate::segment::Segment;

/// A sphere in the world frame: centre and radius (metres).
pub type WorldSphere = (Point3<f64>, f64);

/// The pixels whose viewing ray hits one of `spheres` (ray casting inside each sphere's projected
/// bounding box). `depth`, if given (row-major metres, NaN = no reading), restricts the mask to
/// pixels where the sphere is not behind the observed surface by more than `depth_tolerance`, so
/// that objects in front of the arm keep their pixels.
pub fn arm_mask(
    spheres: &[WorldSphere],
    camera: &PinholeCamera,
    world_from_camera: &Isometry3<f64>,
    depth: Option<&[f32]>,
    depth_tolerance: f64,
) -> Mask {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut mask = Mask::new(w, h);
    let camera_from_world = world_from_camera.inverse();
    for (centre, radius) in spheres {
        if !(radius.is_finite() && *radius > 0.0) {
            continue;
        }
        let c = camera_from_world * centre;
        if !(c.z.is_finite() && c.z > *radius) {
            continue;
        }
        let Some(px) = camera.project(&c) else {
            continue;
        };
        // Generous bound: the projected radius at the sphere's nearest depth, plus a margin for
        // distortion.
        let rp = (radius * camera.fx.max(camera.fy) / (c.z - radius)).min(1e5) * 1.2 + 3.0;
        let u0 = (px.x - rp).floor().clamp(0.0, w as f64 - 1.0) as usize;
        let u1 = (px.x + rp).ceil().clamp(0.0, w as f64 - 1.0) as usize;
        let v0 = (px.y - rp).floor().clamp(0.0, h as f64 - 1.0) as usize;
        let v1 = (px.y + rp).ceil().clamp(0.0, h as f64 - 1.0) as usize;
        for v in v0..=v1 {
            for u in u0..=u1 {
                let ray = camera.ray(&Point2::new(u as f64, v as f64));
                let dir = ray.normalize();
                let b = dir.dot(&c.coords);
                let disc = b * b - (c.coords.norm_squared() - radius * radius);
                if disc < 0.0 {
                    continue;
                }
                let t = b - disc.sqrt();
                let z_hit = t * dir.z;
                let visible = depth
                    .and_then(|d| d.get(v * w + u))
                    .is_none_or(|&d| !d.is_finite() || z_hit <= f64::from(d) + depth_tolerance);
                if visible {
                    mask.set(u, v, true);
                }
            }
        }
    }
    mask
}

/// Drops the segments of which more than `max_overlap` (a fraction of their pixels) is arm.
pub fn drop_arm_segments(segments: Vec<Segment>, arm: &Mask, max_overlap: f64) -> Vec<Segment> {
    segments
        .into_iter()
        .filter(|s| {
            s.pixels == 0 || (s.mask.and(arm).count() as f64) <= max_overlap * s.pixels as f64
        })
        .collect()
}
