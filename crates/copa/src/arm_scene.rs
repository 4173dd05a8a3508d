//! The arm and planning scenes as Foxglove scene entities, for the MCAP files of `copa run`
//! (`plan.mcap`) and `copa plan --mcap`.
//!
//! The arm is drawn as the spheres the planner checks: the fine ones (within a few millimetres of
//! Franka's meshes) for single states, the coarse ones for every sample of a motion.

use std::collections::BTreeSet;

use copa_capture::foxglove::{
    Color, CubePrimitive, CylinderPrimitive, LinePrimitive, Pose, SceneEntity, SceneUpdate,
    SpherePrimitive, Time, Vector3,
};
use copa_capture::mcap_out::FoxgloveWriter;
use copa_plan::{AttachedObject, RobotCollision, ShapeSpec};
use nalgebra::{Isometry3, Point3};
use serde::Serialize;

use crate::{PipelineError, Stage};

/// The arm's colour over a motion.
pub const ARM: Color = Color::rgba(1.0, 0.55, 0.1, 0.9);
/// The colour of objects the hand holds.
pub const HELD: Color = Color::rgba(0.8, 0.3, 0.9, 0.9);
/// The colour of links and objects in contact.
pub const CONTACT: Color = Color::rgba(1.0, 0.1, 0.1, 0.9);

/// Which of a link's fitted spheres to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spheres {
    /// The coarse spheres (a few per link).
    Coarse,
    /// The fine spheres (hundreds per link).
    Fine,
}

/// One sample of a motion on `/plan/joints`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
struct JointSample<'a> {
    /// The sample's time.
    timestamp: Time,
    /// Joint names.
    name: &'a [String],
    /// Positions (rad or m).
    position: &'a [f64],
    /// Velocities (rad/s or m/s).
    velocity: &'a [f64],
}

/// A motion to draw: joint names and, per sample, its time from the start (seconds), positions
/// and velocities.
#[derive(Debug, Clone, Copy)]
pub struct Motion<'a> {
    /// Joint names (the chain's).
    pub joint_names: &'a [String],
    /// Sample times from 0.
    pub times: &'a [f64],
    /// Positions per sample.
    pub positions: &'a [Vec<f64>],
    /// Velocities per sample.
    pub velocities: &'a [Vec<f64>],
}

fn output(e: impl std::fmt::Display) -> PipelineError {
    PipelineError::component(Stage::Output, e)
}

/// The arm's spheres at chain configuration `q` and the objects it `held` into `e`; links and
/// held objects named in `red` are drawn in [`CONTACT`].
///
/// # Errors
/// [`PipelineError::Component`] (stage output) for a configuration of the wrong length or a held
/// object on a link the robot does not carry.
pub fn draw_arm(
    e: &mut SceneEntity,
    robot: &RobotCollision,
    q: &[f64],
    which: Spheres,
    color: Color,
    red: &BTreeSet<String>,
    held: &[AttachedObject],
) -> Result<(), PipelineError> {
    for (link, pose) in robot.link_poses(q).map_err(output)? {
        let Some(s) = robot.link_spheres(&link) else {
            continue;
        };
        let c = if red.contains(&link) { CONTACT } else { color };
        let spheres = match which {
            Spheres::Coarse => &s.coarse,
            Spheres::Fine => &s.spheres,
        };
        for sp in spheres {
            e.spheres
                .push(ball(&at_point(pose * sp.center), sp.radius, c));
        }
    }
    for a in held {
        let link_pose = robot
            .frame_pose(&a.link, q)
            .map_err(|err| output(format!("held object {}: {err}", a.id)))?;
        let c = if red.contains(&a.id) { CONTACT } else { HELD };
        for (pose, shape) in &a.shapes {
            draw_shape(e, &(link_pose * pose), shape, c);
        }
    }
    Ok(())
}

/// A sphere primitive of radius `r` at `pose`.
fn ball(pose: &Isometry3<f64>, r: f64, color: Color) -> SpherePrimitive {
    SpherePrimitive {
        pose: Pose::from_isometry(pose),
        size: Vector3 {
            x: 2.0 * r,
            y: 2.0 * r,
            z: 2.0 * r,
        },
        color,
    }
}

