//! CoPa's prompts, kept as versioned template files, and the questions built from them.
//!
//! A template file starts with `copa-prompt NAME` and `version N`, then a `--- system` and a
//! `--- user` section. `{{variable}}` is replaced when rendering; rendering fails on a missing or
//! an unknown variable, so a template and its caller cannot drift apart silently.

use crate::answers::{ConstraintLinesParser, DirectPoseParser, MarkParser, StepsParser};
use crate::ask::AnswerParser;
use crate::error::VlmError;
use crate::request::{Image, Request};

/// The built-in prompts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PromptKind {
    /// Coarse grounding for the grasp: which object to hold.
    GraspObject,
    /// Fine grounding for the grasp: which part of it to hold.
    GraspPart,
    /// Coarse grounding for motion: which objects take part in the task.
    TaskObjects,
    /// Fine grounding for motion: which parts of an object matter.
    TaskParts,
    /// Spatial constraints and subsequent actions on the annotated image.
    Constraints,
    /// The end-effector motion stated as numbers (the "without constraints" ablation).
    DirectPose,
    /// Splitting a long instruction into steps.
    Decompose,
}

impl PromptKind {
    /// Every kind.
    pub const ALL: [PromptKind; 7] = [
        PromptKind::GraspObject,
        PromptKind::GraspPart,
        PromptKind::TaskObjects,
        PromptKind::TaskParts,
        PromptKind::Constraints,
        PromptKind::DirectPose,
        PromptKind::Decompose,
    ];

    /// The template name (also the request label).
    pub fn name(self) -> &'static str {
        match self {
            PromptKind::GraspObject => "grasp_object",
            PromptKind::GraspPart => "grasp_part",
            PromptKind::TaskObjects => "task_objects",
            PromptKind::TaskParts => "task_parts",
            PromptKind::Constraints => "constraints",
            PromptKind::DirectPose => "direct_pose",
            PromptKind::Decompose => "decompose",
        }
    }

    fn source(self) -> &'static str {
        match self {
            PromptKind::GraspObject => include_str!("../prompts/grasp_object.v1.txt"),
            PromptKind::GraspPart => include_str!("../prompts/grasp_part.v1.txt"),
            PromptKind::TaskObjects => include_str!("../prompts/task_objects.v1.txt"),
            PromptKind::TaskParts => include_str!("../prompts/task_parts.v1.txt"),
            PromptKind::Constraints => include_str!("../prompts/constraints.v2.txt"),
            PromptKind::DirectPose => include_str!("../prompts/direct_pose.v1.txt"),
            PromptKind::Decompose => include_str!("../prompts/decompose.v1.txt"),
        }
    }
}

/// A parsed prompt template.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PromptTemplate {
    /// The name from the header.
    pub name: String,
    /// The version from the header.
    pub version: u32,
    /// The system section.
    pub system: String,
    /// The user section.
    pub user: String,
}

/// A rendered prompt.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RenderedPrompt {
    /// `name@version`, recorded as the request label's suffix.
    pub id: String,
    /// The system prompt.
    pub system: String,
    /// The user text.
    pub user: String,
}

impl PromptTemplate {
    /// A built-in template.
    pub fn builtin(kind: PromptKind) -> Result<Self, VlmError> {
        PromptTemplate::parse(kind.source())
    }

    /// Parses template text (see the module docs for the format).
    pub fn parse(text: &str) -> Result<Self, VlmError> {
        let bad = |name: &str, reason: &str| VlmError::Prompt {
            name: name.to_owned(),
            reason: reason.to_owned(),
        };
        let mut lines = text.lines();
        let name = lines
            .next()
            .and_then(|l| l.trim().strip_prefix("copa-prompt "))
            .map(|n| n.trim().to_owned())
            .filter(|n| !n.is_empty())
            .ok_or_else(|| bad("?", "the first line must be `copa-prompt NAME`"))?;
        let version = lines
            .next()
            .and_then(|l| l.trim().strip_prefix("version "))
            .and_then(|v| v.trim().parse::<u32>().ok())
            .ok_or_else(|| bad(&name, "the second line must be `version N`"))?;
        let mut system: Option<Vec<&str>> = None;
        let mut user: Option<Vec<&str>> = None;
        let mut current: Option<&mut Vec<&str>> = None;
        for line in lines {
            match line.trim_end() {
                "--- system" => {
                    if system.is_some() {
                        return Err(bad(&name, "two system sections"));
                    }
                    current = Some(system.insert(Vec::new()));
                }
                "--- user" => {
                    if user.is_some() {
                        return Err(bad(&name, "two user sections"));
                    }
                    current = Some(user.insert(Vec::new()));
                }
                l => match current.as_mut() {
                    Some(c) => c.push(l),
                    None if l.trim().is_empty() => {}
                    None => return Err(bad(&name, "text before the first section")),
                },
            }
        }
        let join = |v: Option<Vec<&str>>| v.map(|v| v.join("\n").trim().to_owned());
        let system = join(system).ok_or_else(|| bad(&name, "no `--- system` section"))?;
        let user = join(user).ok_or_else(|| bad(&name, "no `--- user` section"))?;
        Ok(PromptTemplate {
            name,
            version,
            system,
            user,
        })
    }

