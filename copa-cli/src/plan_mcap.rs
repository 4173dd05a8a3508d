//! `copa plan --mcap`: the scene, the arm at its start and goals, and the planned motion, as a
//! Foxglove MCAP (`foxglove.SceneUpdate` in the `json` encoding).
//!
//! Topics, all in the robot's base frame:
//! - `/plan/world`: every world object's shapes (boxes, spheres, cylinders, capsules; meshes as
//!   their edges);
//! - `/plan/start` and `/plan/goals`: the arm's fine collision spheres (the model the planner
//!   checks) at the start and at each goal, with held objects; links in contact are red;
//! - `/plan/arm`: the arm's coarse spheres and held objects at every trajectory sample, stamped
//!   with the sample's time from 0, so that Foxglove plays the motion;
//! - `/plan/hand_path`: the path of the chain's tip over the trajectory;
//! - `/plan/joints`: joint names, positions and velocities at every sample (for a Plot panel).

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::{Context, Result};
use copa_capture::foxglove::{
    Color, CubePrimitive, CylinderPrimitive, LinePrimitive, Pose, SceneEntity, SceneUpdate,
    SpherePrimitive, Time, Vector3,
};
use copa_capture::mcap_out::{FoxgloveWriteOptions, FoxgloveWriter};
use copa_plan::{Plan, PlanStatus, RobotCollision, Scene, ShapeSpec};
use nalgebra::{Isometry3, Point3};
use serde::Serialize;

/// The frame every entity is drawn in.
const FRAME: &str = "world";

const WORLD: Color = Color::rgba(0.55, 0.6, 0.7, 0.8);
const START: Color = Color::rgba(0.2, 0.8, 0.3, 0.35);
const GOAL: Color = Color::rgba(0.25, 0.5, 1.0, 0.35);
const ARM: Color = Color::rgba(1.0, 0.55, 0.1, 0.9);
const HELD: Color = Color::rgba(0.8, 0.3, 0.9, 0.9);
const CONTACT: Color = Color::rgba(1.0, 0.1, 0.1, 0.9);
const PATH: Color = Color::rgba(1.0, 0.9, 0.1, 1.0);

/// One trajectory sample on `/plan/joints`.
#[derive(Debug, Serialize, schemars::JsonSchema)]
struct JointSample<'a> {
    /// Time from the trajectory's start.
    timestamp: Time,
    /// Joint names.
    name: &'a [String],
    /// Positions (rad or m).
    position: &'a [f64],
    /// Velocities (rad/s or m/s).
    velocity: &'a [f64],
}

/// Which spheres of a link to draw.
#[derive(Clone, Copy)]
enum Spheres {
    Coarse,
    Fine,
}

/// An MCAP file opened for a plan (before planning, so that an unusable path stops the command
/// first).
pub(crate) struct PlanMcap(FoxgloveWriter);

impl PlanMcap {
    /// Creates the file.
    pub(crate) fn create(path: &Path) -> Result<PlanMcap> {
        let w = FoxgloveWriter::create(
            path,
            FoxgloveWriteOptions {
                world_frame: FRAME.into(),
                ..FoxgloveWriteOptions::default()
            },
        )?;
        Ok(PlanMcap(w))
    }

    /// Draws what the planner saw and did (see the module docs) and closes the file.
    pub(crate) fn write(
        self,
        scene: &Scene,
        robot: &RobotCollision,
        start: &[f64],
        goals: &[Vec<f64>],
        plan: &Plan,
    ) -> Result<()> {
        let mut w = self.0;
        draw(&mut w, scene, robot, start, goals, plan)?;
        w.finish()?;
        Ok(())
    }
}

