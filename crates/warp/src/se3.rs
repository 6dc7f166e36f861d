//! Batched, differentiable SE(3) on tch tensors: 6-vector poses `[wx, wy, wz, tx, ty, tz]`
//! (axis-angle rotation, translation) and 4x4 rigid transforms.
//!
//! Frames live in names: `T_src_tgt` maps a point from the target camera's frame to the source
//! camera's frame, `X_src = T_src_tgt X_tgt`. The translation of a 6-vector is the translation
//! column of its matrix (`T = [R(w) | t]`), not the `se(3)` exponential coordinates (the monodepth2
//! and SfMLearner convention).

use tch::{Kind, Tensor};

use crate::error::{Dim, Result, check};

/// Below this squared rotation angle (rad^2), Rodrigues' coefficients are evaluated by their
/// Taylor series (truncation error `theta^6 / 5040`, below 1e-15 here), which keeps the map and
/// its gradient finite at `w = 0`.
pub const SMALL_ANGLE_SQ: f64 = 1e-4;

/// Above `cos(theta) < NEAR_PI_COS`, [`rotation_to_axis_angle`] reads the axis from the symmetric
/// part of `R` instead of its skew part (which vanishes at `theta = pi`).
pub const NEAR_PI_COS: f64 = -0.99;

fn float_kind(t: &Tensor) -> (Kind, tch::Device) {
    (t.kind(), t.device())
}

/// The skew-symmetric matrix `[w]_x` of a (B, 3) tensor: (B, 3, 3).
fn skew(w: &Tensor) -> Tensor {
    let wx = w.select(1, 0);
    let wy = w.select(1, 1);
    let wz = w.select(1, 2);
    let z = wx.zeros_like();
    Tensor::stack(&[&z, &(-&wz), &wy, &wz, &z, &(-&wx), &(-&wy), &wx, &z], 1).view([-1, 3, 3])
}

/// `vee(A - A^T)` of a (B, 3, 3) tensor: `[A21 - A12, A02 - A20, A10 - A01]` (B, 3), which is
/// `2 sin(theta) a` for a rotation `A` by `theta` about the unit axis `a`.
fn vee_antisym(a: &Tensor) -> Tensor {
    let e = |r: i64, c: i64| a.select(1, r).select(1, c);
    Tensor::stack(
        &[e(2, 1) - e(1, 2), e(0, 2) - e(2, 0), e(1, 0) - e(0, 1)],
        1,
    )
}

/// Rodrigues' formula for a batch of axis-angle vectors `w` (B, 3), radians:
/// `R = I + (sin theta / theta) [w]_x + ((1 - cos theta) / theta^2) [w]_x^2`, `theta = |w|`,
/// with `(1 - cos theta) = 2 sin^2(theta / 2)` (no cancellation) and Taylor coefficients for
/// `theta^2 < SMALL_ANGLE_SQ`, selected with `where` so that autograd is finite at `w = 0`.
/// Returns (B, 3, 3) in the kind and on the device of `w`.
pub fn axis_angle_to_matrix(w: &Tensor) -> Result<Tensor> {
    check("w", w, &[Dim::Any("B"), Dim::Is("", 3)])?;
    Ok(rodrigues(w))
}

fn rodrigues(w: &Tensor) -> Tensor {
    let theta2 = (w * w).sum_dim_intlist([1i64].as_slice(), true, None); // (B, 1)
    let small = theta2.lt(SMALL_ANGLE_SQ);
    let ones = theta2.ones_like();
    // Safe argument: the exact branch never sees theta = 0, so its gradient stays finite.
    let theta2_safe = theta2.where_self(&small.logical_not(), &ones);
    let theta = theta2_safe.sqrt();
    let a_exact = theta.sin() / &theta;
    let half_sin = (&theta * 0.5).sin();
    let b_exact = &half_sin * &half_sin * 2.0 / &theta2_safe;
    let theta4 = &theta2 * &theta2;
    let a_taylor: Tensor = 1.0 - &theta2 / 6.0 + &theta4 / 120.0;
    let b_taylor: Tensor = 0.5 - &theta2 / 24.0 + &theta4 / 720.0;
    let a = a_taylor.where_self(&small, &a_exact).unsqueeze(2);
    let b = b_taylor.where_self(&small, &b_exact).unsqueeze(2);
    let k = skew(w);
    let eye = Tensor::eye(3, float_kind(w)).unsqueeze(0);
    eye + a * &k + b * k.bmm(&k)
}

