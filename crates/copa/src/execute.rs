//! From target poses to one checked joint trajectory: a collision world built from the view
//! (the table plane as a slab, everything above it as voxels), IK for each pose (the collision-free
//! solution nearest the previous configuration), RRT-Connect between consecutive configurations
//! (with the grasped object attached to the hand after the grasp), shortcutting, time
//! parameterisation, and the planner's final check of every segment at 1/64 rad.
//!
//! The grasped object stays in the world until the hand closes on it (the hand and fingers may
//! touch it); from then on it is a box attached to the hand, fitted to its points in the hand
//! frame, and its voxels leave the world. The motion to P1 keeps the held object clear of
//! everything; the follow-up actions after P1 (strike down, push, pour) are contact motions, so
//! there the held object may touch the scene voxels (never the table, never the arm).
//!
//! When a post-grasp pose cannot be reached, the constraints' own freedom is used: the
//! alternatives of [`MotionOutcome::alternatives`](crate::MotionOutcome::alternatives) (the same
//! constraints met with the motion turned about the vertical) are tried, nearest turn first.

use std::time::Instant;

use copa_constraints::{Gripper, PoseStep};
use copa_plan::{
    AttachedObject, Checker, Plan as SegmentPlan, PlanStatus, PlannerSettings, RobotCollision,
    ShapeSpec, Trajectory, World,
};
use copa_robot::{Chain, IkMode, IkSettings, IkSolver};
use nalgebra::{Isometry3, Point3, Vector3};

use copa_geom::mask::Mask;

use crate::error::{PipelineError, Stage};
use crate::grasping::GraspOutcome;
use crate::run::Run;
use crate::view::View;

/// Settings of the execution planning.
#[derive(Debug, Clone)]
pub struct ExecutionSettings {
    /// The planner (seed, range, budgets, trajectory rate and scaling).
    pub planner: PlannerSettings,
    /// Inverse kinematics (tolerances, tries, time budget). The first solution found from the
    /// previous configuration is taken when it is collision-free; otherwise the whole budget is
    /// spent collecting distinct solutions and the nearest free one is taken.
    pub ik: IkSettings,
    /// Side of the voxels the view's points become, metres.
    pub voxel_size: f64,
    /// Points less than this above the table plane are the table's, metres.
    pub table_margin: f64,
    /// Pixels the grasped object's mask is dilated by before its points are taken out.
    pub object_dilation: usize,
    /// The link the hand frame (TCP) belongs to.
    pub tcp_link: String,
    /// The configuration the arm starts from when the capture has no joint state.
    pub start: Vec<f64>,
    /// The follow-up actions (P2 on) move the hand in a straight line, turning evenly, where IK
    /// can follow the line; otherwise their segments are planned like the others.
    pub straight_actions: bool,
}

