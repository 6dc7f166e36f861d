use tch::{Device, Kind, Tensor};

use crate::{Intrinsics, PyramidGrid, WarpError};

const GRIDS: [PyramidGrid; 2] = [PyramidGrid::Centre, PyramidGrid::Stride];

/// The ramp image `I(u, v) = 0.7 u + 0.3 v` (1, 1, h, w) in f64.
fn ramp(h: i64, w: i64) -> Tensor {
    let u = Tensor::arange(w, (Kind::Double, Device::Cpu)).view([1, 1, 1, w]);
    let v = Tensor::arange(h, (Kind::Double, Device::Cpu)).view([1, 1, h, 1]);
    u * 0.7 + v * 0.3
}

fn bilinear(img: &Tensor, x: f64, y: f64) -> f64 {
    let (j, i) = (x.floor() as i64, y.floor() as i64);
    let (fx, fy) = (x - j as f64, y - i as f64);
    let at = |jj: i64, ii: i64| img.double_value(&[0, 0, ii, jj]);
    (1.0 - fy) * ((1.0 - fx) * at(j, i) + fx * at(j + 1, i))
        + fy * ((1.0 - fx) * at(j, i + 1) + fx * at(j + 1, i + 1))
}

/// `K X / z` with `K` read from a (1, 3, 3) tensor.
fn project(k: &Tensor, p: [f64; 3]) -> (f64, f64) {
    let e = |r: i64, c: i64| k.double_value(&[0, r, c]);
    (
        e(0, 0) * p[0] / p[2] + e(0, 2),
        e(1, 1) * p[1] / p[2] + e(1, 2),
    )
}

/// On each grid, a level's images and intrinsics agree: a point's brightness on a ramp is the same
/// at its full-resolution projection and at its projection with the level's `K` into the level's
/// image. The other grid's `K` misses by half a pixel's worth of brightness at level 1 and more below.
#[test]
fn levels_images_and_intrinsics_agree_on_each_grid() {
    let (h, w) = (32i64, 96i64);
    let img = ramp(h, w);
    let k = Intrinsics::new(55.6, 61.2, 46.97, 15.76)
        .to_tensor(1, Device::Cpu)
        .to_kind(Kind::Double);
    let point = [0.8, -0.3, 6.0];
    let (u, v) = project(&k, point);
    let full = 0.7 * u + 0.3 * v;
    for grid in GRIDS {
        let other = GRIDS.into_iter().find(|g| *g != grid).unwrap();
        for s in 1..4 {
            let f = 1i64 << s;
            let (h_s, w_s) = (h / f, w / f);
            let level = grid.downsample(&img, h_s, w_s).unwrap();
            let (x, y) = project(&grid.intrinsics(&k, h, w, h_s, w_s).unwrap(), point);
            let got = bilinear(&level, x, y);
            assert!(
                (got - full).abs() < 1e-9,
                "{grid:?} level {s}: {got} vs {full}"
            );
            let (x2, y2) = project(&other.intrinsics(&k, h, w, h_s, w_s).unwrap(), point);
            let shift = 0.5 * (1.0 - 1.0 / f as f64);
            assert!(((x2 - x).abs() - shift).abs() < 1e-9 && ((y2 - y).abs() - shift).abs() < 1e-9);
        }
    }
    // The centre grid's K is the scalar Intrinsics::resized.
    let k_s = PyramidGrid::Centre.intrinsics(&k, h, w, 4, 12).unwrap();
    let want = Intrinsics::new(55.6, 61.2, 46.97, 15.76)
        .resized(96, 32, 12, 4)
        .unwrap();
    assert!((k_s.double_value(&[0, 0, 2]) - want.cx).abs() < 1e-5); // K went through f32
}

/// Up-sampling a level back to full size is exact for a ramp away from the edges, on both grids.
#[test]
fn upsampling_a_level_gives_the_ramp_back() {
    let (h, w) = (32i64, 96i64);
    let img = ramp(h, w);
    for grid in GRIDS {
        for s in 0..4 {
            let f = 1i64 << s;
            let level = grid.downsample(&img, h / f, w / f).unwrap();
            let up = grid.upsample(&level, h, w).unwrap();
            assert_eq!(up.size(), vec![1, 1, h, w]);
            let inner = |t: &Tensor| t.narrow(2, f, h - 2 * f).narrow(3, f, w - 2 * f);
            let err = (inner(&up) - inner(&img)).abs().max().double_value(&[]);
            assert!(err < 1e-9, "{grid:?} level {s}: {err}");
        }
    }
    // The stride grid keeps the samples: level pixel m is full-resolution pixel f m.
    let level = PyramidGrid::Stride.downsample(&img, 4, 12).unwrap();
    assert!((level.double_value(&[0, 0, 2, 5]) - (0.7 * 40.0 + 0.3 * 16.0)).abs() < 1e-9);
}

#[test]
fn bad_levels_are_shape_errors() {
    let img = ramp(32, 96);
    let k = Tensor::eye(3, (Kind::Float, Device::Cpu)).unsqueeze(0);
    for grid in GRIDS {
        assert!(grid.downsample(&img, 32, 96).unwrap().equal(&img));
        // 32 / 8 = 4 but 96 / 16 = 6; 96 / 7 is not an integer.
        for (h_s, w_s) in [(4, 16), (4, 7), (0, 12)] {
            assert!(matches!(
                grid.downsample(&img, h_s, w_s),
                Err(WarpError::Shape {
                    arg: "(h_s, w_s)",
                    ..
                })
            ));
            assert!(grid.intrinsics(&k, 32, 96, h_s, w_s).is_err());
        }
        assert!(matches!(
            grid.downsample(&img.view([32, 96]), 4, 12),
            Err(WarpError::Shape { arg: "x", .. })
        ));
        assert!(matches!(
            grid.intrinsics(&k.view([3, 3]), 32, 96, 4, 12),
            Err(WarpError::Shape { arg: "k", .. })
        ));
        assert!(grid.upsample(&img.narrow(3, 0, 95), 32, 96).is_err());
    }
}
