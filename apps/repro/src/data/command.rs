//! `repro dataset`: index a KITTI-layout tree with the training pipeline, read every batch of one epoch
//! through the background loader, and report the snippet count and the loader's throughput.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};

use super::{Augment, CameraId, Dataset, DatasetConfig, Loader, LoaderConfig};
use crate::synth::ImageSize;

/// `repro dataset`: check a data tree and measure the loader.
#[derive(clap::Args, Debug, Clone)]
pub struct DatasetArgs {
    /// Tree root (holding `sequences/` and `poses/`).
    #[arg(long)]
    pub data: PathBuf,
    /// Comma-separated sequence names (default: 00-08).
    #[arg(long, value_delimiter = ',')]
    pub sequences: Option<Vec<String>>,
    /// Frames per snippet.
    #[arg(long, default_value_t = 3)]
    pub length: usize,
    /// Frame stride inside a snippet.
    #[arg(long, default_value_t = 1)]
    pub stride: usize,
    /// Camera: 0, 1 (gray), 2 (left colour), 3 (right colour).
    #[arg(long, default_value_t = 2)]
    pub camera: usize,
    /// Training size HEIGHTxWIDTH.
    #[arg(long, default_value = "128x416")]
    pub size: ImageSize,
    /// Snippets per batch.
    #[arg(long, default_value_t = 4)]
    pub batch: usize,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    /// Epochs to read (the second one comes from the in-memory cache).
    #[arg(long, default_value_t = 1)]
    pub epochs: u64,
    /// No augmentation.
    #[arg(long)]
    pub no_augment: bool,
}

/// Entry point of `repro dataset`.
pub fn run(args: &DatasetArgs) -> Result<()> {
    let camera = match args.camera {
        0 => CameraId::Gray0,
        1 => CameraId::Gray1,
        2 => CameraId::Left,
        3 => CameraId::Right,
        c => anyhow::bail!("--camera must be 0..3, got {c}"),
    };
    let cfg = DatasetConfig {
        sequences: args
            .sequences
            .clone()
            .unwrap_or_else(super::train_sequences),
        snippet_len: args.length,
        stride: args.stride,
        camera,
        size: (args.size.height, args.size.width),
        augment: (!args.no_augment).then(Augment::default),
        ..DatasetConfig::default()
    };
    let ds = Arc::new(
        Dataset::open(&args.data, &cfg)
            .with_context(|| format!("opening {}", args.data.display()))?,
    );
    println!(
        "{}: {} snippets of {} frames (stride {}) at {}",
        args.data.display(),
        ds.len(),
        args.length,
        args.stride,
        args.size
    );
    let loader = Loader::new(
        ds.clone(),
        LoaderConfig {
            batch: args.batch,
            workers: args.workers,
            ..LoaderConfig::default()
        },
    )?;
    for epoch in 0..args.epochs {
        let start = std::time::Instant::now();
        let mut snippets = 0usize;
        for b in loader.epoch(epoch) {
            let b = b?;
            snippets += b.indices.len();
        }
        let secs = start.elapsed().as_secs_f64();
        println!(
            "epoch {epoch}: {} batches, {snippets} snippets in {secs:.2} s ({:.1} snippets/s, {} workers)",
            loader.batches_per_epoch(),
            snippets as f64 / secs.max(1e-9),
            args.workers
        );
    }
    Ok(())
}
