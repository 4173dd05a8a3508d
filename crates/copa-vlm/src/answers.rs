//! Parsers for CoPa's answers: mark labels, constraint lines, direct poses, task steps.
//!
//! Each parser accepts the JSON its schema describes (bare, in a Markdown code fence, or embedded
//! in prose) and also the reference implementation's text forms: a line such as
//! `Object Label: [2]` or `Target Object Part: [1, 4, 11]`, and `<Start Constraint>` ...
//! `<End Constraint>` / `<Start Subsequent Actions>` ... `<End Subsequent Actions>` blocks.

use serde_json::{Value, json};

use crate::ask::AnswerParser;

/// Finds a JSON object in an answer: the whole text, a fenced block, or the outermost braces.
pub fn extract_json(raw: &str) -> Option<Value> {
    let t = raw.trim();
    if let Ok(v @ Value::Object(_)) = serde_json::from_str::<Value>(t) {
        return Some(v);
    }
    // ```json ... ```
    let mut rest = t;
    while let Some(start) = rest.find("```") {
        let after = &rest[start + 3..];
        let body_start = after.find('\n').map(|i| i + 1).unwrap_or(0);
        let body = &after[body_start..];
        let Some(end) = body.find("```") else { break };
        if let Ok(v @ Value::Object(_)) = serde_json::from_str::<Value>(body[..end].trim()) {
            return Some(v);
        }
        rest = &body[end + 3..];
    }
    let (a, b) = (t.find('{')?, t.rfind('}')?);
    if a < b
        && let Ok(v @ Value::Object(_)) = serde_json::from_str::<Value>(&t[a..=b])
    {
        return Some(v);
    }
    None
}

/// Parses `[1, 4, 11]` (or `[ ]`) at the start of `s`; returns the numbers.
fn bracket_list(s: &str) -> Option<Vec<i64>> {
    let s = s.trim_start();
    let inner = s.strip_prefix('[')?;
    let end = inner.find(']')?;
    let body = inner[..end].trim();
    if body.is_empty() {
        return Some(Vec::new());
    }
    body.split(',')
        .map(|p| {
            p.trim()
                .trim_matches(|c| c == '"' || c == '\'')
                .parse::<i64>()
                .ok()
        })
        .collect()
}

/// The analysis and labels of a Set-of-Mark answer.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MarkAnswer {
    /// The model's reasoning (empty when it gave none).
    pub analysis: String,
    /// The chosen mark numbers, in the order given, without repeats.
    pub labels: Vec<u32>,
}

/// Parses Set-of-Mark answers: which numbered mark(s) the model picked.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MarkParser {
    /// The heading of the reference's text form, e.g. `Object Label` or `Target Object Part`.
    pub heading: String,
    /// The number of marks drawn (valid labels are 1..=marks).
    pub marks: u32,
    /// Whether several labels may be chosen (task-relevant parts) or exactly one (the grasp).
    pub multiple: bool,
}

impl MarkParser {
    /// Exactly one label out of `marks`.
    pub fn single(heading: impl Into<String>, marks: u32) -> Self {
        MarkParser {
            heading: heading.into(),
            marks,
            multiple: false,
        }
    }

    /// One or more labels out of `marks`.
    pub fn multiple(heading: impl Into<String>, marks: u32) -> Self {
        MarkParser {
            heading: heading.into(),
            marks,
            multiple: true,
        }
    }

    fn labels_in_json(&self, v: &Value) -> Option<Result<(String, Vec<i64>), String>> {
        let obj = v.as_object()?;
        let analysis = ["analysis", "reasoning"]
            .iter()
            .find_map(|k| obj.get(*k).and_then(Value::as_str))
            .unwrap_or("")
            .to_owned();
        let heading_key = self.heading.to_ascii_lowercase().replace(' ', "_");
        let found = obj.iter().find(|(k, _)| {
            let k = k.to_ascii_lowercase().replace(' ', "_");
            k == "labels"
                || k == "label"
                || k == heading_key
                || k.ends_with("_label")
                || k.ends_with("_labels")
                || k == "part"
                || k == "parts"
        });
        let (key, val) = found?;
        let labels = match val {
            Value::Array(a) => a
                .iter()
                .map(|x| {
                    x.as_i64()
                        .or_else(|| x.as_str().and_then(|s| s.trim().parse().ok()))
                        .ok_or_else(|| format!("`{key}` must hold integers, found {x}"))
                })
                .collect::<Result<Vec<i64>, String>>(),
            Value::Number(n) => n
                .as_i64()
                .map(|i| vec![i])
                .ok_or_else(|| format!("`{key}` must be an integer, found {n}")),
            other => Err(format!("`{key}` must be a list of integers, found {other}")),
        };
        Some(labels.map(|l| (analysis, l)))
    }

