//! Collision spheres per link (the fitted, conservative approximation of the link meshes), their
//! JSON file, and a self-collision check that honours the SRDF's disabled pairs.
//!
//! Every sphere is in its link's frame. A pair of links is tested level by level: bounding sphere
//! against bounding sphere, then coarse spheres, then fine spheres; the pair is free as soon as
//! one level shows no overlap (each level contains the link geometry), and in contact only when
//! the fine spheres overlap.

use std::path::Path;

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::error::{Result, RobotError};
use crate::model::Robot;
use crate::srdf::Srdf;

/// A sphere: centre (metres, in a link frame) and radius (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "[f64; 4]", into = "[f64; 4]")]
pub struct Sphere {
    /// Centre.
    pub center: Point3<f64>,
    /// Radius.
    pub radius: f64,
}

impl From<[f64; 4]> for Sphere {
    fn from(v: [f64; 4]) -> Self {
        Self {
            center: Point3::new(v[0], v[1], v[2]),
            radius: v[3],
        }
    }
}

impl From<Sphere> for [f64; 4] {
    fn from(s: Sphere) -> Self {
        [s.center.x, s.center.y, s.center.z, s.radius]
    }
}

impl Sphere {
    /// Whether `p` is inside or on the sphere.
    #[must_use]
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        (p - self.center).norm_squared() <= self.radius * self.radius
    }

    /// A sphere containing all of `spheres` (centred on the middle of their bounding box), or
    /// `None` for an empty list.
    #[must_use]
    pub fn enclosing(spheres: &[Sphere]) -> Option<Sphere> {
        let first = spheres.first()?;
        let mut lo = first.center - nalgebra::Vector3::repeat(first.radius);
        let mut hi = first.center + nalgebra::Vector3::repeat(first.radius);
        for s in spheres {
            lo = lo.inf(&(s.center - nalgebra::Vector3::repeat(s.radius)));
            hi = hi.sup(&(s.center + nalgebra::Vector3::repeat(s.radius)));
        }
        let center = nalgebra::center(&lo, &hi);
        let radius = spheres
            .iter()
            .map(|s| (s.center - center).norm() + s.radius)
            .fold(0.0, f64::max);
        Some(Sphere { center, radius })
    }
}

/// The collision spheres of one link, in three levels: one bounding sphere, a few coarse spheres
/// and the tight fine spheres. The coarse and the fine union each contain the link's collision
/// geometry on their own, so either level proves a pair free.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkSpheres {
    /// The link's name.
    pub link: String,
    /// One sphere containing every coarse and fine sphere.
    pub bound: Sphere,
    /// Coarse spheres (fitted with a larger tolerance), whose union contains the geometry.
    pub coarse: Vec<Sphere>,
    /// How far the coarse spheres reach beyond the surface at most (metres), as measured.
    pub coarse_excess: f64,
    /// A guaranteed bound on the coarse spheres' excess (metres; 0 in files written before it
    /// was recorded).
    #[serde(default)]
    pub coarse_excess_bound: f64,
    /// The fine spheres, whose union contains the link's collision geometry.
    pub spheres: Vec<Sphere>,
    /// How far the fine spheres reach beyond the link's surface at most (metres), as measured by
    /// the fit: the largest distance to the mesh of points spread densely (at most 0.5 mm apart by
    /// default) over every sphere's part of the union's boundary outside the mesh.
    pub worst_excess: f64,
    /// A guaranteed bound on the fine spheres' excess (metres): the largest `radius - depth of
    /// the centre inside the mesh` (0 in files written before it was recorded).
    #[serde(default)]
    pub excess_bound: f64,
    /// Vertices of the link's collision mesh that the fit covered (all of them).
    pub mesh_vertices: usize,
}

/// The collision spheres of a robot, as written by `copa robot fit-collision`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CollisionSpheres {
    /// Always `copa-collision-spheres/1`.
    pub format: String,
    /// The robot's name in its URDF.
    pub robot: String,
    /// The excess the fine fit aimed for (metres).
    pub tolerance: f64,
    /// The excess the coarse fit aimed for (metres; 0 in files written before it was recorded).
    #[serde(default)]
    pub coarse_tolerance: f64,
    /// One entry per link with geometry.
    pub links: Vec<LinkSpheres>,
}

/// The format tag of [`CollisionSpheres`] files.
pub const SPHERES_FORMAT: &str = "copa-collision-spheres/1";

