//! Typed errors of the loss functions: each names the function and the argument at fault.

use tch::{Device, Kind, TchError};

/// Everything a loss function can reject. Every variant names the function (`function`) and, where it
/// applies, the argument (`arg`) that was wrong.
#[derive(Debug, thiserror::Error)]
pub enum LossError {
    /// A tensor has the wrong number of dimensions or the wrong sizes.
    #[error("{function}: `{arg}` must be {expected}, got shape {got:?}")]
    Shape {
        /// The loss function that rejected the input.
        function: &'static str,
        /// The argument at fault.
        arg: &'static str,
        /// What the shape should have been, in words, e.g. `(B, 1, H, W) with B, H, W of \`image\``.
        expected: String,
        /// The shape received.
        got: Vec<i64>,
    },
    /// A tensor lives on another device than the reference argument.
    #[error("{function}: `{arg}` is on {got:?} but `{reference}` is on {expected:?}")]
    Device {
        /// The loss function that rejected the input.
        function: &'static str,
        /// The argument at fault.
        arg: &'static str,
        /// The argument whose device the others must share.
        reference: &'static str,
        /// The device of `arg`.
        got: Device,
        /// The device of `reference`.
        expected: Device,
    },
    /// A tensor has an unusable element type (not floating point, or not the reference's type).
    #[error("{function}: `{arg}` has dtype {got:?}, expected {expected}")]
    Kind {
        /// The loss function that rejected the input.
        function: &'static str,
        /// The argument at fault.
        arg: &'static str,
        /// The dtype received.
        got: Kind,
        /// The dtype wanted, in words.
        expected: String,
    },
    /// A scalar hyper-parameter is out of its range.
    #[error("{function}: parameter `{name}` = {value} is invalid: {reason}")]
    Parameter {
        /// The loss function that rejected the input.
        function: &'static str,
        /// The parameter at fault.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The range it must lie in, in words.
        reason: &'static str,
    },
    /// A list argument (source views, half-cycles, loss terms) is empty.
    #[error("{function}: `{arg}` is empty: {what}")]
    Empty {
        /// The loss function that rejected the input.
        function: &'static str,
        /// The argument at fault.
        arg: &'static str,
        /// What was expected there.
        what: &'static str,
    },
    /// The feature extractor of the perceptual loss failed.
    #[error("{function}: the feature extractor failed on `{arg}`: {source}")]
    Extractor {
        /// The loss function that called the extractor.
        function: &'static str,
        /// The image it was given (`pred` or `target`).
        arg: &'static str,
        /// The extractor's error.
        #[source]
        source: TchError,
    },
    /// A fogvo-warp function (the flow warp) rejected its input.
    #[error("{function}: {source}")]
    Warp {
        /// The loss function that called it.
        function: &'static str,
        /// fogvo-warp's error.
        #[source]
        source: fogvo_warp::WarpError,
    },
    /// libtorch reported an error (e.g. while reading a value back).
    #[error("{function}: libtorch error: {source}")]
    Torch {
        /// The function in which it happened.
        function: &'static str,
        /// libtorch's error.
        #[source]
        source: TchError,
    },
}