    fn labels_in_text(&self, raw: &str) -> Option<(String, Vec<i64>)> {
        let lower = raw.to_ascii_lowercase();
        let heading = self.heading.to_ascii_lowercase();
        // The last occurrence of the heading followed by a bracket list.
        let mut pos = lower.len();
        while let Some(i) = lower[..pos].rfind(&heading) {
            let after = &raw[i + heading.len()..];
            let after = after.trim_start_matches(['*', ':', ' ', '=']);
            if let Some(l) = bracket_list(after) {
                return Some((raw[..i].trim().to_owned(), l));
            }
            // `Object Label: 2`
            let digits: String = after.chars().take_while(char::is_ascii_digit).collect();
            if let Ok(n) = digits.parse::<i64>() {
                return Some((raw[..i].trim().to_owned(), vec![n]));
            }
            pos = i;
        }
        // Any line ending in a bracket list (`Answer: [3]`, or a bare `[1, 4]`).
        for (line_start, line) in line_offsets(raw).into_iter().rev() {
            let t = line.trim().trim_end_matches('.');
            if let Some(open) = t.rfind('[')
                && t.ends_with(']')
                && let Some(l) = bracket_list(&t[open..])
            {
                return Some((raw[..line_start].trim().to_owned(), l));
            }
        }
        None
    }
}

fn line_offsets(s: &str) -> Vec<(usize, &str)> {
    let mut out = Vec::new();
    let mut start = 0;
    for line in s.split('\n') {
        out.push((start, line));
        start += line.len() + 1;
    }
    out
}

impl AnswerParser for MarkParser {
    type Output = MarkAnswer;

    fn schema_name(&self) -> &str {
        "mark_answer"
    }

    fn schema(&self) -> Value {
        let mut labels = json!({"type": "array", "items": {"type": "integer"}, "minItems": 1});
        if !self.multiple {
            labels["maxItems"] = json!(1);
        }
        json!({
            "type": "object",
            "properties": {
                "analysis": {"type": "string", "description": "reasoning, written before the labels"},
                "labels": labels,
            },
            "required": ["analysis", "labels"],
            "additionalProperties": false,
        })
    }

    fn parse(&self, raw: &str) -> Result<MarkAnswer, String> {
        let (analysis, labels) = match extract_json(raw).and_then(|v| self.labels_in_json(&v)) {
            Some(r) => r?,
            None => self.labels_in_text(raw).ok_or_else(|| {
                format!(
                    "no labels found: give them as JSON {{\"analysis\": ..., \"labels\": [N]}} or end with a line `{}: [N]`",
                    self.heading
                )
            })?,
        };
        if labels.is_empty() {
            return Err("the label list is empty".to_owned());
        }
        let mut out: Vec<u32> = Vec::new();
        for l in labels {
            if l < 1 || l > i64::from(self.marks) {
                return Err(format!(
                    "label {l} does not exist: the image shows marks 1 to {}",
                    self.marks
                ));
            }
            let l = l as u32;
            if !out.contains(&l) {
                out.push(l);
            }
        }
        if !self.multiple && out.len() != 1 {
            return Err(format!("exactly one label is wanted, got {}", out.len()));
        }
        Ok(MarkAnswer {
            analysis,
            labels: out,
        })
    }
}

/// The sentences of a constraint answer, before the constraints crate reads them.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct ConstraintLines {
    /// The model's reasoning.
    pub reasoning: String,
    /// One spatial constraint per entry (`Vector 2 and Vector 5 are on the same line, ...`).
    pub constraints: Vec<String>,
    /// One subsequent action per entry (`move down 5 cm`, `open the gripper`).
    pub actions: Vec<String>,
}

