//! MoveIt planning scenes and motion plan requests in YAML (the MotionBenchMaker files).
//!
//! A scene gives `world.collision_objects[]`, each with an `id`, an optional object `pose`,
//! `primitives[{type, dimensions}]` with `primitive_poses[]` and `meshes[{vertices, triangles}]`
//! with `mesh_poses[]`; an `allowed_collision_matrix` (`entry_names`, `entry_values`); and
//! `robot_state.attached_collision_objects[]` (`link_name`, `object`, `touch_links`), whose poses
//! are in the frame of the link they are attached to.
//!
//! Primitive dimensions follow MoveIt's `shape_msgs/SolidPrimitive`: a box is `[x, y, z]` full
//! extents, a sphere `[radius]`, a cylinder and a cone `[height, radius]` about z. copa adds
//! `capsule` (`[height, radius]`, the height between the cap centres). Types may be names
//! (`box`) or MoveIt's numbers (1 box, 2 sphere, 3 cylinder, 4 cone). A cone is kept as the
//! cylinder that contains it (conservative). Positions are `[x, y, z]` or `{x, y, z}`;
//! orientations are `[x, y, z, w]` or `{x, y, z, w}` and are normalised.
//!
//! A request gives `start_state.joint_state` (`name`, `position`) and `goal_constraints[]`, each
//! with `joint_constraints[{joint_name, position}]`; one goal configuration per goal constraint.

use std::path::Path;

use copa_robot::Chain;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::error::{PlanError, Result};

/// A collision shape in its own frame (metres).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum ShapeSpec {
    /// A box centred on the origin.
    Box {
        /// Half the side lengths along x, y and z.
        half_extents: Vector3<f64>,
    },
    /// A sphere centred on the origin.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A cylinder about z, centred on the origin.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Half the length along z.
        half_height: f64,
    },
    /// A capsule about z, centred on the origin.
    Capsule {
        /// Radius.
        radius: f64,
        /// Half the distance between the cap centres.
        half_height: f64,
    },
    /// A triangle mesh (treated as a surface).
    TriMesh {
        /// Vertices in the shape frame.
        vertices: Vec<Point3<f64>>,
        /// Triangles as vertex indices.
        triangles: Vec<[u32; 3]>,
    },
}

/// One object of a scene: an id and its shapes, each posed in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// The object's id.
    pub id: String,
    /// `(world_from_shape, shape)` for every primitive and mesh.
    pub shapes: Vec<(Isometry3<f64>, ShapeSpec)>,
}

/// An object attached to a robot link: it moves with the link and may touch `touch_links`.
#[derive(Debug, Clone, PartialEq)]
pub struct AttachedObject {
    /// The object's id.
    pub id: String,
    /// The link it is attached to.
    pub link: String,
    /// `(link_from_shape, shape)`: the shapes in the link frame.
    pub shapes: Vec<(Isometry3<f64>, ShapeSpec)>,
    /// Links the object may touch (the attach link itself always may).
    pub touch_links: Vec<String>,
}

/// A planning scene: world objects, allowed collisions and attached objects.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scene {
    /// The scene's name (may be empty).
    pub name: String,
    /// World objects in file order.
    pub objects: Vec<SceneObject>,
    /// Pairs of names (links or object ids) that may touch, from the allowed-collision matrix.
    pub allowed: Vec<(String, String)>,
    /// Objects attached to the robot.
    pub attached: Vec<AttachedObject>,
    /// The robot state's joint values, `(name, value)`, when the scene has one.
    pub joint_state: Vec<(String, f64)>,
}

/// A motion plan request: a start state and one or more goal configurations.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Request {
    /// The file (or name) it was read from, for diagnostics.
    pub source_name: String,
    /// The planning group (`panda_arm`), may be empty.
    pub group: String,
    /// Start joint values, `(name, value)`, in file order.
    pub start: Vec<(String, f64)>,
    /// Goal joint values per goal constraint, `(name, value)` in file order.
    pub goals: Vec<Vec<(String, f64)>>,
    /// The allowed planning time in seconds, when given and positive.
    pub allowed_planning_time: Option<f64>,
}