fn draw(
    w: &mut FoxgloveWriter,
    scene: &Scene,
    robot: &RobotCollision,
    start: &[f64],
    goals: &[Vec<f64>],
    plan: &Plan,
) -> Result<()> {
    let scene_update = |entities| SceneUpdate {
        deletions: Vec::new(),
        entities,
    };
    let mut world = Vec::new();
    for o in &scene.objects {
        let mut e = SceneEntity::new(0, FRAME, &o.id);
        for (pose, shape) in &o.shapes {
            draw_shape(&mut e, pose, shape, WORLD);
        }
        world.push(e);
    }
    w.write_message(
        "/plan/world",
        "foxglove.SceneUpdate",
        0,
        &scene_update(world),
    )?;

    let (start_contacts, goal_contacts) = contact_names(&plan.report.status);
    let mut e = SceneEntity::new(0, FRAME, "start");
    draw_arm(
        &mut e,
        scene,
        robot,
        start,
        Spheres::Fine,
        START,
        &start_contacts,
    )?;
    w.write_message(
        "/plan/start",
        "foxglove.SceneUpdate",
        0,
        &scene_update(vec![e]),
    )?;
    let mut entities = Vec::new();
    for (g, q) in goals.iter().enumerate() {
        let mut e = SceneEntity::new(0, FRAME, &format!("goal_{g}"));
        let red = match &goal_contacts {
            Some((k, names)) if *k == g => names.clone(),
            _ => BTreeSet::new(),
        };
        draw_arm(&mut e, scene, robot, q, Spheres::Fine, GOAL, &red)?;
        entities.push(e);
    }
    w.write_message(
        "/plan/goals",
        "foxglove.SceneUpdate",
        0,
        &scene_update(entities),
    )?;

    if let Some(t) = &plan.trajectory {
        let tip = robot.chain().tip().to_owned();
        let mut hand = Vec::with_capacity(t.times.len());
        for ((&time, q), v) in t.times.iter().zip(&t.positions).zip(&t.velocities) {
            let ns = (time * 1e9).round() as u64;
            let mut e = SceneEntity::new(ns, FRAME, "arm");
            draw_arm(
                &mut e,
                scene,
                robot,
                q,
                Spheres::Coarse,
                ARM,
                &BTreeSet::new(),
            )?;
            w.write_message(
                "/plan/arm",
                "foxglove.SceneUpdate",
                ns,
                &scene_update(vec![e]),
            )?;
            w.write_message(
                "/plan/joints",
                "copa.JointSample",
                ns,
                &JointSample {
                    timestamp: Time::from_ns(ns),
                    name: &t.joint_names,
                    position: q,
                    velocity: v,
                },
            )?;
            hand.push(robot.frame_pose(&tip, q)?.translation.vector.into());
        }
        let mut e = SceneEntity::new(0, FRAME, "hand_path");
        e.lines.push(LinePrimitive {
            kind: 0,
            pose: Pose::default(),
            thickness: 3.0,
            scale_invariant: true,
            points: hand,
            color: PATH,
            colors: Vec::new(),
            indices: Vec::new(),
        });
        w.write_message(
            "/plan/hand_path",
            "foxglove.SceneUpdate",
            0,
            &scene_update(vec![e]),
        )?;
    }
    Ok(())
}

/// The names (links and objects) in contact at the start, and at the goal the status names.
fn contact_names(status: &PlanStatus) -> (BTreeSet<String>, Option<(usize, BTreeSet<String>)>) {
    let names = |contacts: &[copa_plan::Contact]| {
        contacts
            .iter()
            .flat_map(|c| [c.first.clone(), c.second.clone()])
            .collect::<BTreeSet<_>>()
    };
    match status {
        PlanStatus::StartInCollision { contacts } => (names(contacts), None),
        PlanStatus::GoalInCollision { goal, contacts } => {
            (BTreeSet::new(), Some((*goal, names(contacts))))
        }
        _ => (BTreeSet::new(), None),
    }
}

/// The arm's spheres at `q` and the objects it holds into `e`; links and held objects named in
/// `red` are drawn red.
fn draw_arm(
    e: &mut SceneEntity,
    scene: &Scene,
    robot: &RobotCollision,
    q: &[f64],
    which: Spheres,
    color: Color,
    red: &BTreeSet<String>,
) -> Result<()> {
    for (link, pose) in robot.link_poses(q)? {
        let Some(s) = robot.link_spheres(&link) else {
            continue;
        };
        let c = if red.contains(&link) { CONTACT } else { color };
        let spheres = match which {
            Spheres::Coarse => &s.coarse,
            Spheres::Fine => &s.spheres,
        };
        for sp in spheres {
            let at = pose * sp.center;
            e.spheres.push(SpherePrimitive {
                pose: Pose::from_isometry(&Isometry3::translation(at.x, at.y, at.z)),
                size: Vector3 {
                    x: 2.0 * sp.radius,
                    y: 2.0 * sp.radius,
                    z: 2.0 * sp.radius,
                },
                color: c,
            });
        }
    }
    for a in &scene.attached {
        let link_pose = robot
            .frame_pose(&a.link, q)
            .with_context(|| format!("attached object {}", a.id))?;
        let c = if red.contains(&a.id) { CONTACT } else { HELD };
        for (pose, shape) in &a.shapes {
            draw_shape(e, &(link_pose * pose), shape, c);
        }
    }
    Ok(())
}

/// One shape at `pose` into `e`: a mesh as its edges, a capsule as a cylinder and two spheres.
fn draw_shape(e: &mut SceneEntity, pose: &Isometry3<f64>, shape: &ShapeSpec, color: Color) {
    let along_z = |d: f64| Pose::from_isometry(&(pose * Isometry3::translation(0.0, 0.0, d)));
    let ball = |at: Pose, r: f64| SpherePrimitive {
        pose: at,
        size: Vector3 {
            x: 2.0 * r,
            y: 2.0 * r,
            z: 2.0 * r,
        },
        color,
    };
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
        ShapeSpec::Sphere { radius } => e.spheres.push(ball(along_z(0.0), *radius)),
        ShapeSpec::Cylinder {
            radius,
            half_height,
        } => e.cylinders.push(cylinder(*radius, *half_height)),
        ShapeSpec::Capsule {
            radius,
            half_height,
        } => {
            e.cylinders.push(cylinder(*radius, *half_height));
            e.spheres.push(ball(along_z(*half_height), *radius));
            e.spheres.push(ball(along_z(-*half_height), *radius));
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
