//! The error type of the crate: everything that is wrong with the *input*.
//!
//! Numerical outcomes (a solve that does not converge, an over-constrained set) are not errors:
//! they are reported by [`crate::SolveStatus`].

/// What is wrong with an elements file, a constraint text or JSON, or a solver setting.
///
/// Line numbers are 1-based and count lines of the whole input, prose included.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A required `<Start ...>` / `<End ...>` block is absent or not closed.
    #[error("missing block: {block}")]
    MissingBlock {
        /// Which block and what is missing, e.g. "`<Start Constraint>` ... `<End Constraint>`".
        block: String,
    },
    /// A block holds no sentence at all.
    #[error("line {line}: the {block} block is empty")]
    EmptyBlock {
        /// The line of the block's start marker.
        line: usize,
        /// "constraint" or "subsequent actions".
        block: String,
    },
    /// A sentence matches none of the known constraint or action forms.
    #[error("line {line}: unknown sentence {sentence:?}: {reason}")]
    UnknownSentence {
        /// The line of the sentence.
        line: usize,
        /// The sentence as written.
        sentence: String,
        /// Why it was not understood.
        reason: String,
    },
    /// A sentence refers to an element id that the elements do not define.
    #[error("line {line}: {sentence:?}: unknown element {kind} {id}")]
    UnknownElement {
        /// The line of the sentence (0 when the constraint has no source line).
        line: usize,
        /// The sentence (canonical form when it has no source text).
        sentence: String,
        /// The kind word used in the sentence ("Point", "Vector", "Surface").
        kind: String,
        /// The id.
        id: String,
    },
    /// An element is used as a kind it is not, e.g. "Surface 3 used as a vector".
    #[error("line {line}: {sentence:?}: {kind} {id} used as a {used_as}")]
    WrongKind {
        /// The line of the sentence (0 when the constraint has no source line).
        line: usize,
        /// The sentence.
        sentence: String,
        /// The element's actual kind ("Point", "Vector", "Surface").
        kind: String,
        /// The id.
        id: String,
        /// The kind the sentence needs ("vector", "surface").
        used_as: String,
    },
    /// The first element of a constraint must move with the grasped object, but this one is
    /// marked as part of the static scene.
    #[error(
        "line {line}: {sentence:?}: element {id} belongs to the scene but is moved by the constraint"
    )]
    StaticSubject {
        /// The line of the sentence.
        line: usize,
        /// The sentence.
        sentence: String,
        /// The id.
        id: String,
    },
    /// A number that must be finite (and sometimes positive) is not.
    #[error("{context}: bad value {field} = {value}: {reason}")]
    BadValue {
        /// Where: "line 4", "element 2", "settings".
        context: String,
        /// Which field.
        field: String,
        /// The value as text.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A direction (vector direction, surface normal, table normal) has zero length.
    #[error("element {id}: zero-length {field}")]
    ZeroDirection {
        /// The element id ("table" for the table).
        id: String,
        /// "direction" or "normal".
        field: String,
    },
    /// Two elements share an id.
    #[error("duplicate element id {id}")]
    DuplicateId {
        /// The id.
        id: String,
    },
    /// A JSON document does not have the expected shape.
    #[error("{what} JSON, line {line} column {column}: {reason}")]
    Json {
        /// Which document: "constraints" or "elements".
        what: String,
        /// 1-based line of the problem.
        line: usize,
        /// 1-based column.
        column: usize,
        /// serde's explanation.
        reason: String,
    },
    /// A solver setting is out of range.
    #[error("bad solver setting {name} = {value}: {reason}")]
    BadSetting {
        /// The setting.
        name: String,
        /// Its value.
        value: f64,
        /// The allowed range.
        reason: String,
    },
    /// An instruction of the rule-based ablation matches none of the paper's formats.
    #[error(
        "instruction {instruction:?} matches none of the rule-based formats (Hammer A. / Press A with B. / Open A. / Pour water from A to B. / Put A into B.)"
    )]
    UnknownInstruction {
        /// The instruction.
        instruction: String,
    },
}

/// The error of the parse functions (the crate has one error type).
pub type ParseError = Error;

impl Error {
    pub(crate) fn json(what: &str, e: &serde_json::Error) -> Self {
        Error::Json {
            what: what.to_string(),
            line: e.line(),
            column: e.column(),
            reason: e.to_string(),
        }
    }
}
