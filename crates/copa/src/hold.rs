//! Where the grasped object really sits in the hand.
//!
//! The motion module assumes a rigid grasp: the object stays where the grasp's view saw it,
//! relative to the hand. Real objects turn between the fingers as they close and sag as they are
//! lifted, by a centimetre or a few degrees, which a tool's tip or a stem's end turns into
//! centimetres at the target. [`measure_hold`] registers the object's points from the grasp's
//! view (O0) to a view taken with the object in the hand (O1), starting from the rigid-grasp
//! guess, and reports how the object moved in the hand frame. [`MotionOutcome::held_moved`] and
//! [`GraspOutcome::held_moved`] then correct the motion and the held object the planner attaches.
//!
//! [`MotionOutcome::held_moved`]: crate::motion::MotionOutcome::held_moved

use copa_geom::cloud::{is_finite, voxel_downsample};
use copa_geom::register::{IcpSettings, IcpTarget, Registration, icp_to};
use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{PipelineError, Stage};
use crate::grasping::GraspOutcome;
use crate::view::View;

/// Settings of [`measure_hold`].
#[derive(Debug, Clone, PartialEq)]
pub struct HoldSettings {
    /// Voxel edge both clouds are thinned to (metres).
    pub voxel: f64,
    /// Margin around the object's predicted box in which the after-grasp view's points are
    /// taken (metres).
    pub margin: f64,
    /// Points at most this high above the table are left out of both clouds (metres): the
    /// table itself, and what the object stood on.
    pub above_table: f64,
    /// A measured move in the hand larger than this is not trusted (metres).
    pub max_shift: f64,
    /// A measured turn in the hand larger than this is not trusted (radians). A kettle held by a
    /// tab at its rim can really turn by 30 degrees and more as it is lifted.
    pub max_turn: f64,
    /// The fewest of the object's points the registration must pair at the end.
    pub min_fraction: f64,
    /// The largest root mean square distance of the final pairs that is trusted (metres): a
    /// registration caught in a wrong fit leaves a larger one than a depth sensor's noise.
    pub max_rms: f64,
    /// Points each cloud needs at least.
    pub min_points: usize,
    /// Turns (degrees) of the extra starting guesses, each tried either way about the closing
    /// axis and about the approach.
    pub start_turns: Vec<f64>,
    /// The registration.
    pub icp: IcpSettings,
}

impl Default for HoldSettings {
    fn default() -> Self {
        HoldSettings {
            voxel: 0.0025,
            margin: 0.05,
            above_table: 0.008,
            max_shift: 0.05,
            max_turn: 40f64.to_radians(),
            min_fraction: 0.25,
            max_rms: 0.0012,
            min_points: 30,
            start_turns: vec![12.0, 24.0],
            icp: IcpSettings::default(),
        }
    }
}

/// How the grasped object moved in the hand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hold {
    /// The move in the hand frame: `hand_from_object_measured = in_hand *
    /// hand_from_object_assumed`, the identity for a rigid grasp.
    pub in_hand: Isometry3<f64>,
    /// The registration behind it (`transform` maps the grasp view's points to the after view's).
    pub registration: Registration,
    /// The object's points from the grasp's view (thinned).
    pub source_points: usize,
    /// The after view's points around the object (thinned).
    pub target_points: usize,
    /// How far the object's centre moved in the world between the two views (metres). A part
    /// that is fixed or mounted (a drawer's handle before the pull) stays where it was: it is
    /// held, but not carried, and there is no hold to correct.
    pub object_moved: f64,
}

impl Hold {
    /// How far the object moved in the hand (metres).
    #[must_use]
    pub fn shift(&self) -> f64 {
        self.in_hand.translation.vector.norm()
    }

    /// How far the object turned in the hand (radians).
    #[must_use]
    pub fn turn(&self) -> f64 {
        self.in_hand.rotation.angle()
    }
}

