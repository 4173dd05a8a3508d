//! The constraint model: what the VLM asks of the grasped object's parts.
//!
//! Lengths are metres and angles radians in the model; the text form writes centimetres and
//! degrees and converts at the boundary. The first element of every constraint (`a`) is on the
//! grasped object and is moved by the solved transform; every other element is read at its
//! current position.

use std::fmt;

use crate::action::Action;

/// The kind word a sentence uses for an element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RefKind {
    /// "Point N": any element's point (a point, a vector's tip, a surface's centre).
    Point,
    /// "Vector N": a vector element (its tip and direction).
    Vector,
    /// "Surface N": a surface element (its centre and normal).
    Surface,
}

impl RefKind {
    /// The word as the canonical sentence writes it.
    #[must_use]
    pub fn word(self) -> &'static str {
        match self {
            RefKind::Point => "Point",
            RefKind::Vector => "Vector",
            RefKind::Surface => "Surface",
        }
    }
}

/// A reference to an element: the kind word and the id, as in "Vector 2".
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ElementRef {
    /// The kind word.
    pub kind: RefKind,
    /// The id.
    pub id: String,
}

impl ElementRef {
    /// A reference.
    #[must_use]
    pub fn new(kind: RefKind, id: &str) -> Self {
        ElementRef {
            kind,
            id: id.to_string(),
        }
    }
}

impl fmt::Display for ElementRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.kind.word(), self.id)
    }
}

/// Direction requirement of a vector perpendicular to the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pointing {
    /// Either way.
    Any,
    /// Along the table normal.
    Up,
    /// Against the table normal.
    Down,
}

/// One kind of spatial constraint. `a` is always the moved element.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum ConstraintKind {
    /// "Vector A and Vector B are on the same line, with the same / opposite direction."
    SameLine {
        /// Moved vector.
        a: ElementRef,
        /// Static vector.
        b: ElementRef,
        /// True for "the same direction", false for "the opposite direction".
        same_direction: bool,
    },
    /// "The target position of Point A is x cm along Vector B from Point C's current position."
    AlongVector {
        /// Moved point.
        a: ElementRef,
        /// Static vector giving the direction.
        b: ElementRef,
        /// Static point (its current position).
        c: ElementRef,
        /// Offset along the vector (m).
        distance: f64,
    },
    /// "Vector A is parallel to the table surface."
    VectorParallelToTable {
        /// Moved vector.
        a: ElementRef,
    },
    /// "Surface A is parallel to the table surface."
    SurfaceParallelToTable {
        /// Moved surface.
        a: ElementRef,
    },
    /// "Vector A is perpendicular to the table surface[, pointing upward / downward]."
    VectorPerpendicularToTable {
        /// Moved vector.
        a: ElementRef,
        /// Direction requirement.
        pointing: Pointing,
    },
    /// "Point A is x cm above the table surface."
    AboveTable {
        /// Moved point.
        a: ElementRef,
        /// Height above the table (m).
        height: f64,
    },
    /// "Point A is at least x cm above the table surface." (inequality)
    AtLeastAboveTable {
        /// Moved point.
        a: ElementRef,
        /// Minimum height above the table (m).
        height: f64,
    },
    /// "Vector A is parallel to Vector B." (either direction)
    VectorsParallel {
        /// Moved vector.
        a: ElementRef,
        /// Static vector.
        b: ElementRef,
    },
    /// "Vector A is perpendicular to Vector B."
    VectorsPerpendicular {
        /// Moved vector.
        a: ElementRef,
        /// Static vector.
        b: ElementRef,
    },
    /// "Vector A is at x degrees to Vector B."
    VectorsAngle {
        /// Moved vector.
        a: ElementRef,
        /// Static vector.
        b: ElementRef,
        /// Angle between the directions (rad, in [0, pi]).
        angle: f64,
    },
    /// "Point A is x cm from Point B."
    PointDistance {
        /// Moved point.
        a: ElementRef,
        /// Static point.
        b: ElementRef,
        /// Distance (m, >= 0).
        distance: f64,
    },
    /// "Point A is on the plane of Surface B."
    PointOnPlane {
        /// Moved point.
        a: ElementRef,
        /// Static surface.
        b: ElementRef,
    },
    /// "Point A is inside the box from (x, y, z) cm to (x, y, z) cm." (inequality, world axes)
    PointInBox {
        /// Moved point.
        a: ElementRef,
        /// Lower corner (m).
        min: [f64; 3],
        /// Upper corner (m).
        max: [f64; 3],
    },
    /// "Keep the current orientation." (the rotation of the transform is the identity)
    KeepOrientation,
    /// "Rotate at most x degrees." (inequality on the rotation angle of the transform)
    MaxRotation {
        /// Largest rotation angle (rad).
        angle: f64,
    },
}

