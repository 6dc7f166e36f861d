//! The workspace's one integration test binary: cross-crate properties, one module per crate pairing.

mod losses;
mod metrics;
mod nets;
mod warp;