impl CollisionSpheres {
    /// Parses the JSON form; `source_name` names it in errors.
    ///
    /// # Errors
    /// [`RobotError::Spheres`] for malformed JSON, a wrong format tag, a non-finite or negative
    /// number, or a link with two entries.
    pub fn from_json_str(text: &str, source_name: &str) -> Result<Self> {
        let bad = |message: String| RobotError::Spheres {
            source_name: source_name.to_owned(),
            message,
        };
        let s: Self = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        if s.format != SPHERES_FORMAT {
            return Err(bad(format!(
                "format is {:?}, expected {SPHERES_FORMAT:?}",
                s.format
            )));
        }
        let mut seen = std::collections::BTreeSet::new();
        for l in &s.links {
            if !seen.insert(l.link.as_str()) {
                return Err(bad(format!("link {} has two entries", l.link)));
            }
            for (k, sp) in std::iter::once(&l.bound)
                .chain(&l.coarse)
                .chain(&l.spheres)
                .enumerate()
            {
                let ok = sp.center.coords.iter().all(|x| x.is_finite())
                    && sp.radius.is_finite()
                    && sp.radius >= 0.0;
                if !ok {
                    return Err(bad(format!(
                        "link {}: sphere {k} {:?} is not finite with a non-negative radius",
                        l.link,
                        <[f64; 4]>::from(*sp)
                    )));
                }
            }
        }
        Ok(s)
    }

    /// Reads a JSON file.
    ///
    /// # Errors
    /// [`RobotError::Io`] and the errors of [`CollisionSpheres::from_json_str`].
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| RobotError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_json_str(&text, &path.display().to_string())
    }

    /// The JSON form, with one sphere per line.
    #[must_use]
    pub fn to_json_string(&self) -> String {
        let js = |v: &dyn erased::Json| v.json();
        let sphere = |s: &Sphere| js(&<[f64; 4]>::from(*s));
        let list = |v: &[Sphere]| {
            let items: Vec<String> = v.iter().map(|s| format!("      {}", sphere(s))).collect();
            format!("[\n{}\n    ]", items.join(",\n"))
        };
        let links: Vec<String> = self
            .links
            .iter()
            .map(|l| {
                format!(
                    "    {{\n    \"link\": {},\n    \"bound\": {},\n    \"coarse_excess\": {},\n    \"coarse_excess_bound\": {},\n    \"worst_excess\": {},\n    \"excess_bound\": {},\n    \"mesh_vertices\": {},\n    \"coarse\": {},\n    \"spheres\": {}\n    }}",
                    js(&l.link),
                    sphere(&l.bound),
                    js(&l.coarse_excess),
                    js(&l.coarse_excess_bound),
                    js(&l.worst_excess),
                    js(&l.excess_bound),
                    js(&l.mesh_vertices),
                    list(&l.coarse),
                    list(&l.spheres)
                )
            })
            .collect();
        format!(
            "{{\n  \"format\": {},\n  \"robot\": {},\n  \"tolerance\": {},\n  \"coarse_tolerance\": {},\n  \"links\": [\n{}\n  ]\n}}",
            js(&self.format),
            js(&self.robot),
            js(&self.tolerance),
            js(&self.coarse_tolerance),
            links.join(",\n")
        )
    }

    /// The spheres of link `name`, if it has any.
    #[must_use]
    pub fn link(&self, name: &str) -> Option<&LinkSpheres> {
        self.links.iter().find(|l| l.link == name)
    }

    /// Total number of fine spheres.
    #[must_use]
    pub fn sphere_count(&self) -> usize {
        self.links.iter().map(|l| l.spheres.len()).sum()
    }
}

/// Two links whose spheres overlap.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// First link's name.
    pub link_a: String,
    /// Second link's name.
    pub link_b: String,
    /// The deepest overlap of two of their spheres (metres, positive).
    pub depth: f64,
}

/// The outcome of a self-collision check.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SelfCollisionReport {
    /// Every checked pair in contact, deepest first.
    pub contacts: Vec<Contact>,
    /// The number of link pairs checked.
    pub pairs_checked: usize,
}

impl SelfCollisionReport {
    /// Whether no checked pair is in contact.
    #[must_use]
    pub fn is_free(&self) -> bool {
        self.contacts.is_empty()
    }
}

/// A self-collision checker: the robot's link spheres and the link pairs to test (every pair of
/// links with spheres, minus links joined by a joint, minus the SRDF's disabled pairs).
#[derive(Debug, Clone)]
pub struct SelfCollision {
    /// For each entry of `spheres`, the robot link index.
    link_of: Vec<usize>,
    spheres: Vec<LinkSpheres>,
    /// Index pairs into `spheres`.
    pairs: Vec<(usize, usize)>,
    padding: f64,
}