impl Request {
    /// Parses request YAML; `source_name` names the text in errors.
    ///
    /// # Errors
    /// [`PlanError::Yaml`] for malformed YAML, [`PlanError::BadField`] for unusable values.
    pub fn from_yaml_str(text: &str, source_name: &str) -> Result<Self> {
        let raw: RawRequest = parse(text, source_name)?;
        let bad = |field: String, message: &str| PlanError::BadField {
            source_name: source_name.to_owned(),
            field,
            message: message.to_owned(),
        };
        let mut start = Vec::new();
        if let Some(s) = raw.start_state.and_then(|s| s.joint_state) {
            if s.name.len() != s.position.len() {
                return Err(bad(
                    "start_state.joint_state".into(),
                    &format!("{} names but {} positions", s.name.len(), s.position.len()),
                ));
            }
            for (i, (n, v)) in s.name.into_iter().zip(s.position).enumerate() {
                if !v.is_finite() {
                    return Err(bad(
                        format!("start_state.joint_state.position[{i}]"),
                        "not a finite number",
                    ));
                }
                start.push((n, v));
            }
        }
        let mut goals = Vec::new();
        for (g, c) in raw.goal_constraints.into_iter().enumerate() {
            let mut goal = Vec::new();
            for (i, j) in c.joint_constraints.into_iter().enumerate() {
                if !j.position.is_finite() {
                    return Err(bad(
                        format!("goal_constraints[{g}].joint_constraints[{i}].position"),
                        "not a finite number",
                    ));
                }
                goal.push((j.joint_name, j.position));
            }
            if !goal.is_empty() {
                goals.push(goal);
            }
        }
        Ok(Self {
            source_name: source_name.to_owned(),
            group: raw.group_name,
            start,
            goals,
            allowed_planning_time: raw
                .allowed_planning_time
                .filter(|t| t.is_finite() && *t > 0.0),
        })
    }

    /// The start values of `chain`'s joints, in chain order.
    ///
    /// # Errors
    /// [`PlanError::MissingJoint`] naming the first chain joint without a start value.
    pub fn start_arm(&self, chain: &Chain) -> Result<Vec<f64>> {
        values_for(chain, &self.start, &self.source_name, "start_state")
    }

    /// Every goal configuration of `chain`, in chain joint order (one per goal constraint).
    ///
    /// # Errors
    /// [`PlanError::MissingJoint`] naming the goal and the chain joint it lacks.
    pub fn goal_configs(&self, chain: &Chain) -> Result<Vec<Vec<f64>>> {
        self.goals
            .iter()
            .enumerate()
            .map(|(g, goal)| {
                values_for(
                    chain,
                    goal,
                    &self.source_name,
                    &format!("goal_constraints[{g}]"),
                )
            })
            .collect()
    }

    /// The start value of one joint by name (for joints off the chain such as fingers).
    #[must_use]
    pub fn start_value(&self, joint: &str) -> Option<f64> {
        self.start.iter().find(|(n, _)| n == joint).map(|(_, v)| *v)
    }
}

fn values_for(
    chain: &Chain,
    values: &[(String, f64)],
    source_name: &str,
    what: &str,
) -> Result<Vec<f64>> {
    chain
        .joint_names()
        .iter()
        .map(|j| {
            values
                .iter()
                .find(|(n, _)| n == j)
                .map(|(_, v)| *v)
                .ok_or_else(|| PlanError::MissingJoint {
                    source_name: source_name.to_owned(),
                    what: what.to_owned(),
                    joint: j.clone(),
                })
        })
        .collect()
}

