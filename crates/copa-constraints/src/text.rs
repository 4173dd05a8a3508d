//! The text form the VLM writes: `<Start Constraint>` ... `<End Constraint>` and
//! `<Start Subsequent Actions>` ... `<End Subsequent Actions>` blocks, one sentence a line.
//!
//! Outside the blocks anything goes (the VLM's analysis). Inside, every non-blank line must be a
//! known sentence; matching ignores case, list numbering ("1.", "2)", "-"), commas, Markdown
//! emphasis and trailing punctuation. A sentence may end with `[weight W]`.

use crate::action::{Action, Direction};
use crate::constraint::{
    Constraint, ConstraintKind, ConstraintSet, ElementRef, Pointing, RefKind, Source,
};
use crate::error::Error;

/// Longest input line the parser looks at (longer lines are an error, not a slow match).
const MAX_LINE: usize = 2000;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Block {
    Constraint,
    Actions,
}

fn find_ci(hay: &str, needle: &str) -> Option<usize> {
    hay.to_ascii_lowercase().find(needle)
}

/// Start and end markers of a block, lower case, without the closing `>` (so that plurals such
/// as `<Start Constraints>` match too).
fn markers(b: Block) -> (&'static str, &'static str) {
    match b {
        Block::Constraint => ("<start constraint", "<end constraint"),
        Block::Actions => ("<start subsequent action", "<end subsequent action"),
    }
}

/// Cuts a marker (up to and including its `>`) from a line; returns (before, after).
fn cut_marker<'a>(line: &'a str, marker: &str) -> Option<(&'a str, &'a str)> {
    let i = find_ci(line, marker)?;
    let rest = &line[i..];
    let end = rest.find('>').map_or(rest.len(), |j| j + 1);
    Some((&line[..i], &rest[end..]))
}

/// Reads the reference text form. See the module docs.
pub fn parse_text(text: &str) -> Result<ConstraintSet, Error> {
    let mut set = ConstraintSet::default();
    let mut state: Option<(Block, usize, usize)> = None; // block, start line, sentences seen
    let mut saw_constraint_block = false;
    let mut saw_explicit_none = false;
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let mut line = raw;
        loop {
            match state {
                None => {
                    let opened = [Block::Constraint, Block::Actions]
                        .into_iter()
                        .filter_map(|b| {
                            cut_marker(line, markers(b).0).map(|(pre, post)| (b, pre.len(), post))
                        })
                        .min_by_key(|(_, at, _)| *at);
                    let Some((b, _, post)) = opened else { break };
                    if b == Block::Constraint {
                        saw_constraint_block = true;
                    }
                    state = Some((b, line_no, 0));
                    line = post;
                }
                Some((b, start, count)) => {
                    let (content, after, closed) = match cut_marker(line, markers(b).1) {
                        Some((pre, post)) => (pre, post, true),
                        None => (line, "", false),
                    };
                    let mut n = count;
                    if let Some(sentence) = clean(content) {
                        if sentence.len() > MAX_LINE {
                            return Err(Error::UnknownSentence {
                                line: line_no,
                                sentence: sentence.chars().take(80).collect(),
                                reason: format!("longer than {MAX_LINE} characters"),
                            });
                        }
                        match b {
                            Block::Constraint => {
                                let mut c = parse_constraint(&sentence, line_no)?;
                                c.source = Some(Source {
                                    line: line_no,
                                    text: content.trim().to_string(),
                                });
                                set.constraints.push(c);
                                n += 1;
                            }
                            Block::Actions => {
                                if is_none(&sentence) {
                                    saw_explicit_none = true;
                                } else {
                                    set.actions.push(parse_action(&sentence, line_no)?);
                                }
                                n += 1;
                            }
                        }
                    }
                    if closed {
                        if n == 0 {
                            return Err(Error::EmptyBlock {
                                line: start,
                                block: match b {
                                    Block::Constraint => "constraint".into(),
                                    Block::Actions => "subsequent actions".into(),
                                },
                            });
                        }
                        state = None;
                        line = after;
                    } else {
                        state = Some((b, start, n));
                        break;
                    }
                }
            }
        }
    }
    if let Some((b, start, _)) = state {
        return Err(Error::MissingBlock {
            block: format!(
                "{} opened on line {start} is never closed",
                match b {
                    Block::Constraint => "<Start Constraint>",
                    Block::Actions => "<Start Subsequent Actions>",
                }
            ),
        });
    }
    if !saw_constraint_block {
        return Err(Error::MissingBlock {
            block: "<Start Constraint> ... <End Constraint>".into(),
        });
    }
    let _ = saw_explicit_none;
    Ok(set)
}

