//! The JSON form of a constraint set, for VLMs with structured output.
//!
//! ```json
//! {"constraints": [{"type": "same_line", "a": "1", "b": "2", "direction": "opposite", "weight": 1}],
//!  "subsequent_actions": [{"type": "move", "direction": "down", "distance_cm": 6}]}
//! ```
//!
//! Element fields hold ids; the constraint type fixes each element's kind (`a` of `same_line` is
//! a vector, `a` of `above_table` a point, ...). Lengths are centimetres (`_cm`) and angles
//! degrees (`_degrees`), as in the text form. Every field is required (strict structured-output
//! mode); `weight` is 1 for an ordinary constraint. The schema is [`crate::schema`].

use serde::{Deserialize, Serialize};

use crate::action::{Action, Direction};
use crate::constraint::{
    Constraint, ConstraintKind, ConstraintSet, ElementRef, Pointing, RefKind, Source,
};
use crate::error::Error;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonSet {
    constraints: Vec<JsonConstraint>,
    subsequent_actions: Vec<JsonAction>,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum SameOrOpposite {
    Same,
    Opposite,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum JsonPointing {
    Any,
    Up,
    Down,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum JsonConstraint {
    SameLine {
        a: String,
        b: String,
        direction: SameOrOpposite,
        weight: f64,
    },
    AlongVector {
        a: String,
        b: String,
        c: String,
        distance_cm: f64,
        weight: f64,
    },
    VectorParallelToTable {
        a: String,
        weight: f64,
    },
    SurfaceParallelToTable {
        a: String,
        weight: f64,
    },
    VectorPerpendicularToTable {
        a: String,
        pointing: JsonPointing,
        weight: f64,
    },
    AboveTable {
        a: String,
        height_cm: f64,
        weight: f64,
    },
    AtLeastAboveTable {
        a: String,
        height_cm: f64,
        weight: f64,
    },
    VectorsParallel {
        a: String,
        b: String,
        weight: f64,
    },
    VectorsPerpendicular {
        a: String,
        b: String,
        weight: f64,
    },
    VectorsAngle {
        a: String,
        b: String,
        angle_degrees: f64,
        weight: f64,
    },
    PointDistance {
        a: String,
        b: String,
        distance_cm: f64,
        weight: f64,
    },
    PointOnPlane {
        a: String,
        b: String,
        weight: f64,
    },
    PointInBox {
        a: String,
        min_cm: [f64; 3],
        max_cm: [f64; 3],
        weight: f64,
    },
    KeepOrientation {
        weight: f64,
    },
    MaxRotation {
        angle_degrees: f64,
        weight: f64,
    },
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum JsonDirection {
    Up,
    Down,
    Left,
    Right,
    Forward,
    Backward,
}

impl From<JsonDirection> for Direction {
    fn from(d: JsonDirection) -> Self {
        match d {
            JsonDirection::Up => Direction::Up,
            JsonDirection::Down => Direction::Down,
            JsonDirection::Left => Direction::Left,
            JsonDirection::Right => Direction::Right,
            JsonDirection::Forward => Direction::Forward,
            JsonDirection::Backward => Direction::Backward,
        }
    }
}

impl From<Direction> for JsonDirection {
    fn from(d: Direction) -> Self {
        match d {
            Direction::Up => JsonDirection::Up,
            Direction::Down => JsonDirection::Down,
            Direction::Left => JsonDirection::Left,
            Direction::Right => JsonDirection::Right,
            Direction::Forward => JsonDirection::Forward,
            Direction::Backward => JsonDirection::Backward,
        }
    }
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum JsonAction {
    Move {
        direction: JsonDirection,
        distance_cm: f64,
    },
    Rotate {
        angle_degrees: f64,
    },
    Tilt {
        direction: JsonDirection,
        angle_degrees: f64,
    },
    OpenGripper,
    CloseGripper,
}

fn r(kind: RefKind, id: &str) -> ElementRef {
    ElementRef::new(kind, id)
}

/// Reads the JSON form. Sources are set to `constraints[i]` and the canonical sentence.
pub fn parse_json(text: &str) -> Result<ConstraintSet, Error> {
    let raw: JsonSet = serde_json::from_str(text).map_err(|e| Error::json("constraints", &e))?;
    let mut set = ConstraintSet::default();
    for (i, c) in raw.constraints.into_iter().enumerate() {
        let ctx = format!("constraints[{i}]");
        let finite = |x: f64, field: &str| -> Result<f64, Error> {
            if x.is_finite() && x.abs() <= 1e6 {
                Ok(x)
            } else {
                Err(Error::BadValue {
                    context: ctx.clone(),
                    field: field.into(),
                    value: x.to_string(),
                    reason: "must be finite and at most 1e6 in magnitude".into(),
                })
            }
        };
        let check_id = |id: &str| -> Result<(), Error> {
            if !id.is_empty()
                && id
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            {
                Ok(())
            } else {
                Err(Error::BadValue {
                    context: ctx.clone(),
                    field: "element id".into(),
                    value: id.to_string(),
                    reason: "ids are letters, digits, '_' and '-'".into(),
                })
            }
        };
        use ConstraintKind as K;
        use RefKind::{Point as P, Surface as S, Vector as V};
        let (kind, weight) = match c {
            JsonConstraint::SameLine {
                a,
                b,
                direction,
                weight,
            } => (
                K::SameLine {
                    a: r(V, &a),
                    b: r(V, &b),
                    same_direction: matches!(direction, SameOrOpposite::Same),
                },
                weight,
            ),
            JsonConstraint::AlongVector {
                a,
                b,
                c,
                distance_cm,
                weight,
            } => (
                K::AlongVector {
                    a: r(P, &a),
                    b: r(V, &b),
                    c: r(P, &c),
                    distance: finite(distance_cm, "distance_cm")? / 100.0,
                },
                weight,
            ),
            JsonConstraint::VectorParallelToTable { a, weight } => {
                (K::VectorParallelToTable { a: r(V, &a) }, weight)
            }
            JsonConstraint::SurfaceParallelToTable { a, weight } => {
                (K::SurfaceParallelToTable { a: r(S, &a) }, weight)
            }
            JsonConstraint::VectorPerpendicularToTable {
                a,
                pointing,
                weight,
            } => (
                K::VectorPerpendicularToTable {
                    a: r(V, &a),
                    pointing: match pointing {
                        JsonPointing::Any => Pointing::Any,
                        JsonPointing::Up => Pointing::Up,
                        JsonPointing::Down => Pointing::Down,
                    },
                },
                weight,
            ),
            JsonConstraint::AboveTable {
                a,
                height_cm,
                weight,
            } => (
                K::AboveTable {
                    a: r(P, &a),
                    height: finite(height_cm, "height_cm")? / 100.0,
                },
                weight,
            ),
            JsonConstraint::AtLeastAboveTable {
                a,
                height_cm,
                weight,
            } => (
                K::AtLeastAboveTable {
                    a: r(P, &a),
                    height: finite(height_cm, "height_cm")? / 100.0,
                },
                weight,
            ),
            JsonConstraint::VectorsParallel { a, b, weight } => (
                K::VectorsParallel {
                    a: r(V, &a),
                    b: r(V, &b),
                },
                weight,
            ),
            JsonConstraint::VectorsPerpendicular { a, b, weight } => (
                K::VectorsPerpendicular {
                    a: r(V, &a),
                    b: r(V, &b),
                },
                weight,
            ),
            JsonConstraint::VectorsAngle {
                a,
                b,
                angle_degrees,
                weight,
            } => {
                let deg = finite(angle_degrees, "angle_degrees")?;
                if !(0.0..=180.0).contains(&deg) {
                    return Err(Error::BadValue {
                        context: ctx,
                        field: "angle_degrees".into(),
                        value: deg.to_string(),
                        reason: "an angle between vectors is 0 to 180 degrees".into(),
                    });
                }
                (
                    K::VectorsAngle {
                        a: r(V, &a),
                        b: r(V, &b),
                        angle: deg.to_radians(),
                    },
                    weight,
                )
            }
            JsonConstraint::PointDistance {
                a,
                b,
                distance_cm,
                weight,
            } => {
                let d = finite(distance_cm, "distance_cm")?;
                if d < 0.0 {
                    return Err(Error::BadValue {
                        context: ctx,
                        field: "distance_cm".into(),
                        value: d.to_string(),
                        reason: "must not be negative".into(),
                    });
                }
                (
                    K::PointDistance {
                        a: r(P, &a),
                        b: r(P, &b),
                        distance: d / 100.0,
                    },
                    weight,
                )
            }
            JsonConstraint::PointOnPlane { a, b, weight } => (
                K::PointOnPlane {
                    a: r(P, &a),
                    b: r(S, &b),
                },
                weight,
            ),
            JsonConstraint::PointInBox {
                a,
                min_cm,
                max_cm,
                weight,
            } => {
                let mut min = [0.0; 3];
                let mut max = [0.0; 3];
                for k in 0..3 {
                    min[k] = finite(min_cm[k], "min_cm")? / 100.0;
                    max[k] = finite(max_cm[k], "max_cm")? / 100.0;
                    if min[k] > max[k] {
                        return Err(Error::BadValue {
                            context: ctx,
                            field: "min_cm".into(),
                            value: format!("{min_cm:?} .. {max_cm:?}"),
                            reason: "the lower corner must not exceed the upper one".into(),
                        });
                    }
                }
                (
                    K::PointInBox {
                        a: r(P, &a),
                        min,
                        max,
                    },
                    weight,
                )
            }
            JsonConstraint::KeepOrientation { weight } => (K::KeepOrientation, weight),
            JsonConstraint::MaxRotation {
                angle_degrees,
                weight,
            } => {
                let deg = finite(angle_degrees, "angle_degrees")?;
                if deg < 0.0 {
                    return Err(Error::BadValue {
                        context: ctx,
                        field: "angle_degrees".into(),
                        value: deg.to_string(),
                        reason: "must not be negative".into(),
                    });
                }
                (
                    K::MaxRotation {
                        angle: deg.to_radians(),
                    },
                    weight,
                )
            }
        };
        if !(weight.is_finite() && weight > 0.0 && weight <= 1e6) {
            return Err(Error::BadValue {
                context: ctx,
                field: "weight".into(),
                value: weight.to_string(),
                reason: "a weight is a positive finite number".into(),
            });
        }
        for e in kind.refs() {
            check_id(&e.id)?;
        }
        let mut c = Constraint {
            kind,
            weight,
            source: None,
        };
        c.source = Some(Source {
            line: i + 1,
            text: format!("{ctx}: {c}"),
        });
        set.constraints.push(c);
    }
    if set.constraints.is_empty() {
        return Err(Error::EmptyBlock {
            line: 1,
            block: "constraint".into(),
        });
    }
    for (i, a) in raw.subsequent_actions.into_iter().enumerate() {
        let bad = |field: &str, x: f64| Error::BadValue {
            context: format!("subsequent_actions[{i}]"),
            field: field.into(),
            value: x.to_string(),
            reason: "must be finite".into(),
        };
        set.actions.push(match a {
            JsonAction::Move {
                direction,
                distance_cm,
            } => {
                if !distance_cm.is_finite() {
                    return Err(bad("distance_cm", distance_cm));
                }
                Action::Move {
                    direction: direction.into(),
                    distance: distance_cm / 100.0,
                }
            }
            JsonAction::Tilt {
                direction,
                angle_degrees,
            } => {
                if !angle_degrees.is_finite() {
                    return Err(bad("angle_degrees", angle_degrees));
                }
                let direction = Direction::from(direction);
                if matches!(direction, Direction::Up | Direction::Down) {
                    return Err(Error::BadValue {
                        context: format!("subsequent_actions[{i}]"),
                        field: "direction".into(),
                        value: direction.word().into(),
                        reason: "a tilt goes left, right, forward or backward".into(),
                    });
                }
                Action::Tilt {
                    direction,
                    angle: angle_degrees.to_radians(),
                }
            }
            JsonAction::Rotate { angle_degrees } => {
                if !angle_degrees.is_finite() {
                    return Err(bad("angle_degrees", angle_degrees));
                }
                Action::Rotate {
                    angle: angle_degrees.to_radians(),
                }
            }
            JsonAction::OpenGripper => Action::OpenGripper,
            JsonAction::CloseGripper => Action::CloseGripper,
        });
    }
    Ok(set)
}

/// The JSON form of a set (what [`parse_json`] reads back).
///
/// Element kinds are implied by the constraint type, so a "Point" reference to a vector's tip
/// and a "Vector" reference print the same id.
#[must_use]
pub fn to_json(set: &ConstraintSet) -> serde_json::Value {
    use ConstraintKind as K;
    let cm = |x: f64| {
        crate::constraint::num(x * 100.0)
            .parse::<f64>()
            .unwrap_or(x * 100.0)
    };
    let deg = |x: f64| {
        crate::constraint::num(x.to_degrees())
            .parse::<f64>()
            .unwrap_or(x.to_degrees())
    };
    let constraints: Vec<JsonConstraint> = set
        .constraints
        .iter()
        .map(|c| {
            let w = c.weight;
            let id = |e: &ElementRef| e.id.clone();
            match &c.kind {
                K::SameLine {
                    a,
                    b,
                    same_direction,
                } => JsonConstraint::SameLine {
                    a: id(a),
                    b: id(b),
                    direction: if *same_direction {
                        SameOrOpposite::Same
                    } else {
                        SameOrOpposite::Opposite
                    },
                    weight: w,
                },
                K::AlongVector { a, b, c, distance } => JsonConstraint::AlongVector {
                    a: id(a),
                    b: id(b),
                    c: id(c),
                    distance_cm: cm(*distance),
                    weight: w,
                },
                K::VectorParallelToTable { a } => JsonConstraint::VectorParallelToTable {
                    a: id(a),
                    weight: w,
                },
                K::SurfaceParallelToTable { a } => JsonConstraint::SurfaceParallelToTable {
                    a: id(a),
                    weight: w,
                },
                K::VectorPerpendicularToTable { a, pointing } => {
                    JsonConstraint::VectorPerpendicularToTable {
                        a: id(a),
                        pointing: match pointing {
                            Pointing::Any => JsonPointing::Any,
                            Pointing::Up => JsonPointing::Up,
                            Pointing::Down => JsonPointing::Down,
                        },
                        weight: w,
                    }
                }
                K::AboveTable { a, height } => JsonConstraint::AboveTable {
                    a: id(a),
                    height_cm: cm(*height),
                    weight: w,
                },
                K::AtLeastAboveTable { a, height } => JsonConstraint::AtLeastAboveTable {
                    a: id(a),
                    height_cm: cm(*height),
                    weight: w,
                },
                K::VectorsParallel { a, b } => JsonConstraint::VectorsParallel {
                    a: id(a),
                    b: id(b),
                    weight: w,
                },
                K::VectorsPerpendicular { a, b } => JsonConstraint::VectorsPerpendicular {
                    a: id(a),
                    b: id(b),
                    weight: w,
                },
                K::VectorsAngle { a, b, angle } => JsonConstraint::VectorsAngle {
                    a: id(a),
                    b: id(b),
                    angle_degrees: deg(*angle),
                    weight: w,
                },
                K::PointDistance { a, b, distance } => JsonConstraint::PointDistance {
                    a: id(a),
                    b: id(b),
                    distance_cm: cm(*distance),
                    weight: w,
                },
                K::PointOnPlane { a, b } => JsonConstraint::PointOnPlane {
                    a: id(a),
                    b: id(b),
                    weight: w,
                },
                K::PointInBox { a, min, max } => JsonConstraint::PointInBox {
                    a: id(a),
                    min_cm: [cm(min[0]), cm(min[1]), cm(min[2])],
                    max_cm: [cm(max[0]), cm(max[1]), cm(max[2])],
                    weight: w,
                },
                K::KeepOrientation => JsonConstraint::KeepOrientation { weight: w },
                K::MaxRotation { angle } => JsonConstraint::MaxRotation {
                    angle_degrees: deg(*angle),
                    weight: w,
                },
            }
        })
        .collect();
    let actions = set
        .actions
        .iter()
        .map(|a| match a {
            Action::Move {
                direction,
                distance,
            } => JsonAction::Move {
                direction: (*direction).into(),
                distance_cm: cm(*distance),
            },
            Action::Rotate { angle } => JsonAction::Rotate {
                angle_degrees: deg(*angle),
            },
            Action::Tilt { direction, angle } => JsonAction::Tilt {
                direction: (*direction).into(),
                angle_degrees: deg(*angle),
            },
            Action::OpenGripper => JsonAction::OpenGripper,
            Action::CloseGripper => JsonAction::CloseGripper,
        })
        .collect();
    serde_json::to_value(JsonSet {
        constraints,
        subsequent_actions: actions,
    })
    .unwrap_or(serde_json::Value::Null)
}

/// The JSON Schema of the JSON form (draft 2020-12), also shipped as
/// `schema/constraints.schema.json`. Every object lists all its properties as required and
/// forbids others, as OpenAI's strict structured-output mode demands.
#[must_use]
pub fn schema() -> serde_json::Value {
    serde_json::from_str(SCHEMA).unwrap_or(serde_json::Value::Null)
}

const SCHEMA: &str = include_str!("../schema/constraints.schema.json");