/// Lines between `<Start NAME>` and `<End NAME>` (case-insensitive), trimmed, blank ones and list
/// markers dropped. `None` when the block is absent or not closed.
pub fn extract_block(raw: &str, name: &str) -> Option<Vec<String>> {
    let lower = raw.to_ascii_lowercase();
    let open = format!("<start {}>", name.to_ascii_lowercase());
    let close = format!("<end {}>", name.to_ascii_lowercase());
    let a = lower.rfind(&open)? + open.len();
    let b = a + lower[a..].find(&close)?;
    Some(
        raw[a..b]
            .lines()
            .map(|l| {
                l.trim()
                    .trim_start_matches(['-', '*', '•'])
                    .trim_start_matches(|c: char| c.is_ascii_digit())
                    .trim_start_matches(['.', ')'])
                    .trim()
                    .to_owned()
            })
            .filter(|l| !l.is_empty())
            .collect(),
    )
}

/// Parses constraint answers into sentences: JSON `{"reasoning", "constraints", "actions"}` or the
/// reference's `<Start Constraint>` and `<Start Subsequent Actions>` blocks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ConstraintLinesParser;

impl AnswerParser for ConstraintLinesParser {
    type Output = ConstraintLines;

    fn schema_name(&self) -> &str {
        "constraint_answer"
    }

    fn schema(&self) -> Value {
        json!({
            "type": "object",
            "properties": {
                "reasoning": {"type": "string"},
                "constraints": {"type": "array", "items": {"type": "string"}},
                "actions": {"type": "array", "items": {"type": "string"}},
            },
            "required": ["reasoning", "constraints", "actions"],
            "additionalProperties": false,
        })
    }

    fn parse(&self, raw: &str) -> Result<ConstraintLines, String> {
        if let Some(v) = extract_json(raw)
            && (v.get("constraints").is_some() || v.get("actions").is_some())
        {
            let list = |k: &str| -> Result<Vec<String>, String> {
                match v.get(k) {
                    None | Some(Value::Null) => Ok(Vec::new()),
                    Some(Value::Array(a)) => a
                        .iter()
                        .map(|x| {
                            x.as_str().map(|s| s.trim().to_owned()).ok_or_else(|| {
                                format!("`{k}` must be a list of sentences, found {x}")
                            })
                        })
                        .collect(),
                    Some(other) => Err(format!("`{k}` must be a list of sentences, found {other}")),
                }
            };
            let out = ConstraintLines {
                reasoning: v
                    .get("reasoning")
                    .and_then(Value::as_str)
                    .unwrap_or("")
                    .to_owned(),
                constraints: list("constraints")?,
                actions: list("actions")?,
            };
            if out.constraints.is_empty() && out.actions.is_empty() {
                return Err("both `constraints` and `actions` are empty".to_owned());
            }
            return Ok(out);
        }
        let constraints =
            extract_block(raw, "Constraint").or_else(|| extract_block(raw, "Constraints"));
        let actions = extract_block(raw, "Subsequent Actions")
            .or_else(|| extract_block(raw, "Subsequent Action"));
        if constraints.is_none() && actions.is_none() {
            return Err(
                "no answer found: give JSON {\"reasoning\", \"constraints\", \"actions\"} or \
                        <Start Constraint> ... <End Constraint> and <Start Subsequent Actions> ... \
                        <End Subsequent Actions> blocks"
                    .to_owned(),
            );
        }
        let first_block = ["<start constraint", "<start subsequent"]
            .iter()
            .filter_map(|m| raw.to_ascii_lowercase().find(m))
            .min()
            .unwrap_or(raw.len());
        Ok(ConstraintLines {
            reasoning: raw[..first_block].trim().to_owned(),
            constraints: constraints.unwrap_or_default(),
            actions: actions.unwrap_or_default(),
        })
    }
}

/// A directly stated end-effector motion (the "without constraints" ablation), in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct DirectPose {
    /// The model's reasoning.
    pub reasoning: String,
    /// Translation of the end effector in the world (robot base) frame, metres.
    pub translation_m: [f64; 3],
    /// Rotation of the end effector about the world x, y, z axes (applied in that order), radians.
    pub rotation_rad: [f64; 3],
}

/// Parses direct pose answers: JSON `{"reasoning", "translation_cm": [x, y, z],
/// "rotation_deg": [rx, ry, rz]}` or text lines `Translation: [x, y, z]` and `Rotation: [...]`.
/// Centimetres and degrees are converted to metres and radians here.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DirectPoseParser;

fn three(v: &[f64], what: &str) -> Result<[f64; 3], String> {
    match v {
        [a, b, c] if v.iter().all(|x| x.is_finite()) => Ok([*a, *b, *c]),
        [_, _, _] => Err(format!("`{what}` holds a non-finite number")),
        _ => Err(format!(
            "`{what}` must hold exactly three numbers, found {}",
            v.len()
        )),
    }
}

