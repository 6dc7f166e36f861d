//! The one error type of the crate: every variant names the file, line, column or argument at fault.

use std::path::PathBuf;

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, MetricsError>;

/// Everything that can go wrong while reading inputs or computing a metric.
#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    /// A file or directory could not be read or written.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },
    /// A line holds the wrong number of values.
    #[error("{}:{line}: expected {expected} numbers, found {found}", .path.display())]
    ColumnCount {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was expected, e.g. `"12 or 13"`.
        expected: String,
        /// How many values the line holds.
        found: usize,
    },
    /// A value is not a number.
    #[error("{}:{line}: column {column}: cannot parse {token:?} as a number", .path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// 1-based column (value) number.
        column: usize,
        /// The offending text.
        token: String,
    },
    /// A value is NaN or infinite.
    #[error("{}:{line}: column {column}: value {token:?} is not finite", .path.display())]
    NotFinite {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// 1-based column (value) number.
        column: usize,
        /// The offending text.
        token: String,
    },
    /// A leading frame index is not a non-negative integer, repeats, or the ground truth does not list
    /// frames `0..N` in order.
    #[error("{}:{line}: {reason}", .path.display())]
    FrameIndex {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with the index.
        reason: String,
    },
    /// A pose matrix cannot be inverted.
    #[error("{}:{line}: pose matrix is singular", .path.display())]
    SingularPose {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
    },
    /// The rotation part of a pose is not a rotation matrix (not orthonormal, or a reflection).
    #[error("{}:{line}: the rotation is not a rotation matrix: {reason}", .path.display())]
    NotRotation {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Which test failed, with the measured value and the tolerance.
        reason: String,
    },
    /// The inputs cover only part of each other and the caller asked for all (`--strict`).
    #[error("{what}: partial evaluation refused (--strict): {detail}")]
    Partial {
        /// What was evaluated.
        what: String,
        /// The counts.
        detail: String,
    },
    /// A file holds no data line.
    #[error("{}: no data lines", .path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// A predicted frame has no ground-truth pose.
    #[error("{}:{line}: predicted frame {frame} has no pose in the ground truth {} ({gt_len} poses)", .pred.display(), .gt.display())]
    FrameNotInGroundTruth {
        /// The prediction file.
        pred: PathBuf,
        /// 1-based line number in the prediction file.
        line: usize,
        /// The frame index.
        frame: usize,
        /// The ground-truth file.
        gt: PathBuf,
        /// Number of ground-truth poses.
        gt_len: usize,
    },
    /// Two inputs that must have the same length do not.
    #[error("{what}: {} has {left_len} entries but {} has {right_len}", .left.display(), .right.display())]
    LengthMismatch {
        /// What is being compared.
        what: String,
        /// First input.
        left: PathBuf,
        /// Its length.
        left_len: usize,
        /// Second input.
        right: PathBuf,
        /// Its length.
        right_len: usize,
    },
    /// Two images that must have the same size do not.
    #[error("{}: size {pred_width}x{pred_height} differs from the ground truth {} ({gt_width}x{gt_height})", .pred.display(), .gt.display())]
    SizeMismatch {
        /// The prediction image.
        pred: PathBuf,
        /// Its width.
        pred_width: usize,
        /// Its height.
        pred_height: usize,
        /// The ground-truth image.
        gt: PathBuf,
        /// Its width.
        gt_width: usize,
        /// Its height.
        gt_height: usize,
    },
    /// An image has no pixel that passes the validity mask.
    #[error("{}: no valid ground-truth pixel ({min} < gt < {cap} m inside the crop)", .image.display())]
    NoValidPixel {
        /// The ground-truth image.
        image: PathBuf,
        /// Lower bound of valid depth (m).
        min: f64,
        /// Upper bound of valid depth (m).
        cap: f64,
    },
    /// An image could not be decoded or encoded, or is not a 16-bit grayscale depth PNG.
    #[error("{}: {reason}", .path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// A file has no counterpart of the same name in the other directory (prediction vs ground truth).
    #[error("{}: no counterpart of the same name (expected {})", .file.display(), .expected.display())]
    MissingCounterpart {
        /// The file that has no counterpart.
        file: PathBuf,
        /// Where the counterpart was looked for.
        expected: PathBuf,
    },
    /// A directory holds no file of the expected kind.
    #[error("{}: no *.{extension} files", .dir.display())]
    EmptyDir {
        /// The directory.
        dir: PathBuf,
        /// The extension looked for.
        extension: String,
    },
    /// A metric is undefined for this input (e.g. a prediction that is all zeros).
    #[error("{}: {reason}", .source_name.display())]
    Degenerate {
        /// The input (file or argument) at fault.
        source_name: PathBuf,
        /// Why the metric is undefined.
        reason: String,
    },
    /// A function argument is out of its domain.
    #[error("invalid argument `{name}`: {reason}")]
    InvalidArgument {
        /// The argument's name.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

impl MetricsError {
    /// Shorthand for [`MetricsError::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}