impl Default for ExecutionSettings {
    fn default() -> Self {
        ExecutionSettings {
            planner: PlannerSettings::default(),
            ik: IkSettings {
                mode: IkMode::FirstFound,
                max_tries: 200,
                ..IkSettings::default()
            },
            voxel_size: 0.01,
            table_margin: 0.01,
            object_dilation: 5,
            straight_actions: true,
            tcp_link: "panda_hand_tcp".into(),
            // The SRDF's "ready" state.
            start: vec![0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
        }
    }
}

/// One planned motion between two named configurations.
#[derive(Debug, Clone)]
pub struct Motion {
    /// The pose the motion ends at (`pre-grasp`, `grasp`, `P1`, ...).
    pub to: String,
    /// Whether the grasped object rides in the hand.
    pub holding: bool,
    /// The planner's output (report, simplified path, trajectory).
    pub plan: SegmentPlan,
}

/// The execution plan: a configuration per pose and the motions joining them.
#[derive(Debug, Clone)]
pub struct Execution {
    /// Joint names of the planned chain.
    pub joint_names: Vec<String>,
    /// The start configuration.
    pub start: Vec<f64>,
    /// `(pose name, configuration, gripper after it)` in order.
    pub configurations: Vec<(String, Vec<f64>, Gripper)>,
    /// The motions, one per pose.
    pub motions: Vec<Motion>,
    /// All motions joined into one trajectory (times continue from one motion to the next).
    pub trajectory: Trajectory,
    /// The hand (TCP) position at each trajectory sample, for drawing.
    pub hand_path: Vec<Point3<f64>>,
    /// P1..PN as executed: the solved sequence, or the alternative that was reachable.
    pub steps: Vec<PoseStep>,
    /// Which of [`MotionOutcome::alternatives`](crate::MotionOutcome::alternatives) was used
    /// (`None`: the poses as solved).
    pub alternative: Option<usize>,
    /// IK time in total.
    pub ik_seconds: f64,
    /// Planning time in total (search, shortcutting, timing, final check).
    pub plan_seconds: f64,
    /// Which of the grasp's candidates was executed, when the execution planned the grasp
    /// (`None`: it started after the grasp).
    pub grasp_candidate: Option<usize>,
    /// The grasp outcome with that candidate as the grasp (its pre-grasp and lift), when it was
    /// planned here: the grasp the motion module and the post-grasp planning must use.
    pub grasp: Option<Box<GraspOutcome>>,
}

pub(crate) fn component(stage: Stage, e: impl std::fmt::Display) -> PipelineError {
    PipelineError::component(stage, e)
}

/// The collision world of a view: the table slab, the voxels above it (`scene`) and, when
/// `with_object`, the grasped object's voxels as their own object (`object`; its mask dilated).
/// Returns the world and the grasped object's points.
fn world_of(
    view: &View,
    others: &[View],
    run: &Run,
    settings: &ExecutionSettings,
    with_object: bool,
) -> Result<(World, Vec<Point3<f64>>), PipelineError> {
    world_filtered(
        view,
        others,
        &run.grasp,
        Some(&run.grasp.object_mask),
        settings,
        with_object,
        &|_| false,
    )
}

/// The table point under the grasp (on the fitted plane) and the table's up direction.
pub(crate) fn table_frame(grasp: &GraspOutcome) -> (Point3<f64>, Vector3<f64>) {
    let up = grasp.up();
    let table_point = match &grasp.table {
        Some(t) => {
            let c = grasp.grasp.centre();
            c - t.plane.normal.into_inner() * t.plane.signed_distance(&c)
        }
        None => Point3::origin(),
    };
    (table_point, up)
}

/// Whether world point `p` projects into `silhouette` in `view` at or behind (no nearer than
/// [`OBJECT_DEPTH_TOLERANCE`] in front of) the surface `view` sees at that pixel; a pixel
/// without depth counts as behind.
fn behind_silhouette(view: &View, silhouette: &Mask, p: &Point3<f64>) -> bool {
    let camera_from_world = view.world_from_camera.inverse();
    let c = camera_from_world * p;
    if c.z <= 0.0 {
        return false;
    }
    let Some(px) = view.camera.project(&c) else {
        return false;
    };
    let (u, v) = (px.x.round(), px.y.round());
    let (w, h) = (view.cloud.width(), view.cloud.height());
    if !(u >= 0.0 && v >= 0.0 && (u as usize) < w && (v as usize) < h) {
        return false;
    }
    let (u, v) = (u as usize, v as usize);
    if !silhouette.get(u, v) {
        return false;
    }
    let seen = view.cloud.points()[v * w + u];
    !copa_geom::cloud::is_finite(&seen)
        || c.z >= (camera_from_world * seen).z - OBJECT_DEPTH_TOLERANCE
}

/// How far in front of the surface the first camera sees a point of another camera may lie
/// and still be the grasped object's, metres.
const OBJECT_DEPTH_TOLERANCE: f64 = 0.01;

/// [`world_of`] with the grasped object's pixels given by `object_mask` (`None`: the view shows
/// no pixel of the grasped object where the grasp saw it) and every point for which `ignore`
/// holds left out (the robot itself, the object in the hand).
pub(crate) fn world_filtered(
    view: &View,
    others: &[View],
    grasp: &GraspOutcome,
    object_mask: Option<&Mask>,
    settings: &ExecutionSettings,
    with_object: bool,
    ignore: &dyn Fn(&Point3<f64>) -> bool,
) -> Result<(World, Vec<Point3<f64>>), PipelineError> {
    let (table_point, up) = table_frame(grasp);
    let height = |p: &Point3<f64>| (p - table_point).dot(&up);
    let object = object_mask.map(|m| m.dilate(settings.object_dilation));
    let w = view.cloud.width();
    let mut scene = Vec::new();
    let mut near_object = Vec::new();
    let mut held = Vec::new();
    for (i, p) in view.cloud.points().iter().enumerate() {
        if !copa_geom::cloud::is_finite(p) || height(p) < settings.table_margin || ignore(p) {
            continue;
        }
        if let (Some(object), Some(mask)) = (&object, object_mask)
            && object.get(i % w, i / w)
        {
            if mask.get(i % w, i / w) {
                held.push(*p);
            }
            near_object.push(*p);
            continue;
        }
        scene.push(*p);
    }
    // Other cameras add what the first one cannot see; their points near the grasped object
    // (within a voxel of its points) are the object's.
    let cell = |p: &Point3<f64>| {
        [
            (p.x / settings.voxel_size).floor() as i64,
            (p.y / settings.voxel_size).floor() as i64,
            (p.z / settings.voxel_size).floor() as i64,
        ]
    };
    let mut held_cells = std::collections::HashSet::new();
    let base: std::collections::HashSet<[i64; 3]> = if others.is_empty() {
        std::collections::HashSet::new()
    } else {
        held.iter().map(cell).collect()
    };
    for [x, y, z] in base {
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    held_cells.insert([x + dx, y + dy, z + dz]);
                }
            }
        }
    }
    // Their points that fall inside the grasped object's (dilated) silhouette in this view,
    // at or behind the surface this view sees there, are the object's far side (or hidden
    // behind it, where this view alone would have seen nothing either).
    let behind_object = |p: &Point3<f64>| {
        object
            .as_ref()
            .is_some_and(|m| behind_silhouette(view, m, p))
    };
    for other in others {
        for p in other.cloud.points() {
            if !copa_geom::cloud::is_finite(p) || height(p) < settings.table_margin || ignore(p) {
                continue;
            }
            if held_cells.contains(&cell(p)) || behind_object(p) {
                near_object.push(*p);
            } else {
                scene.push(*p);
            }
        }
    }
    let mut world = World::new();
    // The table: a 5 cm slab whose top lies 5 mm under the fitted plane, under the whole view.
    let centre = table_point - up * 0.03;
    let rotation = nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &up)
        .unwrap_or_else(nalgebra::UnitQuaternion::identity);
    world
        .add_box(
            "table",
            &Isometry3::from_parts(centre.coords.into(), rotation),
            Vector3::new(1.5, 1.5, 0.025),
        )
        .map_err(|e| component(Stage::Planning, e))?;
    world
        .add_point_cloud("scene", &scene, settings.voxel_size)
        .map_err(|e| component(Stage::Planning, e))?;
    if with_object {
        world
            .add_point_cloud("object", &near_object, settings.voxel_size)
            .map_err(|e| component(Stage::Planning, e))?;
    }
    Ok((world, held))
}

