//! copa-plan: collision-free motion planning for a URDF arm (the Franka Panda ships with it).
//!
//! - [`World`]: named obstacles (boxes, spheres, cylinders, capsules, triangle meshes, voxelised
//!   point clouds) with a bounding-volume hierarchy, built by hand or from a MoveIt scene
//!   ([`moveit::load_scene`]); [`World::intersects_shape`] tests any parry shape exactly.
//! - [`RobotCollision`]: the arm's chain with the fitted collision spheres of copa-robot
//!   (bounding sphere, coarse and fine spheres per link), the SRDF's disabled pairs, velocity and
//!   acceleration limits; [`RobotCollision::panda`] loads the shipped Panda.
//! - [`Checker`]: world, robot, allowed-collision matrix and attached objects;
//!   [`Checker::is_valid`] (fast, conservative, allocation-free, thread-safe),
//!   [`Checker::check`] (names the links and objects in contact) and
//!   [`Checker::motion_valid`] (straight joint motions proven free along their whole length:
//!   intervals tested at their middles with the spheres grown by how far they can move within
//!   them, halved where a part is not yet proven; see "Continuous motion checks" below).
//! - [`rrt_connect`], [`simplify()`], [`time_parameterize`], [`validate_path`] and [`plan`], which
//!   does them all and never returns a trajectory that fails the final check at 64 samples per
//!   radian.
//!
//! ## Conventions
//! - SI units: metres, radians, seconds. The world frame is the robot's base frame (z up).
//! - Joint vectors hold one value per joint of the planned chain, base first (the order of
//!   [`copa_robot::Chain::joint_names`]). Distances between configurations are Euclidean in
//!   joint space; "resolution" is samples per radian of that distance.
//! - Cylinders and capsules are about their local z axis; box sizes are half extents here (MoveIt
//!   files give full extents, converted on reading).
//! - Randomness comes from [`PlannerSettings::seed`]: the same inputs and seed give the same path.
//!
//! ## Geometry, precision and parry
//! parry3d 0.25 is used because it is built on nalgebra 0.34, the workspace's version: shapes and
//! poses cross over by a cast, with no second linear-algebra library (parry 0.31 moved to glam).
//! The hot loop works in f32 (parry's precision) on flat arrays with closed-form sphere tests
//! against boxes, spheres, cylinders and capsules, and parry's queries for meshes and attached
//! objects; every sphere radius is padded by [`world::SPHERE_PAD`] (10 um) so rounding can add
//! contacts but never hide one. All f64-to-f32 conversion lives in one private module.
//!
//! ## Continuous motion checks
//! A point of a link moves, when joint `j` turns by `dq`, by at most `|dq|` times its distance
//! from joint `j`'s axis. Those distances are bounded once per link and joint, whatever the
//! configuration (by the lengths between consecutive joint origins, fixed in one body each, plus
//! the distance from the last joint to the farthest sphere centre). [`Checker::motion_valid`]
//! tests an interval of a motion at its middle with every sphere grown by half the interval's
//! worth of that bound. For a link against the world the growth is tightened, where the bound
//! touches something, from the link's velocity at the middle: over half an interval `h` a point
//! moves by at most `h |v| + h^2 A / 2`, where `|v|` is at most the bound centre's speed plus
//! the link's angular speed times its spread (the joint velocities summed as vectors, not as
//! magnitudes) and `A` bounds the acceleration of the link's points for joints moving at
//! constant rates (from the same distance bounds). For self pairs it is tightened with the
//! second link's actual distances from the axes of the joints between the two. A free grown
//! test proves the whole interval free. The first intervals are the
//! fewest equal ones (an odd number, so that the middle one is centred on the motion's
//! middle, which is tested first) in which no part grows by more than 20 cm, visited in
//! bisection order; intervals are halved, breadth first, and each part (a link against the
//! world, or a self pair) is dropped from the halves of an interval over which it is proven
//! free, so a
//! motion far from every obstacle is proven by a handful of configurations and one that passes
//! near a shape by as many as its clearance needs; a part still unproven when the growth is
//! below 20 um refuses the motion. So a returned path passes [`validate_path`] at any
//! resolution, and [`plan`] never has to re-plan. (With attached objects the motion is first cut
//! into the resolution's equal intervals, 32 per radian by default, then halved where needed.)
//! [`MotionCheck::Sampled`] keeps the plain sampled test at the resolution (contacts between
//! samples go unseen).
//!
//! Forward kinematics for these tests is formed in f64 and rounded once to f32 (the poses match
//! copa-robot's chain to f32 rounding).
//!
//! ## Example
//! ```
//! use copa_plan::{Checker, PlannerSettings, RobotCollision, World, plan};
//! use nalgebra::{Isometry3, Vector3};
//!
//! let mut world = World::new();
//! world.add_box("table", &Isometry3::translation(0.5, 0.0, -0.05), Vector3::new(0.4, 0.6, 0.05))?;
//! let checker = Checker::new(world, RobotCollision::panda()?);
//! let start = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
//! let goal = vec![0.8, 0.2, 0.0, -2.0, 0.0, 2.2, 0.785];
//! let result = plan(&checker, &start, &[goal], &PlannerSettings::default())?;
//! assert!(result.report.solved());
//! let trajectory = result.trajectory.expect("a solved plan has a trajectory");
//! assert!(trajectory.duration() > 0.0);
//! # Ok::<(), copa_plan::PlanError>(())
//! ```