impl ConstraintKind {
    /// Every element reference of the constraint, the moved one first.
    #[must_use]
    pub fn refs(&self) -> Vec<&ElementRef> {
        use ConstraintKind as K;
        match self {
            K::SameLine { a, b, .. }
            | K::VectorsParallel { a, b }
            | K::VectorsPerpendicular { a, b }
            | K::VectorsAngle { a, b, .. }
            | K::PointDistance { a, b, .. }
            | K::PointOnPlane { a, b } => vec![a, b],
            K::AlongVector { a, b, c, .. } => vec![a, b, c],
            K::VectorParallelToTable { a }
            | K::SurfaceParallelToTable { a }
            | K::VectorPerpendicularToTable { a, .. }
            | K::AboveTable { a, .. }
            | K::AtLeastAboveTable { a, .. }
            | K::PointInBox { a, .. } => vec![a],
            K::KeepOrientation | K::MaxRotation { .. } => vec![],
        }
    }

    /// True for the inequality constraints (at least above, inside a box, at most a rotation).
    #[must_use]
    pub fn is_inequality(&self) -> bool {
        matches!(
            self,
            ConstraintKind::AtLeastAboveTable { .. }
                | ConstraintKind::PointInBox { .. }
                | ConstraintKind::MaxRotation { .. }
        )
    }
}

/// Where a constraint came from in a text or JSON input.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Source {
    /// 1-based line in the text (for JSON: 1-based index in the `constraints` array).
    pub line: usize,
    /// The sentence as written.
    pub text: String,
}

/// A constraint with its weight (1 unless stated) and source.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    /// What is asked.
    pub kind: ConstraintKind,
    /// Its weight in the total loss (> 0).
    pub weight: f64,
    /// Where it was written, when parsed.
    pub source: Option<Source>,
}

impl Constraint {
    /// A constraint of weight 1 without a source.
    #[must_use]
    pub fn new(kind: ConstraintKind) -> Self {
        Constraint {
            kind,
            weight: 1.0,
            source: None,
        }
    }

    /// The same constraint with a weight.
    #[must_use]
    pub fn weighted(mut self, weight: f64) -> Self {
        self.weight = weight;
        self
    }

    /// The canonical sentence (as [`fmt::Display`] prints it).
    #[must_use]
    pub fn sentence(&self) -> String {
        self.to_string()
    }

    pub(crate) fn line_and_text(&self) -> (usize, String) {
        match &self.source {
            Some(s) => (s.line, s.text.clone()),
            None => (0, self.sentence()),
        }
    }
}

/// Formats a number for a sentence: at most 9 decimals, no trailing zeros.
pub(crate) fn num(x: f64) -> String {
    let r = (x * 1e9).round() / 1e9;
    let r = if r == 0.0 { 0.0 } else { r };
    format!("{r}")
}

fn cm(x: f64) -> String {
    num(x * 100.0)
}

fn deg(x: f64) -> String {
    num(x.to_degrees())
}

