//! The robot description: links, joints and collision geometry read from URDF.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::error::{Result, RobotError};

/// How a joint moves its child link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum JointKind {
    /// Rotation about the axis, within limits.
    Revolute,
    /// Rotation about the axis without limits.
    Continuous,
    /// Translation along the axis, within limits.
    Prismatic,
    /// No motion.
    Fixed,
}

/// Position, velocity and effort limits of a joint (radians or metres, per second, N m or N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position (`-inf` for a continuous joint).
    pub lower: f64,
    /// Highest position (`+inf` for a continuous joint).
    pub upper: f64,
    /// Largest speed (rad/s or m/s; `+inf` when not given).
    pub velocity: f64,
    /// Largest effort (N m or N; `+inf` when not given).
    pub effort: f64,
}

/// A joint that follows another: `value = multiplier * value(target) + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mimic {
    /// Index of the followed joint in [`Robot::joints`].
    pub target: usize,
    /// Gain.
    pub multiplier: f64,
    /// Offset (radians or metres).
    pub offset: f64,
}

/// One joint of the description.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The joint's name.
    pub name: String,
    /// How it moves.
    pub kind: JointKind,
    /// Index of the parent link in [`Robot::links`].
    pub parent: usize,
    /// Index of the child link in [`Robot::links`].
    pub child: usize,
    /// The joint frame at zero position, in the parent link frame (the URDF `origin`).
    pub parent_from_joint: Isometry3<f64>,
    /// Unit axis of motion in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Limits.
    pub limits: JointLimits,
    /// Set when the joint follows another.
    pub mimic: Option<Mimic>,
    /// Line of the joint element in the URDF, from 1 (0 when unknown).
    pub line: u32,
}

impl Joint {
    /// Whether the joint moves (is not fixed).
    #[must_use]
    pub fn is_moving(&self) -> bool {
        self.kind != JointKind::Fixed
    }

    /// The child link frame in the parent link frame at joint position `value`.
    #[must_use]
    pub fn parent_from_child(&self, value: f64) -> Isometry3<f64> {
        match self.kind {
            JointKind::Fixed => self.parent_from_joint,
            JointKind::Revolute | JointKind::Continuous => {
                self.parent_from_joint
                    * Isometry3::from_parts(
                        Translation3::identity(),
                        UnitQuaternion::from_axis_angle(&self.axis, value),
                    )
            }
            JointKind::Prismatic => {
                self.parent_from_joint
                    * Isometry3::from_parts(
                        Translation3::from(self.axis.into_inner() * value),
                        UnitQuaternion::identity(),
                    )
            }
        }
    }
}

/// A collision shape as the URDF states it, in its own frame.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Shape {
    /// A box centred on the origin with these half extents (metres).
    Box {
        /// Half the side lengths along x, y, z.
        half_extents: Vector3<f64>,
    },
    /// A sphere centred on the origin.
    Sphere {
        /// Radius (metres).
        radius: f64,
    },
    /// A cylinder about z, centred on the origin.
    Cylinder {
        /// Radius (metres).
        radius: f64,
        /// Length along z (metres).
        length: f64,
    },
    /// A capsule about z, centred on the origin (`length` between the two cap centres).
    Capsule {
        /// Radius (metres).
        radius: f64,
        /// Distance between the cap centres (metres).
        length: f64,
    },
    /// A triangle mesh file.
    Mesh {
        /// The file name as written in the URDF (may be a `package://` or `file://` URI).
        filename: String,
        /// Per-axis scale.
        scale: Vector3<f64>,
    },
}

/// One collision element of a link.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionElement {
    /// The shape's frame in the link frame.
    pub link_from_shape: Isometry3<f64>,
    /// The shape.
    pub shape: Shape,
}

/// One link of the description.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// The link's name.
    pub name: String,
    /// Index of the joint whose child this link is (`None` for the root).
    pub parent_joint: Option<usize>,
    /// Collision geometry in the link frame.
    pub collision: Vec<CollisionElement>,
}

/// A robot description: a tree of links connected by joints, read from URDF.
///
/// Links and joints keep the order of the file. Joint positions for the whole tree are given as
/// one value per *active* joint (moving and not a mimic), in the order of [`Robot::active_joints`].
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    name: String,
    source_name: String,
    links: Vec<Link>,
    joints: Vec<Joint>,
    root: usize,
    /// Link indices, parents before children.
    order: Vec<usize>,
    active: Vec<usize>,
    /// For each joint, its index in `active` (`None` for fixed and mimic joints).
    active_index: Vec<Option<usize>>,
}