/// Strips numbering, emphasis and trailing punctuation; `None` for a blank line.
fn clean(line: &str) -> Option<String> {
    let s: String = line
        .chars()
        .filter(|c| !matches!(c, '*' | '`' | '"'))
        .map(|c| if c == '\u{2019}' { '\'' } else { c })
        .collect();
    let mut s = s.trim();
    // list markers: "1.", "1)", "(1)", "-", "•"
    if let Some(rest) = s.strip_prefix(['-', '\u{2022}']) {
        s = rest.trim_start();
    } else {
        let digits = s
            .trim_start_matches('(')
            .chars()
            .take_while(char::is_ascii_digit)
            .count();
        let lead = s.len() - s.trim_start_matches('(').len();
        if digits > 0 {
            let after = &s[lead + digits..];
            if let Some(rest) = after.strip_prefix(['.', ')', ':'])
                && (rest.starts_with(char::is_whitespace) || rest.is_empty())
            {
                s = rest.trim_start();
            }
        }
    }
    let s = s.trim_end_matches(|c: char| matches!(c, '.' | '!' | ';' | ',') || c.is_whitespace());
    (!s.is_empty()).then(|| s.to_string())
}

fn is_none(sentence: &str) -> bool {
    let l = sentence.to_ascii_lowercase();
    l == "none" || l == "no subsequent actions" || l == "no further actions"
}

/// Splits a cleaned sentence into tokens: words, `(`, `)`, `[`, `]` and `'s`; commas dropped.
fn tokens(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let flush = |cur: &mut String, out: &mut Vec<String>| {
        if !cur.is_empty() {
            // "5cm" -> "5", "cm"
            if cur.len() > 2
                && cur.to_ascii_lowercase().ends_with("cm")
                && cur[..cur.len() - 2].parse::<f64>().is_ok()
            {
                let n = cur[..cur.len() - 2].to_string();
                out.push(n);
                out.push("cm".into());
            } else {
                out.push(std::mem::take(cur));
            }
            cur.clear();
        }
    };
    let chars: Vec<char> = s.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        if c.is_whitespace() || c == ',' || c == ';' || c == ':' {
            flush(&mut cur, &mut out);
        } else if matches!(c, '(' | ')' | '[' | ']') {
            flush(&mut cur, &mut out);
            out.push(c.to_string());
        } else if c == '\''
            && chars.get(i + 1).is_some_and(|n| *n == 's' || *n == 'S')
            && chars.get(i + 2).is_none_or(|n| !n.is_alphanumeric())
        {
            flush(&mut cur, &mut out);
            out.push("'s".into());
            i += 1;
        } else if c == '\u{b0}' {
            flush(&mut cur, &mut out);
            out.push("degrees".into());
        } else {
            cur.push(c);
        }
        i += 1;
    }
    flush(&mut cur, &mut out);
    out
}

