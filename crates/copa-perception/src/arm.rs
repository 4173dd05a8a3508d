//! Robot-arm masks: the pixels a robot's collision spheres cover in a camera, and dropping the
//! segments that are mostly arm (marks on the arm confuse the VLM, grasps on it are useless).
//!
//! [`ArmModel`] places copa-robot's fitted collision spheres by forward kinematics of the whole
//! robot tree (arm and fingers) at a joint state, in the world frame; [`arm_mask`] ray-casts those
//! spheres into a camera and [`drop_arm_segments`] removes the segments that are mostly arm.
//! [`ArmModel::mask`] does both steps of the mask for one camera.
//!
//! The robot's root link sits at [`ArmModel::world_from_root`] in the world; copa's world frame is
//! the robot base frame, so that is the identity unless the arm is mounted elsewhere.
//!
//! ```
//! use copa_perception::arm::ArmModel;
//! use copa_robot::{CollisionSpheres, Robot};
//!
//! let urdf = r#"<robot name="stick">
//!   <link name="base"/> <link name="pole"/>
//!   <joint name="lift" type="prismatic">
//!     <parent link="base"/> <child link="pole"/> <axis xyz="0 0 1"/>
//!     <limit lower="0" upper="0.5" effort="10" velocity="1"/>
//!   </joint>
//! </robot>"#;
//! let spheres = r#"{"format": "copa-collision-spheres/1", "robot": "stick", "tolerance": 0.01,
//!   "links": [{"link": "pole", "bound": [0, 0, 0, 0.05], "coarse": [[0, 0, 0, 0.05]],
//!              "coarse_excess": 0.0, "spheres": [[0, 0, 0, 0.05]], "worst_excess": 0.0,
//!              "mesh_vertices": 0}]}"#;
//! let robot = Robot::from_urdf_str(urdf, "stick.urdf")?;
//! let spheres = CollisionSpheres::from_json_str(spheres, "stick.json")?;
//! let arm = ArmModel::new(robot, &spheres)?;
//! let state = arm.joint_values(&["lift".to_string()], &[0.3])?;
//! assert!(state.missing.is_empty());
//! let placed = arm.spheres(&state.values)?;
//! assert!((placed[0].0.z - 0.3).abs() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use copa_geom::camera::PinholeCamera;
use copa_geom::mask::Mask;
use copa_robot::{CollisionSpheres, Robot};
use nalgebra::{Isometry3, Point2, Point3};

use crate::PerceptionError;
use crate::segment::Segment;

/// Which of a link's fitted sphere sets [`ArmModel`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SphereLevel {
    /// The fine spheres (tight: a few millimetres beyond the link surface).
    #[default]
    Fine,
    /// The coarse spheres (a few dozen per robot, centimetres beyond the surface; much faster).
    Coarse,
}

/// A robot's collision spheres, ready to be placed at a joint state.
#[derive(Debug, Clone)]
pub struct ArmModel {
    robot: Robot,
    /// Per link with spheres: index into [`Robot::links`] and its spheres (centre in the link
    /// frame, radius).
    links: Vec<(usize, Vec<WorldSphere>)>,
    /// The robot's root link in the world (identity: the world is the robot base frame).
    pub world_from_root: Isometry3<f64>,
}

/// Joint values for [`ArmModel::spheres`] matched from named positions (a joint state message).
#[derive(Debug, Clone, PartialEq)]
pub struct JointValues {
    /// One value per active joint of the robot, in the order of `Robot::active_joints`.
    pub values: Vec<f64>,
    /// Active joints the state did not name; they are at 0 clamped into their limits.
    pub missing: Vec<String>,
}

impl ArmModel {
    /// The robot with its fine collision spheres.
    ///
    /// # Errors
    /// [`PerceptionError::Arm`] when a link of `spheres` is not in `robot`.
    pub fn new(robot: Robot, spheres: &CollisionSpheres) -> Result<ArmModel, PerceptionError> {
        ArmModel::with_level(robot, spheres, SphereLevel::Fine)
    }