impl Scene {
    /// Parses planning-scene YAML; `source_name` names the text in errors.
    ///
    /// # Errors
    /// [`PlanError::Yaml`] for malformed YAML (with line and column), [`PlanError::BadField`] for
    /// unusable values (naming the field).
    pub fn from_yaml_str(text: &str, source_name: &str) -> Result<Self> {
        let raw: RawScene = parse(text, source_name)?;
        let mut objects = Vec::new();
        for (k, o) in raw
            .world
            .map(|w| w.collision_objects)
            .unwrap_or_default()
            .into_iter()
            .enumerate()
        {
            let field = format!("world.collision_objects[{k}]");
            objects.push(convert_object(o, source_name, &field)?);
        }
        let mut allowed = Vec::new();
        if let Some(acm) = raw.allowed_collision_matrix {
            let n = acm.entry_names.len();
            if acm.entry_values.len() != n {
                return Err(PlanError::BadField {
                    source_name: source_name.to_owned(),
                    field: "allowed_collision_matrix.entry_values".into(),
                    message: format!("{} rows for {n} entry names", acm.entry_values.len()),
                });
            }
            for (i, row) in acm.entry_values.iter().enumerate() {
                if row.len() != n {
                    return Err(PlanError::BadField {
                        source_name: source_name.to_owned(),
                        field: format!("allowed_collision_matrix.entry_values[{i}]"),
                        message: format!("{} values for {n} entry names", row.len()),
                    });
                }
                for (j, &v) in row.iter().enumerate().skip(i + 1) {
                    // MoveIt allows a pair when either triangle says so.
                    if v || acm.entry_values[j][i] {
                        allowed.push((acm.entry_names[i].clone(), acm.entry_names[j].clone()));
                    }
                }
            }
        }
        let mut attached = Vec::new();
        let mut joint_state = Vec::new();
        if let Some(state) = raw.robot_state {
            if let Some(js) = state.joint_state {
                joint_state = js
                    .name
                    .into_iter()
                    .zip(js.position)
                    .filter(|(_, v)| v.is_finite())
                    .collect();
            }
            for (k, a) in state.attached_collision_objects.into_iter().enumerate() {
                let field = format!("robot_state.attached_collision_objects[{k}]");
                if a.link_name.is_empty() {
                    return Err(PlanError::BadField {
                        source_name: source_name.to_owned(),
                        field: format!("{field}.link_name"),
                        message: "empty".into(),
                    });
                }
                let o = convert_object(a.object, source_name, &format!("{field}.object"))?;
                attached.push(AttachedObject {
                    id: o.id,
                    link: a.link_name,
                    shapes: o.shapes,
                    touch_links: a.touch_links,
                });
            }
        }
        Ok(Self {
            name: raw.name,
            objects,
            allowed,
            attached,
            joint_state,
        })
    }
}

/// Reads a planning-scene YAML file.
///
/// # Errors
/// [`PlanError::Io`] when it cannot be read, else as [`Scene::from_yaml_str`].
pub fn load_scene(path: impl AsRef<Path>) -> Result<Scene> {
    let path = path.as_ref();
    let text = read(path)?;
    Scene::from_yaml_str(&text, &path.display().to_string())
}

/// Reads a motion-plan-request YAML file.
///
/// # Errors
/// [`PlanError::Io`] when it cannot be read, else as [`Request::from_yaml_str`].
pub fn load_request(path: impl AsRef<Path>) -> Result<Request> {
    let path = path.as_ref();
    let text = read(path)?;
    Request::from_yaml_str(&text, &path.display().to_string())
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| PlanError::Io {
        path: path.to_owned(),
        source,
    })
}

fn parse<T: for<'de> Deserialize<'de>>(text: &str, source_name: &str) -> Result<T> {
    if text.trim().is_empty() {
        return Err(PlanError::Yaml {
            source_name: source_name.to_owned(),
            line: 0,
            column: 0,
            message: "empty document".into(),
        });
    }
    serde_yaml_ng::from_str(text).map_err(|e| {
        let (line, column) = e.location().map_or((0, 0), |l| (l.line(), l.column()));
        PlanError::Yaml {
            source_name: source_name.to_owned(),
            line,
            column,
            message: e.to_string(),
        }
    })
}