    /// The variables used, sorted and without repeats.
    pub fn variables(&self) -> Vec<String> {
        let mut out = Vec::new();
        for text in [&self.system, &self.user] {
            let mut rest = text.as_str();
            while let Some(a) = rest.find("{{") {
                let Some(b) = rest[a..].find("}}") else { break };
                out.push(rest[a + 2..a + b].trim().to_owned());
                rest = &rest[a + b + 2..];
            }
        }
        out.sort();
        out.dedup();
        out
    }

    /// Fills in the variables. Every variable used must be given, and every one given must be used.
    pub fn render(&self, vars: &[(&str, &str)]) -> Result<RenderedPrompt, VlmError> {
        let used = self.variables();
        for (k, _) in vars {
            if !used.iter().any(|u| u == k) {
                return Err(VlmError::Prompt {
                    name: self.name.clone(),
                    reason: format!("variable {k:?} is not used by the template"),
                });
            }
        }
        let fill = |text: &str| -> Result<String, VlmError> {
            let mut out = String::with_capacity(text.len());
            let mut rest = text;
            while let Some(a) = rest.find("{{") {
                out.push_str(&rest[..a]);
                let b = rest[a..].find("}}").ok_or_else(|| VlmError::Prompt {
                    name: self.name.clone(),
                    reason: "an unclosed `{{`".to_owned(),
                })?;
                let key = rest[a + 2..a + b].trim();
                let value = vars
                    .iter()
                    .find(|(k, _)| *k == key)
                    .map(|(_, v)| *v)
                    .ok_or_else(|| VlmError::Prompt {
                        name: self.name.clone(),
                        reason: format!("variable {key:?} has no value"),
                    })?;
                out.push_str(value);
                rest = &rest[a + b + 2..];
            }
            out.push_str(rest);
            Ok(out)
        };
        Ok(RenderedPrompt {
            id: format!("{}@{}", self.name, self.version),
            system: fill(&self.system)?,
            user: fill(&self.user)?,
        })
    }
}

/// A request together with the parser of its answer.
#[derive(Clone, Debug)]
pub struct Question<P> {
    /// The request (its schema is the parser's).
    pub request: Request,
    /// The parser.
    pub parser: P,
}

fn question<P: AnswerParser>(
    kind: PromptKind,
    vars: &[(&str, &str)],
    images: &[Image],
    parser: P,
) -> Result<Question<P>, VlmError> {
    let r = PromptTemplate::builtin(kind)?.render(vars)?;
    let request = Request::new(kind.name(), r.system, r.user, images)
        .with_schema(parser.schema_name().to_owned(), parser.schema());
    Ok(Question { request, parser })
}

/// Which object to grasp, on the Set-of-Mark image of the scene with `marks` marks.
pub fn grasp_object(
    instruction: &str,
    image: &Image,
    marks: u32,
) -> Result<Question<MarkParser>, VlmError> {
    let m = marks.to_string();
    question(
        PromptKind::GraspObject,
        &[("instruction", instruction), ("marks", &m)],
        std::slice::from_ref(image),
        MarkParser::single("Object Label", marks),
    )
}

/// Which part of `object` (a short description, e.g. "the hammer") to grasp, on the marked crop.
pub fn grasp_part(
    instruction: &str,
    object: &str,
    image: &Image,
    marks: u32,
) -> Result<Question<MarkParser>, VlmError> {
    let m = marks.to_string();
    question(
        PromptKind::GraspPart,
        &[
            ("instruction", instruction),
            ("object", object),
            ("marks", &m),
        ],
        std::slice::from_ref(image),
        MarkParser::single("Target Object Part", marks),
    )
}

/// Which objects take part in the task, with `grasped` already in the hand.
pub fn task_objects(
    instruction: &str,
    grasped: &str,
    image: &Image,
    marks: u32,
) -> Result<Question<MarkParser>, VlmError> {
    let m = marks.to_string();
    question(
        PromptKind::TaskObjects,
        &[
            ("instruction", instruction),
            ("grasped", grasped),
            ("marks", &m),
        ],
        std::slice::from_ref(image),
        MarkParser::multiple("Object Label", marks),
    )
}