/// Side of the cells the held object's points are grouped into, in the hand frame, metres.
const HELD_CELL: f64 = 0.02;
/// Padding of each held cell's box, metres.
const HELD_PADDING: f64 = 0.005;

/// The grasped object attached to the hand: its points in the hand frame grouped into cells of
/// [`HELD_CELL`], each cell a box around its points padded by [`HELD_PADDING`]. One box around
/// every point would be axis-aligned in the hand frame: for a tilted hand it would reach far
/// beyond the object (into the table, into neighbours). Each box is then clipped at the table:
/// at the grasp its lowest corner is raised to the plane (`floor`: a point on the table and its
/// upward unit normal), so the object resting on the table does not start in collision with it.
pub(crate) fn attached_box(
    held: &[Point3<f64>],
    world_from_hand: &Isometry3<f64>,
    link_from_tcp: &Isometry3<f64>,
    floor: &(Point3<f64>, Vector3<f64>),
) -> Option<AttachedObject> {
    let hand_from_world = world_from_hand.inverse();
    let mut cells: std::collections::BTreeMap<[i64; 3], (Vector3<f64>, Vector3<f64>)> =
        std::collections::BTreeMap::new();
    for p in held {
        let l = (hand_from_world * p).coords;
        let key = [
            (l.x / HELD_CELL).floor() as i64,
            (l.y / HELD_CELL).floor() as i64,
            (l.z / HELD_CELL).floor() as i64,
        ];
        let e = cells.entry(key).or_insert((l, l));
        e.0 = e.0.inf(&l);
        e.1 = e.1.sup(&l);
    }
    if cells.is_empty() {
        return None;
    }
    let up = hand_from_world.rotation * floor.1;
    let table = (hand_from_world * floor.0).coords;
    let shapes = cells
        .values()
        .map(|(lo, hi)| {
            let (centre, half) = clip_at_floor(
                (hi + lo) / 2.0,
                (hi - lo) / 2.0 + Vector3::repeat(HELD_PADDING),
                &up,
                &table,
            );
            (
                link_from_tcp * Isometry3::translation(centre.x, centre.y, centre.z),
                ShapeSpec::Box { half_extents: half },
            )
        })
        .collect();
    Some(AttachedObject {
        id: "grasped".into(),
        link: "panda_hand".into(),
        shapes,
        touch_links: vec![
            "panda_hand".into(),
            "panda_leftfinger".into(),
            "panda_rightfinger".into(),
        ],
    })
}

/// A box (`centre`, `half` extents, axis-aligned in its frame) shrunk along the axis nearest
/// `up` so that its lowest corner is no lower than the plane through `table` with normal `up`
/// (all in the box's frame). The face away from the table stays; a box entirely below keeps a
/// millimetre of thickness.
fn clip_at_floor(
    mut centre: Vector3<f64>,
    mut half: Vector3<f64>,
    up: &Vector3<f64>,
    table: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let lowest = (centre - table).dot(up) - half.dot(&up.abs());
    if lowest >= 0.0 {
        return (centre, half);
    }
    let k = up.iamax();
    let a = up[k].abs();
    if a < 1e-9 {
        return (centre, half);
    }
    let shrink = (-lowest / (2.0 * a)).min(half[k] - 0.0005).max(0.0);
    half[k] -= shrink;
    centre[k] += shrink * up[k].signum();
    (centre, half)
}

/// Plans the arm's motion through every pose of `run` (see the [module docs](self)).
///
/// `view` is the camera the grasp was chosen in; `others` are further cameras of the same moment,
/// whose points join the collision world. `start` is the arm's current configuration (the
/// capture's joint state); `None` uses [`ExecutionSettings::start`].
///
/// When the grasp cannot be reached or joined, the other candidates inside the part are tried
/// in score order as [`plan_grasp`](crate::closed_loop::plan_grasp) does, each with P1..PN
/// moved to it ([`motion_for_grasp`](crate::closed_loop::motion_for_grasp)); the one used is
/// [`Execution::grasp_candidate`] and [`Execution::grasp`].
///
/// # Errors
/// [`PipelineError::Unreachable`] naming the pose and the IK error, [`PipelineError::NoPath`]
/// with the planner's statistics, [`PipelineError::Component`] for a broken robot model or
/// settings.
pub fn plan_execution(
    view: &View,
    others: &[View],
    run: &Run,
    robot: &RobotCollision,
    start: Option<&[f64]>,
    settings: &ExecutionSettings,
) -> Result<Execution, PipelineError> {
    let mut first_error = None;
    for index in crate::closed_loop::grasp_order(&run.grasp) {
        let candidate = if index == run.grasp.chosen {
            std::borrow::Cow::Borrowed(run)
        } else {
            let Some(grasp) = run.grasp.with_candidate(index) else {
                continue;
            };
            let mut other = run.clone();
            other.motion = crate::closed_loop::motion_for_grasp(
                &run.motion,
                &run.grasp.grasp.world_from_hand,
                &grasp.grasp.world_from_hand,
            );
            other.grasp = grasp;
            std::borrow::Cow::Owned(other)
        };
        match plan_execution_once(view, others, &candidate, robot, start, settings) {
            Ok(mut e) => {
                e.grasp_candidate = Some(index);
                e.grasp = Some(Box::new(candidate.grasp.clone()));
                return Ok(e);
            }
            Err(e) if e.is_infeasible() => {
                first_error.get_or_insert(e);
            }
            Err(e) => return Err(e),
        }
    }
    Err(first_error.unwrap_or_else(|| PipelineError::NoGrasp {
        object: run.grasp.object,
        part: run.grasp.part_name.clone(),
        proposed: run.grasp.candidates.len(),
        dilations: run.grasp.dilations,
    }))
}

