//! Subsequent actions (paper Table IV) and the pose sequence they produce; the rule-based
//! post-grasp poses of the "w/o foundation" ablation (paper Table V).
//!
//! Directions follow the paper: *up* / *down* are along the world z axis; *forward* / *backward*
//! are along the hand's current approach axis (hand z), so "Move backward 10 cm" pulls a drawer
//! handle; *left* / *right* are the world +y / -y axes (the robot's left when it faces +x).
//! "Rotate the end-effector x degrees" turns the hand about its own approach axis (the Panda's
//! 7th joint), right-handed.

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
    /// "Open the gripper."
    OpenGripper,
    /// "Close the gripper."
    CloseGripper,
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