fn convert_object(o: RawObject, source_name: &str, field: &str) -> Result<SceneObject> {
    let bad = |f: String, message: String| PlanError::BadField {
        source_name: source_name.to_owned(),
        field: f,
        message,
    };
    if o.id.is_empty() {
        return Err(bad(format!("{field}.id"), "empty object id".into()));
    }
    let object_pose = match &o.pose {
        Some(p) => to_pose(p).map_err(|m| bad(format!("{field}.pose"), m))?,
        None => Isometry3::identity(),
    };
    if o.primitive_poses.len() != o.primitives.len() {
        return Err(bad(
            format!("{field}.primitive_poses"),
            format!(
                "{} poses for {} primitives",
                o.primitive_poses.len(),
                o.primitives.len()
            ),
        ));
    }
    if o.mesh_poses.len() != o.meshes.len() {
        return Err(bad(
            format!("{field}.mesh_poses"),
            format!("{} poses for {} meshes", o.mesh_poses.len(), o.meshes.len()),
        ));
    }
    let mut shapes = Vec::new();
    for (i, (p, pose)) in o.primitives.iter().zip(&o.primitive_poses).enumerate() {
        let pf = format!("{field}.primitives[{i}]");
        let pose = to_pose(pose).map_err(|m| bad(format!("{field}.primitive_poses[{i}]"), m))?;
        let shape = to_primitive(p).map_err(|m| bad(pf, m))?;
        shapes.push((object_pose * pose, shape));
    }
    for (i, (m, pose)) in o.meshes.into_iter().zip(&o.mesh_poses).enumerate() {
        let mf = format!("{field}.meshes[{i}]");
        let pose = to_pose(pose).map_err(|e| bad(format!("{field}.mesh_poses[{i}]"), e))?;
        let mut vertices = Vec::with_capacity(m.vertices.len());
        for (k, v) in m.vertices.iter().enumerate() {
            let v = v
                .get()
                .ok_or_else(|| bad(format!("{mf}.vertices[{k}]"), "not 3 finite numbers".into()))?;
            vertices.push(Point3::from(v));
        }
        let mut triangles = Vec::with_capacity(m.triangles.len());
        for (k, t) in m.triangles.iter().enumerate() {
            let idx = t.vertex_indices;
            if idx.iter().any(|&x| x as usize >= vertices.len()) {
                return Err(bad(
                    format!("{mf}.triangles[{k}].vertex_indices"),
                    format!("index beyond the {} vertices", vertices.len()),
                ));
            }
            triangles.push(idx);
        }
        if triangles.is_empty() {
            return Err(bad(format!("{mf}.triangles"), "no triangles".into()));
        }
        shapes.push((
            object_pose * pose,
            ShapeSpec::TriMesh {
                vertices,
                triangles,
            },
        ));
    }
    Ok(SceneObject { id: o.id, shapes })
}

fn to_primitive(p: &RawPrimitive) -> std::result::Result<ShapeSpec, String> {
    let kind = match &p.kind {
        RawKind::Name(n) => n.to_ascii_lowercase(),
        RawKind::Number(1) => "box".into(),
        RawKind::Number(2) => "sphere".into(),
        RawKind::Number(3) => "cylinder".into(),
        RawKind::Number(4) => "cone".into(),
        RawKind::Number(n) => return Err(format!("unknown primitive type {n}")),
    };
    let d = &p.dimensions;
    if d.iter().any(|x| !x.is_finite() || *x < 0.0) {
        return Err("dimensions must be finite and not negative".into());
    }
    let need = |n: usize| {
        if d.len() == n {
            Ok(())
        } else {
            Err(format!("{kind} needs {n} dimensions, got {}", d.len()))
        }
    };
    match kind.as_str() {
        "box" => {
            need(3)?;
            Ok(ShapeSpec::Box {
                half_extents: Vector3::new(d[0], d[1], d[2]) * 0.5,
            })
        }
        "sphere" => {
            need(1)?;
            Ok(ShapeSpec::Sphere { radius: d[0] })
        }
        "cylinder" | "cone" => {
            need(2)?;
            Ok(ShapeSpec::Cylinder {
                radius: d[1],
                half_height: d[0] * 0.5,
            })
        }
        "capsule" => {
            need(2)?;
            Ok(ShapeSpec::Capsule {
                radius: d[1],
                half_height: d[0] * 0.5,
            })
        }
        other => Err(format!("unknown primitive type {other:?}")),
    }
}