#![warn(missing_docs)]

mod checker;
mod convert;
mod error;
mod kin;
pub mod moveit;
mod robot;
mod rrt;
mod simplify;
mod trajectory;
pub mod world;

pub use checker::{
    AllowedCollisions, CheckScratch, Checker, Contact, ContactKind, DEFAULT_RESOLUTION,
    MotionCheck, VALIDATION_RESOLUTION, Validity, distance,
};
pub use error::{PlanError, Result};
pub use moveit::{
    AttachedObject, Request, Scene, SceneObject, ShapeSpec, load_request, load_scene,
};
pub use robot::{
    DEFAULT_ACCELERATION_LIMIT, PANDA_ACCELERATION_LIMITS, PANDA_FINGER_JOINT,
    PANDA_FINGER_OPENING, RobotCollision,
};
pub use rrt::{
    DEFAULT_DOMAIN_RADIUS, MAX_REJECTED, PlanReport, PlanStatus, PlannerSettings, Sampler,
    rrt_connect,
};
pub use simplify::{SimplifyReport, path_length, simplify};
pub use trajectory::{
    Trajectory, time_as_one_motion, time_parameterize, validate_path, validate_trajectory,
};
pub use world::World;

/// The parry3d version this crate is built on, for callers that build their own shapes.
pub use parry3d;

use serde::Serialize;

/// Everything [`plan`] produced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plan {
    /// The search's report (its path is the raw RRT-Connect path).
    pub report: PlanReport,
    /// The simplification report, when solved.
    pub simplify: Option<SimplifyReport>,
    /// The simplified path, when solved.
    pub path: Vec<Vec<f64>>,
    /// The time-parameterised trajectory, when solved; it passed [`validate_trajectory`] at
    /// [`VALIDATION_RESOLUTION`].
    pub trajectory: Option<Trajectory>,
}

/// Plans, simplifies, times and validates: the full pipeline.
///
/// A planning outcome other than success comes back as the report's status, with no path. A
/// solved path is simplified, timed within the robot's velocity and acceleration limits (scaled
/// by the settings) and re-validated at [`VALIDATION_RESOLUTION`]. With the checker's default
/// swept motion test ([`Checker::motion_is_proven`]) every motion of the path is proven free
/// along its length, so that check passes by construction. With sampled motions
/// ([`MotionCheck::Sampled`]), a path or trajectory that fails it (a contact between the samples
/// of the planning resolution) is planned once more with motions checked at twice
/// [`VALIDATION_RESOLUTION`] (the report is then that of the second search). A failure of the
/// final check is an error, never an output.
///
/// # Errors
/// [`PlanError::BadSetting`], [`PlanError::WrongDof`], [`PlanError::InvalidTrajectory`].
pub fn plan(
    checker: &Checker,
    start: &[f64],
    goals: &[Vec<f64>],
    settings: &PlannerSettings,
) -> Result<Plan> {
    let robot = checker.robot();
    let vel: Vec<f64> = robot
        .velocity_limits()
        .iter()
        .map(|v| v * settings.velocity_scale)
        .collect();
    let acc: Vec<f64> = robot
        .acceleration_limits()
        .iter()
        .map(|a| a * settings.acceleration_scale)
        .collect();
    // The second attempt checks motions at twice the validation resolution, so that a contact
    // between the samples of the planning resolution is found while planning.
    let fine = PlannerSettings {
        resolution: settings.resolution.max(2.0 * VALIDATION_RESOLUTION),
        ..settings.clone()
    };
    let attempts: &[&PlannerSettings] =
        if fine.resolution > settings.resolution && !checker.motion_is_proven() {
            &[settings, &fine]
        } else {
            &[settings]
        };
    let mut outcome = None;
    for (k, attempt) in attempts.iter().enumerate() {
        let report = rrt_connect(checker, start, goals, attempt)?;
        if !report.solved() {
            return Ok(Plan {
                report,
                simplify: None,
                path: Vec::new(),
                trajectory: None,
            });
        }
        let (path, simplify_report) = simplify(checker, &report.path, attempt);
        let checked = validate_path(checker, &path, VALIDATION_RESOLUTION).and_then(|()| {
            let trajectory = time_parameterize(
                &path,
                robot.chain().joint_names(),
                &vel,
                &acc,
                settings.rate_hz,
            )?;
            validate_trajectory(checker, &trajectory, VALIDATION_RESOLUTION)?;
            Ok(trajectory)
        });
        match checked {
            Ok(trajectory) => {
                outcome = Some((report, simplify_report, path, trajectory));
                break;
            }
            Err(e) if k + 1 == attempts.len() => return Err(e),
            Err(_) => {}
        }
    }
    let Some((report, simplify_report, path, trajectory)) = outcome else {
        return Err(PlanError::InvalidTrajectory {
            segment: 0,
            fraction: 0.0,
            detail: "no attempt was made".into(),
        });
    };
    Ok(Plan {
        report,
        simplify: Some(simplify_report),
        path,
        trajectory: Some(trajectory),
    })
}
