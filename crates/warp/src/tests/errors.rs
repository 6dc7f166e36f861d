//! Wrong shapes and kinds give typed errors that name the argument, never a panic.

use tch::{Device, Kind, Tensor};

use crate::cpu::{self, Image};
use crate::{Intrinsics, WarpError, backproject, pixel_to_grid, project, reconstruct, se3};

fn z(shape: &[i64]) -> Tensor {
    Tensor::zeros(shape, (Kind::Float, Device::Cpu))
}

fn shape_arg(r: crate::Result<Tensor>) -> &'static str {
    match r {
        Err(WarpError::Shape { arg, .. }) => arg,
        other => panic!("expected a shape error, got {other:?}"),
    }
}

#[test]
fn se3_functions_reject_wrong_shapes() {
    assert_eq!(shape_arg(se3::pose_vec_to_matrix(&z(&[2, 5]))), "pose");
    assert_eq!(shape_arg(se3::pose_vec_to_matrix(&z(&[6]))), "pose");
    assert_eq!(shape_arg(se3::axis_angle_to_matrix(&z(&[2, 4]))), "w");
    assert_eq!(shape_arg(se3::rotation_to_axis_angle(&z(&[2, 4, 4]))), "r");
    assert_eq!(shape_arg(se3::matrix_to_pose_vec(&z(&[2, 3, 4]))), "t");
    assert_eq!(shape_arg(se3::invert(&z(&[4, 4]))), "t");
    assert_eq!(
        shape_arg(se3::compose(&z(&[2, 4, 4]), &z(&[3, 4, 4]))),
        "t_b_c"
    );
    assert_eq!(shape_arg(se3::euler_zyx_to_matrix(&z(&[1, 6]))), "angles");
    assert_eq!(
        shape_arg(se3::sfmlearner_pose_vec_to_matrix(&z(&[1, 3]))),
        "pose"
    );
    let ints = Tensor::zeros([1, 6], (Kind::Int64, Device::Cpu));
    assert!(matches!(
        se3::pose_vec_to_matrix(&ints),
        Err(WarpError::Kind {
            arg: "pose",
            kind: Kind::Int64
        })
    ));
}

#[test]
fn camera_functions_reject_wrong_shapes() {
    assert_eq!(
        shape_arg(backproject(&z(&[2, 2, 4, 5]), &z(&[2, 3, 3]))),
        "depth"
    );
    assert_eq!(
        shape_arg(backproject(&z(&[2, 1, 4, 5]), &z(&[1, 3, 3]))),
        "k_inv"
    );
    let p = |r: crate::Result<crate::Projection>| match r {
        Err(WarpError::Shape { arg, .. }) => arg,
        other => panic!("expected a shape error, got {other:?}"),
    };
    assert_eq!(
        p(project(&z(&[2, 4, 7]), &z(&[2, 3, 3]), &z(&[2, 4, 4]))),
        "points"
    );
    assert_eq!(
        p(project(&z(&[2, 3, 7]), &z(&[2, 3, 4]), &z(&[2, 4, 4]))),
        "k"
    );
    assert_eq!(
        p(project(&z(&[2, 3, 7]), &z(&[2, 3, 3]), &z(&[1, 4, 4]))),
        "t_src_tgt"
    );
    assert_eq!(shape_arg(pixel_to_grid(&z(&[1, 2, 19]), 4, 5)), "pixels");
    assert!(matches!(
        crate::pixel_grid(0, 5, &z(&[1])),
        Err(WarpError::InvalidValue { arg: "height", .. })
    ));
    assert!(matches!(
        pixel_to_grid(&z(&[1, 2, 5]), 1, 5),
        Err(WarpError::InvalidValue { arg: "height", .. })
    ));
}

#[test]
fn reconstruct_rejects_each_wrong_argument() {
    let k = Intrinsics::new(5.0, 5.0, 2.0, 1.5).to_tensor(2, Device::Cpu);
    let (img, d, t) = (z(&[2, 3, 4, 5]), z(&[2, 1, 4, 5]), z(&[2, 4, 4]));
    let arg = |r: crate::Result<crate::Reconstruction>| match r {
        Err(WarpError::Shape { arg, expected, got }) => {
            assert!(!expected.is_empty() && !got.is_empty());
            arg
        }
        other => panic!("expected a shape error, got {other:?}"),
    };
    assert_eq!(arg(reconstruct(&z(&[3, 4, 5]), &d, &t, &k)), "src_image");
    assert_eq!(
        arg(reconstruct(&img, &z(&[2, 1, 4, 6]), &t, &k)),
        "tgt_depth"
    );
    assert_eq!(
        arg(reconstruct(&img, &z(&[1, 1, 4, 5]), &t, &k)),
        "tgt_depth"
    );
    assert_eq!(arg(reconstruct(&img, &d, &z(&[2, 3, 4]), &k)), "t_src_tgt");
    assert_eq!(arg(reconstruct(&img, &d, &t, &z(&[2, 4, 4]))), "k");
    // The message names the argument and both shapes.
    let msg = reconstruct(&img, &z(&[2, 1, 4, 6]), &t, &k)
        .unwrap_err()
        .to_string();
    assert_eq!(
        msg,
        "argument `tgt_depth`: expected shape (B=2, 1, H=4, W=5), got [2, 1, 4, 6]"
    );
    // A singular K is a libtorch error, not a panic.
    let singular = Intrinsics::new(0.0, 5.0, 2.0, 1.5).to_tensor(2, Device::Cpu);
    let r = reconstruct(&img, &d, &t, &singular);
    assert!(matches!(r, Err(WarpError::Torch(_))), "{r:?}");
    assert!(matches!(
        reconstruct(&z(&[2, 3, 1, 5]), &z(&[2, 1, 1, 5]), &t, &k),
        Err(WarpError::InvalidValue { arg: "height", .. })
    ));
}

#[test]
fn cpu_twin_rejects_bad_buffers() {
    assert!(matches!(
        Image::new(3, 4, 5, vec![0.0; 59]),
        Err(WarpError::Length {
            arg: "data",
            expected: 60,
            got: 59,
            ..
        })
    ));
    assert!(matches!(
        Image::new(0, 4, 5, vec![]),
        Err(WarpError::Length { .. })
    ));
    let src = Image::new(3, 4, 5, vec![0.0; 60]).unwrap();
    let depth = Image::new(1, 4, 4, vec![1.0; 16]).unwrap();
    let k = Intrinsics::new(5.0, 5.0, 2.0, 1.5);
    let r = cpu::reconstruct(&src, &depth, &nalgebra::Matrix4::identity(), &k);
    assert!(
        matches!(
            r,
            Err(WarpError::Shape {
                arg: "tgt_depth",
                ..
            })
        ),
        "{r:?}"
    );
}