#[derive(Debug, Clone, Copy)]
enum Pat {
    /// A word (lower case).
    W(&'static str),
    /// An optional word.
    Opt(&'static str),
    /// One of several words; the index is captured.
    Alt(&'static [&'static str]),
    /// An element reference: a kind word and an id.
    El,
    /// A finite number.
    N,
}

#[derive(Debug, Clone)]
enum Cap {
    El(ElementRef),
    N(f64),
    Alt(usize),
}

fn parse_pattern(p: &'static str) -> Vec<Pat> {
    p.split_whitespace()
        .map(|w| match w {
            "{el}" => Pat::El,
            "{n}" => Pat::N,
            "{up}" => Pat::Alt(&["upward", "upwards", "up"]),
            "{down}" => Pat::Alt(&["downward", "downwards", "down"]),
            "{dir}" => Pat::Alt(DIRS),
            _ if w.ends_with('?') => Pat::Opt(&w[..w.len() - 1]),
            _ => Pat::W(w),
        })
        .collect()
}

fn kind_word(w: &str) -> Option<RefKind> {
    match w.to_ascii_lowercase().as_str() {
        "point" => Some(RefKind::Point),
        "vector" => Some(RefKind::Vector),
        "surface" => Some(RefKind::Surface),
        _ => None,
    }
}

fn is_id(w: &str) -> bool {
    !w.is_empty()
        && w.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// Largest magnitude a number may have (centimetres, degrees, weights): anything larger is
/// not a length on a tabletop and would not print back exactly.
const MAX_NUMBER: f64 = 1e6;

fn number(w: &str) -> Option<f64> {
    let x: f64 = w.parse().ok()?;
    (x.is_finite() && x.abs() <= MAX_NUMBER).then_some(x)
}

fn matches(pat: &[Pat], toks: &[String], caps: &mut Vec<Cap>) -> bool {
    let Some((p, rest)) = pat.split_first() else {
        return toks.is_empty();
    };
    let mark = caps.len();
    let ok = match p {
        Pat::W(w) => {
            toks.first().is_some_and(|t| t.eq_ignore_ascii_case(w))
                && matches(rest, &toks[1..], caps)
        }
        Pat::Opt(w) => {
            (toks.first().is_some_and(|t| t.eq_ignore_ascii_case(w))
                && matches(rest, &toks[1..], caps))
                || {
                    caps.truncate(mark);
                    matches(rest, toks, caps)
                }
        }
        Pat::Alt(ws) => match toks
            .first()
            .and_then(|t| ws.iter().position(|w| t.eq_ignore_ascii_case(w)))
        {
            Some(k) => {
                caps.push(Cap::Alt(k));
                matches(rest, &toks[1..], caps)
            }
            None => false,
        },
        Pat::El => {
            if toks.len() >= 2 && is_id(&toks[1]) {
                if let Some(kind) = kind_word(&toks[0]) {
                    caps.push(Cap::El(ElementRef::new(kind, &toks[1])));
                    matches(rest, &toks[2..], caps)
                } else {
                    false
                }
            } else {
                false
            }
        }
        Pat::N => match toks.first().and_then(|t| number(t)) {
            Some(x) => {
                caps.push(Cap::N(x));
                matches(rest, &toks[1..], caps)
            }
            None => false,
        },
    };
    if !ok {
        caps.truncate(mark);
    }
    ok
}

#[derive(Debug, Clone, Copy)]
enum Form {
    SameLine,
    Along,
    ParallelTable,
    PerpTable,
    PerpTableUp,
    PerpTableDown,
    Above,
    AtLeast,
    Parallel,
    Perpendicular,
    Angle,
    Distance,
    OnPlane,
    InBox,
    Keep,
    MaxRot,
}

const FORMS: &[(Form, &str)] = &[
    (
        Form::SameLine,
        "{el} and {el} are on the same line with the same direction",
    ),
    (
        Form::SameLine,
        "{el} and {el} are on the same line with the opposite direction",
    ),
    (
        Form::Along,
        "the target position of {el} is {n} cm along {el} from {el} 's current? position",
    ),
    (
        Form::ParallelTable,
        "{el} is parallel to the table surface?",
    ),
    (
        Form::PerpTableUp,
        "{el} is perpendicular to the table surface? pointing {up}",
    ),
    (
        Form::PerpTableDown,
        "{el} is perpendicular to the table surface? pointing {down}",
    ),
    (
        Form::PerpTable,
        "{el} is perpendicular to the table surface?",
    ),
    (Form::Above, "{el} is {n} cm above the table surface?"),
    (
        Form::AtLeast,
        "{el} is at least {n} cm above the table surface?",
    ),
    (Form::Parallel, "{el} is parallel to {el}"),
    (Form::Perpendicular, "{el} is perpendicular to {el}"),
    (Form::Angle, "{el} is at {n} degrees to {el}"),
    (Form::Angle, "{el} is at {n} degree to {el}"),
    (Form::Distance, "{el} is {n} cm away? from {el}"),
    (Form::OnPlane, "{el} is on the plane of {el}"),
    (
        Form::InBox,
        "{el} is inside the box from ( {n} {n} {n} ) cm to ( {n} {n} {n} ) cm",
    ),
    (Form::Keep, "keep the current orientation"),
    (Form::MaxRot, "rotate at most {n} degrees"),
];

/// Splits a trailing `[weight W]` (or `(weight W)`) from the tokens.
fn split_weight(toks: &mut Vec<String>, line: usize, sentence: &str) -> Result<f64, Error> {
    let n = toks.len();
    if n >= 4
        && (toks[n - 4] == "[" && toks[n - 1] == "]" || toks[n - 4] == "(" && toks[n - 1] == ")")
        && toks[n - 3].eq_ignore_ascii_case("weight")
    {
        let w = number(&toks[n - 2])
            .filter(|w| *w > 0.0)
            .ok_or_else(|| Error::BadValue {
                context: format!("line {line}"),
                field: "weight".into(),
                value: toks[n - 2].clone(),
                reason: format!("a weight is a positive finite number (in {sentence:?})"),
            })?;
        toks.truncate(n - 4);
        return Ok(w);
    }
    Ok(1.0)
}

fn wrong_kind(line: usize, sentence: &str, r: &ElementRef, used_as: &str) -> Error {
    Error::WrongKind {
        line,
        sentence: sentence.to_string(),
        kind: r.kind.word().to_string(),
        id: r.id.clone(),
        used_as: used_as.to_string(),
    }
}

/// Parses one cleaned constraint sentence.
pub(crate) fn parse_constraint(sentence: &str, line: usize) -> Result<Constraint, Error> {
    let mut toks = tokens(sentence);
    let weight = split_weight(&mut toks, line, sentence)?;
    let mut caps = Vec::new();
    let mut found = None;
    for (i, (form, pat)) in FORMS.iter().enumerate() {
        caps.clear();
        if matches(&parse_pattern(pat), &toks, &mut caps) {
            found = Some((i, *form));
            break;
        }
    }
    let Some((index, form)) = found else {
        return Err(Error::UnknownSentence {
            line,
            sentence: sentence.to_string(),
            reason: "not one of the constraint forms".into(),
        });
    };
    let els: Vec<ElementRef> = caps
        .iter()
        .filter_map(|c| {
            if let Cap::El(r) = c {
                Some(r.clone())
            } else {
                None
            }
        })
        .collect();
    let nums: Vec<f64> = caps
        .iter()
        .filter_map(|c| if let Cap::N(x) = c { Some(*x) } else { None })
        .collect();
    let need = |r: &ElementRef, kind: RefKind, used_as: &str| -> Result<(), Error> {
        if r.kind == kind {
            Ok(())
        } else {
            Err(wrong_kind(line, sentence, r, used_as))
        }
    };
    let point = |r: &ElementRef| -> Result<(), Error> {
        // a vector's or a surface's point is fine, so every kind word is
        let _ = r;
        Ok(())
    };
    let nonneg = |x: f64, field: &str| -> Result<f64, Error> {
        if x >= 0.0 {
            Ok(x)
        } else {
            Err(Error::BadValue {
                context: format!("line {line}"),
                field: field.to_string(),
                value: x.to_string(),
                reason: format!("must not be negative (in {sentence:?})"),
            })
        }
    };
    use ConstraintKind as K;
    let kind = match form {
        Form::SameLine => {
            need(&els[0], RefKind::Vector, "vector")?;
            need(&els[1], RefKind::Vector, "vector")?;
            K::SameLine {
                a: els[0].clone(),
                b: els[1].clone(),
                same_direction: index == 0,
            }
        }
        Form::Along => {
            point(&els[0])?;
            need(&els[1], RefKind::Vector, "vector")?;
            K::AlongVector {
                a: els[0].clone(),
                b: els[1].clone(),
                c: els[2].clone(),
                distance: nums[0] / 100.0,
            }
        }
        Form::ParallelTable => match els[0].kind {
            RefKind::Vector => K::VectorParallelToTable { a: els[0].clone() },
            RefKind::Surface => K::SurfaceParallelToTable { a: els[0].clone() },
            RefKind::Point => {
                return Err(wrong_kind(line, sentence, &els[0], "vector or a surface"));
            }
        },
        Form::PerpTable | Form::PerpTableUp | Form::PerpTableDown => {
            need(&els[0], RefKind::Vector, "vector")?;
            K::VectorPerpendicularToTable {
                a: els[0].clone(),
                pointing: match form {
                    Form::PerpTableUp => Pointing::Up,
                    Form::PerpTableDown => Pointing::Down,
                    _ => Pointing::Any,
                },
            }
        }
        Form::Above => K::AboveTable {
            a: els[0].clone(),
            height: nums[0] / 100.0,
        },
        Form::AtLeast => K::AtLeastAboveTable {
            a: els[0].clone(),
            height: nums[0] / 100.0,
        },
        Form::Parallel | Form::Perpendicular | Form::Angle => {
            need(&els[0], RefKind::Vector, "vector")?;
            need(&els[1], RefKind::Vector, "vector")?;
            let (a, b) = (els[0].clone(), els[1].clone());
            match form {
                Form::Parallel => K::VectorsParallel { a, b },
                Form::Perpendicular => K::VectorsPerpendicular { a, b },
                _ => {
                    let deg = nums[0];
                    if !(0.0..=180.0).contains(&deg) {
                        return Err(Error::BadValue {
                            context: format!("line {line}"),
                            field: "angle".into(),
                            value: deg.to_string(),
                            reason: format!(
                                "an angle between vectors is 0 to 180 degrees (in {sentence:?})"
                            ),
                        });
                    }
                    K::VectorsAngle {
                        a,
                        b,
                        angle: deg.to_radians(),
                    }
                }
            }
        }
        Form::Distance => K::PointDistance {
            a: els[0].clone(),
            b: els[1].clone(),
            distance: nonneg(nums[0], "distance")? / 100.0,
        },
        Form::OnPlane => {
            need(&els[1], RefKind::Surface, "surface")?;
            K::PointOnPlane {
                a: els[0].clone(),
                b: els[1].clone(),
            }
        }
        Form::InBox => {
            let min = [nums[0] / 100.0, nums[1] / 100.0, nums[2] / 100.0];
            let max = [nums[3] / 100.0, nums[4] / 100.0, nums[5] / 100.0];
            if (0..3).any(|k| min[k] > max[k]) {
                return Err(Error::BadValue {
                    context: format!("line {line}"),
                    field: "box".into(),
                    value: format!("{min:?} .. {max:?}"),
                    reason: format!(
                        "the lower corner must not exceed the upper one (in {sentence:?})"
                    ),
                });
            }
            K::PointInBox {
                a: els[0].clone(),
                min,
                max,
            }
        }
        Form::Keep => K::KeepOrientation,
        Form::MaxRot => K::MaxRotation {
            angle: nonneg(nums[0], "angle")?.to_radians(),
        },
    };
    Ok(Constraint {
        kind,
        weight,
        source: None,
    })
}

const ACTIONS: &[(&str, u8)] = &[
    ("move vertically? {dir} {n} cm", 0),
    ("move horizontally? {dir} {n} cm", 0),
    ("move {n} cm {dir}", 1),
    ("move {n} cm along the approach direction", 2),
    ("move {n} cm along the approach axis", 2),
    ("rotate the end-effector {n} degrees", 3),
    ("the? end-effector rotates {n} degrees", 3),
    ("rotate the gripper {n} degrees", 3),
    ("rotate {n} degrees", 3),
    ("tilt the? end-effector {n} degrees to? the? {dir}", 6),
    ("tilt the? gripper {n} degrees to? the? {dir}", 6),
    ("tilt {n} degrees to? the? {dir}", 6),
    ("tilt the? end-effector to? the? {dir} {n} degrees", 6),
    ("tilt to? the? {dir} {n} degrees", 6),
    ("open the? gripper", 4),
    ("close the? gripper", 5),
];

const DIRS: &[&str] = &[
    "up",
    "upward",
    "upwards",
    "down",
    "downward",
    "downwards",
    "left",
    "right",
    "forward",
    "forwards",
    "backward",
    "backwards",
];

fn dir_of(k: usize) -> Direction {
    match k {
        0..=2 => Direction::Up,
        3..=5 => Direction::Down,
        6 => Direction::Left,
        7 => Direction::Right,
        8 | 9 => Direction::Forward,
        _ => Direction::Backward,
    }
}

/// Parses one cleaned action sentence.
pub(crate) fn parse_action(sentence: &str, line: usize) -> Result<Action, Error> {
    let toks = tokens(sentence);
    let mut caps = Vec::new();
    for (pat, form) in ACTIONS {
        caps.clear();
        if !matches(&parse_pattern(pat), &toks, &mut caps) {
            continue;
        }
        let n = caps
            .iter()
            .find_map(|c| if let Cap::N(x) = c { Some(*x) } else { None });
        let d = caps
            .iter()
            .find_map(|c| if let Cap::Alt(k) = c { Some(*k) } else { None });
        let n = n.unwrap_or(0.0);
        return Ok(match form {
            0 | 1 => Action::Move {
                direction: dir_of(d.unwrap_or(0)),
                distance: n / 100.0,
            },
            2 => Action::Move {
                direction: Direction::Forward,
                distance: n / 100.0,
            },
            3 => Action::Rotate {
                angle: n.to_radians(),
            },
            6 => {
                let direction = dir_of(d.unwrap_or(0));
                if matches!(direction, Direction::Up | Direction::Down) {
                    return Err(Error::UnknownSentence {
                        line,
                        sentence: sentence.to_string(),
                        reason: "a tilt goes left, right, forward or backward, not up or down"
                            .into(),
                    });
                }
                Action::Tilt {
                    direction,
                    angle: n.to_radians(),
                }
            }
            4 => Action::OpenGripper,
            _ => Action::CloseGripper,
        });
    }
    Err(Error::UnknownSentence {
        line,
        sentence: sentence.to_string(),
        reason: "not one of the subsequent-action forms".into(),
    })
}

/// Reads the target poses a VLM writes directly (the "w/o constraint" ablation): a
/// `<Start Poses>` ... `<End Poses>` block, one pose a line, each
/// `Position (x, y, z) cm, rotation (roll, pitch, yaw) degrees.`: the hand position in the world
/// frame and its orientation as roll about x, pitch about y, yaw about z (`R = Rz(yaw) Ry(pitch)
/// Rx(roll)`). Returns `world_from_hand` poses in metres and radians.
///
/// # Errors
/// [`Error::MissingBlock`], [`Error::EmptyBlock`], or [`Error::UnknownSentence`] naming the line.
pub fn parse_poses(text: &str) -> Result<Vec<nalgebra::Isometry3<f64>>, Error> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, raw) in text.lines().enumerate() {
        let line_no = i + 1;
        let mut line = raw;
        if start.is_none() {
            let Some((_, post)) = cut_marker(line, "<start pose") else {
                continue;
            };
            start = Some(line_no);
            line = post;
        }
        let (content, closed) = match cut_marker(line, "<end pose") {
            Some((pre, _)) => (pre, true),
            None => (line, false),
        };
        if let Some(sentence) = clean(content) {
            let toks = tokens(&sentence);
            let mut caps = Vec::new();
            let pat = parse_pattern("position ( {n} {n} {n} ) cm rotation ( {n} {n} {n} ) degrees");
            if sentence.len() > MAX_LINE || !matches(&pat, &toks, &mut caps) {
                return Err(Error::UnknownSentence {
                    line: line_no,
                    sentence: sentence.chars().take(200).collect(),
                    reason:
                        "expected \"Position (x, y, z) cm, rotation (roll, pitch, yaw) degrees\""
                            .into(),
                });
            }
            let n: Vec<f64> = caps
                .iter()
                .filter_map(|c| if let Cap::N(x) = c { Some(*x) } else { None })
                .collect();
            out.push(nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::new(n[0] / 100.0, n[1] / 100.0, n[2] / 100.0),
                nalgebra::UnitQuaternion::from_euler_angles(
                    n[3].to_radians(),
                    n[4].to_radians(),
                    n[5].to_radians(),
                ),
            ));
        }
        if closed {
            if out.is_empty() {
                return Err(Error::EmptyBlock {
                    line: start.unwrap_or(line_no),
                    block: "poses".into(),
                });
            }
            return Ok(out);
        }
    }
    Err(Error::MissingBlock {
        block: "<Start Poses> ... <End Poses>".into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cleaning_strips_numbering_and_punctuation() {
        assert_eq!(
            clean("  1. Vector 1 is parallel.  ").as_deref(),
            Some("Vector 1 is parallel")
        );
        assert_eq!(
            clean("(2) **Keep the current orientation**;").as_deref(),
            Some("Keep the current orientation")
        );
        assert_eq!(
            clean("- Open the gripper!").as_deref(),
            Some("Open the gripper")
        );
        assert_eq!(clean("   ").as_deref(), None);
    }

    #[test]
    fn numeric_poses_of_the_ablation() {
        let poses = parse_poses(
            "Answer:\n<Start Poses>\n1. Position (50, -10, 30) cm, rotation (180, 0, 90) degrees.\n<End Poses>",
        )
        .expect("parses");
        assert_eq!(poses.len(), 1);
        assert!(
            (poses[0].translation.vector - nalgebra::Vector3::new(0.5, -0.1, 0.3)).norm() < 1e-12
        );
        let z = poses[0].rotation * nalgebra::Vector3::z();
        assert!(
            (z + nalgebra::Vector3::z()).norm() < 1e-12,
            "rolled half a turn: approach down"
        );
        assert!(matches!(
            parse_poses("<Start Poses>\nfly\n<End Poses>"),
            Err(Error::UnknownSentence { line: 2, .. })
        ));
        assert!(matches!(
            parse_poses("<Start Poses>\n<End Poses>"),
            Err(Error::EmptyBlock { .. })
        ));
        assert!(matches!(
            parse_poses("nothing"),
            Err(Error::MissingBlock { .. })
        ));
    }

    #[test]
    fn tokens_split_possessives_and_units() {
        assert_eq!(
            tokens("Point C's current, 5cm"),
            vec!["Point", "C", "'s", "current", "5", "cm"]
        );
    }
}
