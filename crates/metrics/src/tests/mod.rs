//! Unit tests of fogvo-metrics: known answers (kitti-odom-eval reference values, SfMLearner snippet files),
//! invariants (proptest), parity with numpy, and error cases that must name the file and line.

mod align;
#[cfg(feature = "cli")]
mod cli;
mod common;
mod depth;
mod fuzz;
mod odometry;
mod poses;
mod snippets;
