//! Geometric elements of task-relevant parts: points, vectors, surfaces and the table.
//!
//! Coordinates are metres in the world (robot base) frame. Directions are unit vectors (normalised
//! when the elements are built). The elements file is JSON:
//!
//! ```json
//! {
//!   "table": {"point": [0.5, 0.0, 0.07], "normal": [0.0, 0.0, 1.0]},
//!   "hand": {"translation": [0.4, 0.0, 0.3], "rotation_xyzw": [1.0, 0.0, 0.0, 0.0]},
//!   "elements": [
//!     {"id": "1", "kind": "vector", "tail": [0.40, -0.1, 0.10], "tip": [0.50, -0.1, 0.10], "object": "grasped"},
//!     {"id": "2", "kind": "surface", "center": [0.60, 0.1, 0.05], "normal": [0.0, 0.0, 1.0], "object": "scene"},
//!     {"id": "3", "kind": "point", "point": [0.55, 0.0, 0.02]}
//!   ]
//! }
//! ```
//!
//! `table`, `hand`, `name` and `object` are optional; the table defaults to the paper's (point
//! (0.5, 0, 0.07), normal (0, 0, 1)) and the hand pose to the identity. `object` is `"grasped"` (the
//! part moves rigidly with the hand) or `"scene"` (static); when absent the element may be used in
//! either role.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::Error;

/// Which rigid body an element belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Owner {
    /// Not stated: the element may be moved (as a constraint's first element) or stay static.
    #[default]
    Unknown,
    /// On the grasped object: moved by the solved transform.
    Grasped,
    /// On the static scene.
    Scene,
}

/// The geometry of one element.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A single point.
    Point {
        /// The point (m).
        point: Point3<f64>,
    },
    /// A slender part: a segment from `tail` (nearer the robot) to `tip`; its point is the tip.
    Vector {
        /// The end nearer the robot (m).
        tail: Point3<f64>,
        /// The far end, the element's point (m).
        tip: Point3<f64>,
        /// Unit direction from tail to tip.
        direction: Vector3<f64>,
    },
    /// A flat part: its centre and unit normal.
    Surface {
        /// Centre (m).
        center: Point3<f64>,
        /// Unit normal.
        normal: Vector3<f64>,
    },
}

impl Shape {
    /// The element's point: the point itself, a vector's tip or a surface's centre.
    #[must_use]
    pub fn point(&self) -> Point3<f64> {
        match self {
            Shape::Point { point } => *point,
            Shape::Vector { tip, .. } => *tip,
            Shape::Surface { center, .. } => *center,
        }
    }

    /// The kind word of the element: "Point", "Vector" or "Surface".
    #[must_use]
    pub fn kind_name(&self) -> &'static str {
        match self {
            Shape::Point { .. } => "Point",
            Shape::Vector { .. } => "Vector",
            Shape::Surface { .. } => "Surface",
        }
    }
}

/// One element with its id.
#[derive(Debug, Clone, PartialEq)]
pub struct Element {
    /// The id the constraints use ("1", "hammer_handle").
    pub id: String,
    /// A free-text name, for reports.
    pub name: Option<String>,
    /// The geometry.
    pub shape: Shape,
    /// Which body it belongs to.
    pub owner: Owner,
}

/// The table: a point on it and its upward unit normal (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table {
    /// A point on the table top (m).
    pub point: Point3<f64>,
    /// Upward unit normal.
    pub normal: Vector3<f64>,
}

impl Default for Table {
    /// The paper's table: point (0.5, 0, 0.07), normal (0, 0, 1).
    fn default() -> Self {
        Table {
            point: Point3::new(0.5, 0.0, 0.07),
            normal: Vector3::z(),
        }
    }
}

/// All elements of a scene, the table and the current hand pose.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Elements {
    elements: Vec<Element>,
    /// The table.
    pub table: Table,
    /// The current hand pose `world_from_hand` (identity when not given).
    pub hand: Isometry3<f64>,
}

fn check_point(id: &str, field: &str, p: [f64; 3]) -> Result<Point3<f64>, Error> {
    if p.iter().all(|x| x.is_finite()) {
        Ok(Point3::from(p))
    } else {
        Err(Error::BadValue {
            context: format!("element {id}"),
            field: field.to_string(),
            value: format!("{p:?}"),
            reason: "coordinates must be finite".into(),
        })
    }
}