/// Which parts of `object` matter for the task, on its marked crop.
pub fn task_parts(
    instruction: &str,
    object: &str,
    image: &Image,
    marks: u32,
) -> Result<Question<MarkParser>, VlmError> {
    let m = marks.to_string();
    question(
        PromptKind::TaskParts,
        &[
            ("instruction", instruction),
            ("object", object),
            ("marks", &m),
        ],
        std::slice::from_ref(image),
        MarkParser::multiple("Target Object Part", marks),
    )
}

/// The constraints and subsequent actions, on the annotated image. `elements` lists the element
/// ids with a short description each (one per line); `parser` decides the answer form: pass
/// [`ConstraintLinesParser`] or the constraints crate's parser.
pub fn constraints<P: AnswerParser>(
    instruction: &str,
    grasped: &str,
    elements: &str,
    image: &Image,
    parser: P,
) -> Result<Question<P>, VlmError> {
    let format = "Answer with a JSON object that follows the given schema, reasoning first. If you \
                  cannot answer in JSON, write the constraints between the lines <Start Constraint> \
                  and <End Constraint>, and the actions between <Start Subsequent Actions> and \
                  <End Subsequent Actions>, one per line.";
    question(
        PromptKind::Constraints,
        &[
            ("instruction", instruction),
            ("grasped", grasped),
            ("elements", elements),
            ("answer_format", format),
        ],
        std::slice::from_ref(image),
        parser,
    )
}

/// The constraint question with the sentence parser of this crate.
pub fn constraint_lines(
    instruction: &str,
    grasped: &str,
    elements: &str,
    image: &Image,
) -> Result<Question<ConstraintLinesParser>, VlmError> {
    constraints(instruction, grasped, elements, image, ConstraintLinesParser)
}

/// The direct pose question; `scene` describes the task-relevant elements in centimetres.
pub fn direct_pose(
    instruction: &str,
    grasped: &str,
    scene: &str,
    image: &Image,
) -> Result<Question<DirectPoseParser>, VlmError> {
    question(
        PromptKind::DirectPose,
        &[
            ("instruction", instruction),
            ("grasped", grasped),
            ("scene", scene),
        ],
        std::slice::from_ref(image),
        DirectPoseParser,
    )
}

/// Splitting a long instruction into steps (text only).
pub fn decompose(instruction: &str) -> Result<Question<StepsParser>, VlmError> {
    question(
        PromptKind::Decompose,
        &[("instruction", instruction)],
        &[],
        StepsParser,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_parses_and_names_itself() {
        for kind in PromptKind::ALL {
            let t = PromptTemplate::builtin(kind).expect("builtin template");
            assert_eq!(t.name, kind.name());
            // The constraint prompt's second version added the tilt action.
            let version = if kind == PromptKind::Constraints {
                2
            } else {
                1
            };
            assert_eq!(t.version, version);
            assert!(t.variables().contains(&"instruction".to_owned()));
            assert!(!t.system.is_empty() && !t.user.is_empty());
        }
    }

    #[test]
    fn render_rejects_missing_and_unknown_variables() {
        let t = PromptTemplate::builtin(PromptKind::Decompose).expect("decompose");
        let r = t
            .render(&[("instruction", "tidy the desk")])
            .expect("render");
        assert!(r.user.contains("\"tidy the desk\""));
        assert!(!r.user.contains("{{"));
        assert_eq!(r.id, "decompose@1");
        assert!(matches!(t.render(&[]), Err(VlmError::Prompt { .. })));
        assert!(matches!(
            t.render(&[("instruction", "x"), ("extra", "y")]),
            Err(VlmError::Prompt { .. })
        ));
        assert!(PromptTemplate::parse("copa-prompt x\nversion 1\n--- user\nhi").is_err());
        assert!(PromptTemplate::parse("hello").is_err());
    }

    #[test]
    fn the_constraint_prompt_lists_types_and_three_examples() {
        let t = PromptTemplate::builtin(PromptKind::Constraints).expect("constraints");
        for needle in [
            "on the same line, with the same direction",
            "cm along Vector B from Point C's current position",
            "parallel to the table surface",
            "perpendicular to the table surface, pointing downward",
            "cm above the table surface",
            "open the gripper",
            "First explain your reasoning",
        ] {
            assert!(t.user.contains(needle), "{needle}");
        }
        assert_eq!(t.user.matches("\n- \"").count(), 3);
    }
}
