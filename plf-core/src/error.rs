//! The one error type of the workspace core.

/// Result with the core [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in plf-core, by category, so a caller can act on the kind.
///
/// Every variant that concerns user data names *where* (point index, sample index, parameter
/// name), so that a message is enough to find the offending input.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A point's normal is zero, too short to normalise, or has a NaN or infinite component.
    #[error("point {point}: normal {normal:?} is zero or not finite")]
    InvalidNormal {
        /// Index of the point in the cloud.
        point: usize,
        /// The normal as given.
        normal: [f32; 3],
    },
    /// A point's position has a NaN or infinite component.
    #[error("point {point}: position {position:?} is not finite")]
    InvalidPosition {
        /// Index of the point in the cloud.
        point: usize,
        /// The position as given.
        position: [f32; 3],
    },
    /// A sample direction is zero or not finite.
    #[error("point {point}, sample {sample}: direction {direction:?} is zero or not finite")]
    InvalidDirection {
        /// Index of the point.
        point: usize,
        /// Index of the sample within that point's samples.
        sample: usize,
        /// The direction as given.
        direction: [f32; 3],
    },
    /// A sample colour has a NaN or infinite channel.
    #[error("point {point}, sample {sample}: colour {value:?} is not finite")]
    NonFiniteValue {
        /// Index of the point.
        point: usize,
        /// Index of the sample within that point's samples.
        sample: usize,
        /// The colour as given.
        value: [f32; 3],
    },
    /// A colour value is finite but so large that the fit would overflow `f32` storage.
    #[error(
        "point {point}: value magnitude {magnitude:e} exceeds the storable range (|v| <= {limit:e})"
    )]
    ValueOutOfRange {
        /// Index of the point.
        point: usize,
        /// The largest magnitude seen.
        magnitude: f64,
        /// The largest magnitude accepted.
        limit: f64,
    },
    /// An eye position or query direction is not finite.
    #[error("{what} {value:?} is not finite")]
    NonFiniteQuery {
        /// What was queried ("eye position", "direction").
        what: &'static str,
        /// The value given.
        value: [f32; 3],
    },
    /// Arrays that must agree in length do not, or offsets are not monotone.
    #[error("layout: {0}")]
    Layout(String),
    /// A parameter is outside its allowed range; the message names the parameter and the range.
    #[error("parameter `{name}`: {reason}")]
    InvalidParameter {
        /// The parameter's name as the user spells it.
        name: &'static str,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// A point index given to a batch call is out of range.
    #[error("point index {index} is out of range (the field has {len} points)")]
    IndexOutOfRange {
        /// The index given.
        index: usize,
        /// The number of points.
        len: usize,
    },
    /// An output buffer has the wrong length.
    #[error("output buffer holds {got} colours, {expected} are needed")]
    BufferLength {
        /// Colours needed.
        expected: usize,
        /// Colours the buffer holds.
        got: usize,
    },
    /// No backend is registered under this kind.
    #[error("unknown representation kind `{0}` (not registered)")]
    UnknownKind(String),
    /// Two registrations use the same kind.
    #[error("representation kind `{0}` is registered twice")]
    DuplicateKind(String),
    /// A kind string breaks the naming rule (non-empty, lowercase ASCII letters, digits, `-`, `_`).
    #[error("representation kind `{0}` is not a stable lowercase name")]
    InvalidKind(String),
    /// A numerical routine failed for one point, and no fallback applied.
    #[error("point {point}: numerical failure: {reason}")]
    Numerical {
        /// Index of the point.
        point: usize,
        /// What failed.
        reason: String,
    },
    /// A backend specification (`svd:40x40:20%` with its options) is malformed or out of range.
    #[error("backend `{spec}`: {reason}")]
    InvalidSpec {
        /// The specification as given.
        spec: String,
        /// What is wrong and what is accepted.
        reason: String,
    },
    /// A `key=value` option list is malformed.
    #[error("option `{option}`: {reason}")]
    InvalidOption {
        /// The piece as given.
        option: String,
        /// What is wrong.
        reason: String,
    },
    /// Serialising or deserialising a representation failed.
    #[error("serialization of `{kind}`: {message}")]
    Serialization {
        /// The representation kind.
        kind: String,
        /// The serializer's message.
        message: String,
    },
}

impl Error {
    /// The same error with every point index shifted by `by`: for errors raised inside a chunk
    /// of consecutive points (which counts from 0) reported against the whole cloud.
    #[must_use]
    pub fn offset_points(mut self, by: usize) -> Self {
        match &mut self {
            Error::InvalidNormal { point, .. }
            | Error::InvalidPosition { point, .. }
            | Error::InvalidDirection { point, .. }
            | Error::NonFiniteValue { point, .. }
            | Error::ValueOutOfRange { point, .. }
            | Error::Numerical { point, .. } => *point += by,
            _ => {}
        }
        self
    }
}
