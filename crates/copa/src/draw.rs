//! Pictures of the pipeline's choices: grasp candidates, target poses and trajectories drawn over
//! the view.

use copa_perception::grasp::Grasp;
use copa_perception::som::{draw_disc, draw_line};
use nalgebra::{Isometry3, Point2, Point3};

use crate::view::View;

fn projector(view: &View) -> impl Fn(&Point3<f64>) -> Option<Point2<f64>> + '_ {
    let camera_from_world = view.world_from_camera.inverse();
    move |p| {
        let pc = camera_from_world * p;
        if pc.z <= 1e-6 {
            return None;
        }
        view.camera.project(&pc)
    }
}

/// Draws a hand pose as its two fingertips joined by a bar, with a stroke back along the approach
/// (toward the wrist).
fn hand(
    img: &mut image::RgbImage,
    view: &View,
    pose: &Isometry3<f64>,
    width: f64,
    colour: [u8; 3],
    thickness: u32,
) {
    let project = projector(view);
    let c = Point3::from(pose.translation.vector);
    let y = pose.rotation * nalgebra::Vector3::y() * (width / 2.0);
    let z = pose.rotation * nalgebra::Vector3::z();
    let (Some(a), Some(b), Some(m), Some(w)) = (
        project(&(c - y)),
        project(&(c + y)),
        project(&c),
        project(&(c - z * 0.06)),
    ) else {
        return;
    };
    draw_line(img, a, b, colour, thickness);
    draw_line(img, m, w, colour, thickness);
    let r = 1.0 + f64::from(thickness);
    draw_disc(img, a, r, colour);
    draw_disc(img, b, r, colour);
}

/// How many kept and how many rejected candidates [`grasps`] draws (best scores first).
pub const DRAWN_CANDIDATES: usize = 10;

/// The best [`DRAWN_CANDIDATES`] candidates rejected by the part filter (grey), the best kept ones
/// (yellow) and the chosen one (white, drawn last and thicker). `candidates` are best first.
#[must_use]
pub fn grasps(
    base: &image::RgbImage,
    candidates: &[Grasp],
    kept: &[usize],
    best: usize,
    view: &View,
) -> image::RgbImage {
    let mut img = base.clone();
    let rejected = (0..candidates.len()).filter(|k| !kept.contains(k));
    for k in rejected.take(DRAWN_CANDIDATES) {
        let g = &candidates[k];
        hand(
            &mut img,
            view,
            &g.world_from_hand,
            g.width,
            [150, 150, 150],
            1,
        );
    }
    for &k in kept.iter().filter(|&&k| k != best).take(DRAWN_CANDIDATES) {
        if let Some(g) = candidates.get(k) {
            hand(
                &mut img,
                view,
                &g.world_from_hand,
                g.width,
                [255, 220, 0],
                1,
            );
        }
    }
    if let Some(g) = candidates.get(best) {
        hand(
            &mut img,
            view,
            &g.world_from_hand,
            g.width,
            [255, 255, 255],
            2,
        );
    }
    img
}

/// Target hand poses, numbered by colour from the first (cyan) to the last (magenta), joined in
/// order by a line of their origins.
#[must_use]
pub fn poses(base: &image::RgbImage, poses: &[Isometry3<f64>], view: &View) -> image::RgbImage {
    let mut img = base.clone();
    let project = projector(view);
    let n = poses.len().max(2) - 1;
    let colour = |k: usize| {
        let t = k as f64 / n as f64;
        [
            (255.0 * t).round() as u8,
            (255.0 * (1.0 - t)).round() as u8,
            255,
        ]
    };
    for (k, w) in poses.windows(2).enumerate() {
        let a = project(&Point3::from(w[0].translation.vector));
        let b = project(&Point3::from(w[1].translation.vector));
        if let (Some(a), Some(b)) = (a, b) {
            draw_line(&mut img, a, b, colour(k), 1);
        }
    }
    for (k, p) in poses.iter().enumerate() {
        hand(&mut img, view, p, 0.08, colour(k), 2);
    }
    img
}

/// A polyline through world points (for example the hand along a trajectory).
#[must_use]
pub fn path(
    base: &image::RgbImage,
    points: &[Point3<f64>],
    view: &View,
    colour: [u8; 3],
) -> image::RgbImage {
    let mut img = base.clone();
    let project = projector(view);
    for w in points.windows(2) {
        if let (Some(a), Some(b)) = (project(&w[0]), project(&w[1])) {
            draw_line(&mut img, a, b, colour, 2);
        }
    }
    img
}