/// [`plan_execution`] for the grasp of `run` alone.
fn plan_execution_once(
    view: &View,
    others: &[View],
    run: &Run,
    robot: &RobotCollision,
    start: Option<&[f64]>,
    settings: &ExecutionSettings,
) -> Result<Execution, PipelineError> {
    let chain = robot.chain().clone();
    let tcp_chain = Chain::new(robot.robot(), chain.base(), &settings.tcp_link)
        .map_err(|e| component(Stage::Ik, e))?;
    let link_from_tcp = {
        let q = chain.mid_limits();
        let hand = chain.fk_isometry(&q).map_err(|e| component(Stage::Ik, e))?;
        let tcp = tcp_chain
            .fk_isometry(&q)
            .map_err(|e| component(Stage::Ik, e))?;
        hand.inverse() * tcp
    };
    let mut ik =
        IkSolver::new(tcp_chain, settings.ik.clone()).map_err(|e| component(Stage::Ik, e))?;

    let (world_before, held) = world_of(view, others, run, settings, true)?;
    let (world_after, _) = world_of(view, others, run, settings, false)?;
    let mut before = Checker::new(world_before, robot.clone());
    allow_grasp_contact(&mut before);
    before.allow("panda_link0", "table");
    let mut after = Checker::new(world_after, robot.clone());
    after.allow("panda_link0", "table");
    if let Some(obj) = attached_box(
        &held,
        &run.grasp.grasp.world_from_hand,
        &link_from_tcp,
        &table_frame(&run.grasp),
    ) {
        after
            .attach(&obj)
            .map_err(|e| component(Stage::Planning, e))?;
    }
    let mut contact = after.clone();
    crate::execute::allow_contact(&mut contact);
    // Before the grasp the hand and fingers may touch the grasped object's voxels (they close
    // around it); every other link keeps clear of them, and everything keeps clear of the rest.

    let start: Vec<f64> = start.map_or_else(|| settings.start.clone(), <[f64]>::to_vec);
    let poses = run.poses();
    let grasp_index = poses
        .iter()
        .position(|(name, _, _)| name == "grasp")
        .unwrap_or(1);
    let p1_index = poses
        .iter()
        .position(|(name, _, _)| name == "P1")
        .unwrap_or(poses.len());
    let checker_for = |k: usize| {
        if k <= grasp_index {
            &before
        } else if k <= p1_index {
            &after
        } else {
            &contact
        }
    };

    let t_ik = Instant::now();
    let mut configurations = Vec::with_capacity(poses.len());
    let mut seed = start.clone();
    // Pre-grasp, grasp and lift first; then P1..PN as solved, or else the first alternative
    // (the same constraints met turned about the vertical) whose every pose is reachable.
    for (k, (name, pose, gripper)) in poses.iter().enumerate().take(p1_index) {
        let q = solve_pose(&mut ik, settings, checker_for(k), name, pose, &seed)?;
        seed.clone_from(&q);
        configurations.push((name.clone(), q, *gripper));
    }
    let (turn, steps, found, found_vias) =
        reach_steps(&mut ik, settings, &run.motion, &seed, |j| {
            checker_for(p1_index + j)
        })?;
    let mut vias: Vias = vec![Vec::new(); configurations.len()];
    configurations.extend(found);
    vias.extend(found_vias);
    let ik_seconds = t_ik.elapsed().as_secs_f64();

    // The motion into the grasp still has the object in the world; the lift carries it.
    let checkers: Vec<&Checker> = (0..configurations.len()).map(checker_for).collect();
    let holding: Vec<bool> = (0..configurations.len()).map(|k| k > grasp_index).collect();
    let mut exec = finish(
        robot,
        &link_from_tcp,
        start,
        configurations,
        &vias,
        &checkers,
        &holding,
        steps,
        turn,
        ik_seconds,
        settings,
    )?;
    exec.grasp_candidate = Some(run.grasp.chosen);
    Ok(exec)
}

