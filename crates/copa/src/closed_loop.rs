//! The pipeline one step at a time, for a robot that acts between the steps: plan the grasp
//! from the first view (O0), execute it, look again (O1), then plan the post-grasp motion from
//! the arm's *current* configuration with the object in the hand.
//!
//! - [`plan_grasp`]: the arm from its start through pre-grasp, grasp and lift. The hand and
//!   fingers may touch the grasped object until they close on it; from the grasp on it rides in
//!   the hand as a box fitted to its points.
//! - [`plan_motion`]: from the configuration after the lift through P1..PN, the grasped object
//!   attached. O1 sees the arm and the object it holds, so the collision world leaves out the
//!   points inside the robot's spheres at the start configuration and the points inside the held
//!   object's box there, both padded ([`SelfFilter`]), as MoveIt's self filter does.
//! - [`run_capture`]: the whole `copa run` on an observation (views, both modules, execution,
//!   the trajectory image, `plan.json` and the Foxglove MCAP), shared by the command line and the
//!   Python package; [`start_configuration`] and [`plan_document`] are its parts.
//!
//! Frames and units are the crate's: world = robot base frame, metres, radians, seconds; joint
//! vectors follow the planned chain's joint order.

use std::path::Path;
use std::time::Instant;

use copa_capture::Observation;
use copa_capture::mcap_out::{FoxgloveWriteOptions, FoxgloveWriter};
use copa_capture::plan::{JointTrajectory, Plan, Timing, TrajectoryPoint};
use copa_constraints::Gripper;
use copa_plan::{Checker, RobotCollision, ShapeSpec};
use copa_robot::{Chain, IkSolver};
use copa_vlm::{Blocking, Vlm};
use nalgebra::{Isometry3, Point3, Vector3};

use crate::error::{PipelineError, Stage};
use crate::execute::{
    Execution, ExecutionSettings, attached_box, component, finish, plan_execution, reach_steps,
    solve_pose, world_filtered,
};
use crate::grasping::GraspOutcome;
use crate::motion::MotionOutcome;
use crate::run::{Failure, PipelineSettings, Run};
use crate::view::View;

/// How much of a view counts as the robot itself and as the object in its hand.
#[derive(Debug, Clone, PartialEq)]
pub struct SelfFilter {
    /// Points within this distance of the robot's coarse collision spheres at the start
    /// configuration are the robot's, metres.
    pub robot_padding: f64,
    /// Points within this distance of the held object's box at the start configuration are the
    /// object's, metres.
    pub held_padding: f64,
}

impl Default for SelfFilter {
    fn default() -> Self {
        SelfFilter {
            robot_padding: 0.02,
            held_padding: 0.02,
        }
    }
}

/// The robot's coarse spheres at `q`, in the world frame, radii padded: `(centre, radius)`.
///
/// # Errors
/// [`PipelineError::Component`] for a configuration of the wrong length.
pub fn robot_spheres(
    robot: &RobotCollision,
    q: &[f64],
    padding: f64,
) -> Result<Vec<(Point3<f64>, f64)>, PipelineError> {
    let poses = robot
        .link_poses(q)
        .map_err(|e| component(Stage::Planning, e))?;
    let mut out = Vec::new();
    for (link, world_from_link) in &poses {
        let Some(s) = robot.link_spheres(link) else {
            continue;
        };
        let spheres = if s.coarse.is_empty() {
            &s.spheres
        } else {
            &s.coarse
        };
        out.extend(
            spheres
                .iter()
                .map(|sp| (world_from_link * sp.center, (sp.radius + padding).max(0.0))),
        );
    }
    Ok(out)
}

/// A test for "this point is the robot's": inside one of [`robot_spheres`].
fn inside_any(spheres: &[(Point3<f64>, f64)], p: &Point3<f64>) -> bool {
    spheres.iter().any(|(c, r)| (p - c).norm_squared() <= r * r)
}

/// Whether `p` lies inside the box `half` (padded by `pad`) at `world_from_box`.
fn inside_box(
    world_from_box: &Isometry3<f64>,
    half: &Vector3<f64>,
    pad: f64,
    p: &Point3<f64>,
) -> bool {
    let l = world_from_box.inverse_transform_point(p);
    l.x.abs() <= half.x + pad && l.y.abs() <= half.y + pad && l.z.abs() <= half.z + pad
}

/// The grasped object's points, seen in the grasp's view.
fn held_points(grasp_view: &View, grasp: &GraspOutcome) -> Vec<Point3<f64>> {
    let w = grasp_view.cloud.width();
    let (table_point, up) = crate::execute::table_frame(grasp);
    grasp_view
        .cloud
        .points()
        .iter()
        .enumerate()
        .filter(|(i, p)| {
            copa_geom::cloud::is_finite(p)
                && grasp.object_mask.get(i % w, i / w)
                && (*p - table_point).dot(&up) >= 0.0
        })
        .map(|(_, p)| *p)
        .collect()
}

/// Whether two views are the same camera (name, size and pose), so that the grasp's masks
/// index the same pixels.
fn same_camera(a: &View, b: &View) -> bool {
    a.name == b.name
        && a.cloud.width() == b.cloud.width()
        && a.cloud.height() == b.cloud.height()
        && (a.world_from_camera.to_homogeneous() - b.world_from_camera.to_homogeneous())
            .abs()
            .max()
            < 1e-9
}

/// The IK solver of the TCP and `panda_hand -> TCP`.
fn tcp_solver(
    robot: &RobotCollision,
    settings: &ExecutionSettings,
) -> Result<(IkSolver, Isometry3<f64>), PipelineError> {
    let chain = robot.chain();
    let tcp_chain = Chain::new(robot.robot(), chain.base(), &settings.tcp_link)
        .map_err(|e| component(Stage::Ik, e))?;
    let q = chain.mid_limits();
    let hand = chain.fk_isometry(&q).map_err(|e| component(Stage::Ik, e))?;
    let tcp = tcp_chain
        .fk_isometry(&q)
        .map_err(|e| component(Stage::Ik, e))?;
    let ik = IkSolver::new(tcp_chain, settings.ik.clone()).map_err(|e| component(Stage::Ik, e))?;
    Ok((ik, hand.inverse() * tcp))
}

