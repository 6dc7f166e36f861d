//! Typed errors of the networks crate.

use std::path::PathBuf;

/// Everything that can go wrong when building, running, loading or saving a network.
#[derive(Debug, thiserror::Error)]
pub enum NetsError {
    /// A tensor argument has the wrong shape.
    #[error("argument `{arg}`: expected shape {expected}, got {got:?}")]
    Shape {
        /// The argument's name.
        arg: &'static str,
        /// The expected shape, in words, e.g. "(B, 3, H, W) with H, W multiples of 32".
        expected: String,
        /// The shape that was given.
        got: Vec<i64>,
    },
    /// A tensor argument has the wrong element type.
    #[error("argument `{arg}`: expected dtype f32, got {got}")]
    Dtype {
        /// The argument's name.
        arg: &'static str,
        /// The dtype that was given.
        got: String,
    },
    /// A configuration field holds an unsupported value.
    #[error("config field `{field}`: {reason}")]
    Config {
        /// The field's name, e.g. `layers`.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A tensor in a weights file does not have the shape the network expects.
    #[error(
        "weights file {}: tensor `{name}` has shape {found:?}, the network's `{var}` expects {expected:?}",
        file.display()
    )]
    WeightShape {
        /// The weights file.
        file: PathBuf,
        /// The tensor's name in the file.
        name: String,
        /// The variable's name in the network.
        var: String,
        /// The shape the network expects.
        expected: Vec<i64>,
        /// The shape found in the file.
        found: Vec<i64>,
    },
    /// Strict loading found variables with no tensor in the file.
    #[error("weights file {}: {} variable(s) missing, first: {:?}", file.display(), names.len(), names.first())]
    MissingWeights {
        /// The weights file.
        file: PathBuf,
        /// The network's variable names that were not found.
        names: Vec<String>,
    },
    /// Reading or writing a weights file failed.
    #[error("weights file {}: {source}", file.display())]
    WeightsIo {
        /// The weights file.
        file: PathBuf,
        /// The underlying error.
        source: tch::TchError,
    },
    /// Renaming a temporary file into place failed.
    #[error("renaming {} to {}: {source}", from.display(), to.display())]
    Rename {
        /// The temporary file.
        from: PathBuf,
        /// The destination.
        to: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A libtorch operation failed.
    #[error(transparent)]
    Torch(#[from] tch::TchError),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, NetsError>;

impl From<NetsError> for tch::TchError {
    fn from(e: NetsError) -> Self {
        match e {
            NetsError::Torch(t) => t,
            other => tch::TchError::Shape(other.to_string()),
        }
    }
}
