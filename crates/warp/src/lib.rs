//! fogvo-warp: differentiable view synthesis for self-supervised monocular depth and visual
//! odometry, on tch tensors (any device, batched), with an f64 nalgebra twin ([`cpu`]).
//!
//! * [`se3`]: 6-vector poses `[wx, wy, wz, tx, ty, tz]` (axis-angle Rodrigues with a
//!   differentiable small-angle branch) to 4x4 transforms and back, inverse, composition,
//!   SfMLearner's Euler form.
//! * [`Intrinsics`]: `K` from a KITTI `P`, pyramid scaling, horizontal flip, tensors.
//! * [`backproject`], [`project`], [`pixel_to_grid`] and [`reconstruct`], the view
//!   reconstruction of the paper's Eq. 1: `p_src ~ K T_src_tgt D_tgt(p_tgt) K^-1 p_tgt`, bilinear
//!   sampling with border padding and `align_corners = true`.
//! * [`rigid_flow`], [`flow_warp`] and [`end_point_error`]: the optical flow that Eq. 1 induces,
//!   view synthesis along any flow field (GeoNet's rigid and full flows), and the flow metric.
//! * [`PyramidGrid`]: the pixel grid of a multi-scale pyramid (area-centred or stride-sampled) with
//!   its image downsampling, level intrinsics and upsampling, so that a level's images, `K` and a
//!   network's coarse depth agree.
//! * [`disp_to_depth`]: `depth = 1 / (1/max + (1/min - 1/max) s)`.
//! * [`mean_normalised_depth`]: the same with the inverse depth divided by its mean over each image
//!   or over the batch ([`MeanOver`]), `depth = c mean(x) / x` (after Wang et al. 2018), so a loss
//!   cannot move the global depth scale.
//!
//! Conventions: NCHW, depth in metres, integer pixel centres (`u = 0..W-1`), `T_src_tgt` maps
//! target-frame points to the source frame.
//!
//! ```
//! use fogvo_warp::{Intrinsics, reconstruct, se3};
//! use tch::{Device, Kind, Tensor};
//!
//! let k = Intrinsics::new(200.0, 200.0, 31.5, 15.5);
//! let src = Tensor::rand([1, 3, 32, 64], (Kind::Float, Device::Cpu));
//! let depth = Tensor::full([1, 1, 32, 64], 10.0, (Kind::Float, Device::Cpu));
//! let pose = Tensor::from_slice(&[0.0f32, 0.01, 0.0, 0.0, 0.0, 0.5]).view([1, 6]);
//! let t_src_tgt = se3::pose_vec_to_matrix(&pose)?;
//! let rec = reconstruct(&src, &depth, &t_src_tgt, &k.to_tensor(1, Device::Cpu))?;
//! assert_eq!(rec.warped.size(), vec![1, 3, 32, 64]);
//! # Ok::<(), fogvo_warp::WarpError>(())
//! ```
#![deny(missing_docs)]

mod camera;
pub mod cpu;
mod depth;
mod error;
mod flow;
mod intrinsics;
mod pyramid;
mod reconstruct;
pub mod se3;

pub use camera::{
    MIN_PROJECTED_DEPTH, Projection, backproject, pixel_grid, pixel_to_grid, project,
};
pub use depth::{
    MAX_DEPTH, MIN_DEPTH, MeanOver, Window, depth_to_disp, disp_to_depth, mean_normalised_depth,
};
pub use error::{Result, WarpError};
pub use flow::{end_point_error, flow_warp, rigid_flow};
pub use intrinsics::{Intrinsics, resize_intrinsics, resized_centre};
pub use pyramid::PyramidGrid;
pub use reconstruct::{
    GRID_SAMPLE_BILINEAR, GRID_SAMPLE_BORDER, INSIDE_TOLERANCE_PX, Reconstruction, reconstruct,
};

#[cfg(test)]
mod tests;
