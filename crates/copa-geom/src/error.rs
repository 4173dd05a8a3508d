//! The error type of copa-geom.

/// What went wrong in a geometric computation whose input was unusable.
///
/// Numerical outcomes that are not input errors (a fit with few inliers, say) are reported in the
/// returned values instead.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GeomError {
    /// Fewer points than the computation needs (for example a plane from two points).
    #[error("{what}: needs at least {needed} points, got {got}")]
    TooFewPoints {
        /// What was being computed or from what input.
        what: String,
        /// The minimum number of points.
        needed: usize,
        /// The number of usable points that were given.
        got: usize,
    },
    /// The input is degenerate for the computation (all points on a line for a plane, say).
    #[error("{what}: degenerate input ({why})")]
    Degenerate {
        /// What was being computed.
        what: String,
        /// Why the input cannot give an answer.
        why: String,
    },
    /// A value is NaN or infinite where a finite one is required.
    #[error("{what}: value is not finite ({value})")]
    NonFinite {
        /// Which field or input.
        what: String,
        /// The offending value.
        value: f64,
    },
    /// A parameter is outside its allowed range.
    #[error("{what} = {value} is invalid: {why}")]
    InvalidParameter {
        /// Which parameter.
        what: String,
        /// Its value.
        value: f64,
        /// The rule it breaks.
        why: String,
    },
    /// Two inputs that must have the same size do not.
    #[error("{what}: size mismatch, expected {expected}, got {got}")]
    SizeMismatch {
        /// What was compared.
        what: String,
        /// The size expected.
        expected: String,
        /// The size given.
        got: String,
    },
}
