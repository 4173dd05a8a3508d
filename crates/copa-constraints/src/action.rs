//! Subsequent actions (paper Table IV) and the pose sequence they produce; the rule-based
//! post-grasp poses of the "w/o foundation" ablation (paper Table V).
//!
//! Directions follow the paper: *up* / *down* are along the world z axis; *forward* / *backward*
//! are along the hand's current approach axis (hand z), so "Move backward 10 cm" pulls a drawer
//! handle; *left* / *right* are the world +y / -y axes (the robot's left when it faces +x).
//! "Rotate the end-effector x degrees" turns the hand about its own approach axis (the Panda's
//! 7th joint), right-handed.
//!
//! "Tilt the end-effector x degrees to the left" (an action beyond the paper's Table IV) turns the
//! hand about a horizontal axis through its TCP so that the held object's side in that direction
//! goes down and its top leans that way: how a kettle gripped from above is tipped over its spout,
//! which a turn about a vertical approach axis cannot do. Left and right are the world +y / -y
//! axes; forward and backward are the approach axis laid flat on the table, or the world +x / -x
//! axes (away from / toward the robot) when the hand points within 20 degrees of straight up or
//! down. A parallel gripper holds firmly against a turn about an axis across its closing line
//! and weakly against one about that line, so when the closing axis, laid flat, is within 60
//! degrees of the named direction the object tips along the closing axis (the turn is about the
//! horizontal axis across it, toward the named side); otherwise exactly toward the named side.

use std::fmt;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::constraint::num;
use crate::error::Error;

/// A direction of a straight move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// World +z.
    Up,
    /// World -z.
    Down,
    /// World +y.
    Left,
    /// World -y.
    Right,
    /// Along the hand's approach axis.
    Forward,
    /// Against the hand's approach axis.
    Backward,
}

impl Direction {
    /// The word of the canonical sentence.
    #[must_use]
    pub fn word(self) -> &'static str {
        match self {
            Direction::Up => "up",
            Direction::Down => "down",
            Direction::Left => "left",
            Direction::Right => "right",
            Direction::Forward => "forward",
            Direction::Backward => "backward",
        }
    }

    /// The unit world-frame direction for a hand at `world_from_hand`.
    #[must_use]
    pub fn vector(self, world_from_hand: &Isometry3<f64>) -> Vector3<f64> {
        let approach = world_from_hand.rotation * Vector3::z();
        match self {
            Direction::Up => Vector3::z(),
            Direction::Down => -Vector3::z(),
            Direction::Left => Vector3::y(),
            Direction::Right => -Vector3::y(),
            Direction::Forward => approach,
            Direction::Backward => -approach,
        }
    }
}

/// One subsequent action.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// "Move down 6 cm." (metres inside)
    Move {
        /// Which way.
        direction: Direction,
        /// How far (m).
        distance: f64,
    },
    /// "Rotate the end-effector 180 degrees." (radians inside)
    Rotate {
        /// Angle about the hand's approach axis (rad).
        angle: f64,
    },
    /// "Tilt the end-effector 90 degrees to the left." (radians inside)
    Tilt {
        /// Which side goes down: left, right, forward or backward (never up or down).
        direction: Direction,
        /// How far (rad).
        angle: f64,
    },
    /// "Open the gripper."
    OpenGripper,
    /// "Close the gripper."
    CloseGripper,
}

impl Direction {
    /// The horizontal unit direction a tilt toward `self` lowers, for a hand at `world_from_hand`:
    /// the named direction, or the hand's closing axis laid flat when that is within 60 degrees
    /// of it (see the module docs); `None` for up and down, which are not tilts.
    #[must_use]
    pub fn tilt_toward(self, world_from_hand: &Isometry3<f64>) -> Option<Vector3<f64>> {
        let named = self.named_tilt(world_from_hand)?;
        let c = world_from_hand.rotation * Vector3::y();
        let flat = Vector3::new(c.x, c.y, 0.0);
        if flat.norm() < 20f64.to_radians().sin() {
            return Some(named);
        }
        let flat = flat.normalize();
        let along = flat.dot(&named);
        Some(if along.abs() >= 0.5 {
            flat * along.signum()
        } else {
            named
        })
    }