fn number_list(s: &str) -> Option<Vec<f64>> {
    let s = s.trim_start();
    let inner = s.strip_prefix('[')?;
    let end = inner.find(']')?;
    inner[..end]
        .split(',')
        .map(|p| p.trim().parse::<f64>().ok())
        .collect()
}

impl AnswerParser for DirectPoseParser {
    type Output = DirectPose;

    fn schema_name(&self) -> &str {
        "direct_pose"
    }

    fn schema(&self) -> Value {
        let vec3 =
            json!({"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3});
        json!({
            "type": "object",
            "properties": {
                "reasoning": {"type": "string"},
                "translation_cm": vec3,
                "rotation_deg": vec3,
            },
            "required": ["reasoning", "translation_cm", "rotation_deg"],
            "additionalProperties": false,
        })
    }

    fn parse(&self, raw: &str) -> Result<DirectPose, String> {
        let (reasoning, t, r) = if let Some(v) = extract_json(raw) {
            let get = |k: &str| -> Result<Vec<f64>, String> {
                v.get(k)
                    .and_then(Value::as_array)
                    .ok_or_else(|| format!("`{k}` is missing or not a list"))?
                    .iter()
                    .map(|x| {
                        x.as_f64()
                            .ok_or_else(|| format!("`{k}` must hold numbers, found {x}"))
                    })
                    .collect()
            };
            (
                v.get("reasoning")
                    .and_then(Value::as_str)
                    .unwrap_or("")
                    .to_owned(),
                get("translation_cm")?,
                get("rotation_deg")?,
            )
        } else {
            let lower = raw.to_ascii_lowercase();
            let find = |k: &str| -> Result<Vec<f64>, String> {
                let i = lower.rfind(k).ok_or_else(|| format!("no `{k}` line"))?;
                let after = raw[i + k.len()..].trim_start_matches(|c: char| c != '[' && c != '\n');
                number_list(after).ok_or_else(|| format!("`{k}` is not followed by [x, y, z]"))
            };
            let t = find("translation")?;
            let r = find("rotation")?;
            let cut = lower
                .find("translation")
                .unwrap_or(0)
                .min(lower.find("rotation").unwrap_or(0));
            (raw[..cut].trim().to_owned(), t, r)
        };
        let t = three(&t, "translation_cm")?;
        let r = three(&r, "rotation_deg")?;
        Ok(DirectPose {
            reasoning,
            translation_m: t.map(|x| x / 100.0),
            rotation_rad: r.map(f64::to_radians),
        })
    }
}

/// Steps of a decomposed instruction.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Steps {
    /// The model's reasoning.
    pub reasoning: String,
    /// One short instruction per step, in order.
    pub steps: Vec<String>,
}

/// Parses decomposition answers: JSON `{"reasoning", "steps": [...]}` or a numbered list
/// (`1. pick up the hammer`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepsParser;

impl AnswerParser for StepsParser {
    type Output = Steps;

    fn schema_name(&self) -> &str {
        "steps"
    }

    fn schema(&self) -> Value {
        json!({
            "type": "object",
            "properties": {
                "reasoning": {"type": "string"},
                "steps": {"type": "array", "items": {"type": "string"}, "minItems": 1},
            },
            "required": ["reasoning", "steps"],
            "additionalProperties": false,
        })
    }