/// Plans a motion into each configuration in turn from `start` and joins them.
#[allow(clippy::too_many_arguments)]
pub(crate) fn finish(
    robot: &RobotCollision,
    link_from_tcp: &Isometry3<f64>,
    start: Vec<f64>,
    configurations: Vec<(String, Vec<f64>, Gripper)>,
    vias: &[Vec<Vec<f64>>],
    checkers: &[&Checker],
    holding: &[bool],
    steps: Vec<PoseStep>,
    alternative: Option<usize>,
    ik_seconds: f64,
    settings: &ExecutionSettings,
) -> Result<Execution, PipelineError> {
    let t_plan = Instant::now();
    let mut motions = Vec::with_capacity(configurations.len());
    let mut from = start.clone();
    for (k, (name, q, _)) in configurations.iter().enumerate() {
        // A straight-line action passes through its waypoints, unless a motion between two of
        // them is not free: then it is planned like any other segment.
        if let Some(via) = vias.get(k).filter(|v| !v.is_empty()) {
            let path: Vec<Vec<f64>> = std::iter::once(from.clone())
                .chain(via.iter().cloned())
                .chain(std::iter::once(q.clone()))
                .collect();
            if let Some(plan) = follow_line(checkers[k], path, &settings.planner)? {
                from.clone_from(q);
                motions.push(Motion {
                    to: name.clone(),
                    holding: holding[k],
                    plan,
                });
                continue;
            }
        }
        let mut planner = settings.planner.clone();
        planner.seed = settings.planner.seed.wrapping_add(k as u64);
        let plan = copa_plan::plan(checkers[k], &from, std::slice::from_ref(q), &planner).map_err(
            |e| PipelineError::NoPath {
                pose: name.clone(),
                detail: e.to_string(),
            },
        )?;
        if plan.trajectory.is_none() {
            return Err(PipelineError::NoPath {
                pose: name.clone(),
                detail: describe_status(&plan),
            });
        }
        from.clone_from(q);
        motions.push(Motion {
            to: name.clone(),
            holding: holding[k],
            plan,
        });
    }
    let plan_seconds = t_plan.elapsed().as_secs_f64();
    let chain = robot.chain();
    let trajectory = join(&motions, chain.joint_names());
    let hand_path = trajectory
        .positions
        .iter()
        .filter_map(|q| chain.fk_isometry(q).ok())
        .map(|t| Point3::from((t * link_from_tcp).translation.vector))
        .collect();
    Ok(Execution {
        joint_names: chain.joint_names().to_vec(),
        start,
        configurations,
        motions,
        trajectory,
        hand_path,
        steps,
        alternative,
        ik_seconds,
        plan_seconds,
        grasp_candidate: None,
        grasp: None,
    })
}

/// Lets the fingers touch the object about to be grasped ("object"): they close on it. The
/// hand's body may not: a palm pushed into a cabinet's front or a drawer's face to reach its
/// handle is stopped there by the real one.
pub(crate) fn allow_grasp_contact(checker: &mut Checker) {
    for link in ["panda_leftfinger", "panda_rightfinger"] {
        checker.allow(link, "object");
    }
}

/// The follow-up actions after P1 are contact motions: the held object and the fingers that
/// hold it may touch the scene's voxels (what they strike, push or sweep); never the table,
/// and no other link.
pub(crate) fn allow_contact(checker: &mut Checker) {
    for link in ["grasped", "panda_leftfinger", "panda_rightfinger"] {
        checker.allow(link, "scene");
    }
}

/// A configuration per pose of `steps`, each the IK solution nearest the one before (from
/// `seed`), collision-free for `checker_for(step index)`.
type Reached = Vec<(String, Vec<f64>, Gripper)>;

/// Per configuration, the waypoints a straight-line follow-up action passes through before it
/// (empty: the segment is planned).
type Vias = Vec<Vec<Vec<f64>>>;

/// A follow-up action's hand moves in a straight line, turning evenly: the line is solved by IK
/// in steps of at most this far (m) ...
const LINE_STEP: f64 = 0.01;
/// ... and this much turn (rad).
const LINE_TURN: f64 = 5.0 * std::f64::consts::PI / 180.0;
/// A step of the line that moves any joint further than this (rad) is a jump to another IK
/// branch, not a straight motion: the action is planned instead.
const LINE_JUMP: f64 = 0.5;

