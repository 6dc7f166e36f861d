//! The trainer's batch source: the data pipeline of `crate::data` (dataset + background loader)
//! addressed by training step, so that a resumed run sees exactly the batches an uninterrupted one
//! would.
//!
//! Step `k` is batch `k mod n` of epoch `k div n` (`n` full batches per epoch; the last, shorter batch of
//! an epoch is dropped so every step has `data.batch_size` snippets). The loader's order and
//! augmentation are functions of `(seed, epoch, position)`, independent of the worker count.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};

use super::config::TrainConfig;
use super::cycle::Batch;
use crate::data::{Augment, CameraId, Dataset, DatasetConfig, EpochIter, Loader, LoaderConfig};

/// Batches waiting in the loader's queue at most.
const QUEUE: usize = 4;

/// The camera and image-folder override of a `data.camera` folder name.
pub(crate) fn camera(name: &str) -> (CameraId, Option<String>) {
    match name {
        "image_0" => (CameraId::Gray0, None),
        "image_1" => (CameraId::Gray1, None),
        "image_2" => (CameraId::Left, None),
        "image_3" => (CameraId::Right, None),
        other => (CameraId::Left, Some(other.to_string())),
    }
}

/// Training snippets of a config, batch by step.
pub struct SnippetDataset {
    loader: Loader,
    describe: String,
}

impl SnippetDataset {
    /// Indexes the training sequences of `cfg` under `root`.
    pub fn open(cfg: &TrainConfig, root: &Path) -> Result<Self> {
        let d = &cfg.data;
        let (cam, image_dir) = camera(&d.camera);
        let dc = DatasetConfig {
            sequences: d.train_sequences.clone(),
            snippet_len: d.snippet_length,
            stride: d.frame_stride,
            step: 1,
            camera: cam,
            image_dir,
            size: (d.height, d.width),
            augment: d.augment.then(Augment::default),
            seed: cfg.run.seed,
            cache: d.cache,
            load_depth: false,
            stereo: d.stereo,
        };
        let dataset = Dataset::open(root, &dc)
            .with_context(|| format!("training data under {}", root.display()))?;
        let n = dataset.len();
        if n < d.batch_size {
            bail!(
                "{} training snippets under {}, fewer than one batch of {}",
                n,
                root.display(),
                d.batch_size
            );
        }
        let lc = LoaderConfig {
            batch: d.batch_size,
            shuffle: true,
            seed: cfg.run.seed,
            workers: d.workers.max(1),
            queue: QUEUE,
            drop_last: true,
        };
        let loader = Loader::new(Arc::new(dataset), lc)?;
        let describe = format!(
            "{n} snippets of {} frames from sequences {} under {}",
            d.snippet_length,
            d.train_sequences.join(","),
            root.display()
        );
        Ok(Self { loader, describe })
    }

    /// Full batches per epoch.
    pub fn steps_per_epoch(&self) -> u64 {
        self.loader.batches_per_epoch() as u64
    }

    fn position(&self, step: u64) -> (u64, usize) {
        let n = self.steps_per_epoch().max(1);
        (step / n, (step % n) as usize)
    }

    /// The batch of step `step`, built on the calling thread.
    #[cfg(test)]
    pub fn batch(&mut self, step: u64) -> Result<Batch> {
        let (epoch, b) = self.position(step);
        let batch = self.loader.batch(epoch, b)?;
        Ok(Batch {
            frames: batch.frames,
            k: batch.k,
            gt_poses: batch.poses,
            right_frames: batch.right_frames,
            baselines: batch.baselines,
        })
    }

    /// How many snippets of step `step`'s batch were flipped.
    #[cfg(test)]
    pub fn flipped_in(&mut self, step: u64) -> usize {
        let (epoch, b) = self.position(step);
        let batch = self.loader.batch(epoch, b).unwrap();
        batch.flipped.iter().filter(|&&f| f).count()
    }

    /// What the data is, for the log.
    pub fn describe(&self) -> String {
        self.describe.clone()
    }
}

/// Batches of consecutive steps made in the background by the loader's workers.
pub struct Prefetcher {
    dataset: SnippetDataset,
    current: Option<(u64, usize, EpochIter)>,
}

impl Prefetcher {
    /// Starts at step `start` (the end is implied by the caller).
    pub fn start(dataset: SnippetDataset, _start: u64, _end: u64) -> Self {
        Self {
            dataset,
            current: None,
        }
    }

    /// The batch of `step`; consecutive steps stream from one epoch iterator.
    pub fn next(&mut self, step: u64) -> Result<Batch> {
        let (epoch, b) = self.dataset.position(step);
        let reuse = matches!(&self.current, Some((e, next, _)) if *e == epoch && *next == b);
        if !reuse {
            self.current = Some((epoch, b, self.dataset.loader.epoch_from(epoch, b)));
        }
        let (_, next, iter) = self.current.as_mut().context("loader state")?;
        *next += 1;
        let batch = iter.next().context("the data loader ended early")??;
        Ok(Batch {
            frames: batch.frames,
            k: batch.k,
            gt_poses: batch.poses,
            right_frames: batch.right_frames,
            baselines: batch.baselines,
        })
    }
}

/// Data root from an optional override and the config.
pub fn data_root(cfg: &TrainConfig, over: Option<&Path>) -> PathBuf {
    over.map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(&cfg.data.root))
}