fn to_pose(p: &RawPose) -> std::result::Result<Isometry3<f64>, String> {
    let t = match &p.position {
        Some(v) => v.get().ok_or("position is not 3 finite numbers")?,
        None => [0.0; 3],
    };
    let q = match &p.orientation {
        Some(v) => v.get().ok_or("orientation is not 4 finite numbers")?,
        None => [0.0, 0.0, 0.0, 1.0],
    };
    let quat = Quaternion::new(q[3], q[0], q[1], q[2]);
    let norm = quat.norm();
    if norm.is_nan() || norm <= 1e-9 {
        return Err("orientation quaternion has zero length".into());
    }
    Ok(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(quat),
    ))
}

// ---- raw serde shapes (unknown fields are ignored) ----

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawScene {
    name: String,
    world: Option<RawWorld>,
    allowed_collision_matrix: Option<RawAcm>,
    robot_state: Option<RawRobotState>,
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawWorld {
    collision_objects: Vec<RawObject>,
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawAcm {
    entry_names: Vec<String>,
    entry_values: Vec<Vec<bool>>,
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawRobotState {
    joint_state: Option<RawJointState>,
    attached_collision_objects: Vec<RawAttached>,
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawJointState {
    name: Vec<String>,
    position: Vec<f64>,
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawAttached {
    link_name: String,
    object: RawObject,
    touch_links: Vec<String>,
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawObject {
    id: String,
    pose: Option<RawPose>,
    primitives: Vec<RawPrimitive>,
    primitive_poses: Vec<RawPose>,
    meshes: Vec<RawMesh>,
    mesh_poses: Vec<RawPose>,
}

#[derive(Deserialize)]
struct RawPrimitive {
    #[serde(rename = "type")]
    kind: RawKind,
    #[serde(default)]
    dimensions: Vec<f64>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawKind {
    Number(i64),
    Name(String),
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawPose {
    position: Option<RawVec>,
    orientation: Option<RawVec>,
}

/// A vector as a list or as a map with x, y, z (and w).
#[derive(Deserialize)]
#[serde(untagged)]
enum RawVec {
    List(Vec<f64>),
    Map {
        x: f64,
        y: f64,
        z: f64,
        #[serde(default)]
        w: Option<f64>,
    },
}

impl RawVec {
    fn get<const N: usize>(&self) -> Option<[f64; N]> {
        let v: Vec<f64> = match self {
            Self::List(l) => l.clone(),
            Self::Map { x, y, z, w } => {
                let mut v = vec![*x, *y, *z];
                v.extend(w.iter().copied());
                v
            }
        };
        let arr: [f64; N] = v.try_into().ok()?;
        arr.iter().all(|x| x.is_finite()).then_some(arr)
    }
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawMesh {
    vertices: Vec<RawVec>,
    triangles: Vec<RawTriangle>,
}

#[derive(Deserialize)]
struct RawTriangle {
    vertex_indices: [u32; 3],
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawRequest {
    group_name: String,
    start_state: Option<RawRobotState>,
    goal_constraints: Vec<RawGoal>,
    allowed_planning_time: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(default)]
struct RawGoal {
    joint_constraints: Vec<RawJointConstraint>,
}

#[derive(Deserialize)]
struct RawJointConstraint {
    joint_name: String,
    position: f64,
}
