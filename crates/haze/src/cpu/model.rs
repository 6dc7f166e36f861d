//! The atmospheric scattering model (Eq. 2) on CPU images.

use crate::error::{HazeError, Result};
use crate::image::{PlanarRgb, Plane};
use crate::model::RayIntrinsics;

/// Distance along the viewing ray from depth (metres):
/// `l(u, v) = d(u, v) sqrt(fx^2 + (u - cx)^2 + (v - cy)^2) / fx` (Foggy Cityscapes' form, which takes
/// `fy = fx`; exact for square pixels such as KITTI's).
pub fn ray_distance(depth: &Plane, intrinsics: &fogvo_warp::Intrinsics) -> Plane {
    let k = RayIntrinsics::from(intrinsics);
    let (w, h) = (depth.width(), depth.height());
    let du: Vec<f32> = (0..w).map(|u| (u as f32 - k.cx).powi(2)).collect();
    let fx2 = k.fx * k.fx;
    let inv_fx = 1.0 / k.fx;
    let d = depth.data();
    let mut out = vec![0.0f32; w * h];
    for v in 0..h {
        let dv = (v as f32 - k.cy).powi(2) + fx2;
        let row = &d[v * w..(v + 1) * w];
        let o = &mut out[v * w..(v + 1) * w];
        for u in 0..w {
            o[u] = row[u] * (dv + du[u]).sqrt() * inv_fx;
        }
    }
    Plane::from_parts(w, h, out)
}

/// Transmission `t = exp(-beta l)` of a homogeneous fog with attenuation `beta` (m^-1) over the
/// ray distance `l` (m). `beta >= 0`; `l = +inf` (sky) gives 0, `beta = 0` gives 1 everywhere.
pub fn transmission_from_distance(distance: &Plane, beta: f32) -> Result<Plane> {
    crate::model::check_beta(f64::from(beta))?;
    // beta = 0 is no fog, also at infinite distance (where -0 * inf would be NaN)
    let data = distance
        .data()
        .iter()
        .map(|&l| if beta == 0.0 { 1.0 } else { (-beta * l).exp() })
        .collect();
    Ok(Plane::from_parts(distance.width(), distance.height(), data))
}

/// Eq. 2 forward: `I = J t + A (1 - t)` per channel.
pub fn hazy_from_clear(
    clear: &PlanarRgb,
    transmission: &Plane,
    airlight: [f32; 3],
) -> Result<PlanarRgb> {
    let (w, h) = (clear.width(), clear.height());
    transmission.check_same_size("transmission", w, h)?;
    let t = transmission.data();
    let n = w * h;
    let mut out = vec![0.0f32; 3 * n];
    for (c, &a) in airlight.iter().enumerate() {
        let j = clear.channel(c);
        let o = &mut out[c * n..(c + 1) * n];
        for ((o, &j), &t) in o.iter_mut().zip(j).zip(t) {
            *o = j * t + a * (1.0 - t);
        }
    }
    Ok(PlanarRgb::from_parts(w, h, out))
}

/// Eq. 2 inverse: `J = (I - A) / max(t, t0) + A` per channel, `t0 > 0` (default [`crate::T0_MIN`]).
pub fn clear_from_hazy(
    hazy: &PlanarRgb,
    transmission: &Plane,
    airlight: [f32; 3],
    t0: f32,
) -> Result<PlanarRgb> {
    if !(t0 > 0.0 && t0.is_finite()) {
        return Err(HazeError::InvalidParam {
            name: "t0",
            value: f64::from(t0),
            reason: "must be finite and > 0",
        });
    }
    let (w, h) = (hazy.width(), hazy.height());
    transmission.check_same_size("transmission", w, h)?;
    let t = transmission.data();
    let n = w * h;
    let mut out = vec![0.0f32; 3 * n];
    for (c, &a) in airlight.iter().enumerate() {
        let i = hazy.channel(c);
        let o = &mut out[c * n..(c + 1) * n];
        for k in 0..n {
            o[k] = (i[k] - a) / t[k].max(t0) + a;
        }
    }
    Ok(PlanarRgb::from_parts(w, h, out))
}