fn vec3(v: &urdf_rs::Vec3) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(vec3(&p.xyz)),
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

fn finite3(v: &urdf_rs::Vec3) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Lines of the `<link name=..>` and `<joint name=..>` elements, for diagnostics.
#[derive(Default)]
struct Lines {
    links: HashMap<String, Vec<u32>>,
    joints: HashMap<String, Vec<u32>>,
}

impl Lines {
    fn joint(&self, name: &str, nth: usize) -> u32 {
        self.joints
            .get(name)
            .and_then(|v| v.get(nth).or(v.first()))
            .copied()
            .unwrap_or(0)
    }
    fn link(&self, name: &str, nth: usize) -> u32 {
        self.links
            .get(name)
            .and_then(|v| v.get(nth).or(v.first()))
            .copied()
            .unwrap_or(0)
    }
}

/// Checks well-formedness with a parser that reports positions, and notes element lines.
fn scan_xml(text: &str, source_name: &str) -> Result<Lines> {
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let pos = e.pos();
        RobotError::Xml {
            source_name: source_name.to_owned(),
            line: pos.row,
            column: pos.col,
            message: e.to_string(),
        }
    })?;
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(RobotError::Urdf {
            source_name: source_name.to_owned(),
            message: format!(
                "the root element is <{}>, expected <robot>",
                root.tag_name().name()
            ),
        });
    }
    let mut lines = Lines::default();
    for node in root.children().filter(roxmltree::Node::is_element) {
        let Some(name) = node.attribute("name") else {
            continue;
        };
        let line = doc.text_pos_at(node.range().start).row;
        match node.tag_name().name() {
            "link" => lines.links.entry(name.to_owned()).or_default().push(line),
            "joint" => lines.joints.entry(name.to_owned()).or_default().push(line),
            _ => {}
        }
        // Joint types urdf-rs does not know are reported here, with their line.
        if node.tag_name().name() == "joint" {
            let kind = node.attribute("type").unwrap_or("");
            if !matches!(
                kind,
                "revolute"
                    | "continuous"
                    | "prismatic"
                    | "fixed"
                    | "floating"
                    | "planar"
                    | "spherical"
            ) {
                return Err(RobotError::UnsupportedJoint {
                    source_name: source_name.to_owned(),
                    line,
                    joint: name.to_owned(),
                    kind: kind.to_owned(),
                });
            }
        }
    }
    Ok(lines)
}