/// The configurations that take the hand from `from` (at `q_from`) to `to` in a straight line
/// turning evenly, each the IK solution from the one before, free for `checker` and no joint
/// moving more than [`LINE_JUMP`] between them; the last is at `to`. `None` when a step is out
/// of reach, in collision or a jump.
fn line_waypoints(
    ik: &mut IkSolver,
    checker: &Checker,
    from: &Isometry3<f64>,
    to: &Isometry3<f64>,
    q_from: &[f64],
) -> Option<Vec<Vec<f64>>> {
    let shift = (to.translation.vector - from.translation.vector).norm();
    let turn = from.rotation.angle_to(&to.rotation);
    let n = ((shift / LINE_STEP).max(turn / LINE_TURN).ceil() as usize).max(1);
    let mut q = q_from.to_vec();
    let mut out = Vec::with_capacity(n);
    for i in 1..=n {
        let t = i as f64 / n as f64;
        let pose = from.lerp_slerp(to, t);
        let target = nalgebra::IsometryMatrix3::from_parts(
            pose.translation,
            pose.rotation.to_rotation_matrix(),
        );
        let report = ik.solve(&target, &q).ok()?;
        let jump = report
            .q
            .iter()
            .zip(&q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if !report.converged() || jump > LINE_JUMP || !checker.is_valid(&report.q) {
            return None;
        }
        q.clone_from(&report.q);
        out.push(q.clone());
    }
    Some(out)
}

/// The segment through `path` (from its first waypoint, through every one, to its last), timed
/// as one motion within the limits of `settings` ([`copa_plan::time_as_one_motion`]) and
/// validated like a planned one; `None` when a motion between two waypoints is not free.
fn follow_line(
    checker: &Checker,
    path: Vec<Vec<f64>>,
    settings: &PlannerSettings,
) -> Result<Option<SegmentPlan>, PipelineError> {
    let started = Instant::now();
    if !path.windows(2).all(|w| checker.motion_valid(&w[0], &w[1])) {
        return Ok(None);
    }
    let robot = checker.robot();
    let scaled = |limits: &[f64], k: f64| limits.iter().map(|v| v * k).collect::<Vec<_>>();
    let trajectory = copa_plan::time_as_one_motion(
        &path,
        robot.chain().joint_names(),
        &scaled(robot.velocity_limits(), settings.velocity_scale),
        &scaled(robot.acceleration_limits(), settings.acceleration_scale),
        settings.rate_hz,
    )
    .map_err(|e| component(Stage::Planning, e))?;
    if copa_plan::validate_trajectory(checker, &trajectory, copa_plan::VALIDATION_RESOLUTION)
        .is_err()
    {
        return Ok(None);
    }
    Ok(Some(SegmentPlan {
        report: copa_plan::PlanReport {
            status: PlanStatus::Solved,
            path: path.clone(),
            iterations: 0,
            nodes: path.len(),
            steps: path.len().saturating_sub(1),
            redrawn: 0,
            elapsed: started.elapsed(),
            goal_index: Some(0),
            search: 0,
        },
        simplify: None,
        path,
        trajectory: Some(trajectory),
    }))
}

/// P1..PN of `motion` as solved, or else the first of its alternatives (the same constraints
/// met turned about the vertical) whose every pose is reachable from `seed`: which alternative
/// (`None`: as solved), its steps, a configuration per step and the waypoints before each. The
/// follow-up actions (P2 on) move the hand in a straight line from the pose before, turning
/// evenly, where IK can follow that line without a jump and free of collisions; elsewhere their
/// configuration is the nearest free IK solution and the segment is planned. An empty motion
/// reaches nothing.
///
/// # Errors
/// The first sequence's IK error when no sequence is reachable.
pub(crate) fn reach_steps<'c>(
    ik: &mut IkSolver,
    settings: &ExecutionSettings,
    motion: &crate::MotionOutcome,
    seed: &[f64],
    checker_for: impl Fn(usize) -> &'c Checker,
) -> Result<(Option<usize>, Vec<PoseStep>, Reached, Vias), PipelineError> {
    let mut first_error = None;
    // What stopped each alternative: (pose, out of reach rather than in collision).
    let mut stopped: std::collections::BTreeMap<(String, bool), usize> = Default::default();
    let mut first_collision: Option<String> = None;
    for (i, steps) in std::iter::once(&motion.steps)
        .chain(&motion.alternatives)
        .enumerate()
    {
        let mut s = seed.to_vec();
        let mut found = Vec::with_capacity(steps.len());
        let mut vias: Vias = Vec::with_capacity(steps.len());
        for (j, step) in steps.iter().enumerate() {
            let name = format!("P{}", j + 1);
            if j > 0
                && settings.straight_actions
                && let Some(mut line) = line_waypoints(
                    ik,
                    checker_for(j),
                    &steps[j - 1].world_from_hand,
                    &step.world_from_hand,
                    &s,
                )
                && let Some(q) = line.pop()
            {
                s.clone_from(&q);
                found.push((name, q, step.gripper));
                vias.push(line);
                continue;
            }
            match solve_pose(
                ik,
                settings,
                checker_for(j),
                &name,
                &step.world_from_hand,
                &s,
            ) {
                Ok(q) => {
                    s.clone_from(&q);
                    found.push((name, q, step.gripper));
                    vias.push(Vec::new());
                }
                Err(e) => {
                    if i > 0 {
                        let collides = matches!(&e, PipelineError::Unreachable { detail, .. }
                            if detail.contains("in collision"));
                        *stopped.entry((name.clone(), !collides)).or_default() += 1;
                        if collides
                            && first_collision.is_none()
                            && let PipelineError::Unreachable { detail, .. } = &e
                        {
                            first_collision = Some(format!("{name}: {detail}"));
                        }
                    }
                    first_error.get_or_insert(e);
                    break;
                }
            }
        }
        if found.len() == steps.len() {
            return Ok((i.checked_sub(1), steps.clone(), found, vias));
        }
    }
    match first_error {
        // The alternatives' reasons join the first sequence's: "out of reach" for the solved
        // poses is misleading when the turned ones reach but collide.
        Some(PipelineError::Unreachable { pose, detail }) if !stopped.is_empty() => {
            let reasons = stopped
                .iter()
                .map(|((at, far), n)| {
                    let why = if *far { "out of reach" } else { "in collision" };
                    format!("{n} {why} at {at}")
                })
                .collect::<Vec<_>>()
                .join(", ");
            Err(PipelineError::Unreachable {
                pose,
                detail: format!(
                    "{detail}; the {} alternatives turned about the vertical: {reasons}{}",
                    motion.alternatives.len(),
                    first_collision.map_or_else(String::new, |c| format!("; the first, {c}"))
                ),
            })
        }
        Some(e) => Err(e),
        None => Ok((None, Vec::new(), Vec::new(), Vec::new())),
    }
}