    /// The robot with the chosen level of its collision spheres.
    ///
    /// # Errors
    /// [`PerceptionError::Arm`] when a link of `spheres` is not in `robot`.
    pub fn with_level(
        robot: Robot,
        spheres: &CollisionSpheres,
        level: SphereLevel,
    ) -> Result<ArmModel, PerceptionError> {
        let mut links = Vec::with_capacity(spheres.links.len());
        for l in &spheres.links {
            let index = robot
                .link_index(&l.link)
                .map_err(|_| PerceptionError::Arm {
                    robot: robot.name().to_string(),
                    message: format!(
                        "the collision spheres name link `{}`, which the robot lacks",
                        l.link
                    ),
                })?;
            let set = match level {
                SphereLevel::Fine => &l.spheres,
                SphereLevel::Coarse => &l.coarse,
            };
            links.push((index, set.iter().map(|s| (s.center, s.radius)).collect()));
        }
        Ok(ArmModel {
            robot,
            links,
            world_from_root: Isometry3::identity(),
        })
    }

    /// Reads the robot's URDF and its collision-sphere JSON file.
    ///
    /// # Errors
    /// [`PerceptionError::Robot`] for an unreadable or malformed file, and the errors of
    /// [`ArmModel::new`].
    pub fn from_files(
        urdf: &std::path::Path,
        spheres: &std::path::Path,
    ) -> Result<ArmModel, PerceptionError> {
        let robot = Robot::from_urdf_file(urdf)?;
        let spheres = CollisionSpheres::from_file(spheres)?;
        ArmModel::new(robot, &spheres)
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// Number of spheres placed by [`ArmModel::spheres`].
    pub fn sphere_count(&self) -> usize {
        self.links.iter().map(|(_, s)| s.len()).sum()
    }

    /// Matches a named joint state (`names[k]` at `positions[k]`, as in a ROS `JointState`) to the
    /// robot's active joints; names the robot lacks are ignored.
    ///
    /// # Errors
    /// [`PerceptionError::Arm`] when the lists differ in length or a matched position is not
    /// finite.
    pub fn joint_values(
        &self,
        names: &[String],
        positions: &[f64],
    ) -> Result<JointValues, PerceptionError> {
        if names.len() != positions.len() {
            return Err(PerceptionError::Arm {
                robot: self.robot.name().to_string(),
                message: format!(
                    "the joint state has {} names but {} positions",
                    names.len(),
                    positions.len()
                ),
            });
        }
        let joints = self.robot.joints();
        let mut values = Vec::with_capacity(self.robot.active_joints().len());
        let mut missing = Vec::new();
        for &j in self.robot.active_joints() {
            let joint = &joints[j];
            match names.iter().position(|n| *n == joint.name) {
                Some(k) if positions[k].is_finite() => values.push(positions[k]),
                Some(k) => {
                    return Err(PerceptionError::Arm {
                        robot: self.robot.name().to_string(),
                        message: format!("joint `{}` is at {}", joint.name, positions[k]),
                    });
                }
                None => {
                    missing.push(joint.name.clone());
                    values.push(0.0f64.clamp(
                        joint.limits.lower.min(joint.limits.upper),
                        joint.limits.upper.max(joint.limits.lower),
                    ));
                }
            }
        }
        Ok(JointValues { values, missing })
    }

    /// Every collision sphere in the world at `active` (one value per active joint, in the order
    /// of `Robot::active_joints`).
    ///
    /// # Errors
    /// [`PerceptionError::Robot`] when `active` has the wrong length.
    pub fn spheres(&self, active: &[f64]) -> Result<Vec<WorldSphere>, PerceptionError> {
        let poses = self.robot.link_poses(active)?;
        let mut out = Vec::with_capacity(self.sphere_count());
        for (link, spheres) in &self.links {
            let world_from_link = self.world_from_root * poses[*link];
            out.extend(spheres.iter().map(|(c, r)| (world_from_link * c, *r)));
        }
        Ok(out)
    }

    /// The arm's pixels in one camera at `active` (see [`arm_mask`] for `depth` and
    /// `depth_tolerance`).
    ///
    /// # Errors
    /// As [`ArmModel::spheres`], and [`PerceptionError::Size`] when `depth` does not have the
    /// camera's size.
    pub fn mask(
        &self,
        active: &[f64],
        camera: &PinholeCamera,
        world_from_camera: &Isometry3<f64>,
        depth: Option<&[f32]>,
        depth_tolerance: f64,
    ) -> Result<Mask, PerceptionError> {
        let n = camera.width as usize * camera.height as usize;
        if let Some(d) = depth
            && d.len() != n
        {
            return Err(PerceptionError::Size {
                what: "depth image vs camera".into(),
                expected: format!("{n} pixels"),
                got: format!("{} pixels", d.len()),
            });
        }
        let spheres = self.spheres(active)?;
        Ok(arm_mask(
            &spheres,
            camera,
            world_from_camera,
            depth,
            depth_tolerance,
        ))
    }
}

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
