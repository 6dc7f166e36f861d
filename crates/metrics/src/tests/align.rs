use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;

use crate::align::{Sim3, least_squares_scale, umeyama};

fn vec3() -> impl Strategy<Value = Vector3<f64>> {
    (-50.0f64..50.0, -50.0f64..50.0, -50.0f64..50.0).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Umeyama recovers a random Sim(3) from exact correspondences.
    #[test]
    fn umeyama_recovers_random_sim3(
        points in prop::collection::vec(vec3(), 4..40),
        axis in (-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0),
        scale in 0.05f64..20.0,
        t in vec3(),
    ) {
        let rot = Rotation3::new(Vector3::new(axis.0, axis.1, axis.2)).into_inner();
        let truth = Sim3 { rotation: rot, translation: t, scale };
        let target: Vec<_> = points.iter().map(|p| truth.transform_point(p)).collect();
        // Skip (nearly) collinear point sets: the rotation about their line is not determined.
        let mean = points.iter().fold(Vector3::zeros(), |a, p| a + p) / points.len() as f64;
        let mut cov = nalgebra::Matrix3::zeros();
        for p in &points { cov += (p - mean) * (p - mean).transpose(); }
        let ev = cov.symmetric_eigenvalues();
        prop_assume!(ev.min() > 1e-3 * ev.max());
        let est = umeyama(&points, &target, true).unwrap();
        prop_assert!((est.scale - scale).abs() < 1e-9 * scale, "scale {} vs {}", est.scale, scale);
        prop_assert!(max_abs_diff(est.rotation.as_slice(), rot.as_slice()) < 1e-9);
        prop_assert!(max_abs_diff(est.translation.as_slice(), t.as_slice()) < 1e-7);
        // SE(3): the same data without scale (scale 1) is recovered by the 6-DoF fit.
        let rigid: Vec<_> = points.iter().map(|p| rot * p + t).collect();
        let est6 = umeyama(&points, &rigid, false).unwrap();
        prop_assert_eq!(est6.scale, 1.0);
        prop_assert!(max_abs_diff(est6.rotation.as_slice(), rot.as_slice()) < 1e-9);
        prop_assert!(max_abs_diff(est6.translation.as_slice(), t.as_slice()) < 1e-7);
    }

    /// The least-squares scale is exact on scaled points.
    #[test]
    fn least_squares_scale_is_exact(points in prop::collection::vec(vec3(), 1..20), s in 0.01f64..100.0) {
        prop_assume!(points.iter().any(|p| p.norm() > 1e-3));
        let target: Vec<_> = points.iter().map(|p| p * s).collect();
        let est = least_squares_scale(&points, &target).unwrap();
        prop_assert!((est - s).abs() < 1e-12 * s);
    }
}

/// A reflection in the data (target = mirror of source) still yields a proper rotation (det +1).
#[test]
fn umeyama_never_returns_a_reflection() {
    let src = vec![
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 2.0, 0.0),
        Vector3::new(0.0, 0.0, 3.0),
    ];
    let dst: Vec<_> = src.iter().map(|p| Vector3::new(p.x, p.y, -p.z)).collect();
    let est = umeyama(&src, &dst, true).unwrap();
    assert!((est.rotation.determinant() - 1.0).abs() < 1e-12);
    let rt = est.rotation.transpose() * est.rotation;
    assert!((rt - nalgebra::Matrix3::identity()).norm() < 1e-12);
}

#[test]
fn umeyama_errors_name_the_argument() {
    let a = vec![Vector3::new(1.0, 2.0, 3.0)];
    let err = umeyama(&a, &[], true).unwrap_err().to_string();
    assert!(
        err.contains("target") && err.contains("1 source points but 0"),
        "{err}"
    );
    let same = vec![Vector3::new(1.0, 1.0, 1.0); 3];
    let err = umeyama(&same, &same, true).unwrap_err().to_string();
    assert!(err.contains("scale is undefined"), "{err}");
    let zeros = vec![Vector3::zeros(); 3];
    assert!(least_squares_scale(&zeros, &same).is_err());
}

#[test]
fn sim3_matrix_matches_transform_point() {
    let s = Sim3 {
        rotation: Rotation3::new(Vector3::new(0.1, -0.2, 0.3)).into_inner(),
        translation: Vector3::new(1.0, 2.0, 3.0),
        scale: 2.5,
    };
    let p = Vector3::new(-1.0, 0.5, 4.0);
    let h = s.to_matrix() * nalgebra::Vector4::new(p.x, p.y, p.z, 1.0);
    let q = s.transform_point(&p);
    assert!((Vector3::new(h.x, h.y, h.z) - q).norm() < 1e-12);
    assert_eq!(Sim3::identity().transform_point(&p), p);
}
