//! `plan.json`: what copa decided, in a versioned schema.
//!
//! A [`Plan`] holds the chosen grasp and its candidates, the post-grasp poses, the joint trajectory
//! with times, the part elements (vectors and surfaces) it reasoned about, every VLM exchange, the
//! stage images and the stage timings. The pipeline fills it; this module defines, writes and reads
//! it. All poses are `world_from_hand` (the hand frame: z = approach, y = finger closing direction)
//! in the plan's `world_frame`, metres, quaternions `x y z w`; times are seconds from the start of
//! the trajectory; joint positions radians (metres for prismatic joints).
//!
//! The JSON Schema of the format is generated from these types ([`plan_json_schema`]) and shipped
//! as `schema/plan.schema.json` in this crate. [`PLAN_SCHEMA`] names the version; a reader accepts
//! the same major version and rejects others.
//!
//! ```
//! use copa_capture::plan::{Plan, Pose};
//! let mut plan = Plan::new("hammer the nail", "panda_link0");
//! plan.poses.push(copa_capture::plan::PlanPose {
//!     name: "pre-grasp".into(),
//!     pose: Pose::identity(),
//! });
//! let text = plan.to_json();
//! let back = Plan::from_json(std::path::Path::new("plan.json"), &text)?;
//! assert_eq!(back, plan);
//! # Ok::<(), copa_capture::CaptureError>(())
//! ```

use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::CaptureError;

/// The schema name and version written in every plan.
pub const PLAN_SCHEMA: &str = "copa.plan/1";

/// A rigid pose: translation (metres) and rotation (quaternion `x y z w`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Pose {
    /// Translation, metres.
    pub translation: [f64; 3],
    /// Rotation, unit quaternion `x y z w`.
    pub rotation_xyzw: [f64; 4],
}

impl Pose {
    /// The identity.
    pub fn identity() -> Pose {
        Pose {
            translation: [0.0; 3],
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
        }
    }

    /// The pose of an isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Pose {
        let t = iso.translation.vector;
        let q = iso.rotation;
        Pose {
            translation: [t.x, t.y, t.z],
            rotation_xyzw: [q.i, q.j, q.k, q.w],
        }
    }

    /// The isometry (the quaternion is normalised; a zero quaternion gives the identity rotation).
    pub fn isometry(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.rotation_xyzw;
        let q = Quaternion::new(w, x, y, z);
        let rotation = if q.norm() > 1e-12 {
            UnitQuaternion::from_quaternion(q)
        } else {
            UnitQuaternion::identity()
        };
        Isometry3::from_parts(
            Translation3::from(Vector3::from(self.translation)),
            rotation,
        )
    }
}

/// A grasp: the hand's pose and how wide it opens.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Grasp {
    /// `world_from_hand`.
    pub pose: Pose,
    /// Gripper opening, metres.
    pub width: f64,
    /// Score of the proposer (higher is better).
    pub score: f64,
}

/// The grasping stage's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct GraspPlan {
    /// The chosen grasp.
    pub chosen: Grasp,
    /// The object the VLM picked.
    pub object: Option<String>,
    /// The part the VLM picked.
    pub part: Option<String>,
    /// Every candidate considered (the chosen one included).
    pub candidates: Vec<Grasp>,
}

/// A named target pose of the hand.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PlanPose {
    /// What the pose is for (`pre-grasp`, `grasp`, `P1`, `approach`, ...).
    pub name: String,
    /// `world_from_hand`.
    pub pose: Pose,
}

/// One waypoint of a joint trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct TrajectoryPoint {
    /// Seconds from the trajectory's start.
    pub time_s: f64,
    /// Joint positions, in the order of [`JointTrajectory::joint_names`].
    pub positions: Vec<f64>,
    /// Joint velocities (empty when not computed).
    #[serde(default)]
    pub velocities: Vec<f64>,
    /// Hand position in the world at this point, when known (for drawing).
    #[serde(default)]
    pub hand_position: Option<[f64; 3]>,
}

/// A time-parameterised joint trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct JointTrajectory {
    /// Joint names.
    pub joint_names: Vec<String>,
    /// Waypoints in time order.
    pub points: Vec<TrajectoryPoint>,
}

/// A part modelled as a geometric element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ElementKind {
    /// A slender part: a point and a direction (tail to tip).
    Vector,
    /// A flat part: a point and its normal.
    Surface,
}

/// A part element in the world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Element {
    /// The part's name (`hammer_handle`).
    pub name: String,
    /// Vector or surface.
    pub kind: ElementKind,
    /// A point of the element (vector tail, surface centre), metres.
    pub point: [f64; 3],
    /// Unit direction (vector) or normal (surface).
    pub direction: [f64; 3],
    /// Length (vector) or size (surface), metres, when known.
    #[serde(default)]
    pub length: Option<f64>,
}