/// The translation to `p`.
fn at_point(p: Point3<f64>) -> Isometry3<f64> {
    Isometry3::translation(p.x, p.y, p.z)
}

/// One shape at `pose` into `e`: a box, sphere or cylinder as itself, a capsule as a cylinder and
/// two spheres, a mesh as its edges.
pub fn draw_shape(e: &mut SceneEntity, pose: &Isometry3<f64>, shape: &ShapeSpec, color: Color) {
    let along_z = |d: f64| pose * Isometry3::translation(0.0, 0.0, d);
    let cylinder = |r: f64, half: f64| CylinderPrimitive {
        pose: Pose::from_isometry(pose),
        size: Vector3 {
            x: 2.0 * r,
            y: 2.0 * r,
            z: 2.0 * half,
        },
        bottom_scale: 1.0,
        top_scale: 1.0,
        color,
    };
    match shape {
        ShapeSpec::Box { half_extents: h } => e.cubes.push(CubePrimitive {
            pose: Pose::from_isometry(pose),
            size: (2.0 * h).into(),
            color,
        }),
        ShapeSpec::Sphere { radius } => e.spheres.push(ball(pose, *radius, color)),
        ShapeSpec::Cylinder {
            radius,
            half_height,
        } => e.cylinders.push(cylinder(*radius, *half_height)),
        ShapeSpec::Capsule {
            radius,
            half_height,
        } => {
            e.cylinders.push(cylinder(*radius, *half_height));
            e.spheres.push(ball(&along_z(*half_height), *radius, color));
            e.spheres
                .push(ball(&along_z(-*half_height), *radius, color));
        }
        ShapeSpec::TriMesh {
            vertices,
            triangles,
        } => {
            let at = |i: u32| -> Option<Vector3> {
                let p: Point3<f64> = pose * vertices.get(i as usize)?;
                Some(p.coords.into())
            };
            let mut points = Vec::with_capacity(triangles.len() * 6);
            for t in triangles {
                for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                    // A loaded scene has no index past its vertices; one built by hand may.
                    if let (Some(a), Some(b)) = (at(a), at(b)) {
                        points.push(a);
                        points.push(b);
                    }
                }
            }
            e.lines.push(LinePrimitive {
                kind: 2,
                pose: Pose::default(),
                thickness: 1.0,
                scale_invariant: true,
                points,
                color,
                colors: Vec::new(),
                indices: Vec::new(),
            });
        }
        _ => {}
    }
}

/// Writes a motion: at every sample (stamped `stamp_ns` plus its time), the arm's coarse spheres
/// and the objects it holds on `/plan/arm` (entity `arm`, replaced by the next sample) and the
/// joints on `/plan/joints` (names, positions, velocities).
///
/// # Errors
/// [`PipelineError::Component`] (stage output) when the file cannot be written or a sample does
/// not fit the robot.
pub fn write_motion(
    w: &mut FoxgloveWriter,
    frame: &str,
    stamp_ns: u64,
    robot: &RobotCollision,
    held: &[AttachedObject],
    motion: Motion<'_>,
) -> Result<(), PipelineError> {
    let none = BTreeSet::new();
    for ((&t, q), v) in motion
        .times
        .iter()
        .zip(motion.positions)
        .zip(motion.velocities)
    {
        let ns = stamp_ns.saturating_add((t.max(0.0) * 1e9).round() as u64);
        let mut e = SceneEntity::new(ns, frame, "arm");
        draw_arm(&mut e, robot, q, Spheres::Coarse, ARM, &none, held)?;
        let update = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![e],
        };
        w.write_message("/plan/arm", "foxglove.SceneUpdate", ns, &update)
            .map_err(output)?;
        let sample = JointSample {
            timestamp: Time::from_ns(ns),
            name: motion.joint_names,
            position: q,
            velocity: v,
        };
        w.write_message("/plan/joints", "copa.JointSample", ns, &sample)
            .map_err(output)?;
    }
    Ok(())
}
