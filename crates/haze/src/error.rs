//! Typed errors of fogvo-haze: every variant names the argument that was wrong.

/// Everything that can go wrong in fogvo-haze.
#[derive(Debug, thiserror::Error)]
pub enum HazeError {
    /// A tensor argument has the wrong shape.
    #[error("`{arg}`: expected shape {expected}, got {got:?}")]
    Shape {
        /// Name of the argument.
        arg: &'static str,
        /// Human-readable description of the expected shape, e.g. `(B, 3, H, W)`.
        expected: String,
        /// The shape received.
        got: Vec<i64>,
    },
    /// Two CPU images (or an image and a map) do not have the same size.
    #[error("`{arg}`: expected {expected_w}x{expected_h}, got {got_w}x{got_h}")]
    SizeMismatch {
        /// Name of the argument.
        arg: &'static str,
        /// Expected width.
        expected_w: usize,
        /// Expected height.
        expected_h: usize,
        /// Width received.
        got_w: usize,
        /// Height received.
        got_h: usize,
    },
    /// A pixel buffer does not hold `width * height * channels` values.
    #[error("`{arg}`: buffer holds {got} values, expected {expected}")]
    BufferLength {
        /// Name of the argument.
        arg: &'static str,
        /// Expected number of values.
        expected: usize,
        /// Number received.
        got: usize,
    },
    /// A parameter is out of its valid range.
    #[error("parameter `{name}` = {value}: {reason}")]
    InvalidParam {
        /// Name of the parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// An input map holds a value that cannot be used (NaN, negative depth, ...).
    #[error("`{arg}`: invalid value {value} at pixel (x={x}, y={y}): {reason}")]
    InvalidValue {
        /// Name of the argument.
        arg: &'static str,
        /// Column of the first offending pixel.
        x: usize,
        /// Row of the first offending pixel.
        y: usize,
        /// The offending value.
        value: f32,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// An image has no pixel.
    #[error("`{arg}`: image is empty ({width}x{height})")]
    Empty {
        /// Name of the argument.
        arg: &'static str,
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// Two tensor arguments live on different devices.
    #[error(
        "`{arg}` is on {got:?}, expected {expected:?} (the device of the first tensor argument)"
    )]
    Device {
        /// Name of the argument.
        arg: &'static str,
        /// Device of the first tensor argument.
        expected: tch::Device,
        /// Device of this argument.
        got: tch::Device,
    },
    /// A libtorch call failed.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

/// Result alias of fogvo-haze.
pub type Result<T> = std::result::Result<T, HazeError>;