/// One request to a vision-language model and its answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct VlmExchange {
    /// Pipeline stage (`object`, `part`, `constraints`).
    pub stage: String,
    /// Provider and model (`openai:gpt-4o`, `replay`).
    pub model: String,
    /// The prompt text.
    pub prompt: String,
    /// Images sent, as paths relative to the plan file.
    #[serde(default)]
    pub images: Vec<String>,
    /// The answer text.
    pub response: String,
    /// Round-trip time, seconds.
    #[serde(default)]
    pub latency_s: Option<f64>,
}

/// An image a stage wrote.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct StageImage {
    /// The stage.
    pub stage: String,
    /// Path relative to the plan file.
    pub path: String,
}

/// Time a stage took.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Timing {
    /// The stage.
    pub stage: String,
    /// Seconds.
    pub seconds: f64,
}

/// A plan (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Plan {
    /// Always [`PLAN_SCHEMA`].
    pub schema: String,
    /// The language instruction.
    pub instruction: String,
    /// The frame every pose is in (the robot base).
    pub world_frame: String,
    /// The grasp, once chosen.
    #[serde(default)]
    pub grasp: Option<GraspPlan>,
    /// Target hand poses in execution order.
    #[serde(default)]
    pub poses: Vec<PlanPose>,
    /// The joint trajectory, once planned.
    #[serde(default)]
    pub trajectory: Option<JointTrajectory>,
    /// Part elements.
    #[serde(default)]
    pub elements: Vec<Element>,
    /// VLM exchanges in order.
    #[serde(default)]
    pub vlm_exchanges: Vec<VlmExchange>,
    /// Stage images.
    #[serde(default)]
    pub images: Vec<StageImage>,
    /// Stage timings.
    #[serde(default)]
    pub timings: Vec<Timing>,
}

impl Plan {
    /// An empty plan for an instruction.
    pub fn new(instruction: &str, world_frame: &str) -> Plan {
        Plan {
            schema: PLAN_SCHEMA.into(),
            instruction: instruction.into(),
            world_frame: world_frame.into(),
            grasp: None,
            poses: Vec::new(),
            trajectory: None,
            elements: Vec::new(),
            vlm_exchanges: Vec::new(),
            images: Vec::new(),
            timings: Vec::new(),
        }
    }

    /// Pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a plan serialises") + "\n"
    }

    /// Parses a plan; `path` names it in errors. Rejects other schema names or major versions, and
    /// trajectories whose times go backwards or whose rows differ in length from the joint names.
    pub fn from_json(path: &Path, text: &str) -> Result<Plan, CaptureError> {
        let plan: Plan = serde_json::from_str(text).map_err(|e| CaptureError::Json {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let field = |field: &str, why: String| CaptureError::Field {
            path: path.to_path_buf(),
            field: field.into(),
            why,
        };
        let major = |s: &str| s.split('.').next().map(str::to_string);
        let ours = PLAN_SCHEMA.rsplit_once('/').map(|p| p.0);
        let (name, version) = plan.schema.rsplit_once('/').unwrap_or((&plan.schema, ""));
        if Some(name) != ours
            || major(version) != major(PLAN_SCHEMA.rsplit('/').next().unwrap_or(""))
        {
            return Err(field(
                "schema",
                format!(
                    "`{}` is not a plan version this copa reads (expected {PLAN_SCHEMA})",
                    plan.schema
                ),
            ));
        }
        if let Some(traj) = &plan.trajectory {
            let n = traj.joint_names.len();
            let mut last = f64::NEG_INFINITY;
            for (i, p) in traj.points.iter().enumerate() {
                if p.positions.len() != n {
                    return Err(field(
                        &format!("trajectory.points[{i}].positions"),
                        format!("has {} values for {n} joints", p.positions.len()),
                    ));
                }
                if !(p.time_s.is_finite() && p.time_s >= last) {
                    return Err(field(
                        &format!("trajectory.points[{i}].time_s"),
                        format!("{} comes before the previous point's {last}", p.time_s),
                    ));
                }
                last = p.time_s;
            }
        }
        Ok(plan)
    }

    /// Reads a `plan.json`.
    pub fn read(path: &Path) -> Result<Plan, CaptureError> {
        let text = std::fs::read_to_string(path).map_err(|source| CaptureError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Plan::from_json(path, &text)
    }

    /// Writes a `plan.json`.
    pub fn write(&self, path: &Path) -> Result<(), CaptureError> {
        std::fs::write(path, self.to_json()).map_err(|source| CaptureError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// The JSON Schema of `plan.json`, pretty-printed with a final newline.
pub fn plan_json_schema() -> String {
    serde_json::to_string_pretty(&schemars::schema_for!(Plan)).expect("a schema serialises") + "\n"
}
