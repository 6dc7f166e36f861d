//! Parity with an independent PyTorch implementation: `scripts/golden_losses.py` wrote
//! `testdata/goldens.json` (float64 inputs and outputs); every value is recomputed here.

use super::{max_abs_diff, val};
use crate::*;
use serde_json::Value;
use tch::{TchError, Tensor};

const TOL: f64 = 1e-9;

struct Goldens(Value);

impl Goldens {
    fn load() -> Self {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/testdata/goldens.json");
        let text = std::fs::read_to_string(path).unwrap();
        Goldens(serde_json::from_str(&text).unwrap())
    }
    fn tensor(v: &Value) -> Tensor {
        let shape: Vec<i64> = v["shape"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_i64().unwrap())
            .collect();
        let data: Vec<f64> = v["data"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        Tensor::from_slice(&data).view(shape.as_slice())
    }
    fn input(&self, name: &str) -> Tensor {
        Self::tensor(&self.0["inputs"][name])
    }
    fn out_tensor(&self, name: &str) -> Tensor {
        Self::tensor(&self.0["outputs"][name])
    }
    fn out(&self, name: &str) -> f64 {
        self.0["outputs"][name].as_f64().unwrap()
    }
    fn check(&self, name: &str, got: &Tensor) {
        let want = self.out(name);
        let got = val(got);
        assert!(
            (got - want).abs() < TOL,
            "{name}: fogvo {got} vs PyTorch {want}"
        );
    }
}

struct AvgPool2;
impl FeatureExtractor for AvgPool2 {
    fn features(&self, images: &Tensor) -> Result<Tensor, TchError> {
        images.f_avg_pool2d([2, 2], [2, 2], [0, 0], false, true, None::<i64>)
    }
}

#[test]
fn every_loss_matches_the_pytorch_goldens() {
    let g = Goldens::load();
    let t = g.input("target");
    let p = g.input("pred");
    let p2 = g.input("pred2");
    let v = g.input("valid");
    let v2 = g.input("valid2");
    let e = g.input("expl");
    let e2 = g.input("expl2");

    assert!(max_abs_diff(&ssim_map(&p, &t).unwrap(), &g.out_tensor("ssim_map")) < TOL);
    g.check("ssim_loss", &ssim_loss(&p, &t, None).unwrap());
    g.check("ssim_loss_masked", &ssim_loss(&p, &t, Some(&v)).unwrap());
    let pe = photometric_error_map(&p, &t, PHOTOMETRIC_ALPHA).unwrap();
    assert!(max_abs_diff(&pe, &g.out_tensor("photometric_error_map")) < TOL);
    g.check(
        "photometric_loss_masked",
        &photometric_loss(&p, &t, Some(&v), PHOTOMETRIC_ALPHA).unwrap(),
    );
    g.check(
        "explainability_regularization",
        &explainability_regularization(&e).unwrap(),
    );

    let views = [
        SourceView {
            warped: &p,
            valid: Some(&v),
            explainability: Some(&e),
            identity: None,
        },
        SourceView {
            warped: &p2,
            valid: Some(&v2),
            explainability: Some(&e2),
            identity: None,
        },
    ];
    let mean = PixelLoss::default().terms(&t, &views).unwrap();
    g.check("pixel_loss_mean_photometric", &mean.photometric);
    g.check("pixel_loss_mask_reg", &mean.mask_reg);
    g.check("pixel_loss_mean_total", &mean.total);
    let min = PixelLoss {
        reduction: SourceReduction::Min,
        ..PixelLoss::default()
    }
    .terms(&t, &views)
    .unwrap();
    g.check("pixel_loss_min_photometric", &min.photometric);

    let d = g.input("disp");
    g.check("smoothness", &edge_aware_smoothness(&d, &t, None).unwrap());
    g.check(
        "smoothness_masked",
        &edge_aware_smoothness(&d, &t, Some(&v)).unwrap(),
    );
    g.check(
        "lsgan_discriminator",
        &lsgan_discriminator_loss(&g.input("d_real"), &g.input("d_fake")).unwrap(),
    );
    g.check(
        "lsgan_generator",
        &lsgan_generator_loss(&g.input("d_fake")).unwrap(),
    );
    g.check(
        "pose_cycle",
        &pose_cycle_loss(&g.input("p_f"), &g.input("p_b")).unwrap(),
    );
    g.check("gradient_loss", &gradient_loss(&p, &t, None).unwrap());
    g.check(
        "gradient_loss_masked",
        &gradient_loss(&p, &t, Some(&v)).unwrap(),
    );
    g.check(
        "perceptual_avgpool2",
        &perceptual_loss(&AvgPool2, &p, &t, None).unwrap(),
    );
    g.check(
        "perceptual_avgpool2_masked",
        &perceptual_loss(&AvgPool2, &p, &t, Some(&v)).unwrap(),
    );
}
