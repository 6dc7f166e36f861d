//! Eq. 13: weights (serde, defaults), weighted sum, logged terms, errors.

use super::{CPU, val};
use crate::*;
use tch::{Kind, Tensor};

fn scalar(x: f64) -> Tensor {
    Tensor::from(x).to_kind(Kind::Float)
}

#[test]
fn total_is_the_weighted_sum_of_the_computed_terms() {
    let w = LossWeights::default();
    let terms = LossTerms {
        photometric: Some(scalar(0.2)),
        smoothness: Some(scalar(3.0)),
        cycle: Some(scalar(0.5)),
        perceptual: Some(scalar(2.0)),
        ..LossTerms::default()
    };
    let t = total_loss(&w, &terms).unwrap();
    let want = 0.2 * w.photometric + 3.0 * w.smoothness + 0.5 * w.cycle + 2.0 * w.perceptual;
    assert!((val(&t.total) - want).abs() < 1e-6);
    let values = t.values().unwrap();
    let names: Vec<&str> = values.iter().map(|(n, _)| *n).collect();
    assert_eq!(
        names,
        ["total", "cycle", "photometric", "smoothness", "perceptual"]
    );
    assert!(
        (values[3].1 - 3.0).abs() < 1e-6,
        "terms are logged unweighted"
    );
    assert_eq!(t.terms[3].weight, DEFAULT_PERCEPTUAL_WEIGHT);
}

#[test]
fn gradient_reaches_each_term_scaled_by_its_weight() {
    let a = Tensor::from(1.5f32).set_requires_grad(true);
    let b = Tensor::from(0.5f32).set_requires_grad(true);
    let w = LossWeights {
        gan: 0.25,
        gradient: 2.0,
        ..LossWeights::default()
    };
    let terms = LossTerms {
        gan: Some(&a * 1.0),
        gradient: Some(&b * 1.0),
        ..LossTerms::default()
    };
    let t = total_loss(&w, &terms).unwrap();
    let g = Tensor::run_backward(&[&t.total], &[&a, &b], false, false);
    assert!((val(&g[0]) - 0.25).abs() < 1e-7);
    assert!((val(&g[1]) - 2.0).abs() < 1e-7);
}

#[test]
fn weights_deserialize_with_defaults_and_reject_unknown_fields() {
    let w: LossWeights = serde_json::from_str(r#"{ "gan": 0.5, "perceptual": 0.0 }"#).unwrap();
    assert_eq!(
        w,
        LossWeights {
            gan: 0.5,
            perceptual: 0.0,
            ..LossWeights::default()
        }
    );
    assert!(!w.is_enabled(LossTerm::Perceptual) && w.is_enabled(LossTerm::Gan));
    assert!(serde_json::from_str::<LossWeights>(r#"{ "gann": 0.5 }"#).is_err());
    let back: LossWeights = serde_json::from_str(&serde_json::to_string(&w).unwrap()).unwrap();
    assert_eq!(back, w);
}

#[test]
fn total_rejects_bad_terms_and_weights() {
    let w = LossWeights::default();
    assert!(matches!(
        total_loss(&w, &LossTerms::default()),
        Err(LossError::Empty { .. })
    ));
    let not_scalar = LossTerms {
        photometric: Some(Tensor::zeros([2], (Kind::Float, CPU))),
        ..LossTerms::default()
    };
    assert!(matches!(
        total_loss(&w, &not_scalar),
        Err(LossError::Shape {
            arg: "photometric",
            ..
        })
    ));
    let mixed = LossTerms {
        photometric: Some(scalar(1.0)),
        gan: Some(Tensor::from(1.0f64)),
        ..LossTerms::default()
    };
    assert!(matches!(
        total_loss(&w, &mixed),
        Err(LossError::Kind { arg: "gan", .. })
    ));
    let negative = LossWeights { cycle: -1.0, ..w };
    let one = LossTerms {
        photometric: Some(scalar(1.0)),
        ..LossTerms::default()
    };
    assert!(matches!(
        total_loss(&negative, &one),
        Err(LossError::Parameter { name: "cycle", .. })
    ));
}