    /// The named horizontal direction of a tilt (before the closing axis is considered).
    fn named_tilt(self, world_from_hand: &Isometry3<f64>) -> Option<Vector3<f64>> {
        let flat_approach = || {
            let a = world_from_hand.rotation * Vector3::z();
            let flat = Vector3::new(a.x, a.y, 0.0);
            // Within 20 degrees of vertical the approach has no usable horizontal part.
            if flat.norm() < 20f64.to_radians().sin() {
                Vector3::x()
            } else {
                flat.normalize()
            }
        };
        match self {
            Direction::Left => Some(Vector3::y()),
            Direction::Right => Some(-Vector3::y()),
            Direction::Forward => Some(flat_approach()),
            Direction::Backward => Some(-flat_approach()),
            Direction::Up | Direction::Down => None,
        }
    }
}

impl fmt::Display for Action {
    /// The canonical sentence, ending with a period.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Action::Move {
                direction,
                distance,
            } => write!(f, "Move {} {} cm.", direction.word(), num(distance * 100.0)),
            Action::Rotate { angle } => {
                write!(
                    f,
                    "Rotate the end-effector {} degrees.",
                    num(angle.to_degrees())
                )
            }
            Action::Tilt { direction, angle } => {
                let to = match direction {
                    Direction::Left | Direction::Right => "to the ",
                    _ => "",
                };
                write!(
                    f,
                    "Tilt the end-effector {} degrees {to}{}.",
                    num(angle.to_degrees()),
                    direction.word()
                )
            }
            Action::OpenGripper => write!(f, "Open the gripper."),
            Action::CloseGripper => write!(f, "Close the gripper."),
        }
    }
}

/// The gripper's state at a pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Gripper {
    /// Fingers apart.
    Open,
    /// Fingers closed (holding the grasped object).
    Closed,
}

/// One pose of the post-grasp sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseStep {
    /// The hand pose `world_from_hand`.
    pub world_from_hand: Isometry3<f64>,
    /// The gripper once this step is done.
    pub gripper: Gripper,
    /// The action that produced this step (`None` for the first, solved pose).
    pub action: Option<Action>,
}

/// The pose after one action from `world_from_hand`.
#[must_use]
pub fn apply_action(world_from_hand: &Isometry3<f64>, action: &Action) -> Isometry3<f64> {
    match action {
        Action::Move {
            direction,
            distance,
        } => {
            let d = direction.vector(world_from_hand) * *distance;
            Translation3::from(d) * world_from_hand
        }
        Action::Rotate { angle } => {
            world_from_hand * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), *angle)
        }
        Action::Tilt { direction, angle } => match direction.tilt_toward(world_from_hand) {
            Some(toward) => {
                // About up x toward, the top leans toward `toward` and that side goes down.
                let axis = nalgebra::Unit::new_normalize(Vector3::z().cross(&toward));
                let turn = UnitQuaternion::from_axis_angle(&axis, *angle);
                Isometry3::from_parts(world_from_hand.translation, turn * world_from_hand.rotation)
            }
            // The parsers refuse an up or down tilt; a hand-built one leaves the pose as it is.
            None => *world_from_hand,
        },
        Action::OpenGripper | Action::CloseGripper => *world_from_hand,
    }
}

/// The pose sequence P1..PN: `first` (P1, the solved pose, gripper closed) and one step per action.
#[must_use]
pub fn pose_sequence(first: &Isometry3<f64>, actions: &[Action]) -> Vec<PoseStep> {
    let mut out = Vec::with_capacity(actions.len() + 1);
    let mut pose = *first;
    let mut gripper = Gripper::Closed;
    out.push(PoseStep {
        world_from_hand: pose,
        gripper,
        action: None,
    });
    for a in actions {
        pose = apply_action(&pose, a);
        match a {
            Action::OpenGripper => gripper = Gripper::Open,
            Action::CloseGripper => gripper = Gripper::Closed,
            _ => {}
        }
        out.push(PoseStep {
            world_from_hand: pose,
            gripper,
            action: Some(a.clone()),
        });
    }
    out
}

/// The instruction formats of the rule-based ablation (paper Table V); `A` and `B` are object
/// names as written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RuleTask {
    /// "Hammer A.": the hammer goes 5 cm above A, then down 6 cm.
    Hammer {
        /// What to hit.
        target: String,
    },
    /// "Press A with B.": B goes 5 cm above A, then down 6 cm.
    Press {
        /// What to press.
        target: String,
        /// The held tool.
        tool: String,
    },
    /// "Open A.": move backward 10 cm.
    Open {
        /// What to open (its handle is held).
        target: String,
    },
    /// "Pour water from A to B.": A goes 5 cm above B, then the hand turns 180 degrees.
    Pour {
        /// The held container.
        from: String,
        /// The receiving container.
        to: String,
    },
    /// "Put A into B.": A goes 5 cm above B, then the gripper opens.
    Put {
        /// The held object.
        object: String,
        /// The container.
        into: String,
    },
}