impl SelfCollision {
    /// Builds the checker. Links are "adjacent" when one is the nearest ancestor with spheres of
    /// the other (links without geometry in between are skipped, as MoveIt does with fixed frames).
    ///
    /// # Errors
    /// [`RobotError::UnknownLink`] when the sphere set names a link the robot lacks.
    pub fn new(robot: &Robot, spheres: &CollisionSpheres, srdf: Option<&Srdf>) -> Result<Self> {
        let mut link_of = Vec::with_capacity(spheres.links.len());
        for l in &spheres.links {
            link_of.push(robot.link_index(&l.link)?);
        }
        let has: Vec<bool> = (0..robot.links().len())
            .map(|i| link_of.contains(&i))
            .collect();
        let geometric_parent = |mut l: usize| -> Option<usize> {
            loop {
                let j = robot.links()[l].parent_joint?;
                l = robot.joints()[j].parent;
                if has[l] {
                    return Some(l);
                }
            }
        };
        let disabled = |a: &str, b: &str| {
            srdf.is_some_and(|s| {
                s.disabled_collisions
                    .iter()
                    .any(|d| (d.link1 == a && d.link2 == b) || (d.link1 == b && d.link2 == a))
            })
        };
        let mut pairs = Vec::new();
        for a in 0..link_of.len() {
            for b in a + 1..link_of.len() {
                let (la, lb) = (link_of[a], link_of[b]);
                if la == lb
                    || geometric_parent(la) == Some(lb)
                    || geometric_parent(lb) == Some(la)
                    || disabled(&spheres.links[a].link, &spheres.links[b].link)
                {
                    continue;
                }
                pairs.push((a, b));
            }
        }
        Ok(Self {
            link_of,
            spheres: spheres.links.clone(),
            pairs,
            padding: 0.0,
        })
    }

    /// Sets a padding (metres) added to every radius in the check (negative values shrink).
    #[must_use]
    pub fn with_padding(mut self, padding: f64) -> Self {
        self.padding = if padding.is_finite() { padding } else { 0.0 };
        self
    }

    /// The checked link pairs, by name.
    #[must_use]
    pub fn pairs(&self) -> Vec<(&str, &str)> {
        self.pairs
            .iter()
            .map(|&(a, b)| (self.spheres[a].link.as_str(), self.spheres[b].link.as_str()))
            .collect()
    }

    /// Checks a configuration given the pose of every robot link (indexed like
    /// [`Robot::links`], as [`Robot::link_poses`] returns them).
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `link_poses` is shorter than the robot's link list.
    pub fn check(&self, link_poses: &[Isometry3<f64>]) -> Result<SelfCollisionReport> {
        if let Some(&max) = self.link_of.iter().max()
            && max >= link_poses.len()
        {
            return Err(RobotError::WrongDof {
                expected: max + 1,
                got: link_poses.len(),
            });
        }
        let pad = self.padding;
        let world = |k: usize, s: &Sphere| -> Sphere {
            Sphere {
                center: link_poses[self.link_of[k]] * s.center,
                radius: s.radius + pad,
            }
        };
        let deepest = |a: usize, la: &[Sphere], b: usize, lb: &[Sphere]| -> f64 {
            let sb: Vec<Sphere> = lb.iter().map(|s| world(b, s)).collect();
            let mut depth = f64::NEG_INFINITY;
            for s in la {
                let s = world(a, s);
                for t in &sb {
                    depth = depth.max(s.radius + t.radius - (s.center - t.center).norm());
                }
            }
            depth
        };
        let mut contacts = Vec::new();
        for &(a, b) in &self.pairs {
            let (sa, sb) = (&self.spheres[a], &self.spheres[b]);
            if deepest(
                a,
                std::slice::from_ref(&sa.bound),
                b,
                std::slice::from_ref(&sb.bound),
            ) <= 0.0
                || deepest(a, &sa.coarse, b, &sb.coarse) <= 0.0
            {
                continue;
            }
            let depth = deepest(a, &sa.spheres, b, &sb.spheres);
            if depth > 0.0 {
                contacts.push(Contact {
                    link_a: self.spheres[a].link.clone(),
                    link_b: self.spheres[b].link.clone(),
                    depth,
                });
            }
        }
        contacts.sort_by(|x, y| y.depth.total_cmp(&x.depth));
        Ok(SelfCollisionReport {
            contacts,
            pairs_checked: self.pairs.len(),
        })
    }

    /// Checks a configuration of the robot's active joints (see [`Robot::active_joints`]).
    ///
    /// # Errors
    /// [`RobotError::WrongDof`] when `active_values` has the wrong length.
    pub fn check_active(
        &self,
        robot: &Robot,
        active_values: &[f64],
    ) -> Result<SelfCollisionReport> {
        let poses = robot.link_poses(active_values)?;
        self.check(&poses)
    }
}

/// Compact JSON of plain values, for the hand-laid file format.
mod erased {
    /// A value with a compact JSON form.
    pub(super) trait Json {
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> String {
            serde_json::to_string(self).expect("plain numbers and strings always serialise")
        }
    }
}
