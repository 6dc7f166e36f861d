use nalgebra::{Matrix4, Point3};
use proptest::prelude::*;
use tch::{Device, Kind, Tensor};

use super::{mat3_tensor, mat4_tensor, max_abs_diff, t64, values};
use crate::{Intrinsics, backproject, cpu, pixel_to_grid, project};

const K: Intrinsics = Intrinsics::new(120.0, 110.0, 15.5, 11.5);
const H: i64 = 24;
const W: i64 = 32;

fn k_tensor() -> Tensor {
    mat3_tensor(&K.matrix())
}

fn k_inv_tensor() -> Tensor {
    mat3_tensor(&K.inverse_matrix())
}

#[test]
fn backproject_then_project_with_identity_returns_the_pixel_grid() {
    let depth = Tensor::rand([1, 1, H, W], (Kind::Double, Device::Cpu)) * 50.0 + 0.5;
    let (k, k_inv) = (k_tensor(), k_inv_tensor());
    let pts = backproject(&depth, &k_inv).unwrap();
    assert_eq!(pts.size(), vec![1, 3, H * W]);
    // The z row is the depth itself.
    assert!(max_abs_diff(&values(&pts.narrow(1, 2, 1)), &values(&depth)) < 1e-12);
    let proj = project(&pts, &k, &mat4_tensor(&[Matrix4::identity()])).unwrap();
    let grid = crate::pixel_grid(H, W, &depth).unwrap();
    assert!(
        max_abs_diff(
            &values(&proj.pixels),
            &values(&grid.narrow(0, 0, 2).unsqueeze(0))
        ) < 1e-9
    );
    assert!(max_abs_diff(&values(&proj.z), &values(&depth)) < 1e-12);
    // Pixel (u=3, v=2) is at index 2*W + 3.
    let g = values(&grid);
    let i = usize::try_from(2 * W + 3).unwrap();
    let n = usize::try_from(H * W).unwrap();
    assert_eq!((g[i], g[n + i], g[2 * n + i]), (3.0, 2.0, 1.0));
}

#[test]
fn grid_maps_pixel_centres_to_align_corners_coordinates() {
    let pixels = Tensor::from_slice(&[0.0, 31.0, 15.5, 0.0, 23.0, 11.5])
        .view([1, 2, 3])
        .repeat([1, 1, H * W / 3 + 1])
        .narrow(2, 0, H * W);
    let grid = pixel_to_grid(&pixels, H, W).unwrap();
    assert_eq!(grid.size(), vec![1, H, W, 2]);
    let g = values(&grid.view([-1, 2]).narrow(0, 0, 3));
    assert!(
        max_abs_diff(&g, &[-1.0, -1.0, 1.0, 1.0, 0.0, 0.0]) < 1e-15,
        "{g:?}"
    );
}

/// A pure translation along the optical axis over a fronto-parallel plane at depth `z`:
/// `u_src = cx + (u - cx) z / (z + tz)`, `v_src = cy + (v - cy) z / (z + tz)`.
#[test]
fn forward_translation_over_a_plane_follows_the_closed_form() {
    for (z, tz) in [(10.0, 1.0), (10.0, -2.5), (3.0, 0.4)] {
        let depth = Tensor::full([1, 1, H, W], z, (Kind::Double, Device::Cpu));
        let mut t = Matrix4::identity();
        t[(2, 3)] = tz;
        let pts = backproject(&depth, &k_inv_tensor()).unwrap();
        let proj = project(&pts, &k_tensor(), &mat4_tensor(&[t])).unwrap();
        let px = values(&proj.pixels);
        let n = usize::try_from(H * W).unwrap();
        for v in 0..H {
            for u in 0..W {
                let i = usize::try_from(v * W + u).unwrap();
                let (uf, vf) = (
                    f64::from(u32::try_from(u).unwrap()),
                    f64::from(u32::try_from(v).unwrap()),
                );
                let eu = K.cx + (uf - K.cx) * z / (z + tz);
                let ev = K.cy + (vf - K.cy) * z / (z + tz);
                assert!((px[i] - eu).abs() < 1e-10 && (px[n + i] - ev).abs() < 1e-10);
            }
        }
        assert!(
            values(&proj.z)
                .iter()
                .all(|&d| (d - (z + tz)).abs() < 1e-12)
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    /// The tensor backproject/project equals the nalgebra twin at random pixels, depths and poses.
    #[test]
    fn tensor_projection_equals_nalgebra(
        pose in prop::array::uniform6(-0.3f64..0.3),
        d in prop::collection::vec(0.5f64..80.0, 12),
    ) {
        let depth = t64(&d, &[1, 1, 3, 4]);
        let t = cpu::pose_vec_to_matrix(&pose);
        let pts = backproject(&depth, &k_inv_tensor()).unwrap();
        let proj = project(&pts, &k_tensor(), &mat4_tensor(&[t])).unwrap();
        let (px, z, p3) = (values(&proj.pixels), values(&proj.z), values(&pts));
        for (i, &di) in d.iter().enumerate() {
            let (u, v) = (f64::from(u32::try_from(i % 4).unwrap()), f64::from(u32::try_from(i / 4).unwrap()));
            let p = cpu::backproject_point(u, v, di, &K);
            prop_assert!((p.coords - nalgebra::Vector3::new(p3[i], p3[12 + i], p3[24 + i])).abs().max() < 1e-10);
            let q = t.transform_point(&Point3::from(p.coords));
            let (pix, zq) = cpu::project_point(&q, &K);
            prop_assert!((zq - z[i]).abs() < 1e-10);
            if zq > crate::MIN_PROJECTED_DEPTH {
                prop_assert!((pix.x - px[i]).abs() < 1e-8 && (pix.y - px[12 + i]).abs() < 1e-8);
            }
        }
    }
}