fn check_direction(id: &str, field: &str, v: Vector3<f64>) -> Result<Vector3<f64>, Error> {
    if !v.iter().all(|x| x.is_finite()) {
        return Err(Error::BadValue {
            context: format!("element {id}"),
            field: field.to_string(),
            value: format!("{:?}", [v.x, v.y, v.z]),
            reason: "coordinates must be finite".into(),
        });
    }
    let n = v.norm();
    if n < 1e-9 {
        return Err(Error::ZeroDirection {
            id: id.to_string(),
            field: field.to_string(),
        });
    }
    Ok(v / n)
}

fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

impl Element {
    /// A point element.
    ///
    /// # Errors
    /// [`Error::BadValue`] for a non-finite coordinate or an id that is not letters, digits, `_`, `-`.
    pub fn point(id: &str, point: [f64; 3]) -> Result<Self, Error> {
        Self::build(
            id,
            Shape::Point {
                point: check_point(id, "point", point)?,
            },
        )
    }

    /// A vector element from its tail (nearer the robot) to its tip.
    ///
    /// # Errors
    /// [`Error::BadValue`] for non-finite coordinates, [`Error::ZeroDirection`] when tail == tip.
    pub fn vector(id: &str, tail: [f64; 3], tip: [f64; 3]) -> Result<Self, Error> {
        let tail = check_point(id, "tail", tail)?;
        let tip = check_point(id, "tip", tip)?;
        let direction = check_direction(id, "direction", tip - tail)?;
        Self::build(
            id,
            Shape::Vector {
                tail,
                tip,
                direction,
            },
        )
    }

    /// A surface element from its centre and normal (normalised here).
    ///
    /// # Errors
    /// [`Error::BadValue`] for non-finite values, [`Error::ZeroDirection`] for a zero normal.
    pub fn surface(id: &str, center: [f64; 3], normal: [f64; 3]) -> Result<Self, Error> {
        let center = check_point(id, "center", center)?;
        let normal = check_direction(id, "normal", Vector3::from(normal))?;
        Self::build(id, Shape::Surface { center, normal })
    }

    fn build(id: &str, shape: Shape) -> Result<Self, Error> {
        if !valid_id(id) {
            return Err(Error::BadValue {
                context: "element".into(),
                field: "id".into(),
                value: id.to_string(),
                reason: "ids are letters, digits, '_' and '-'".into(),
            });
        }
        Ok(Element {
            id: id.to_string(),
            name: None,
            shape,
            owner: Owner::Unknown,
        })
    }

    /// The same element with an owner.
    #[must_use]
    pub fn owned_by(mut self, owner: Owner) -> Self {
        self.owner = owner;
        self
    }
}