/// IK for one pose: the first solution from `seed` when it is free, else the free one nearest
/// `seed` among the distinct solutions the whole budget finds.
pub(crate) fn solve_pose(
    ik: &mut IkSolver,
    settings: &ExecutionSettings,
    checker: &Checker,
    name: &str,
    pose: &Isometry3<f64>,
    seed: &[f64],
) -> Result<Vec<f64>, PipelineError> {
    let target =
        nalgebra::IsometryMatrix3::from_parts(pose.translation, pose.rotation.to_rotation_matrix());
    let mut report = ik
        .solve(&target, seed)
        .map_err(|e| component(Stage::Ik, e))?;
    if settings.ik.mode == IkMode::FirstFound
        && !(report.converged() && checker.is_valid(&report.q))
    {
        // The first solution collides (or none was found): collect the others.
        ik.set_settings(IkSettings {
            mode: IkMode::NearestToSeed,
            ..settings.ik.clone()
        })
        .map_err(|e| component(Stage::Ik, e))?;
        report = ik
            .solve(&target, seed)
            .map_err(|e| component(Stage::Ik, e))?;
        ik.set_settings(settings.ik.clone())
            .map_err(|e| component(Stage::Ik, e))?;
    }
    let mut candidates: Vec<Vec<f64>> = report.solutions.clone();
    if report.converged() && !candidates.contains(&report.q) {
        candidates.push(report.q.clone());
    }
    candidates
        .sort_by(|a, b| copa_plan::distance(a, seed).total_cmp(&copa_plan::distance(b, seed)));
    if let Some(q) = candidates.into_iter().find(|q| checker.is_valid(q)) {
        return Ok(q);
    }
    let detail = if report.converged() {
        format!(
            "{} solutions found, every one in collision ({})",
            report.solutions.len().max(1),
            describe_validity(checker, &report.q)
        )
    } else {
        format!(
            "no solution within tolerance after {} tries: {:.1} mm and {:.2} deg left",
            report.tries,
            report.position_error * 1e3,
            report.rotation_error.to_degrees()
        )
    };
    Err(PipelineError::Unreachable {
        pose: name.to_owned(),
        detail,
    })
}

fn describe_validity(checker: &Checker, q: &[f64]) -> String {
    match checker.check(q) {
        copa_plan::Validity::Valid => "free".into(),
        other => format!("{other:?}"),
    }
}

pub(crate) fn describe_status(plan: &SegmentPlan) -> String {
    let r = &plan.report;
    let what = match &r.status {
        PlanStatus::Solved => "solved".to_owned(),
        other => format!("{other:?}"),
    };
    format!(
        "{what}; {} iterations, {} nodes, {:.1} ms",
        r.iterations,
        r.nodes,
        r.elapsed.as_secs_f64() * 1e3
    )
}