fn check_start(robot: &RobotCollision, start: &[f64]) -> Result<(), PipelineError> {
    if start.len() != robot.dof() || start.iter().any(|x| !x.is_finite()) {
        return Err(PipelineError::Input {
            stage: Stage::Planning,
            message: format!(
                "start configuration: expected {} finite joint values, got {:?}",
                robot.dof(),
                start
            ),
        });
    }
    Ok(())
}

/// The checker of the approach, before the fingers close (they may touch the object), and the
/// held object's points; [`with_held`] makes each candidate's checker of the lift.
fn grasp_checkers(
    view: &View,
    others: &[View],
    grasp: &GraspOutcome,
    robot: &RobotCollision,
    settings: &ExecutionSettings,
    ignore: &dyn Fn(&Point3<f64>) -> bool,
) -> Result<(Checker, Vec<Point3<f64>>), PipelineError> {
    let (world_before, held) = world_filtered(
        view,
        others,
        grasp,
        Some(&grasp.object_mask),
        settings,
        true,
        ignore,
    )?;
    let mut before = Checker::new(world_before, robot.clone());
    crate::execute::allow_grasp_contact(&mut before);
    before.allow("panda_link0", "table");
    Ok((before, held))
}

/// The checker of the lift: the world without the grasped object, with it attached as it sits
/// in the hand of `grasp`. Scene points within `held_padding` of the held object's cells at the
/// grasp are left out as well, as [`plan_motion`] leaves them out at its start: what the object
/// touches there (a separately segmented piece of it, what it leans on) would otherwise put the
/// lift's start in collision.
#[allow(clippy::too_many_arguments)]
fn with_held(
    view: &View,
    others: &[View],
    held: &[Point3<f64>],
    grasp: &GraspOutcome,
    robot: &RobotCollision,
    settings: &ExecutionSettings,
    link_from_tcp: &Isometry3<f64>,
    ignore: &dyn Fn(&Point3<f64>) -> bool,
    held_padding: f64,
) -> Result<Checker, PipelineError> {
    let attached = attached_box(
        held,
        &grasp.grasp.world_from_hand,
        link_from_tcp,
        &crate::execute::table_frame(grasp),
    );
    let world_from_link = grasp.grasp.world_from_hand * link_from_tcp.inverse();
    let boxes: Vec<(Isometry3<f64>, Vector3<f64>)> = attached
        .iter()
        .flat_map(|obj| obj.shapes.iter())
        .filter_map(|(link_from_shape, shape)| match shape {
            ShapeSpec::Box { half_extents } => {
                Some((world_from_link * link_from_shape, *half_extents))
            }
            _ => None,
        })
        .collect();
    let ignore_all = |p: &Point3<f64>| {
        ignore(p)
            || boxes
                .iter()
                .any(|(pose, half)| inside_box(pose, half, held_padding, p))
    };
    let (world, _) = world_filtered(
        view,
        others,
        grasp,
        Some(&grasp.object_mask),
        settings,
        false,
        &ignore_all,
    )?;
    let mut out = Checker::new(world, robot.clone());
    out.allow("panda_link0", "table");
    if let Some(obj) = attached {
        out.attach(&obj)
            .map_err(|e| component(Stage::Planning, e))?;
    }
    Ok(out)
}

/// How many of the kept candidates [`plan_grasp`] tries at most.
pub const GRASP_TRIES: usize = 24;

/// The grasp and then the other candidates inside the part, best first, at most
/// [`GRASP_TRIES`] in all.
pub(crate) fn grasp_order(grasp: &GraspOutcome) -> Vec<usize> {
    let mut order = vec![grasp.chosen];
    order.extend(
        grasp
            .kept_candidates
            .iter()
            .copied()
            .filter(|&k| k != grasp.chosen && k < grasp.candidates.len()),
    );
    order.truncate(GRASP_TRIES);
    order
}

/// Plans the grasp: from `start` (`None`: [`ExecutionSettings::start`]) through pre-grasp,
/// grasp and lift, on the collision world of `view` (the view the grasp was chosen in) and
/// `others`. Points inside the robot's spheres at `start` are left out (see [`SelfFilter`]).
/// The configurations are named `pre-grasp`, `grasp` and `lift`; the gripper closes at `grasp`.
///
/// When the grasp cannot be reached or joined (a finger in the table, no path to the lift),
/// the other candidates inside the part are tried in score order
/// ([`GraspOutcome::kept_candidates`], at most [`GRASP_TRIES`] in all); the one used is
/// [`Execution::grasp_candidate`], and [`Execution::grasp`] is the outcome with it as the grasp
/// (its own pre-grasp and lift), which the motion module and [`plan_motion`] must then be given.
///
/// # Errors
/// [`PipelineError::Input`] for a bad start; when no candidate works, the first one's
/// [`PipelineError::Unreachable`], [`PipelineError::NoPath`] or [`PipelineError::Component`]
/// as [`plan_execution`].
pub fn plan_grasp(
    view: &View,
    others: &[View],
    grasp: &GraspOutcome,
    robot: &RobotCollision,
    start: Option<&[f64]>,
    settings: &ExecutionSettings,
    filter: &SelfFilter,
) -> Result<Execution, PipelineError> {
    let start: Vec<f64> = start.map_or_else(|| settings.start.clone(), <[f64]>::to_vec);
    check_start(robot, &start)?;
    let (mut ik, link_from_tcp) = tcp_solver(robot, settings)?;
    let spheres = robot_spheres(robot, &start, filter.robot_padding)?;
    let ignore = |p: &Point3<f64>| inside_any(&spheres, p);
    let (before, held) = grasp_checkers(view, others, grasp, robot, settings, &ignore)?;
    let mut first_error = None;
    let mut ik_seconds = 0.0;
    for index in grasp_order(grasp) {
        let Some(candidate) = grasp.with_candidate(index) else {
            continue;
        };
        let after = with_held(
            view,
            others,
            &held,
            &candidate,
            robot,
            settings,
            &link_from_tcp,
            &|p| ignore(p),
            filter.held_padding,
        )?;
        let attempt = reach_grasp(
            &mut ik,
            settings,
            robot,
            &link_from_tcp,
            &start,
            &candidate,
            &before,
            &after,
            &mut ik_seconds,
        );
        match attempt {
            Ok(mut e) => {
                e.grasp_candidate = Some(index);
                e.grasp = Some(Box::new(candidate));
                return Ok(e);
            }
            Err(e) if e.is_infeasible() => {
                first_error.get_or_insert(e);
            }
            Err(e) => return Err(e),
        }
    }
    Err(first_error.unwrap_or_else(|| PipelineError::NoGrasp {
        object: grasp.object,
        part: grasp.part_name.clone(),
        proposed: grasp.candidates.len(),
        dilations: grasp.dilations,
    }))
}

