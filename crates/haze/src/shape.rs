//! Shape and device checks shared by the tensor functions.

use crate::error::{HazeError, Result};
use tch::Tensor;

/// `(B, C, H, W)` of a 4-d tensor; `channels = Some(c)` also requires `C == c`.
pub(crate) fn dims4(arg: &'static str, t: &Tensor, channels: Option<i64>) -> Result<[i64; 4]> {
    let size = t.size();
    let expected = || match channels {
        Some(c) => format!("(B, {c}, H, W)"),
        None => "(B, C, H, W)".to_string(),
    };
    match size.as_slice() {
        &[b, c, h, w] if channels.is_none_or(|want| want == c) && h > 0 && w > 0 => {
            Ok([b, c, h, w])
        }
        _ => Err(HazeError::Shape {
            arg,
            expected: expected(),
            got: size,
        }),
    }
}

/// Requires `t` to be `(B, C, H, W)` with the given `b`, `h`, `w` and channel count `c`.
pub(crate) fn expect4(arg: &'static str, t: &Tensor, b: i64, c: i64, h: i64, w: i64) -> Result<()> {
    let size = t.size();
    if size == [b, c, h, w] {
        Ok(())
    } else {
        Err(HazeError::Shape {
            arg,
            expected: format!("({b}, {c}, {h}, {w})"),
            got: size,
        })
    }
}

/// Requires the airlight to be `(B, 3)`.
pub(crate) fn expect_airlight(arg: &'static str, t: &Tensor, b: i64) -> Result<()> {
    let size = t.size();
    if size == [b, 3] {
        Ok(())
    } else {
        Err(HazeError::Shape {
            arg,
            expected: format!("({b}, 3)"),
            got: size,
        })
    }
}

/// Requires `t` to live on `device`.
pub(crate) fn same_device(arg: &'static str, t: &Tensor, device: tch::Device) -> Result<()> {
    if t.device() == device {
        Ok(())
    } else {
        Err(HazeError::Device {
            arg,
            expected: device,
            got: t.device(),
        })
    }
}