impl fmt::Display for Constraint {
    /// The canonical sentence, ending with a period; a weight other than 1 is appended as
    /// `" [weight W]"` before the period.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use ConstraintKind as K;
        match &self.kind {
            K::SameLine {
                a,
                b,
                same_direction,
            } => write!(
                f,
                "{a} and {b} are on the same line, with the {} direction",
                if *same_direction { "same" } else { "opposite" }
            )?,
            K::AlongVector { a, b, c, distance } => write!(
                f,
                "The target position of {a} is {} cm along {b} from {c}'s current position",
                cm(*distance)
            )?,
            K::VectorParallelToTable { a } | K::SurfaceParallelToTable { a } => {
                write!(f, "{a} is parallel to the table surface")?;
            }
            K::VectorPerpendicularToTable { a, pointing } => {
                write!(f, "{a} is perpendicular to the table surface")?;
                match pointing {
                    Pointing::Any => {}
                    Pointing::Up => write!(f, ", pointing upward")?,
                    Pointing::Down => write!(f, ", pointing downward")?,
                }
            }
            K::AboveTable { a, height } => {
                write!(f, "{a} is {} cm above the table surface", cm(*height))?;
            }
            K::AtLeastAboveTable { a, height } => {
                write!(
                    f,
                    "{a} is at least {} cm above the table surface",
                    cm(*height)
                )?;
            }
            K::VectorsParallel { a, b } => write!(f, "{a} is parallel to {b}")?,
            K::VectorsPerpendicular { a, b } => write!(f, "{a} is perpendicular to {b}")?,
            K::VectorsAngle { a, b, angle } => {
                write!(f, "{a} is at {} degrees to {b}", deg(*angle))?;
            }
            K::PointDistance { a, b, distance } => {
                write!(f, "{a} is {} cm from {b}", cm(*distance))?;
            }
            K::PointOnPlane { a, b } => write!(f, "{a} is on the plane of {b}")?,
            K::PointInBox { a, min, max } => write!(
                f,
                "{a} is inside the box from ({}, {}, {}) cm to ({}, {}, {}) cm",
                cm(min[0]),
                cm(min[1]),
                cm(min[2]),
                cm(max[0]),
                cm(max[1]),
                cm(max[2])
            )?,
            K::KeepOrientation => write!(f, "Keep the current orientation")?,
            K::MaxRotation { angle } => write!(f, "Rotate at most {} degrees", deg(*angle))?,
        }
        if self.weight != 1.0 {
            write!(f, " [weight {}]", num(self.weight))?;
        }
        write!(f, ".")
    }
}

/// The constraints for the first post-grasp pose and the subsequent actions after it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConstraintSet {
    /// The constraints, in order.
    pub constraints: Vec<Constraint>,
    /// The subsequent actions, in order.
    pub actions: Vec<Action>,
}

impl ConstraintSet {
    /// The canonical text: a numbered `<Start Constraint>` block and, when there are actions, a
    /// numbered `<Start Subsequent Actions>` block. [`crate::parse_text`] reads it back to an equal
    /// set (sources aside).
    #[must_use]
    pub fn to_text(&self) -> String {
        let mut s = String::from("<Start Constraint>\n");
        for (i, c) in self.constraints.iter().enumerate() {
            s.push_str(&format!("{}. {c}\n", i + 1));
        }
        s.push_str("<End Constraint>\n");
        if !self.actions.is_empty() {
            s.push_str("<Start Subsequent Actions>\n");
            for (i, a) in self.actions.iter().enumerate() {
                s.push_str(&format!("{}. {a}\n", i + 1));
            }
            s.push_str("<End Subsequent Actions>\n");
        }
        s
    }

    /// True when both sets hold the same constraints (kinds and weights) and actions, whatever
    /// their sources.
    #[must_use]
    pub fn same_as(&self, other: &ConstraintSet) -> bool {
        self.constraints.len() == other.constraints.len()
            && self
                .constraints
                .iter()
                .zip(&other.constraints)
                .all(|(x, y)| x.kind == y.kind && x.weight == y.weight)
            && self.actions == other.actions
    }
}