/// IK for the pre-grasp, grasp and lift of `grasp` and the motions joining them.
#[allow(clippy::too_many_arguments)]
fn reach_grasp(
    ik: &mut IkSolver,
    settings: &ExecutionSettings,
    robot: &RobotCollision,
    link_from_tcp: &Isometry3<f64>,
    start: &[f64],
    grasp: &GraspOutcome,
    before: &Checker,
    after: &Checker,
    ik_seconds: &mut f64,
) -> Result<Execution, PipelineError> {
    let poses = [
        ("pre-grasp", grasp.pre_grasp, Gripper::Open, before),
        (
            "grasp",
            grasp.grasp.world_from_hand,
            Gripper::Closed,
            before,
        ),
        ("lift", grasp.lift, Gripper::Closed, after),
    ];
    let t_ik = Instant::now();
    let mut configurations = Vec::with_capacity(3);
    let mut seed = start.to_vec();
    for (name, pose, gripper, checker) in &poses {
        let q = solve_pose(ik, settings, checker, name, pose, &seed);
        let q = match q {
            Ok(q) => q,
            Err(e) => {
                *ik_seconds += t_ik.elapsed().as_secs_f64();
                return Err(e);
            }
        };
        seed.clone_from(&q);
        configurations.push(((*name).to_owned(), q, *gripper));
    }
    *ik_seconds += t_ik.elapsed().as_secs_f64();
    finish(
        robot,
        link_from_tcp,
        start.to_vec(),
        configurations,
        &[],
        &[before, before, after],
        &[false, false, true],
        Vec::new(),
        None,
        *ik_seconds,
        settings,
    )
}

/// Plans the post-grasp motion: from `start` (the arm's current configuration, after the lift)
/// through P1..PN of `motion`, the grasped object attached to the hand as a box fitted to its
/// points in `grasp_view` (the view the grasp was chosen in).
///
/// The collision world is `view` (O1) and `others`: the table, and the points above it except
/// those inside the robot's spheres at `start` and inside the held object's box at `start`
/// (both padded, see [`SelfFilter`]); when `view` is the grasp's own camera, the grasped
/// object's pixels are left out too (the object has left them). The motion to P1 keeps the held
/// object clear of everything; the follow-up actions may touch the scene (not the table, not the
/// arm). When P1..PN as solved cannot be reached, [`MotionOutcome::alternatives`] are tried in
/// order, as [`plan_execution`] does.
///
/// # Errors
/// [`PipelineError::Input`] for a bad start, [`PipelineError::Unreachable`] (the first
/// sequence's error when no alternative is reachable), [`PipelineError::NoPath`],
/// [`PipelineError::Component`].
#[allow(clippy::too_many_arguments)]
pub fn plan_motion(
    view: &View,
    others: &[View],
    grasp_view: &View,
    grasp: &GraspOutcome,
    motion: &MotionOutcome,
    robot: &RobotCollision,
    start: &[f64],
    settings: &ExecutionSettings,
    filter: &SelfFilter,
) -> Result<Execution, PipelineError> {
    check_start(robot, start)?;
    let (mut ik, link_from_tcp) = tcp_solver(robot, settings)?;
    let held = held_points(grasp_view, grasp);
    let attached = attached_box(
        &held,
        &grasp.grasp.world_from_hand,
        &link_from_tcp,
        &crate::execute::table_frame(grasp),
    );
    let spheres = robot_spheres(robot, start, filter.robot_padding)?;
    // The held object's box where the hand is now.
    let boxes: Vec<(Isometry3<f64>, Vector3<f64>)> = match &attached {
        Some(obj) => {
            let world_from_link = robot
                .frame_pose(&obj.link, start)
                .map_err(|e| component(Stage::Planning, e))?;
            obj.shapes
                .iter()
                .filter_map(|(link_from_shape, shape)| match shape {
                    ShapeSpec::Box { half_extents } => {
                        Some((world_from_link * link_from_shape, *half_extents))
                    }
                    _ => None,
                })
                .collect()
        }
        None => Vec::new(),
    };
    let ignore = |p: &Point3<f64>| {
        inside_any(&spheres, p)
            || boxes
                .iter()
                .any(|(pose, half)| inside_box(pose, half, filter.held_padding, p))
    };
    let object_mask = same_camera(view, grasp_view).then_some(&grasp.object_mask);
    let (world, _) = world_filtered(view, others, grasp, object_mask, settings, false, &ignore)?;
    let mut after = Checker::new(world, robot.clone());
    after.allow("panda_link0", "table");
    if let Some(obj) = &attached {
        after
            .attach(obj)
            .map_err(|e| component(Stage::Planning, e))?;
    }
    let mut contact = after.clone();
    crate::execute::allow_contact(&mut contact);
    let checker_for = |j: usize| if j == 0 { &after } else { &contact };

    let t_ik = Instant::now();
    let (turn, steps, configurations, vias) =
        reach_steps(&mut ik, settings, motion, start, checker_for)?;
    let ik_seconds = t_ik.elapsed().as_secs_f64();
    let checkers: Vec<&Checker> = (0..configurations.len()).map(checker_for).collect();
    let holding = vec![true; configurations.len()];
    finish(
        robot,
        &link_from_tcp,
        start.to_vec(),
        configurations,
        &vias,
        &checkers,
        &holding,
        steps,
        turn,
        ik_seconds,
        settings,
    )
}

/// The observation's arm configuration in the planned chain's joint order, when its joint
/// state names every joint of the chain.
#[must_use]
pub fn start_configuration(obs: &Observation, robot: &RobotCollision) -> Option<Vec<f64>> {
    let js = obs.joint_state.as_ref()?;
    robot
        .chain()
        .joint_names()
        .iter()
        .map(|n| {
            js.name
                .iter()
                .position(|m| m == n)
                .and_then(|i| js.position.get(i).copied())
        })
        .collect()
}