    fn parse(&self, raw: &str) -> Result<Steps, String> {
        let (reasoning, steps) = if let Some(v) = extract_json(raw) {
            let steps = v
                .get("steps")
                .and_then(Value::as_array)
                .ok_or("`steps` is missing or not a list")?
                .iter()
                .map(|s| {
                    s.as_str()
                        .map(|s| s.trim().to_owned())
                        .ok_or_else(|| format!("`steps` must hold sentences, found {s}"))
                })
                .collect::<Result<Vec<_>, _>>()?;
            (
                v.get("reasoning")
                    .and_then(Value::as_str)
                    .unwrap_or("")
                    .to_owned(),
                steps,
            )
        } else {
            let mut steps = Vec::new();
            let mut first_step: Option<usize> = None;
            for (off, line) in line_offsets(raw) {
                let t = line.trim();
                let digits = t.chars().take_while(char::is_ascii_digit).count();
                if digits > 0
                    && let Some(rest) = t[digits..].strip_prefix(['.', ')'])
                    && !rest.trim().is_empty()
                {
                    first_step.get_or_insert(off);
                    steps.push(rest.trim().to_owned());
                }
            }
            (raw[..first_step.unwrap_or(0)].trim().to_owned(), steps)
        };
        if steps.is_empty() || steps.iter().any(String::is_empty) {
            return Err("give at least one non-empty step".to_owned());
        }
        Ok(Steps { reasoning, steps })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mark_answers_in_every_form() {
        let p = MarkParser::single("Object Label", 5);
        let a = p
            .parse("The hammer is number 2.\nObject Label: [2]")
            .expect("text");
        assert_eq!(a.labels, vec![2]);
        assert_eq!(a.analysis, "The hammer is number 2.");
        assert_eq!(
            p.parse("**Object Label:** [3]").expect("bold").labels,
            vec![3]
        );
        assert_eq!(p.parse("Object Label: 4").expect("bare").labels, vec![4]);
        assert_eq!(
            p.parse(r#"{"analysis": "x", "labels": [1]}"#)
                .expect("json")
                .labels,
            vec![1]
        );
        assert_eq!(
            p.parse("```json\n{\"labels\": [5]}\n```")
                .expect("fence")
                .labels,
            vec![5]
        );
        assert_eq!(
            p.parse(r#"{"object_label": 2}"#).expect("int").labels,
            vec![2]
        );
        assert!(
            p.parse("Object Label: [7]")
                .expect_err("range")
                .contains("marks 1 to 5")
        );
        assert!(
            p.parse("Object Label: [1, 2]")
                .expect_err("two")
                .contains("exactly one")
        );
        assert!(p.parse("I am not sure.").is_err());
        let m = MarkParser::multiple("Target Object Part", 12);
        let a = m
            .parse("Handle and head.\nTarget Object Part: [1, 4, 11]")
            .expect("multi");
        assert_eq!(a.labels, vec![1, 4, 11]);
        assert_eq!(
            m.parse("the answer\n[2, 2, 3]").expect("bare list").labels,
            vec![2, 3]
        );
    }

    #[test]
    fn constraint_blocks_and_json() {
        let raw = "The hammer head must hit the nail.\n<Start Constraint>\n1. Vector 2 and Vector 5 are on the same line, with the opposite direction.\n- Point 3 is 10 cm above the table surface.\n<End Constraint>\n<Start Subsequent Actions>\nmove down 5 cm\n<End Subsequent Actions>";
        let c = ConstraintLinesParser.parse(raw).expect("blocks");
        assert_eq!(c.constraints.len(), 2);
        assert!(c.constraints[0].starts_with("Vector 2 and Vector 5"));
        assert_eq!(
            c.constraints[1],
            "Point 3 is 10 cm above the table surface."
        );
        assert_eq!(c.actions, vec!["move down 5 cm"]);
        assert_eq!(c.reasoning, "The hammer head must hit the nail.");
        let j = ConstraintLinesParser
            .parse(r#"{"reasoning": "r", "constraints": ["a"], "actions": []}"#)
            .expect("json");
        assert_eq!(j.constraints, vec!["a"]);
        assert!(
            ConstraintLinesParser
                .parse("<Start Constraint>\nno end")
                .is_err()
        );
    }

    #[test]
    fn poses_and_steps() {
        let p = DirectPoseParser
            .parse(
                r#"{"reasoning": "r", "translation_cm": [10, 0, -5], "rotation_deg": [0, 0, 90]}"#,
            )
            .expect("json");
        assert_eq!(p.translation_m, [0.1, 0.0, -0.05]);
        assert!((p.rotation_rad[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let t = DirectPoseParser
            .parse("Move a bit.\nTranslation: [1, 2, 3] cm\nRotation: [0, 0, 0] degrees")
            .expect("text");
        assert_eq!(t.translation_m, [0.01, 0.02, 0.03]);
        assert!(
            DirectPoseParser
                .parse(r#"{"translation_cm": [1, 2], "rotation_deg": [0,0,0]}"#)
                .is_err()
        );
        let s = StepsParser
            .parse("Plan:\n1. pick up the hammer\n2) hit the nail")
            .expect("list");
        assert_eq!(s.steps, vec!["pick up the hammer", "hit the nail"]);
        assert_eq!(s.reasoning, "Plan:");
        assert!(StepsParser.parse(r#"{"steps": []}"#).is_err());
    }
}