impl RuleTask {
    /// Reads an instruction in one of the five formats (case-insensitive, a trailing period
    /// optional, "the" before a name dropped).
    ///
    /// # Errors
    /// [`Error::UnknownInstruction`] when it matches none.
    pub fn parse(instruction: &str) -> Result<Self, Error> {
        let text = instruction
            .trim()
            .trim_end_matches(['.', '!', ';'])
            .trim()
            .to_string();
        let lower = text.to_ascii_lowercase();
        let name = |s: &str| -> String {
            let s = s.trim();
            let s = s
                .strip_prefix("the ")
                .or_else(|| s.strip_prefix("a "))
                .unwrap_or(s);
            s.trim().to_string()
        };
        let unknown = || Error::UnknownInstruction {
            instruction: instruction.to_string(),
        };
        let split2 = |rest: &str, sep: &str| -> Option<(String, String)> {
            let i = rest.find(sep)?;
            let (x, y) = (name(&rest[..i]), name(&rest[i + sep.len()..]));
            (!x.is_empty() && !y.is_empty()).then_some((x, y))
        };
        let task = if let Some(rest) = lower.strip_prefix("hammer ") {
            RuleTask::Hammer { target: name(rest) }
        } else if let Some(rest) = lower.strip_prefix("press ") {
            let (target, tool) = split2(rest, " with ").ok_or_else(unknown)?;
            RuleTask::Press { target, tool }
        } else if let Some(rest) = lower.strip_prefix("open ") {
            RuleTask::Open { target: name(rest) }
        } else if let Some(rest) = lower.strip_prefix("pour water from ") {
            let (from, to) = split2(rest, " to ").ok_or_else(unknown)?;
            RuleTask::Pour { from, to }
        } else if let Some(rest) = lower.strip_prefix("put ") {
            let (object, into) = split2(rest, " into ").ok_or_else(unknown)?;
            RuleTask::Put { object, into }
        } else {
            return Err(unknown());
        };
        match &task {
            RuleTask::Hammer { target } | RuleTask::Open { target } if target.is_empty() => {
                Err(unknown())
            }
            _ => Ok(task),
        }
    }

    /// The object whose position the first pose is measured against (`None` for "Open A.").
    #[must_use]
    pub fn target(&self) -> Option<&str> {
        match self {
            RuleTask::Hammer { target } | RuleTask::Press { target, .. } => Some(target),
            RuleTask::Pour { to, .. } => Some(to),
            RuleTask::Put { into, .. } => Some(into),
            RuleTask::Open { .. } => None,
        }
    }

    /// The rule-based pose sequence. `held_point` is the grasped object's working point (the
    /// hammer's head, the tool's tip, the container's mouth) and `target_point` the target's
    /// point, both in the world frame; `world_from_hand` is the current hand pose. The first pose
    /// translates the hand so that the held point lands 5 cm above the target (world z); "Open A."
    /// moves backward 10 cm.
    #[must_use]
    pub fn poses(
        &self,
        world_from_hand: &Isometry3<f64>,
        held_point: &Point3<f64>,
        target_point: &Point3<f64>,
    ) -> Vec<PoseStep> {
        let above = || {
            let goal = target_point + Vector3::z() * 0.05;
            Translation3::from(goal - held_point) * world_from_hand
        };
        let down = Action::Move {
            direction: Direction::Down,
            distance: 0.06,
        };
        match self {
            RuleTask::Hammer { .. } | RuleTask::Press { .. } => pose_sequence(&above(), &[down]),
            RuleTask::Open { .. } => {
                let back = Action::Move {
                    direction: Direction::Backward,
                    distance: 0.10,
                };
                let mut steps = pose_sequence(world_from_hand, &[back]);
                steps.remove(0);
                steps
            }
            RuleTask::Pour { .. } => pose_sequence(
                &above(),
                &[Action::Rotate {
                    angle: std::f64::consts::PI,
                }],
            ),
            RuleTask::Put { .. } => pose_sequence(&above(), &[Action::OpenGripper]),
        }
    }
}
