//! The atmospheric scattering model (Eq. 2) on tensors: ray distance, transmission, hazy <-> clear.

use crate::error::{HazeError, Result};
use crate::shape::{dims4, expect_airlight, expect4, same_device};
use tch::Tensor;

/// Lower bound of the transmission in the inverse model (`clear_from_hazy`), He et al.'s `t0`.
pub const T0_MIN: f64 = 0.1;

/// `fx, fy, cx, cy` in `f32`, read once from a [`fogvo_warp::Intrinsics`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct RayIntrinsics {
    pub fx: f32,
    pub cx: f32,
    pub cy: f32,
}

impl From<&fogvo_warp::Intrinsics> for RayIntrinsics {
    fn from(k: &fogvo_warp::Intrinsics) -> Self {
        Self {
            fx: k.fx as f32,
            cx: k.cx as f32,
            cy: k.cy as f32,
        }
    }
}

/// `beta` must be finite and >= 0.
pub(crate) fn check_beta(beta: f64) -> Result<()> {
    if beta.is_finite() && beta >= 0.0 {
        Ok(())
    } else {
        Err(HazeError::InvalidParam {
            name: "beta",
            value: beta,
            reason: "attenuation must be finite and >= 0 (1/m)",
        })
    }
}

/// Distance along the viewing ray, `l = d sqrt(fx^2 + (u - cx)^2 + (v - cy)^2) / fx`, in metres.
///
/// `depth`: `(B, 1, H, W)` metres; `k`: `(B, 3, 3)` pinhole intrinsics in pixels of the depth map
/// (`fx = k[0,0]`, `cx = k[0,2]`, `cy = k[1,2]`); `u = 0..W-1`, `v = 0..H-1` are pixel centres.
/// Returns `(B, 1, H, W)`. Differentiable in `depth`.
pub fn ray_distance(depth: &Tensor, k: &Tensor) -> Result<Tensor> {
    let [b, _, h, w] = dims4("depth", depth, Some(1))?;
    if k.size() != [b, 3, 3] {
        return Err(HazeError::Shape {
            arg: "k",
            expected: format!("({b}, 3, 3)"),
            got: k.size(),
        });
    }
    same_device("k", k, depth.device())?;
    let opts = (depth.kind(), depth.device());
    let k = k.to_kind(depth.kind());
    let fx = k.select(1, 0).select(1, 0).view([b, 1, 1, 1]);
    let cx = k.select(1, 0).select(1, 2).view([b, 1, 1, 1]);
    let cy = k.select(1, 1).select(1, 2).view([b, 1, 1, 1]);
    let u = Tensor::arange(w, opts).view([1, 1, 1, w]);
    let v = Tensor::arange(h, opts).view([1, 1, h, 1]);
    let du = (&u - &cx).square();
    let dv = (&v - &cy).square();
    let scale = (fx.square() + du + dv).sqrt() / &fx;
    Ok(depth * scale)
}

/// Transmission of homogeneous fog, `t = exp(-beta l)`: `distance` `(B, 1, H, W)` in metres,
/// `beta` in m^-1 (>= 0; 0.005 / 0.01 / 0.02 give a meteorological optical range of about
/// 600 / 300 / 150 m). Returns `(B, 1, H, W)` in `(0, 1]`.
pub fn transmission_from_distance(distance: &Tensor, beta: f64) -> Result<Tensor> {
    dims4("distance", distance, Some(1))?;
    check_beta(beta)?;
    if beta == 0.0 {
        // no fog, also at infinite distance (where -0 * inf would be NaN)
        return Ok(distance.ones_like());
    }
    Ok((distance * (-beta)).exp())
}

/// Eq. 2 forward (the haze imaging model): `I = J t + A (1 - t)`.
///
/// `clear` `J`: `(B, 3, H, W)` in `[0, 1]`; `transmission` `t`: `(B, 1, H, W)`; `airlight` `A`: `(B, 3)`.
/// Returns the hazy image `(B, 3, H, W)`. Differentiable in all three.
pub fn hazy_from_clear(clear: &Tensor, transmission: &Tensor, airlight: &Tensor) -> Result<Tensor> {
    let [b, _, h, w] = dims4("clear", clear, Some(3))?;
    expect4("transmission", transmission, b, 1, h, w)?;
    expect_airlight("airlight", airlight, b)?;
    same_device("transmission", transmission, clear.device())?;
    same_device("airlight", airlight, clear.device())?;
    let a = airlight.view([b, 3, 1, 1]);
    Ok(clear * transmission + a * (transmission.ones_like() - transmission))
}

/// Eq. 2 inverse (dehazing): `J = (I - A) / max(t, t0) + A`, `t0 > 0` (He et al. use [`T0_MIN`]).
///
/// `hazy` `I`: `(B, 3, H, W)`; `transmission` `t`: `(B, 1, H, W)`; `airlight` `A`: `(B, 3)`.
/// Returns the clear image `(B, 3, H, W)` (not clipped).
pub fn clear_from_hazy(
    hazy: &Tensor,
    transmission: &Tensor,
    airlight: &Tensor,
    t0: f64,
) -> Result<Tensor> {
    let [b, _, h, w] = dims4("hazy", hazy, Some(3))?;
    expect4("transmission", transmission, b, 1, h, w)?;
    expect_airlight("airlight", airlight, b)?;
    same_device("transmission", transmission, hazy.device())?;
    same_device("airlight", airlight, hazy.device())?;
    if !(t0 > 0.0 && t0.is_finite()) {
        return Err(HazeError::InvalidParam {
            name: "t0",
            value: t0,
            reason: "must be finite and > 0",
        });
    }
    let a = airlight.view([b, 3, 1, 1]).to_kind(hazy.kind());
    Ok((hazy - &a) / transmission.clamp_min(t0) + a)
}

/// Gray value (BT.601 luma) of `(B, 3, H, W)` images, `(B, 1, H, W)`.
pub(crate) fn gray(image: &Tensor) -> Tensor {
    let r = image.narrow(1, 0, 1);
    let g = image.narrow(1, 1, 1);
    let b = image.narrow(1, 2, 1);
    r * f64::from(crate::LUMA_R) + g * f64::from(crate::LUMA_G) + b * f64::from(crate::LUMA_B)
}
