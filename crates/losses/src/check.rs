//! Argument checks shared by every loss (shape, device, dtype), returning typed errors.

use crate::LossError;
use tch::{Kind, Tensor};

/// The sizes of a 4-D tensor, or a [`LossError::Shape`] naming `arg`.
pub(crate) fn dims4(
    function: &'static str,
    arg: &'static str,
    t: &Tensor,
) -> Result<[i64; 4], LossError> {
    match t.size().as_slice() {
        &[b, c, h, w] if b > 0 && c > 0 && h > 0 && w > 0 => Ok([b, c, h, w]),
        other => Err(LossError::Shape {
            function,
            arg,
            expected: "a non-empty 4-D tensor (B, C, H, W)".to_string(),
            got: other.to_vec(),
        }),
    }
}

/// `t` must be a 4-D floating tensor with at least `min_h` rows and `min_w` columns.
pub(crate) fn image(
    function: &'static str,
    arg: &'static str,
    t: &Tensor,
    min_h: i64,
    min_w: i64,
) -> Result<[i64; 4], LossError> {
    let d = dims4(function, arg, t)?;
    if d[2] < min_h || d[3] < min_w {
        return Err(LossError::Shape {
            function,
            arg,
            expected: format!("(B, C, H, W) with H >= {min_h} and W >= {min_w}"),
            got: t.size(),
        });
    }
    floating(function, arg, t)?;
    Ok(d)
}

/// `t` must have a floating-point dtype.
pub(crate) fn floating(
    function: &'static str,
    arg: &'static str,
    t: &Tensor,
) -> Result<(), LossError> {
    let k = t.kind();
    if matches!(k, Kind::Half | Kind::BFloat16 | Kind::Float | Kind::Double) {
        Ok(())
    } else {
        Err(LossError::Kind {
            function,
            arg,
            got: k,
            expected: "a floating-point dtype".to_string(),
        })
    }
}

/// `t` must be on the device of `reference`, and (when `same_kind`) have its dtype.
pub(crate) fn like(
    function: &'static str,
    arg: &'static str,
    t: &Tensor,
    reference_name: &'static str,
    reference: &Tensor,
    same_kind: bool,
) -> Result<(), LossError> {
    if t.device() != reference.device() {
        return Err(LossError::Device {
            function,
            arg,
            reference: reference_name,
            got: t.device(),
            expected: reference.device(),
        });
    }
    if same_kind && t.kind() != reference.kind() {
        return Err(LossError::Kind {
            function,
            arg,
            got: t.kind(),
            expected: format!("{:?} (the dtype of `{reference_name}`)", reference.kind()),
        });
    }
    Ok(())
}

/// `t` must have exactly the shape, device and dtype of `reference`.
pub(crate) fn same(
    function: &'static str,
    arg: &'static str,
    t: &Tensor,
    reference_name: &'static str,
    reference: &Tensor,
) -> Result<(), LossError> {
    if t.size() != reference.size() {
        return Err(LossError::Shape {
            function,
            arg,
            expected: format!("the shape of `{reference_name}`, {:?}", reference.size()),
            got: t.size(),
        });
    }
    like(function, arg, t, reference_name, reference, true)
}

/// Validates an optional validity mask for `values` (B, C, H, W): the mask must be (B, 1, H, W) or
/// (B, C, H, W), on the same device, of any dtype (bool or floating, values in [0, 1]). Returns it
/// converted to the dtype of `values` and detached: validity is a constant, not something to learn.
pub(crate) fn mask(
    function: &'static str,
    arg: &'static str,
    mask: Option<&Tensor>,
    values_name: &'static str,
    values: &Tensor,
) -> Result<Option<Tensor>, LossError> {
    let Some(m) = mask else { return Ok(None) };
    let v = values.size();
    let s = m.size();
    let ok = s.len() == 4
        && v.len() == 4
        && s[0] == v[0]
        && (s[1] == 1 || s[1] == v[1])
        && s[2] == v[2]
        && s[3] == v[3];
    if !ok {
        return Err(LossError::Shape {
            function,
            arg,
            expected: format!("(B, 1, H, W) or (B, C, H, W) matching `{values_name}` {v:?}"),
            got: s,
        });
    }
    like(function, arg, m, values_name, values, false)?;
    Ok(Some(m.detach().to_kind(values.kind())))
}

/// A hyper-parameter must be finite and inside `[lo, hi]`.
pub(crate) fn parameter(
    function: &'static str,
    name: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    reason: &'static str,
) -> Result<(), LossError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(LossError::Parameter {
            function,
            name,
            value,
            reason,
        })
    }
}
