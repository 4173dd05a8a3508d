//! `copa plan --mcap`: the scene, the arm at its start and goals, and the planned motion, as a
//! Foxglove MCAP (`foxglove.SceneUpdate` in the `json` encoding).
//!
//! Topics, all in the robot's base frame:
//! - `/plan/world`: every world object's shapes (boxes, spheres, cylinders, capsules; meshes as
//!   their edges);
//! - `/plan/start` and `/plan/goals`: the arm's fine collision spheres (the model the planner
//!   checks) at the start and at each goal, with held objects; links in contact are red;
//! - `/plan/arm` and `/plan/joints`: the motion ([`copa::arm_scene::write_motion`]), stamped
//!   with each sample's time from 0, so that Foxglove plays it;
//! - `/plan/hand_path`: the path of the chain's tip over the trajectory.

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::Result;
use copa::arm_scene::{Motion, Spheres, draw_arm, draw_shape, write_motion};
use copa_capture::foxglove::{Color, LinePrimitive, Pose, SceneEntity, SceneUpdate};
use copa_capture::mcap_out::{FoxgloveWriteOptions, FoxgloveWriter};
use copa_plan::{Plan, PlanStatus, RobotCollision, Scene};

/// The frame every entity is drawn in.
const FRAME: &str = "world";

const WORLD: Color = Color::rgba(0.55, 0.6, 0.7, 0.8);
const START: Color = Color::rgba(0.2, 0.8, 0.3, 0.35);
const GOAL: Color = Color::rgba(0.25, 0.5, 1.0, 0.35);
const PATH: Color = Color::rgba(1.0, 0.9, 0.1, 1.0);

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
        mut self,
        scene: &Scene,
        robot: &RobotCollision,
        start: &[f64],
        goals: &[Vec<f64>],
        plan: &Plan,
    ) -> Result<()> {
        let w = &mut self.0;
        let scene_topic = |w: &mut FoxgloveWriter, topic: &str, entities| {
            w.write_message(topic, "foxglove.SceneUpdate", 0, &update(entities))
        };
        let mut world = Vec::new();
        for o in &scene.objects {
            let mut e = SceneEntity::new(0, FRAME, &o.id);
            for (pose, shape) in &o.shapes {
                draw_shape(&mut e, pose, shape, WORLD);
            }
            world.push(e);
        }
        scene_topic(w, "/plan/world", world)?;

        let (start_red, goal_red) = contact_names(&plan.report.status);
        let held = &scene.attached;
        let mut e = SceneEntity::new(0, FRAME, "start");
        draw_arm(&mut e, robot, start, Spheres::Fine, START, &start_red, held)?;
        scene_topic(w, "/plan/start", vec![e])?;
        let mut entities = Vec::new();
        for (g, q) in goals.iter().enumerate() {
            let mut e = SceneEntity::new(0, FRAME, &format!("goal_{g}"));
            let red = match &goal_red {
                Some((k, names)) if *k == g => names.clone(),
                _ => BTreeSet::new(),
            };
            draw_arm(&mut e, robot, q, Spheres::Fine, GOAL, &red, held)?;
            entities.push(e);
        }
        scene_topic(w, "/plan/goals", entities)?;

        if let Some(t) = &plan.trajectory {
            let motion = Motion {
                joint_names: &t.joint_names,
                times: &t.times,
                positions: &t.positions,
                velocities: &t.velocities,
            };
            write_motion(w, FRAME, 0, robot, held, motion)?;
            let tip = robot.chain().tip();
            let hand = t
                .positions
                .iter()
                .map(|q| Ok(robot.frame_pose(tip, q)?.translation.vector.into()))
                .collect::<Result<Vec<_>>>()?;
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
            scene_topic(w, "/plan/hand_path", vec![e])?;
        }
        self.0.finish()?;
        Ok(())
    }
}

fn update(entities: Vec<SceneEntity>) -> SceneUpdate {
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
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