/// The run as `plan.json`: [`Run::plan`] with the poses as executed (an alternative when the
/// solved ones were out of reach), the joint trajectory with the hand positions, and the IK
/// and planning timings.
#[must_use]
pub fn plan_document(
    run: &Run,
    execution: Option<&Execution>,
    world_frame: &str,
    images_dir: &str,
) -> Plan {
    let Some(exec) = execution else {
        return run.plan(world_frame, images_dir);
    };
    let mut executed = run.clone();
    executed.motion.steps.clone_from(&exec.steps);
    let mut plan = executed.plan(world_frame, images_dir);
    plan.trajectory = Some(JointTrajectory {
        joint_names: exec.joint_names.clone(),
        points: exec
            .trajectory
            .times
            .iter()
            .enumerate()
            .map(|(i, &t)| TrajectoryPoint {
                time_s: t,
                positions: exec.trajectory.positions[i].clone(),
                velocities: exec.trajectory.velocities[i].clone(),
                hand_position: exec.hand_path.get(i).map(|p| [p.x, p.y, p.z]),
            })
            .collect(),
    });
    plan.timings.push(Timing {
        stage: "ik".into(),
        seconds: exec.ik_seconds,
    });
    plan.timings.push(Timing {
        stage: "planning".into(),
        seconds: exec.plan_seconds,
    });
    plan
}

/// Writes the Foxglove MCAP of a plan: every camera of the observation, the plan's scene and,
/// when it has a trajectory, the arm's motion (`robot`'s coarse spheres on `/plan/arm` and the
/// joints on `/plan/joints` at every sample, from the observation's time on; see
/// [`crate::arm_scene::write_motion`]).
///
/// # Errors
/// [`PipelineError::Component`] (stage output) naming the file.
pub fn write_foxglove(
    path: &Path,
    obs: &Observation,
    plan: &Plan,
    robot: &RobotCollision,
) -> Result<(), PipelineError> {
    let out = |e: copa_capture::CaptureError| component(Stage::Output, e);
    let mut w = FoxgloveWriter::create(
        path,
        FoxgloveWriteOptions {
            world_frame: obs.world_frame.clone(),
            ..FoxgloveWriteOptions::default()
        },
    )
    .map_err(out)?;
    for cam in &obs.cameras {
        w.write_camera(&cam.frame.name, obs.stamp_ns, &cam.frame)
            .map_err(out)?;
    }
    w.write_plan(obs.stamp_ns, plan).map_err(out)?;
    if let Some(t) = &plan.trajectory {
        let times: Vec<f64> = t.points.iter().map(|p| p.time_s).collect();
        let positions: Vec<Vec<f64>> = t.points.iter().map(|p| p.positions.clone()).collect();
        let velocities: Vec<Vec<f64>> = t.points.iter().map(|p| p.velocities.clone()).collect();
        let motion = crate::arm_scene::Motion {
            joint_names: &t.joint_names,
            times: &times,
            positions: &positions,
            velocities: &velocities,
        };
        crate::arm_scene::write_motion(&mut w, &obs.world_frame, obs.stamp_ns, robot, &[], motion)?;
    }
    w.finish().map_err(out)
}

/// The views of an observation, its first camera first, holding the rest as its other cameras
/// (their points join the part models, see [`View::fused_points`]).
///
/// # Errors
/// [`PipelineError::Input`] (stage observe) for an observation without cameras or a camera
/// whose images do not fit together.
pub fn views_of(obs: &Observation) -> Result<Vec<View>, PipelineError> {
    if obs.cameras.is_empty() {
        return Err(PipelineError::Input {
            stage: Stage::Observe,
            message: "the capture holds no camera with colour and depth".into(),
        });
    }
    let views = obs
        .cameras
        .iter()
        .map(|c| View::from_frame(&c.frame))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(with_others(views))
}

/// The first view with the rest as its other cameras.
fn with_others(mut views: Vec<View>) -> Vec<View> {
    if views.len() > 1 {
        let rest = views[1..].to_vec();
        views[0] = views[0].clone().with_others(rest);
    }
    views
}

/// Pixels the robot's spheres cover are widened by this much for the rim their projection
/// misses.
const ARM_MASK_DILATION: usize = 5;

