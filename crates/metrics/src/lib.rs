//! `fogvo-metrics`: the standard KITTI depth and odometry metrics, with no libtorch.
//!
//! * [`depth`]: AbsRel, SqRel, RMSE, RMSE log and the `delta < 1.25^k` accuracies of monodepth2/SfMLearner,
//!   with the Garg and Eigen crops, per-image median scaling and KITTI 16-bit depth PNG I/O.
//! * [`poses`]: pose files: KITTI (12 numbers, or 13 with a leading frame index), TUM
//!   (`t tx ty tz qx qy qz qw`) and `times.txt`; every parse error names the file, line and column.
//! * [`align`]: Umeyama SE(3) / Sim(3) alignment and the least-squares scale.
//! * [`odometry`]: full-trajectory metrics with kitti-odom-eval's definitions and alignments
//!   (`scale`, `scale_7dof`, `7dof`, `6dof`): t_err (%), r_err (deg/100 m), ATE (m), RPE (m, deg).
//! * [`snippets`]: SfMLearner ground-truth pose snippets of any length and the snippet ATE.
//! * `cli` (feature `cli`, off by default): the `eval-traj`, `snippets`, `eval-snippets` and `eval-depth` subcommands shared by
//!   the `fogvo-eval` binary and `repro`.
//!
//! Everything is `f64` on the CPU (nalgebra); no function panics on bad input, every error is a
//! [`MetricsError`] that names the offending file, line or argument.
#![deny(missing_docs)]

pub mod align;
pub mod depth;
mod error;
mod fsutil;
pub mod odometry;
pub mod poses;
pub mod snippets;

#[cfg(feature = "cli")]
pub mod cli;

pub use error::{MetricsError, Result};

#[cfg(test)]
mod tests;