impl Elements {
    /// Elements with the paper's table and an identity hand pose.
    ///
    /// # Errors
    /// [`Error::DuplicateId`] when two elements share an id (ids compare case-insensitively, as
    /// the text form does).
    pub fn new(elements: Vec<Element>) -> Result<Self, Error> {
        let mut ids: Vec<String> = elements.iter().map(|e| e.id.to_ascii_lowercase()).collect();
        ids.sort();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(Error::DuplicateId { id: w[0].clone() });
        }
        Ok(Elements {
            elements,
            table: Table::default(),
            hand: Isometry3::identity(),
        })
    }

    /// The same elements with another table (the normal is normalised).
    ///
    /// # Errors
    /// [`Error::BadValue`] / [`Error::ZeroDirection`] for a non-finite point or a zero normal.
    pub fn with_table(mut self, point: [f64; 3], normal: [f64; 3]) -> Result<Self, Error> {
        self.table = Table {
            point: check_point("table", "point", point)?,
            normal: check_direction("table", "normal", Vector3::from(normal))?,
        };
        Ok(self)
    }

    /// The same elements with the current hand pose.
    #[must_use]
    pub fn with_hand(mut self, world_from_hand: Isometry3<f64>) -> Self {
        self.hand = world_from_hand;
        self
    }

    /// The element with this id (case-insensitive), if any.
    #[must_use]
    pub fn get(&self, id: &str) -> Option<&Element> {
        self.elements.iter().find(|e| e.id.eq_ignore_ascii_case(id))
    }

    /// All elements in file order.
    pub fn iter(&self) -> std::slice::Iter<'_, Element> {
        self.elements.iter()
    }

    /// How many elements (the table not counted).
    #[must_use]
    pub fn len(&self) -> usize {
        self.elements.len()
    }

    /// True when there are no elements.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.elements.is_empty()
    }

    /// Reads an elements JSON document (see the module docs).
    ///
    /// # Errors
    /// [`Error::Json`] for malformed JSON or an unknown field; the element errors of
    /// [`Element::vector`] and friends; [`Error::DuplicateId`].
    pub fn from_json(text: &str) -> Result<Self, Error> {
        let raw: RawFile = serde_json::from_str(text).map_err(|e| Error::json("elements", &e))?;
        let mut out = Vec::with_capacity(raw.elements.len());
        for e in raw.elements {
            let el = match e.shape {
                RawShape::Point { point } => Element::point(&e.id, point)?,
                RawShape::Vector { tail, tip } => Element::vector(&e.id, tail, tip)?,
                RawShape::Surface { center, normal } => Element::surface(&e.id, center, normal)?,
            };
            out.push(Element {
                name: e.name,
                owner: e.object.unwrap_or_default(),
                ..el
            });
        }
        let mut elements = Elements::new(out)?;
        if let Some(t) = raw.table {
            elements = elements.with_table(t.point, t.normal)?;
        }
        if let Some(h) = raw.hand {
            elements.hand = h.to_isometry()?;
        }
        Ok(elements)
    }

    /// The elements as a JSON document that [`Elements::from_json`] reads back.
    #[must_use]
    pub fn to_json(&self) -> serde_json::Value {
        let q = self.hand.rotation.coords;
        let elements: Vec<RawElement> = self
            .elements
            .iter()
            .map(|e| RawElement {
                id: e.id.clone(),
                name: e.name.clone(),
                object: Some(e.owner),
                shape: match &e.shape {
                    Shape::Point { point } => RawShape::Point {
                        point: point.coords.into(),
                    },
                    Shape::Vector { tail, tip, .. } => RawShape::Vector {
                        tail: tail.coords.into(),
                        tip: tip.coords.into(),
                    },
                    Shape::Surface { center, normal } => RawShape::Surface {
                        center: center.coords.into(),
                        normal: (*normal).into(),
                    },
                },
            })
            .collect();
        let file = RawFile {
            table: Some(RawTable {
                point: self.table.point.coords.into(),
                normal: self.table.normal.into(),
            }),
            hand: Some(RawPose {
                translation: self.hand.translation.vector.into(),
                rotation_xyzw: [q.x, q.y, q.z, q.w],
            }),
            elements,
        };
        serde_json::to_value(&file).unwrap_or(serde_json::Value::Null)
    }
}

impl<'a> IntoIterator for &'a Elements {
    type Item = &'a Element;
    type IntoIter = std::slice::Iter<'a, Element>;
    fn into_iter(self) -> Self::IntoIter {
        self.elements.iter()
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    table: Option<RawTable>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hand: Option<RawPose>,
    elements: Vec<RawElement>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTable {
    point: [f64; 3],
    normal: [f64; 3],
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPose {
    translation: [f64; 3],
    rotation_xyzw: [f64; 4],
}

impl RawPose {
    fn to_isometry(&self) -> Result<Isometry3<f64>, Error> {
        let t = check_point("hand", "translation", self.translation)?;
        let [x, y, z, w] = self.rotation_xyzw;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        if !n.is_finite() || n < 1e-9 {
            return Err(Error::BadValue {
                context: "hand".into(),
                field: "rotation_xyzw".into(),
                value: format!("{:?}", self.rotation_xyzw),
                reason: "a finite, non-zero quaternion is needed".into(),
            });
        }
        Ok(Isometry3::from_parts(
            Translation3::from(t.coords),
            UnitQuaternion::from_quaternion(q),
        ))
    }
}

#[derive(Debug, Serialize, Deserialize)]
struct RawElement {
    id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    object: Option<Owner>,
    #[serde(flatten)]
    shape: RawShape,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum RawShape {
    Point { point: [f64; 3] },
    Vector { tail: [f64; 3], tip: [f64; 3] },
    Surface { center: [f64; 3], normal: [f64; 3] },
}