/// A capture taken after the grasp: its views with the robot's own pixels left out (its fine
/// spheres projected at the capture's joint state, see [`View::ignoring`]), and the hand (TCP)
/// pose and arm configuration then. Without a joint state naming every arm joint, the views
/// come back as they are and the state is `None`.
///
/// # Errors
/// [`PipelineError::Input`] for an unusable capture or joint state.
#[allow(clippy::type_complexity)]
pub fn after_grasp_views(
    obs: &Observation,
    robot: &RobotCollision,
) -> Result<(Vec<View>, Option<(Isometry3<f64>, Vec<f64>)>), PipelineError> {
    let views = views_of(obs)?;
    let (Some(q), Some(js)) = (start_configuration(obs, robot), obs.joint_state.as_ref()) else {
        return Ok((views, None));
    };
    let bad = |e: &dyn std::fmt::Display| PipelineError::Input {
        stage: Stage::Observe,
        message: format!("the capture after the grasp: {e}"),
    };
    let tcp = copa_robot::Chain::new(robot.robot(), robot.chain().base(), "panda_hand_tcp")
        .and_then(|c| c.fk_isometry(&q))
        .map_err(|e| bad(&e))?;
    let arm = copa_perception::arm::ArmModel::new(robot.robot().clone(), robot.spheres())
        .map_err(|e| bad(&e))?;
    let active = arm
        .joint_values(&js.name, &js.position)
        .map_err(|e| bad(&e))?
        .values;
    let views = views
        .into_iter()
        .map(|mut v| {
            // The other cameras are joined again below, each with its own pixels left out.
            v.others.clear();
            let mask = arm
                .mask(&active, &v.camera, &v.world_from_camera, None, 0.0)
                .map_err(|e| bad(&e))?
                .dilate(ARM_MASK_DILATION);
            v.ignoring(mask)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((with_others(views), Some((tcp, q))))
}

/// One execution after the other, `b`'s times continuing from `a`'s end. When `b` starts where
/// `a` ends its first sample is dropped; otherwise (the arm was observed elsewhere after the
/// grasp) both are kept, `b`'s a millisecond after `a`'s last.
fn one_after_the_other(mut a: Execution, b: Execution) -> Execution {
    let t0 = a.trajectory.times.last().copied().unwrap_or(0.0);
    let same = match (
        a.trajectory.positions.last(),
        b.trajectory.positions.first(),
    ) {
        (Some(x), Some(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-9)
        }
        _ => false,
    };
    let skip = usize::from(same);
    // Times increase strictly: a jump to where the arm was observed comes a millisecond later.
    let t0 = if same || a.trajectory.times.is_empty() {
        t0
    } else {
        t0 + 1e-3
    };
    let bt = b.trajectory;
    a.trajectory
        .times
        .extend(bt.times.iter().skip(skip).map(|t| t + t0));
    a.trajectory
        .positions
        .extend(bt.positions.into_iter().skip(skip));
    a.trajectory
        .velocities
        .extend(bt.velocities.into_iter().skip(skip));
    a.trajectory
        .accelerations
        .extend(bt.accelerations.into_iter().skip(skip));
    a.hand_path.extend(b.hand_path.into_iter().skip(skip));
    a.configurations.extend(b.configurations);
    a.motions.extend(b.motions);
    a.steps = b.steps;
    a.alternative = b.alternative;
    a.ik_seconds += b.ik_seconds;
    a.plan_seconds += b.plan_seconds;
    a
}

/// `motion` (P1..PN and its alternatives, solved for a grasp whose hand pose was `old`) for
/// the same object motion held by another grasp of the same object at `new` (both at the grasp,
/// world frame): P1 `T` becomes `T * old^-1 * new` and the follow-up actions are applied again
/// from it (see [`MotionOutcome::held_moved`]).
#[must_use]
pub fn motion_for_grasp(
    motion: &MotionOutcome,
    old: &Isometry3<f64>,
    new: &Isometry3<f64>,
) -> MotionOutcome {
    motion.hands_moved(&(old.inverse() * new))
}

/// What [`run_capture`] produced.
#[derive(Debug, Clone)]
pub struct CaptureRun {
    /// The pipeline's result (its trace holds the trajectory image too).
    pub run: Run,
    /// The execution plan (`None` with `plan_motion` off).
    pub execution: Option<Execution>,
    /// The `plan.json` document.
    pub plan: Plan,
    /// With a capture after the grasp: whether it had the arm's joint state (then the robot's
    /// pixels were left out and the hand moved on from where that state puts it; otherwise the
    /// hand was taken to be at the grasp).
    pub after_grasp_state: Option<bool>,
}

/// The whole of `copa run` on an observation: grasping on its first camera, motion planning on
/// `after_grasp`'s first camera (see [`after_grasp_views`]) or on the same view with the grasp
/// applied, and when `plan_motion_too`, the execution plan: from the observation's joint state
/// (or [`ExecutionSettings::start`]) through every pose on one view's world, or with
/// `after_grasp`, the grasp on the first capture's world and the rest from the second capture's
/// arm state (or the lift) on the second's. Then the trajectory drawn over the view, and with
/// `out` the files of `copa run`: `images/`, `plan.json` and `plan.mcap` (a failed run leaves
/// the images drawn so far).
///
/// # Errors
/// A boxed [`Failure`] naming the stage; its trace holds what was drawn and asked until then.
#[allow(clippy::too_many_arguments)]
pub fn run_capture<V: Vlm>(
    vlm: &Blocking<V>,
    instruction: &str,
    obs: &Observation,
    after_grasp: Option<&Observation>,
    settings: &PipelineSettings,
    execution: &ExecutionSettings,
    plan_motion_too: bool,
    out: Option<&Path>,
) -> Result<CaptureRun, Box<Failure>> {
    let fail = |error: PipelineError| {
        Box::new(Failure {
            error,
            trace: crate::Trace::default(),
        })
    };
    let robot = RobotCollision::panda().map_err(|e| fail(component(Stage::Planning, e)))?;
    let views = views_of(obs).map_err(fail)?;
    let after = match after_grasp {
        Some(o) => Some(after_grasp_views(o, &robot).map_err(fail)?),
        None => None,
    };
    let state = after.as_ref().and_then(|(_, s)| s.clone());
    let view = &views[0];
    let motion_views: &[View] = after.as_ref().map_or(&views, |(v, _)| v);
    let images = out.map(|o| o.join("images"));
    let hand_after = state.as_ref().map(|(hand, _)| crate::After::Observed {
        world_from_hand: *hand,
    });
    let mut r = match crate::run_after(
        vlm,
        instruction,
        view,
        &motion_views[0],
        hand_after.as_ref(),
        settings,
    ) {
        Ok(r) => r,
        Err(f) => {
            if let Some(dir) = &images {
                // Leave what the stages drew, so the failure can be looked at.
                let _ = f.trace.write_images(dir);
            }
            return Err(f);
        }
    };
    let poses: Vec<Isometry3<f64>> = r.poses().iter().map(|(_, p, _)| *p).collect();
    let mut exec = None;
    if plan_motion_too {
        let start = start_configuration(obs, &robot);
        let planned = if after.is_some() {
            let filter = SelfFilter::default();
            plan_grasp(
                view,
                &views[1..],
                &r.grasp,
                &robot,
                start.as_deref(),
                execution,
                &filter,
            )
            .and_then(|reach| {
                let from = match &state {
                    Some((_, q)) => q.clone(),
                    None => reach
                        .configurations
                        .last()
                        .map_or_else(|| reach.start.clone(), |c| c.1.clone()),
                };
                // The grasp executed may be a fall-back candidate: the rest is planned for it.
                let used = reach.grasp.as_deref().unwrap_or(&r.grasp);
                let motion = if state.is_none() && used.chosen != r.grasp.chosen {
                    motion_for_grasp(
                        &r.motion,
                        &r.grasp.grasp.world_from_hand,
                        &used.grasp.world_from_hand,
                    )
                } else {
                    r.motion.clone()
                };
                let rest = plan_motion(
                    &motion_views[0],
                    &motion_views[1..],
                    view,
                    used,
                    &motion,
                    &robot,
                    &from,
                    execution,
                    &filter,
                )?;
                Ok(one_after_the_other(reach, rest))
            })
        } else {
            plan_execution(
                &motion_views[0],
                &motion_views[1..],
                &r,
                &robot,
                start.as_deref(),
                execution,
            )
        };
        let e = match planned {
            Ok(e) => {
                if let Some(g) = &e.grasp {
                    r.grasp = (**g).clone();
                }
                e
            }
            Err(error) => {
                if let Some(dir) = &images {
                    let _ = r.trace.write_images(dir);
                }
                return Err(Box::new(Failure {
                    error,
                    trace: r.trace,
                }));
            }
        };
        r.trace.image(
            Stage::Planning,
            "trajectory.png",
            crate::draw::path(
                &crate::draw::poses(&view.rgb, &poses, view),
                &e.hand_path,
                view,
                [255, 60, 60],
            ),
        );
        exec = Some(e);
    } else {
        r.trace.image(
            Stage::Solve,
            "poses.png",
            crate::draw::poses(&view.rgb, &poses, view),
        );
    }
    let plan = plan_document(&r, exec.as_ref(), &obs.world_frame, "images");
    if let (Some(dir), Some(images)) = (out, &images) {
        let keep = |error: PipelineError, r: &Run| {
            Box::new(Failure {
                error,
                trace: r.trace.clone(),
            })
        };
        r.trace.write_images(images).map_err(|e| keep(e, &r))?;
        plan.write(&dir.join("plan.json"))
            .map_err(|e| keep(component(Stage::Output, e), &r))?;
        write_foxglove(&dir.join("plan.mcap"), obs, &plan, &robot).map_err(|e| keep(e, &r))?;
    }
    Ok(CaptureRun {
        run: r,
        execution: exec,
        plan,
        after_grasp_state: after.as_ref().map(|(_, s)| s.is_some()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use copa_constraints::PoseStep;
    use copa_plan::World;

    /// Points on the surface of the arm's fine spheres at `q`: what a camera sees of the arm.
    fn arm_surface(robot: &RobotCollision, q: &[f64]) -> Vec<Point3<f64>> {
        let mut out = Vec::new();
        for (link, pose) in robot.link_poses(q).expect("link poses") {
            let Some(s) = robot.link_spheres(&link) else {
                continue;
            };
            for sp in &s.spheres {
                for k in 0..6 {
                    let mut d = Vector3::zeros();
                    d[k / 2] = if k % 2 == 0 { 1.0 } else { -1.0 };
                    out.push(pose * (sp.center + d * sp.radius));
                }
            }
        }
        out
    }

    #[test]
    fn the_self_filter_removes_the_arm_and_keeps_the_rest() {
        let robot = RobotCollision::panda().expect("shipped Panda");
        let q = ExecutionSettings::default().start;
        let arm = arm_surface(&robot, &q);
        assert!(arm.len() > 100);
        // A post beside the arm that must stay.
        let post: Vec<Point3<f64>> = (0..20)
            .map(|k| Point3::new(0.6, 0.4, 0.02 * f64::from(k)))
            .collect();
        let mut cloud = arm.clone();
        cloud.extend(&post);

        // Unfiltered, the arm's own points put the arm in collision with itself.
        let mut world = World::new();
        world.add_point_cloud("scene", &cloud, 0.01).expect("cloud");
        assert!(!Checker::new(world, robot.clone()).is_valid(&q));

        let spheres =
            robot_spheres(&robot, &q, SelfFilter::default().robot_padding).expect("spheres");
        let kept: Vec<Point3<f64>> = cloud
            .iter()
            .copied()
            .filter(|p| !inside_any(&spheres, p))
            .collect();
        assert_eq!(kept.len(), post.len(), "only the post remains");
        let mut world = World::new();
        world.add_point_cloud("scene", &kept, 0.01).expect("cloud");
        assert!(Checker::new(world, robot.clone()).is_valid(&q));
    }

    #[test]
    fn points_in_the_padded_box_are_the_held_objects() {
        let pose = Isometry3::translation(0.5, 0.0, 0.3);
        let half = Vector3::new(0.05, 0.02, 0.01);
        assert!(inside_box(&pose, &half, 0.0, &Point3::new(0.54, 0.01, 0.3)));
        assert!(!inside_box(&pose, &half, 0.0, &Point3::new(0.56, 0.0, 0.3)));
        assert!(inside_box(&pose, &half, 0.02, &Point3::new(0.56, 0.0, 0.3)));
        assert!(!inside_box(
            &pose,
            &half,
            0.02,
            &Point3::new(0.5, 0.0, 0.35)
        ));
    }

    /// The shipped tabletop view, the oracle's grasp and motion on it, and the lift configuration.
    fn hammer() -> (View, GraspOutcome, MotionOutcome, Vec<f64>) {
        use crate::oracle::{HAMMER_CONSTRAINTS, OracleTask, oracle};
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/captures/tabletop");
        let capture = copa_capture::folder::CaptureFolder::open(&dir).expect("shipped capture");
        let name = capture.frames()[0].clone();
        let view = View::from_frame(&capture.load(&name).expect("frame")).expect("view");
        let parts = copa_perception::import::read_mask_folder(&dir.join("masks")).expect("masks");
        let settings = PipelineSettings::seeded(7);
        let task = OracleTask {
            grasp_part: "hammer_handle".into(),
            task_parts: vec!["hammer_head".into(), "nail".into()],
            constraints: HAMMER_CONSTRAINTS.into(),
        };
        let vlm = Blocking::new(oracle(&view, &settings.grasp, parts, task).expect("oracle"))
            .expect("runtime");
        let mut trace = crate::Trace::default();
        let grasp =
            crate::task_oriented_grasp(&vlm, "hammer the nail", &view, &settings.grasp, &mut trace)
                .expect("grasp");
        let motion = crate::task_aware_motion(
            &vlm,
            "hammer the nail",
            &view,
            &grasp,
            true,
            &settings.motion,
            &mut trace,
        )
        .expect("motion");
        let robot = RobotCollision::panda().expect("Panda");
        let reach = plan_grasp(
            &view,
            &[],
            &grasp,
            &robot,
            None,
            &ExecutionSettings::default(),
            &SelfFilter::default(),
        )
        .expect("the grasp is planned");
        let names: Vec<&str> = reach.configurations.iter().map(|c| c.0.as_str()).collect();
        assert_eq!(names, ["pre-grasp", "grasp", "lift"]);
        let lift = reach.configurations[2].1.clone();
        (view, grasp, motion, lift)
    }

    #[test]
    fn the_motion_plans_with_the_arm_and_the_held_object_in_view() {
        let (view, grasp, motion, lift) = hammer();
        let robot = RobotCollision::panda().expect("Panda");
        let settings = ExecutionSettings::default();
        // O1: the same camera, now seeing the arm at the lift configuration and the object in
        // its hand (points on the arm's spheres and in the held object's box, drawn over the
        // pixels they project to, nearest first).
        let mut seen = arm_surface(&robot, &lift);
        let (_, link_from_tcp) = tcp_solver(&robot, &settings).expect("tcp");
        let held = held_points(&view, &grasp);
        let hand_then = grasp.grasp.world_from_hand;
        let hand_now = robot.frame_pose("panda_hand", &lift).expect("hand pose") * link_from_tcp;
        seen.extend(held.iter().map(|p| hand_now * (hand_then.inverse() * p)));
        let (w, h) = (view.cloud.width(), view.cloud.height());
        let mut points = view.cloud.points().to_vec();
        let camera_from_world = view.world_from_camera.inverse();
        let mut drawn = 0;
        for p in &seen {
            let c = camera_from_world * p;
            let Some(px) = view.camera.project(&c) else {
                continue;
            };
            let (u, v) = (px.x.round() as i64, px.y.round() as i64);
            if u < 0 || v < 0 || u >= w as i64 || v >= h as i64 {
                continue;
            }
            let i = v as usize * w + u as usize;
            let old = camera_from_world * points[i];
            if !copa_geom::cloud::is_finite(&points[i]) || c.z < old.z {
                points[i] = *p;
                drawn += 1;
            }
        }
        assert!(drawn > 200, "only {drawn} pixels show the arm");
        let o1 = View {
            cloud: copa_geom::cloud::OrganizedCloud::from_points(w, h, points).expect("cloud"),
            ..view.clone()
        };

        // Without the self filter the arm stands in its own points.
        let (world, _) =
            world_filtered(&o1, &[], &grasp, None, &settings, false, &|_| false).expect("world");
        assert!(!Checker::new(world, robot.clone()).is_valid(&lift));

        let exec = plan_motion(
            &o1,
            &[],
            &view,
            &grasp,
            &motion,
            &robot,
            &lift,
            &settings,
            &SelfFilter::default(),
        )
        .expect("the motion is planned from the lift with the arm in view");
        let names: Vec<&str> = exec.configurations.iter().map(|c| c.0.as_str()).collect();
        assert_eq!(names, ["P1", "P2"]);
        assert_eq!(exec.trajectory.positions.first(), Some(&lift));
        assert!(exec.motions.iter().all(|m| m.holding));
        let steps = match exec.alternative {
            None => &motion.steps,
            Some(i) => &motion.alternatives[i],
        };
        let end = exec.hand_path.last().expect("hand path");
        let target = steps[1].world_from_hand.translation.vector;
        assert!((end.coords - target).norm() < 1e-3, "{end:?} vs {target:?}");
    }

    #[test]
    fn an_unreachable_grasp_falls_back_to_the_next_kept_candidate() {
        let (view, mut grasp, motion, _) = hammer();
        let robot = RobotCollision::panda().expect("Panda");
        let settings = ExecutionSettings::default();
        assert!(
            grasp.kept_candidates.len() > 1,
            "the part keeps several candidates"
        );
        assert_eq!(grasp.kept_candidates[0], grasp.chosen);
        // The chosen candidate moved 3 m away: out of the arm's reach.
        let chosen = grasp.chosen;
        let far = Isometry3::translation(3.0, 0.0, 0.0) * grasp.grasp.world_from_hand;
        grasp.candidates[chosen].world_from_hand = far;
        let grasp = grasp.with_candidate(chosen).expect("in range");
        let exec = plan_grasp(
            &view,
            &[],
            &grasp,
            &robot,
            None,
            &settings,
            &SelfFilter::default(),
        )
        .expect("another candidate is reachable");
        let used = exec.grasp_candidate.expect("the grasp was planned here");
        assert_ne!(used, chosen);
        assert!(grasp.kept_candidates.contains(&used));
        let g = exec.grasp.as_deref().expect("the grasp used");
        assert_eq!(g.chosen, used);
        assert_eq!(g.grasp, grasp.candidates[used]);
        // Its own pre-grasp (10 cm back along its approach) and lift (10 cm, up or back).
        let at = g.grasp.world_from_hand.translation.vector;
        let back = g.pre_grasp.translation.vector - at;
        assert!((back + g.grasp.approach() * 0.10).norm() < 1e-9, "{back}");
        let up = g.lift.translation.vector - at;
        let want = crate::grasping::lift_offset(&g.grasp.approach(), &g.up(), 0.10);
        assert!((up - want).norm() < 1e-9, "{up}");
        // The hand ends at that lift.
        let end = exec.hand_path.last().expect("path");
        assert!((end.coords - g.lift.translation.vector).norm() < 1e-3);

        // The motion for the grasp used moves the object the same way.
        let moved = motion_for_grasp(
            &motion,
            &grasp.grasp.world_from_hand,
            &g.grasp.world_from_hand,
        );
        for (a, b) in motion.steps.iter().zip(&moved.steps) {
            let object_a = a.world_from_hand * grasp.grasp.world_from_hand.inverse();
            let object_b = b.world_from_hand * g.grasp.world_from_hand.inverse();
            assert!(
                (object_a.to_homogeneous() - object_b.to_homogeneous())
                    .abs()
                    .max()
                    < 1e-9
            );
        }
        assert_eq!(moved.alternatives.len(), motion.alternatives.len());

        // With no candidate reachable, the first one's error comes back.
        let mut none = grasp.clone();
        for c in &mut none.candidates {
            c.world_from_hand = Isometry3::translation(3.0, 0.0, 0.0) * c.world_from_hand;
        }
        let e = plan_grasp(
            &view,
            &[],
            &none,
            &robot,
            None,
            &settings,
            &SelfFilter::default(),
        )
        .expect_err("nothing reachable");
        assert!(e.is_infeasible(), "{e}");
        assert_eq!(e.stage(), Stage::Ik, "{e}");
    }

    #[test]
    fn an_unreachable_motion_says_what_stopped_each_alternative() {
        let (view, grasp, motion, lift) = hammer();
        let robot = RobotCollision::panda().expect("Panda");
        let settings = ExecutionSettings::default();
        let moved = |by: &dyn Fn(&Isometry3<f64>) -> Isometry3<f64>| -> Vec<PoseStep> {
            motion
                .steps
                .iter()
                .map(|s| PoseStep {
                    world_from_hand: by(&s.world_from_hand),
                    ..s.clone()
                })
                .collect()
        };
        // As solved and the first alternative: 3 m away. The second: the hand 5 cm into the
        // table, which the arm reaches but may not enter.
        let far = moved(&|t| Isometry3::translation(3.0, 0.0, 0.0) * t);
        let sunk = moved(&|t| Isometry3::translation(0.0, 0.0, -t.translation.vector.z - 0.05) * t);
        let mut m = motion.clone();
        m.steps.clone_from(&far);
        m.alternatives = vec![far, sunk];
        let e = plan_motion(
            &view,
            &[],
            &view,
            &grasp,
            &m,
            &robot,
            &lift,
            &settings,
            &SelfFilter::default(),
        )
        .expect_err("nothing reachable");
        let text = e.to_string();
        assert_eq!(e.stage(), Stage::Ik, "{text}");
        assert!(
            text.contains(
                "the 2 alternatives turned about the vertical: 1 in collision at P1, 1 out of reach at P1"
            ),
            "{text}"
        );
        assert!(text.contains("the first, P1: "), "{text}");
    }

    #[test]
    fn a_bad_start_is_bad_input() {
        let robot = RobotCollision::panda().expect("Panda");
        let e = check_start(&robot, &[0.0; 3]).expect_err("three joints");
        assert_eq!(e.stage(), Stage::Planning);
        assert!(!e.is_infeasible() && !e.is_provider());
        assert!(check_start(&robot, &[f64::NAN; 7]).is_err());
    }

    /// The shipped tabletop capture as an observation (no joint state).
    fn tabletop_observation() -> Observation {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/captures/tabletop");
        copa_capture::open(&dir, &copa_capture::ObservationOptions::default()).expect("capture")
    }

    #[test]
    fn a_second_capture_plans_the_grasp_on_the_first_and_the_rest_from_the_observed_arm() {
        use crate::oracle::{HAMMER_CONSTRAINTS, OracleTask, oracle};
        let obs = tabletop_observation();
        let settings = PipelineSettings::seeded(7);
        let view = &views_of(&obs).expect("views")[0];
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/captures/tabletop");
        let parts = copa_perception::import::read_mask_folder(&dir.join("masks")).expect("masks");
        let task = OracleTask {
            grasp_part: "hammer_handle".into(),
            task_parts: vec!["hammer_head".into(), "nail".into()],
            constraints: HAMMER_CONSTRAINTS.into(),
        };
        let vlm = Blocking::new(oracle(view, &settings.grasp, parts, task).expect("oracle"))
            .expect("runtime");
        let exec = ExecutionSettings::default();
        let once = run_capture(
            &vlm,
            "hammer the nail",
            &obs,
            None,
            &settings,
            &exec,
            true,
            None,
        )
        .unwrap_or_else(|f| panic!("one capture: {f}"));
        assert_eq!(once.after_grasp_state, None);

        // The second capture without a joint state: the hand is taken to be at the grasp, the
        // grasp is planned on the first capture and the rest from the lift.
        let twice = run_capture(
            &vlm,
            "hammer the nail",
            &obs,
            Some(&obs),
            &settings,
            &exec,
            true,
            None,
        )
        .unwrap_or_else(|f| panic!("two captures: {f}"));
        assert_eq!(twice.after_grasp_state, Some(false));
        let e = twice.execution.as_ref().expect("planned");
        let names: Vec<&str> = e.configurations.iter().map(|c| c.0.as_str()).collect();
        assert_eq!(names, ["pre-grasp", "grasp", "lift", "P1", "P2"]);
        assert!(e.trajectory.times.windows(2).all(|w| w[1] > w[0]));
        assert_eq!(e.trajectory.positions.len(), e.hand_path.len());

        // With the arm's joint state in the second capture (at the lift), its pixels are left
        // out and the motion starts from it.
        let robot = RobotCollision::panda().expect("Panda");
        let lift = e.configurations[2].1.clone();
        let mut after = obs.clone();
        let mut name: Vec<String> = robot.chain().joint_names().to_vec();
        let mut position = lift.clone();
        name.extend([
            "panda_finger_joint1".to_owned(),
            "panda_finger_joint2".to_owned(),
        ]);
        position.extend([0.01, 0.01]);
        after.joint_state = Some(copa_capture::messages::JointStateMsg {
            stamp_ns: 0,
            name,
            position,
            velocity: Vec::new(),
            effort: Vec::new(),
        });
        let (views, state) = after_grasp_views(&after, &robot).expect("views after the grasp");
        let (hand, q) = state.expect("the joint state names every arm joint");
        assert_eq!(q, lift);
        assert!((hand.translation.vector - twice.run.grasp.lift.translation.vector).norm() < 1e-3);
        assert!(
            views[0].robot.as_ref().is_some_and(|m| m.count() > 0),
            "the arm is in view"
        );
        let observed = run_capture(
            &vlm,
            "hammer the nail",
            &obs,
            Some(&after),
            &settings,
            &exec,
            true,
            None,
        )
        .unwrap_or_else(|f| panic!("two captures with the arm's state: {f}"));
        assert_eq!(observed.after_grasp_state, Some(true));
        let e2 = observed.execution.as_ref().expect("planned");
        let lift_index = e2
            .configurations
            .iter()
            .position(|c| c.0 == "lift")
            .expect("lift");
        let p1 = &e2.configurations[lift_index + 1];
        assert_eq!(p1.0, "P1");
    }
}
