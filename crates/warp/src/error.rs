//! Typed errors of fogvo-warp.

use tch::Kind;

/// Every way a fogvo-warp function can reject its input.
#[derive(Debug, thiserror::Error)]
pub enum WarpError {
    /// A tensor argument has the wrong shape.
    #[error("argument `{arg}`: expected shape {expected}, got {got:?}")]
    Shape {
        /// Name of the offending argument.
        arg: &'static str,
        /// The expected shape, e.g. `(B=2, 1, H=128, W=416)`.
        expected: String,
        /// The shape that was passed.
        got: Vec<i64>,
    },
    /// A tensor argument is not floating point.
    #[error("argument `{arg}`: expected a floating-point tensor, got {kind:?}")]
    Kind {
        /// Name of the offending argument.
        arg: &'static str,
        /// The kind that was passed.
        kind: Kind,
    },
    /// A scalar argument is out of its domain.
    #[error("argument `{arg}`: {reason}, got {value}")]
    InvalidValue {
        /// Name of the offending argument.
        arg: &'static str,
        /// The value that was passed.
        value: f64,
        /// What the value should satisfy.
        reason: &'static str,
    },
    /// A flat buffer does not hold the number of elements its declared shape needs.
    #[error("argument `{arg}`: shape {shape} needs {expected} elements, got {got}")]
    Length {
        /// Name of the offending argument.
        arg: &'static str,
        /// The declared shape, e.g. `(C=3, H=4, W=5)`.
        shape: String,
        /// Number of elements the shape needs.
        expected: usize,
        /// Number of elements passed.
        got: usize,
    },
    /// An error raised by libtorch.
    #[error("libtorch error: {0}")]
    Torch(#[from] tch::TchError),
}

/// Result alias of fogvo-warp.
pub type Result<T> = std::result::Result<T, WarpError>;

/// One expected dimension: a fixed size or any size (named for the message).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Dim {
    /// The dimension must equal this size.
    Is(&'static str, i64),
    /// Any size (the name is printed in the message).
    Any(&'static str),
}

fn describe(dims: &[Dim]) -> String {
    let parts: Vec<String> = dims
        .iter()
        .map(|d| match d {
            Dim::Is("", n) => n.to_string(),
            Dim::Is(name, n) => format!("{name}={n}"),
            Dim::Any(name) => (*name).to_string(),
        })
        .collect();
    format!("({})", parts.join(", "))
}

/// Checks that `t` is floating point with the shape `dims`; returns its size.
pub(crate) fn check(arg: &'static str, t: &tch::Tensor, dims: &[Dim]) -> Result<Vec<i64>> {
    let got = t.size();
    let ok = got.len() == dims.len()
        && got.iter().zip(dims).all(|(g, d)| match d {
            Dim::Is(_, n) => g == n,
            Dim::Any(_) => true,
        });
    if !ok {
        return Err(WarpError::Shape {
            arg,
            expected: describe(dims),
            got,
        });
    }
    if !t.is_floating_point() {
        return Err(WarpError::Kind {
            arg,
            kind: t.kind(),
        });
    }
    Ok(got)
}