/// Assembles `[[R, t], [0, 0, 0, 1]]` (B, 4, 4) from `R` (B, 3, 3) and `t` (B, 3).
fn rigid(r: &Tensor, t: &Tensor) -> Tensor {
    let b = r.size()[0];
    let top = Tensor::cat(&[r, &t.unsqueeze(2)], 2);
    let bottom = Tensor::zeros([b, 1, 4], float_kind(r));
    let _ = bottom.narrow(2, 3, 1).fill_(1.0);
    Tensor::cat(&[top, bottom], 1)
}

/// The rigid transform `T = [[R(w), t], [0, 1]]` (B, 4, 4) of a batch of 6-vector poses
/// `pose = [wx, wy, wz, tx, ty, tz]` (B, 6): axis-angle in radians (Rodrigues, see
/// [`axis_angle_to_matrix`]), translation in metres. Differentiable everywhere, including `w = 0`.
pub fn pose_vec_to_matrix(pose: &Tensor) -> Result<Tensor> {
    check("pose", pose, &[Dim::Any("B"), Dim::Is("", 6)])?;
    let r = rodrigues(&pose.narrow(1, 0, 3));
    Ok(rigid(&r, &pose.narrow(1, 3, 3)))
}

/// The axis-angle vector `w` (B, 3), `|w| = theta in [0, pi]`, of rotation matrices `r`
/// (B, 3, 3): `theta = atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2)`,
/// `w = theta / (2 sin theta) vee(R - R^T)`, with a Taylor factor for small angles and, when
/// `cos theta < NEAR_PI_COS`, the axis from the largest column of `(R + R^T) / 2 - cos theta I =
/// (1 - cos theta) a a^T` (sign from `vee(R - R^T)`).
pub fn rotation_to_axis_angle(r: &Tensor) -> Result<Tensor> {
    check("r", r, &[Dim::Any("B"), Dim::Is("", 3), Dim::Is("", 3)])?;
    Ok(log_so3(r))
}

fn log_so3(r: &Tensor) -> Tensor {
    let b = r.size()[0];
    let sum1 = |t: &Tensor| t.sum_dim_intlist([1i64].as_slice(), true, None);
    let v = vee_antisym(r); // 2 sin(theta) a, (B, 3)
    let cos = ((sum1(&r.diagonal(0, 1, 2)) - 1.0) * 0.5).clamp(-1.0, 1.0); // (B, 1)
    let sin2 = sum1(&(&v * &v)) * 0.25; // sin^2(theta), (B, 1)
    let ones = sin2.ones_like();
    let near_pi = cos.lt(NEAR_PI_COS);
    let small = sin2.lt(SMALL_ANGLE_SQ).logical_and(&cos.gt(0.0));
    // Every branch is evaluated for every item; the arguments of the branches an item does not
    // take are replaced by 1 so that no NaN or infinity reaches autograd through `where`.
    let exact = small.logical_or(&near_pi).logical_not();
    let sin = sin2.where_self(&exact, &ones).sqrt();
    let factor_exact = sin.atan2(&cos) / (&sin * 2.0);
    // theta / sin(theta) = 1 + s^2/6 + 3 s^4/40 + ... with s = sin(theta), theta < pi/2.
    let factor_taylor: Tensor = (1.0 + &sin2 / 6.0 + &sin2 * &sin2 * (3.0 / 40.0)) * 0.5;
    let generic = &v * factor_taylor.where_self(&small, &factor_exact);

    // Near pi: the axis from the symmetric part S = (R + R^T)/2 - cos I = (1 - cos) a a^T.
    let eye = Tensor::eye(3, float_kind(r)).unsqueeze(0);
    let s = (r + r.transpose(1, 2)) * 0.5 - &eye * cos.unsqueeze(2);
    let d = s.diagonal(0, 1, 2); // (1 - cos) a_i^2, (B, 3)
    let k = d.argmax(1, true); // (B, 1)
    let col = s
        .gather(2, &k.view([b, 1, 1]).expand([b, 3, 1], false), false)
        .squeeze_dim(2);
    let norm2 = d.gather(1, &k, false) * (-&cos + 1.0); // (1 - cos)^2 a_k^2
    let axis = col / norm2.where_self(&near_pi, &ones).sqrt();
    let sign = sum1(&(&axis * &v)).ge(0.0).to_kind(r.kind()) * 2.0 - 1.0;
    let theta_pi = sin2.where_self(&near_pi, &ones).sqrt().atan2(&cos);
    let near_pi_w = axis * sign * theta_pi;
    near_pi_w.where_self(&near_pi, &generic)
}