/// Measures how the object `grasp` holds sits in the hand, from `after`, a view taken with the
/// hand at `world_from_hand` (its TCP pose) and the object in it.
///
/// The grasp's view's points of the object (`grasp.object_mask`, above the table) are moved as a
/// rigid grasp would move them and registered to the points `after` sees around them (its own
/// and its other cameras', the robot's pixels left out).
///
/// # Errors
/// [`PipelineError::Component`] (stage `modelling`) when either view has too few points of the
/// object, when the registration fails, or when its answer is not trusted: it pairs too few of
/// the object's points or moves the object further than [`HoldSettings::max_shift`] or
/// [`HoldSettings::max_turn`] in the hand.
pub fn measure_hold(
    grasp_view: &View,
    grasp: &GraspOutcome,
    after: &View,
    world_from_hand: &Isometry3<f64>,
    settings: &HoldSettings,
) -> Result<Hold, PipelineError> {
    let fail = |message: String| PipelineError::component(Stage::Modelling, message);
    let (table_point, up) = crate::execute::table_frame(grasp);
    let above = |p: &Point3<f64>| (p - table_point).dot(&up) > settings.above_table;
    let w = grasp_view.cloud.width();
    let source: Vec<Point3<f64>> = grasp_view
        .cloud
        .points()
        .iter()
        .enumerate()
        .filter(|(i, p)| is_finite(p) && grasp.object_mask.get(i % w, i / w) && above(p))
        .map(|(_, p)| *p)
        .collect();
    // Thinned to the voxel, with enough left (`what` and `view` for the error).
    let thinned = |points: &[Point3<f64>], what: &str, view: &str| {
        let out = voxel_downsample(points, settings.voxel).map_err(|e| fail(e.to_string()))?;
        if out.len() < settings.min_points {
            return Err(fail(format!(
                "held object: {} {what} in view '{view}', {} needed",
                out.len(),
                settings.min_points
            )));
        }
        Ok(out)
    };
    let source = thinned(&source, "of its points", &grasp_view.name)?;
    // The rigid grasp's guess: the object moved with the hand.
    let guess = world_from_hand * grasp.grasp.world_from_hand.inverse();
    let (lo, hi) = bounds(source.iter().map(|p| guess * p), settings.margin);
    let inside = |p: &Point3<f64>| {
        (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]) && is_finite(p) && above(p)
    };
    let mut target = Vec::new();
    for view in std::iter::once(after).chain(&after.others) {
        let w = view.cloud.width();
        target.extend(
            view.cloud
                .points()
                .iter()
                .enumerate()
                .filter(|(i, p)| {
                    inside(p) && !view.robot.as_ref().is_some_and(|m| m.get(i % w, i / w))
                })
                .map(|(_, p)| *p),
        );
    }
    let target = thinned(&target, "points around it", &after.name)?;
    let prepared =
        IcpTarget::new(&target, &settings.icp).map_err(|e| fail(format!("held object: {e}")))?;
    // An object turns in the hand about the pads' axis (it sags) or about the approach (the
    // fingers square it up), by up to some 20 degrees: a guess that far off pairs only the points
    // near the fingers. The registration starts from the rigid guess and from guesses turned
    // about those two axes through the TCP, and keeps the fit that pairs the most points.
    let mut best: Option<Registration> = None;
    let mut first_error = None;
    for (axis, angle) in starts(settings) {
        let turn = Isometry3::rotation(axis * angle.to_radians());
        let start = world_from_hand * turn * grasp.grasp.world_from_hand.inverse();
        match icp_to(&source, &prepared, &start, &settings.icp) {
            Ok(r) => {
                let better = best.as_ref().is_none_or(|b| {
                    r.inliers > b.inliers || (r.inliers == b.inliers && r.rms < b.rms)
                });
                if better {
                    best = Some(r);
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    let registration = match (best, first_error) {
        (Some(r), _) => r,
        (None, Some(e)) => return Err(fail(format!("held object: {e}"))),
        (None, None) => return Err(fail("held object: no registration ran".to_owned())),
    };
    let in_hand = world_from_hand.inverse() * registration.transform * grasp.grasp.world_from_hand;
    let centre =
        Point3::from(source.iter().map(|p| p.coords).sum::<Vector3<f64>>() / source.len() as f64);
    let hold = Hold {
        in_hand,
        registration,
        source_points: source.len(),
        target_points: target.len(),
        object_moved: (registration.transform * centre - centre).norm(),
    };
    if registration.inlier_fraction < settings.min_fraction {
        return Err(fail(format!(
            "held object: the registration pairs {:.0}% of its points, {:.0}% needed",
            100.0 * registration.inlier_fraction,
            100.0 * settings.min_fraction
        )));
    }
    if registration.rms > settings.max_rms {
        return Err(fail(format!(
            "held object: the registration leaves {:.2} mm between the views, more than {:.2} mm \
             is not trusted",
            1e3 * registration.rms,
            1e3 * settings.max_rms
        )));
    }
    if hold.shift() > settings.max_shift || hold.turn() > settings.max_turn {
        return Err(fail(format!(
            "held object: measured {:.1} cm and {:.1} deg from the grasp's pose in the hand, \
             more than {:.1} cm or {:.1} deg is not trusted",
            100.0 * hold.shift(),
            hold.turn().to_degrees(),
            100.0 * settings.max_shift,
            settings.max_turn.to_degrees()
        )));
    }
    Ok(hold)
}

/// The registration's starting turns in the hand frame: none, then each of
/// [`HoldSettings::start_turns`] (degrees) either way about the closing axis (y) and the
/// approach (z).
fn starts(settings: &HoldSettings) -> Vec<(Vector3<f64>, f64)> {
    let mut out = vec![(Vector3::z(), 0.0)];
    for axis in [Vector3::y(), Vector3::z()] {
        for &a in &settings.start_turns {
            out.push((axis, a));
            out.push((axis, -a));
        }
    }
    out
}

/// The axis-aligned box of `points`, grown by `margin`.
fn bounds(points: impl Iterator<Item = Point3<f64>>, margin: f64) -> (Vector3<f64>, Vector3<f64>) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in points {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    (lo.add_scalar(-margin), hi.add_scalar(margin))
}