impl Robot {
    /// Reads a URDF file.
    ///
    /// # Errors
    /// [`RobotError::Io`] when the file cannot be read, and every error of [`Robot::from_urdf_str`].
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| RobotError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_urdf_str(&text, &path.display().to_string())
    }

    /// Reads a URDF document; `source_name` names it in error messages.
    ///
    /// # Errors
    /// [`RobotError::Xml`] for malformed XML (with line and column), [`RobotError::Urdf`] for a
    /// document urdf-rs rejects, [`RobotError::Duplicate`], [`RobotError::MissingLink`],
    /// [`RobotError::NotATree`], [`RobotError::UnsupportedJoint`], [`RobotError::BadMimic`] and
    /// [`RobotError::BadValue`] for descriptions that parse but do not make a usable tree.
    pub fn from_urdf_str(text: &str, source_name: &str) -> Result<Self> {
        let lines = scan_xml(text, source_name)?;
        let urdf = urdf_rs::read_from_string(text).map_err(|e| RobotError::Urdf {
            source_name: source_name.to_owned(),
            message: e.to_string(),
        })?;
        Self::from_urdf_robot(&urdf, source_name, &lines)
    }

    fn from_urdf_robot(urdf: &urdf_rs::Robot, source_name: &str, lines: &Lines) -> Result<Self> {
        let src = || source_name.to_owned();
        let mut link_index: HashMap<&str, usize> = HashMap::new();
        let mut seen_links: HashMap<&str, usize> = HashMap::new();
        let mut links = Vec::with_capacity(urdf.links.len());
        for l in &urdf.links {
            let nth = seen_links.entry(&l.name).or_insert(0);
            if link_index.contains_key(l.name.as_str()) {
                return Err(RobotError::Duplicate {
                    source_name: src(),
                    line: lines.link(&l.name, *nth + 1),
                    element: "link",
                    name: l.name.clone(),
                });
            }
            *nth += 1;
            link_index.insert(&l.name, links.len());
            let mut collision = Vec::with_capacity(l.collision.len());
            for c in &l.collision {
                let bad = |message: String| RobotError::BadValue {
                    source_name: src(),
                    line: lines.link(&l.name, 0),
                    element: "link",
                    name: l.name.clone(),
                    message,
                };
                if !finite3(&c.origin.xyz) || !finite3(&c.origin.rpy) {
                    return Err(bad("collision origin is not finite".into()));
                }
                let positive = |what: &str, x: f64| {
                    if x.is_finite() && x >= 0.0 {
                        Ok(x)
                    } else {
                        Err(bad(format!(
                            "collision {what} {x} is not a finite non-negative number"
                        )))
                    }
                };
                let shape = match &c.geometry {
                    urdf_rs::Geometry::Box { size } => Shape::Box {
                        half_extents: Vector3::new(
                            positive("box size", size[0])?,
                            positive("box size", size[1])?,
                            positive("box size", size[2])?,
                        ) * 0.5,
                    },
                    urdf_rs::Geometry::Sphere { radius } => Shape::Sphere {
                        radius: positive("radius", *radius)?,
                    },
                    urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder {
                        radius: positive("radius", *radius)?,
                        length: positive("length", *length)?,
                    },
                    urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule {
                        radius: positive("radius", *radius)?,
                        length: positive("length", *length)?,
                    },
                    urdf_rs::Geometry::Mesh { filename, scale } => {
                        let scale = scale.as_ref().map_or(Vector3::repeat(1.0), vec3);
                        if !scale.iter().all(|s| s.is_finite()) {
                            return Err(bad("mesh scale is not finite".into()));
                        }
                        Shape::Mesh {
                            filename: filename.clone(),
                            scale,
                        }
                    }
                };
                collision.push(CollisionElement {
                    link_from_shape: pose(&c.origin),
                    shape,
                });
            }
            links.push(Link {
                name: l.name.clone(),
                parent_joint: None,
                collision,
            });
        }
        if links.is_empty() {
            return Err(RobotError::NotATree {
                source_name: src(),
                message: "the description has no links".into(),
            });
        }

        let mut joint_index: HashMap<&str, usize> = HashMap::new();
        let mut seen_joints: HashMap<&str, usize> = HashMap::new();
        let mut joints = Vec::with_capacity(urdf.joints.len());
        for j in &urdf.joints {
            let nth = seen_joints.entry(&j.name).or_insert(0);
            let line = lines.joint(&j.name, *nth);
            if joint_index.contains_key(j.name.as_str()) {
                return Err(RobotError::Duplicate {
                    source_name: src(),
                    line,
                    element: "joint",
                    name: j.name.clone(),
                });
            }
            *nth += 1;
            let bad = |message: String| RobotError::BadValue {
                source_name: src(),
                line,
                element: "joint",
                name: j.name.clone(),
                message,
            };
            let kind = match j.joint_type {
                urdf_rs::JointType::Revolute => JointKind::Revolute,
                urdf_rs::JointType::Continuous => JointKind::Continuous,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                ref other => {
                    return Err(RobotError::UnsupportedJoint {
                        source_name: src(),
                        line,
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    });
                }
            };
            let find = |name: &str| {
                link_index
                    .get(name)
                    .copied()
                    .ok_or_else(|| RobotError::MissingLink {
                        source_name: src(),
                        line,
                        joint: j.name.clone(),
                        link: name.to_owned(),
                    })
            };
            let parent = find(&j.parent.link)?;
            let child = find(&j.child.link)?;
            if !finite3(&j.origin.xyz) || !finite3(&j.origin.rpy) {
                return Err(bad("origin is not finite".into()));
            }
            let axis_v = vec3(&j.axis.xyz);
            let axis = if kind == JointKind::Fixed {
                Unit::new_normalize(
                    if axis_v.norm() > 0.0 && axis_v.iter().all(|x| x.is_finite()) {
                        axis_v
                    } else {
                        Vector3::z()
                    },
                )
            } else {
                Unit::try_new(axis_v, 1e-12)
                    .filter(|_| axis_v.iter().all(|x| x.is_finite()))
                    .ok_or_else(|| {
                        bad(format!("axis {:?} is not a usable direction", j.axis.xyz.0))
                    })?
            };
            let (lower, upper) = match kind {
                JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
                JointKind::Fixed => (0.0, 0.0),
                _ => {
                    let (lo, hi) = (j.limit.lower, j.limit.upper);
                    if lo.is_nan() || hi.is_nan() || lo > hi {
                        return Err(bad(format!("limits lower {lo} > upper {hi}")));
                    }
                    (lo, hi)
                }
            };
            let velocity = if j.limit.velocity.is_finite() && j.limit.velocity > 0.0 {
                j.limit.velocity
            } else {
                f64::INFINITY
            };
            let effort = if j.limit.effort.is_finite() && j.limit.effort > 0.0 {
                j.limit.effort
            } else {
                f64::INFINITY
            };
            joint_index.insert(&j.name, joints.len());
            joints.push(Joint {
                name: j.name.clone(),
                kind,
                parent,
                child,
                parent_from_joint: pose(&j.origin),
                axis,
                limits: JointLimits {
                    lower,
                    upper,
                    velocity,
                    effort,
                },
                mimic: None,
                line,
            });
        }
        // Mimics, once every joint is known.
        for (k, j) in urdf.joints.iter().enumerate() {
            let Some(m) = &j.mimic else { continue };
            let bad = |message: &str| RobotError::BadMimic {
                joint: j.name.clone(),
                target: m.joint.clone(),
                message: message.to_owned(),
            };
            let target = *joint_index
                .get(m.joint.as_str())
                .ok_or_else(|| bad("no joint of that name"))?;
            if target == k {
                return Err(bad("a joint cannot follow itself"));
            }
            if !joints[target].is_moving() || !joints[k].is_moving() {
                return Err(bad("both joints must move"));
            }
            if urdf.joints[target].mimic.is_some() {
                return Err(bad("the followed joint is itself a mimic"));
            }
            let multiplier = m.multiplier.unwrap_or(1.0);
            let offset = m.offset.unwrap_or(0.0);
            if !multiplier.is_finite() || !offset.is_finite() {
                return Err(bad("multiplier and offset must be finite"));
            }
            joints[k].mimic = Some(Mimic {
                target,
                multiplier,
                offset,
            });
        }

        // Tree structure: one parent per link, exactly one root, no cycles.
        for (k, j) in joints.iter().enumerate() {
            let child = &mut links[j.child];
            if let Some(other) = child.parent_joint {
                return Err(RobotError::NotATree {
                    source_name: src(),
                    message: format!(
                        "link `{}` is the child of both `{}` and `{}` (a kinematic loop)",
                        child.name, joints[other].name, j.name
                    ),
                });
            }
            child.parent_joint = Some(k);
        }
        let roots: Vec<usize> = (0..links.len())
            .filter(|&i| links[i].parent_joint.is_none())
            .collect();
        if roots.len() != 1 {
            let names: Vec<&str> = roots.iter().map(|&i| links[i].name.as_str()).collect();
            return Err(RobotError::NotATree {
                source_name: src(),
                message: if names.is_empty() {
                    "every link has a parent (the joints form a cycle)".into()
                } else {
                    format!(
                        "{} root links ({}); expected one",
                        names.len(),
                        names.join(", ")
                    )
                },
            });
        }
        let root = roots[0];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
        for j in &joints {
            children[j.parent].push(j.child);
        }
        let mut order = Vec::with_capacity(links.len());
        let mut stack = vec![root];
        while let Some(l) = stack.pop() {
            order.push(l);
            stack.extend(children[l].iter().rev());
        }
        if order.len() != links.len() {
            let unreached: Vec<&str> = (0..links.len())
                .filter(|i| !order.contains(i))
                .map(|i| links[i].name.as_str())
                .collect();
            return Err(RobotError::NotATree {
                source_name: src(),
                message: format!(
                    "links not reachable from the root `{}` (a cycle of joints): {}",
                    links[root].name,
                    unreached.join(", ")
                ),
            });
        }
        let mut active = Vec::new();
        let mut active_index = vec![None; joints.len()];
        for (k, j) in joints.iter().enumerate() {
            if j.is_moving() && j.mimic.is_none() {
                active_index[k] = Some(active.len());
                active.push(k);
            }
        }
        Ok(Self {
            name: urdf.name.clone(),
            source_name: src(),
            links,
            joints,
            root,
            order,
            active,
            active_index,
        })
    }

    /// The robot's name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The name of the file (or text) the description came from.
    #[must_use]
    pub fn source_name(&self) -> &str {
        &self.source_name
    }

    /// The links in file order.
    #[must_use]
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// The joints in file order.
    #[must_use]
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// Index of the root link.
    #[must_use]
    pub fn root(&self) -> usize {
        self.root
    }

    /// Index of the link called `name`.
    ///
    /// # Errors
    /// [`RobotError::UnknownLink`] when there is none.
    pub fn link_index(&self, name: &str) -> Result<usize> {
        self.links
            .iter()
            .position(|l| l.name == name)
            .ok_or_else(|| RobotError::UnknownLink {
                robot: self.name.clone(),
                link: name.to_owned(),
            })
    }

    /// Index of the joint called `name`, if any.
    #[must_use]
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Indices (into [`Robot::joints`]) of the active joints: moving and not mimics.
    #[must_use]
    pub fn active_joints(&self) -> &[usize] {
        &self.active
    }

    /// The position of `joint` (an index into [`Robot::joints`]) given active joint values.
    fn joint_value(&self, joint: usize, active_values: &[f64]) -> f64 {
        let j = &self.joints[joint];
        if let Some(m) = j.mimic {
            let v = self.active_index[m.target].map_or(0.0, |a| active_values[a]);
            m.multiplier * v + m.offset
        } else {
            self.active_index[joint].map_or(0.0, |a| active_values[a])
        }
    }

    /// The pose of every link in the root link frame, indexed like [`Robot::links`], for one value
    /// per active joint.
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `active_values` has the wrong length.
    pub fn link_poses(&self, active_values: &[f64]) -> Result<Vec<Isometry3<f64>>> {
        if active_values.len() != self.active.len() {
            return Err(RobotError::WrongDof {
                expected: self.active.len(),
                got: active_values.len(),
            });
        }
        let mut poses = vec![Isometry3::identity(); self.links.len()];
        for &l in &self.order {
            if let Some(j) = self.links[l].parent_joint {
                let joint = &self.joints[j];
                poses[l] = poses[joint.parent]
                    * joint.parent_from_child(self.joint_value(j, active_values));
            }
        }
        Ok(poses)
    }

    /// The joints from `base` down to `tip` (indices into [`Robot::joints`], base side first).
    ///
    /// # Errors
    /// [`RobotError::NotAChain`] when `tip` is not below `base`.
    pub fn path(&self, base: usize, tip: usize) -> Result<Vec<usize>> {
        let mut path = Vec::new();
        let mut l = tip;
        while l != base {
            let Some(j) = self.links[l].parent_joint else {
                return Err(RobotError::NotAChain {
                    base: self.links[base].name.clone(),
                    tip: self.links[tip].name.clone(),
                });
            };
            path.push(j);
            l = self.joints[j].parent;
        }
        path.reverse();
        Ok(path)
    }

    /// Resolves a mesh file name of the URDF to a file: `package://PKG/REST` and `file://PATH` URIs
    /// are stripped, then the name is tried relative to `urdf_dir`, then each folder of `mesh_dirs`
    /// is searched for the trailing path components of the name (longest first, down to the bare
    /// file name).
    ///
    /// # Errors
    /// [`RobotError::MeshNotFound`] when no candidate exists.
    pub fn resolve_mesh(
        link: &str,
        filename: &str,
        urdf_dir: Option<&Path>,
        mesh_dirs: &[PathBuf],
    ) -> Result<PathBuf> {
        let stripped = filename
            .strip_prefix("package://")
            .or_else(|| filename.strip_prefix("file://"))
            .unwrap_or(filename);
        let direct = Path::new(stripped);
        if direct.is_absolute() && direct.is_file() {
            return Ok(direct.to_owned());
        }
        let mut searched = Vec::new();
        if let Some(dir) = urdf_dir {
            let p = dir.join(stripped);
            if p.is_file() {
                return Ok(p);
            }
            searched.push(dir.display().to_string());
        }
        let parts: Vec<&str> = stripped.split('/').filter(|s| !s.is_empty()).collect();
        for dir in mesh_dirs {
            for start in 0..parts.len() {
                let p = parts[start..]
                    .iter()
                    .fold(dir.clone(), |acc, s| acc.join(s));
                if p.is_file() {
                    return Ok(p);
                }
            }
            searched.push(dir.display().to_string());
        }
        Err(RobotError::MeshNotFound {
            link: link.to_owned(),
            filename: filename.to_owned(),
            searched: searched.join(", "),
        })
    }
}