/// The 6-vector `[wx, wy, wz, tx, ty, tz]` (B, 6) of rigid transforms `t` (B, 4, 4): the rotation
/// block through [`rotation_to_axis_angle`], the translation column as it is. Inverse of
/// [`pose_vec_to_matrix`] for `|w| < pi`.
pub fn matrix_to_pose_vec(t: &Tensor) -> Result<Tensor> {
    check("t", t, &[Dim::Any("B"), Dim::Is("", 4), Dim::Is("", 4)])?;
    let r = t.narrow(1, 0, 3).narrow(2, 0, 3);
    let tr = t.narrow(1, 0, 3).select(2, 3);
    Ok(Tensor::cat(&[log_so3(&r), tr], 1))
}

/// The inverse of rigid transforms `t` (B, 4, 4) in closed form: `[[R^T, -R^T t], [0, 1]]`
/// (so `invert(T_src_tgt) = T_tgt_src`).
pub fn invert(t: &Tensor) -> Result<Tensor> {
    check("t", t, &[Dim::Any("B"), Dim::Is("", 4), Dim::Is("", 4)])?;
    let rt = t.narrow(1, 0, 3).narrow(2, 0, 3).transpose(1, 2);
    let tr = t.narrow(1, 0, 3).narrow(2, 3, 1);
    let new_t = -rt.bmm(&tr).squeeze_dim(2);
    Ok(rigid(&rt, &new_t))
}

/// The composition `T_a_c = T_a_b T_b_c` of two batches of transforms (B, 4, 4) each (a batched
/// matrix product; the batch sizes must match).
pub fn compose(t_a_b: &Tensor, t_b_c: &Tensor) -> Result<Tensor> {
    let s = check(
        "t_a_b",
        t_a_b,
        &[Dim::Any("B"), Dim::Is("", 4), Dim::Is("", 4)],
    )?;
    check(
        "t_b_c",
        t_b_c,
        &[Dim::Is("B", s[0]), Dim::Is("", 4), Dim::Is("", 4)],
    )?;
    Ok(t_a_b.bmm(&t_b_c.to_kind(t_a_b.kind()).to_device(t_a_b.device())))
}

/// SfMLearner's Euler rotation (`euler2mat(z, y, x)` of its `utils.py`): angles (B, 3) ordered
/// `[rz, ry, rx]` (radians, the argument order of `euler2mat`), `M = Rx(rx) Ry(ry) Rz(rz)` with
/// the right-handed elementary rotations (e.g. `Rz = [[c, -s, 0], [s, c, 0], [0, 0, 1]]`).
/// Returns (B, 3, 3). SfMLearner clips each angle to `[-pi, pi]` first; this function does not.
pub fn euler_zyx_to_matrix(angles: &Tensor) -> Result<Tensor> {
    check("angles", angles, &[Dim::Any("B"), Dim::Is("", 3)])?;
    Ok(euler(angles))
}

fn euler(angles: &Tensor) -> Tensor {
    let (rz, ry, rx) = (
        angles.select(1, 0),
        angles.select(1, 1),
        angles.select(1, 2),
    );
    let o = rz.ones_like();
    let z = rz.zeros_like();
    let m = |e: [&Tensor; 9]| Tensor::stack(&e, 1).view([-1, 3, 3]);
    let (cz, sz) = (rz.cos(), rz.sin());
    let (cy, sy) = (ry.cos(), ry.sin());
    let (cx, sx) = (rx.cos(), rx.sin());
    let zmat = m([&cz, &(-&sz), &z, &sz, &cz, &z, &z, &z, &o]);
    let ymat = m([&cy, &z, &sy, &z, &o, &z, &(-&sy), &z, &cy]);
    let xmat = m([&o, &z, &z, &z, &cx, &(-&sx), &z, &sx, &cx]);
    xmat.bmm(&ymat).bmm(&zmat)
}

/// SfMLearner's `pose_vec2mat`: a (B, 6) pose ordered `[tx, ty, tz, rx, ry, rz]` (translation
/// first, then Euler angles) to (B, 4, 4) `[[Rx Ry Rz, t], [0, 1]]`, for loading SfMLearner-style
/// pose outputs.
pub fn sfmlearner_pose_vec_to_matrix(pose: &Tensor) -> Result<Tensor> {
    check("pose", pose, &[Dim::Any("B"), Dim::Is("", 6)])?;
    let t = pose.narrow(1, 0, 3);
    let zyx = pose.narrow(1, 3, 3).flip([1i64]); // [rz, ry, rx]
    Ok(rigid(&euler(&zyx), &t))
}
