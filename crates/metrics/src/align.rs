//! Umeyama alignment of point sets (SE(3) and Sim(3)) and the least-squares scale.
//!
//! Umeyama, "Least-squares estimation of transformation parameters between two point patterns",
//! IEEE PAMI 1991, as implemented by evo and kitti-odom-eval.

use nalgebra::{DMatrix, Matrix3, Matrix4, Vector3};

use crate::{MetricsError, Result};

/// Maximum SVD iterations (the SVD of a `3x3` covariance converges in a handful).
const SVD_MAX_ITERATIONS: usize = 1000;

/// A similarity transform `x -> s R x + t` (SE(3) when `scale == 1`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sim3 {
    /// Rotation `R` (`3x3`, orthonormal, det +1).
    pub rotation: Matrix3<f64>,
    /// Translation `t` (m).
    pub translation: Vector3<f64>,
    /// Scale `s` (> 0).
    pub scale: f64,
}

impl Sim3 {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
            scale: 1.0,
        }
    }

    /// Applies the transform to a point: `s R p + t`.
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p * self.scale + self.translation
    }

    /// The homogeneous `4x4` matrix `[[s R, t], [0, 1]]`.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(self.rotation * self.scale));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }
}

fn check_pair(source: &[Vector3<f64>], target: &[Vector3<f64>]) -> Result<()> {
    if source.len() != target.len() {
        return Err(MetricsError::InvalidArgument {
            name: "target",
            reason: format!(
                "{} source points but {} target points",
                source.len(),
                target.len()
            ),
        });
    }
    if source.is_empty() {
        return Err(MetricsError::InvalidArgument {
            name: "source",
            reason: "no points".to_string(),
        });
    }
    Ok(())
}

/// Least-squares alignment `target_i ~ s R source_i + t` (Umeyama 1991).
///
/// With `mu_x, mu_y` the means, `sigma_x^2 = 1/n sum |x_i - mu_x|^2` and
/// `Sigma = 1/n sum (y_i - mu_y)(x_i - mu_x)^T = U D V^T`:
/// `S = diag(1, 1, -1)` if `det(U) det(V) < 0` else `I` (the sign goes with the smallest singular value),
/// `R = U S V^T`, `s = tr(D S) / sigma_x^2` (or 1 when `with_scale` is false), `t = mu_y - s R mu_x`.
/// Points in metres; any `n >= 1` (the rotation is only determined for three or more non-collinear points).
pub fn umeyama(source: &[Vector3<f64>], target: &[Vector3<f64>], with_scale: bool) -> Result<Sim3> {
    check_pair(source, target)?;
    let n = source.len() as f64;
    let mean_x = source.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let mean_y = target.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let mut sigma_x = 0.0;
    let mut cov = Matrix3::<f64>::zeros();
    for (x, y) in source.iter().zip(target) {
        let dx = x - mean_x;
        let dy = y - mean_y;
        sigma_x += dx.norm_squared();
        cov += dy * dx.transpose();
    }
    sigma_x /= n;
    cov /= n;
    // The general (Golub-Kahan) SVD: nalgebra's special 3x3 path squares the condition number.
    let dyn_cov = DMatrix::from_iterator(3, 3, cov.iter().copied());
    let svd = dyn_cov
        .try_svd(true, true, f64::EPSILON, SVD_MAX_ITERATIONS)
        .ok_or_else(|| MetricsError::InvalidArgument {
            name: "source",
            reason: "SVD of the cross-covariance did not converge".to_string(),
        })?;
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(MetricsError::InvalidArgument {
            name: "source",
            reason: "SVD returned no singular vectors".to_string(),
        });
    };
    let d = svd.singular_values;
    let mut s = [1.0f64; 3];
    if u.determinant() * v_t.determinant() < 0.0 {
        let smallest = (0..3).min_by(|&a, &b| d[a].total_cmp(&d[b])).unwrap_or(2);
        s[smallest] = -1.0;
    }
    let mut rotation = Matrix3::zeros();
    for r in 0..3 {
        for c in 0..3 {
            rotation[(r, c)] = (0..3).map(|k| u[(r, k)] * s[k] * v_t[(k, c)]).sum();
        }
    }
    let scale = if with_scale {
        if sigma_x <= 0.0 {
            return Err(MetricsError::InvalidArgument {
                name: "source",
                reason: "all source points coincide: the scale is undefined".to_string(),
            });
        }
        (0..3).map(|k| d[k] * s[k]).sum::<f64>() / sigma_x
    } else {
        1.0
    };
    let translation = mean_y - rotation * mean_x * scale;
    Ok(Sim3 {
        rotation,
        translation,
        scale,
    })
}

/// The scale minimising `sum |s x_i - y_i|^2`: `s = sum(x . y) / sum(|x|^2)` (kitti-odom-eval's
/// `scale_lse_solver`, SfMLearner's snippet scale).
pub fn least_squares_scale(source: &[Vector3<f64>], target: &[Vector3<f64>]) -> Result<f64> {
    check_pair(source, target)?;
    let num: f64 = source.iter().zip(target).map(|(x, y)| x.dot(y)).sum();
    let den: f64 = source.iter().map(|x| x.norm_squared()).sum();
    if den <= 0.0 {
        return Err(MetricsError::InvalidArgument {
            name: "source",
            reason: "all source points are zero: the scale is undefined".to_string(),
        });
    }
    Ok(num / den)
}