/// Joins the motions' trajectories end to end.
pub(crate) fn join(motions: &[Motion], joint_names: &[String]) -> Trajectory {
    let mut out = Trajectory {
        joint_names: joint_names.to_vec(),
        times: Vec::new(),
        positions: Vec::new(),
        velocities: Vec::new(),
        accelerations: Vec::new(),
    };
    let mut offset = 0.0;
    for m in motions {
        let Some(t) = &m.plan.trajectory else {
            continue;
        };
        // Each motion starts where the previous ended: skip its first sample after the first.
        let skip = usize::from(!out.times.is_empty());
        for i in skip..t.times.len() {
            out.times.push(offset + t.times[i]);
            out.positions.push(t.positions[i].clone());
            out.velocities
                .push(t.velocities.get(i).cloned().unwrap_or_default());
            out.accelerations
                .push(t.accelerations.get(i).cloned().unwrap_or_default());
        }
        offset = out.times.last().copied().unwrap_or(offset);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The points of a 20 x 3 x 3 cm bar lying on the table (z = 0), every 5 mm.
    fn bar() -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        for i in 0..=40 {
            for j in 0..=6 {
                for k in 0..=6 {
                    out.push(Point3::new(
                        0.5 + 0.005 * f64::from(i) - 0.1,
                        0.005 * f64::from(j) - 0.015,
                        0.005 * f64::from(k),
                    ));
                }
            }
        }
        out
    }

    fn boxes(obj: &AttachedObject) -> Vec<(Isometry3<f64>, Vector3<f64>)> {
        obj.shapes
            .iter()
            .map(|(pose, shape)| match shape {
                ShapeSpec::Box { half_extents } => (*pose, *half_extents),
                other => panic!("a box, not {other:?}"),
            })
            .collect()
    }

    /// The lowest corner of a box at `world_from_box`, height above z = 0.
    fn lowest(world_from_box: &Isometry3<f64>, half: &Vector3<f64>) -> f64 {
        let mut low = f64::INFINITY;
        for s in 0..8 {
            let c = Point3::new(
                if s & 1 == 0 { half.x } else { -half.x },
                if s & 2 == 0 { half.y } else { -half.y },
                if s & 4 == 0 { half.z } else { -half.z },
            );
            low = low.min((world_from_box * c).z);
        }
        low
    }

    #[test]
    fn a_tilted_grasp_holds_cell_boxes_clipped_at_the_table() {
        let held = bar();
        // A top-down hand tilted 30 degrees about its x axis, over the bar's middle.
        let down =
            nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let tilt = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.5);
        let hand = Isometry3::from_parts(nalgebra::Translation3::new(0.5, 0.0, 0.02), down * tilt);
        let floor = (Point3::origin(), Vector3::z());
        let link_from_tcp = Isometry3::translation(0.0, 0.0, 0.1034);
        let obj = attached_box(&held, &hand, &link_from_tcp, &floor).expect("points");
        let b = boxes(&obj);
        assert!(b.len() > 10, "one box per occupied cell, got {}", b.len());
        let world_from_link = hand * link_from_tcp.inverse();
        // Every point lies inside some box, and no box reaches below the table.
        for p in &held {
            let inside = b.iter().any(|(pose, half)| {
                let l = (world_from_link * pose).inverse_transform_point(p);
                l.x.abs() <= half.x + 1e-9
                    && l.y.abs() <= half.y + 1e-9
                    && l.z.abs() <= half.z + 1e-9
            });
            // Points at the very bottom may be cut by the clip; those above 5 mm must be kept.
            assert!(inside || p.z < 0.006, "{p} is in no box");
        }
        for (pose, half) in &b {
            let low = lowest(&(world_from_link * pose), half);
            assert!(low >= -1e-9, "a box reaches {low} m below the table");
        }
        // One box around everything (the old model) would have gone 2 cm into the table.
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = -lo;
        for p in &held {
            let l = hand.inverse_transform_point(p).coords;
            lo = lo.inf(&l);
            hi = hi.sup(&l);
        }
        let whole = lowest(
            &(hand
                * Isometry3::translation(
                    (lo.x + hi.x) / 2.0,
                    (lo.y + hi.y) / 2.0,
                    (lo.z + hi.z) / 2.0,
                )),
            &((hi - lo) / 2.0),
        );
        assert!(whole < -0.01, "{whole}");
    }

    /// A 6 cm cube on the table seen by a camera in front and one behind.
    #[test]
    fn the_other_cameras_far_side_of_the_object_is_the_objects() {
        use copa_geom::camera::PinholeCamera;
        use copa_geom::cloud::OrganizedCloud;
        use copa_geom::synthetic::{Object, Scene, Shape, look_at, render};
        let scene = Scene {
            objects: vec![
                Object {
                    shape: Shape::Plane {
                        point: Point3::origin(),
                        normal: Vector3::z_axis(),
                    },
                    label: 1,
                    colour: [100, 100, 100],
                },
                Object {
                    shape: Shape::Cuboid {
                        pose: Isometry3::translation(0.0, 0.0, 0.03),
                        half_extents: Vector3::repeat(0.03),
                    },
                    label: 2,
                    colour: [200, 50, 50],
                },
                // Another object beside the cube, seen by both cameras.
                Object {
                    shape: Shape::Cuboid {
                        pose: Isometry3::translation(0.0, 0.15, 0.03),
                        half_extents: Vector3::repeat(0.03),
                    },
                    label: 3,
                    colour: [50, 50, 200],
                },
            ],
        };
        let camera = PinholeCamera::new(320, 240, 300.0, 300.0, 159.5, 119.5).expect("camera");
        let view_at = |eye: Point3<f64>| {
            let pose = look_at(&eye, &Point3::new(0.0, 0.05, 0.03), &Vector3::z());
            let r = render(&scene, &camera, &pose);
            let cloud = OrganizedCloud::from_depth(&r.depth, &camera, &pose).expect("cloud");
            let view = View {
                name: "cam".into(),
                rgb: image::RgbImage::new(320, 240),
                cloud,
                camera,
                world_from_camera: pose,
                robot: None,
                others: Vec::new(),
            };
            (view, r.mask(2), r.mask(3))
        };
        let (front, cube, _) = view_at(Point3::new(0.6, 0.05, 0.4));
        let (back, back_cube, back_other) = view_at(Point3::new(-0.6, 0.05, 0.4));
        let silhouette = cube.dilate(2);
        let points = |mask: &Mask| -> Vec<Point3<f64>> {
            back.cloud
                .masked(mask)
                .expect("same size")
                .into_iter()
                .map(|(_, p)| p)
                .collect()
        };
        // The back camera's view of the cube: its far side, which the front camera cannot see.
        let far = points(&back_cube);
        assert!(far.len() > 100);
        let hits = far
            .iter()
            .filter(|p| behind_silhouette(&front, &silhouette, p))
            .count();
        assert!(
            hits as f64 > 0.95 * far.len() as f64,
            "{hits} of {} far-side points are the object's",
            far.len()
        );
        // The other object is not.
        let other = points(&back_other);
        assert!(other.len() > 100);
        assert!(
            other
                .iter()
                .all(|p| !behind_silhouette(&front, &silhouette, p))
        );
        // Nor a point in front of the cube, between it and the camera.
        assert!(!behind_silhouette(
            &front,
            &silhouette,
            &Point3::new(0.1, 0.0, 0.08)
        ));
    }

    #[test]
    fn clipping_keeps_the_face_away_from_the_table() {
        let up = Vector3::z();
        let table = Vector3::zeros();
        // Above the table: unchanged.
        let (c, h) = clip_at_floor(
            Vector3::new(0.0, 0.0, 0.05),
            Vector3::repeat(0.01),
            &up,
            &table,
        );
        assert_eq!(
            (c, h),
            (Vector3::new(0.0, 0.0, 0.05), Vector3::repeat(0.01))
        );
        // 1 cm into the table: the bottom rises to the plane, the top stays.
        let (c, h) = clip_at_floor(
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::repeat(0.01),
            &up,
            &table,
        );
        assert!((c.z - h.z - 0.0).abs() < 1e-12, "bottom at {}", c.z - h.z);
        assert!((c.z + h.z - 0.01).abs() < 1e-12, "top at {}", c.z + h.z);
        // Upside down (the table's normal is -z in the box frame): the same from the other side.
        let (c, h) = clip_at_floor(Vector3::zeros(), Vector3::repeat(0.01), &-up, &table);
        assert!((c.z + h.z).abs() < 1e-12 && (c.z - h.z + 0.01).abs() < 1e-12);
    }

    #[test]
    fn contact_motions_let_the_fingers_touch_the_scene_but_not_the_table() {
        let robot = RobotCollision::panda().expect("Panda");
        let mut c = Checker::new(World::new(), robot);
        allow_contact(&mut c);
        for link in ["grasped", "panda_leftfinger", "panda_rightfinger"] {
            assert!(c.allowed().is_allowed(link, "scene"), "{link}");
            assert!(!c.allowed().is_allowed(link, "table"), "{link}");
        }
        assert!(!c.allowed().is_allowed("panda_hand", "scene"));
    }
}
