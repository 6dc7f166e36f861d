//! Batches made by background worker threads through a bounded queue, in a deterministic order.
//!
//! Epoch `e` visits the snippets in the order `order(e)`: a ChaCha8 permutation seeded by `(seed, e)`
//! when shuffling, else `0..N`. Batch `b` holds positions `b B .. (b + 1) B` of that order (the last one
//! shorter unless `drop_last`); the snippet at position `p` is augmented with the draw `(seed, e, p)`.
//! Workers take batch numbers from a shared counter and send finished batches through a
//! `sync_channel(queue)`; the iterator hands them out in batch order, so the result does not depend on
//! the number of workers or on timing. Dropping the iterator stops the workers.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, sync_channel};
use std::thread::JoinHandle;

use fogvo_warp::Intrinsics;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use tch::{Device, Tensor};

use super::{DataError, Dataset, Result};

/// A batch of snippets.
#[derive(Debug)]
pub struct Batch {
    /// Frames (B, L, 3, H, W), RGB in [0, 1], CPU `f32`.
    pub frames: Tensor,
    /// Intrinsics (B, 3, 3), pixels of H x W.
    pub k: Tensor,
    /// The same intrinsics as structs.
    pub intrinsics: Vec<Intrinsics>,
    /// Ground-truth camera-to-world poses (B, L, 4, 4) `f64`, when every snippet has them.
    pub poses: Option<Tensor>,
    /// Ground-truth depth (B, L, 1, H, W) metres, when loaded.
    pub depth: Option<Tensor>,
    /// Snippet indices into the dataset.
    pub indices: Vec<usize>,
    /// Whether each snippet was flipped.
    pub flipped: Vec<bool>,
    /// Right images (B, L, 3, H, W) of a stereo dataset.
    pub right_frames: Option<Tensor>,
    /// Stereo baselines (B,) metres `f32` of a stereo dataset.
    pub baselines: Option<Tensor>,
}

/// Loader settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LoaderConfig {
    /// Snippets per batch `B` (>= 1).
    pub batch: usize,
    /// Shuffle each epoch.
    pub shuffle: bool,
    /// Seed of the order and the augmentation.
    pub seed: u64,
    /// Worker threads (>= 1).
    pub workers: usize,
    /// Finished batches waiting in the queue at most (>= 1).
    pub queue: usize,
    /// Drop the last, shorter batch of an epoch.
    pub drop_last: bool,
}

impl Default for LoaderConfig {
    /// Batch 4, shuffled, seed 0, 2 workers, queue 4, keep the last batch.
    fn default() -> Self {
        Self {
            batch: 4,
            shuffle: true,
            seed: 0,
            workers: 2,
            queue: 4,
            drop_last: false,
        }
    }
}

/// SplitMix64 of a pair: independent streams for `(seed, epoch)` and `(seed, epoch, position)`.
fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The batch source over a [`Dataset`].
#[derive(Debug, Clone)]
pub struct Loader {
    dataset: Arc<Dataset>,
    cfg: LoaderConfig,
}

impl Loader {
    /// A loader; errors on a zero batch, worker or queue count.
    pub fn new(dataset: Arc<Dataset>, cfg: LoaderConfig) -> Result<Self> {
        if cfg.batch == 0 || cfg.workers == 0 || cfg.queue == 0 {
            return Err(DataError::Config(format!(
                "batch ({}), workers ({}) and queue ({}) must be >= 1",
                cfg.batch, cfg.workers, cfg.queue
            )));
        }
        Ok(Self { dataset, cfg })
    }

    /// The dataset.
    pub fn dataset(&self) -> &Arc<Dataset> {
        &self.dataset
    }

    /// Batches per epoch.
    pub fn batches_per_epoch(&self) -> usize {
        let n = self.dataset.len();
        if self.cfg.drop_last {
            n / self.cfg.batch
        } else {
            n.div_ceil(self.cfg.batch)
        }
    }

    /// The snippet order of epoch `epoch`.
    pub fn order(&self, epoch: u64) -> Vec<usize> {
        let mut idx: Vec<usize> = (0..self.dataset.len()).collect();
        if self.cfg.shuffle {
            idx.shuffle(&mut ChaCha8Rng::seed_from_u64(mix(self.cfg.seed, epoch)));
        }
        idx
    }

    /// Builds batch `b` of epoch `epoch` on the calling thread (what the workers do).
    pub fn batch(&self, epoch: u64, b: usize) -> Result<Batch> {
        make_batch(&self.dataset, &self.order(epoch), &self.cfg, epoch, b)
    }

    /// The batches of epoch `epoch`, made in the background.
    pub fn epoch(&self, epoch: u64) -> EpochIter {
        self.epoch_from(epoch, 0)
    }

    /// The batches of epoch `epoch` from batch `first` on (to resume in the middle of an epoch).
    pub fn epoch_from(&self, epoch: u64, first: usize) -> EpochIter {
        let total = self.batches_per_epoch();
        let order = Arc::new(self.order(epoch));
        let next = Arc::new(AtomicUsize::new(first));
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = sync_channel(self.cfg.queue);
        let handles = (0..self.cfg.workers.min(total.saturating_sub(first)).max(1))
            .map(|_| {
                let (ds, order, next, stop, tx, cfg) = (
                    self.dataset.clone(),
                    order.clone(),
                    next.clone(),
                    stop.clone(),
                    tx.clone(),
                    self.cfg,
                );
                std::thread::spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        let b = next.fetch_add(1, Ordering::Relaxed);
                        if b >= total {
                            break;
                        }
                        let res = make_batch(&ds, &order, &cfg, epoch, b);
                        if tx.send((b, res)).is_err() {
                            break;
                        }
                    }
                })
            })
            .collect();
        EpochIter {
            rx: Some(rx),
            pending: BTreeMap::new(),
            next: first,
            total,
            stop,
            handles,
        }
    }
}

fn make_batch(
    ds: &Dataset,
    order: &[usize],
    cfg: &LoaderConfig,
    epoch: u64,
    b: usize,
) -> Result<Batch> {
    let start = b * cfg.batch;
    let end = (start + cfg.batch).min(order.len());
    if start >= end {
        return Err(DataError::Index {
            index: start,
            len: order.len(),
        });
    }
    let mut frames = Vec::with_capacity(end - start);
    let mut intrinsics = Vec::new();
    let mut poses = Vec::new();
    let mut depth = Vec::new();
    let mut flipped = Vec::new();
    let mut right = Vec::new();
    let mut baselines = Vec::new();
    for (p, &i) in order.iter().enumerate().take(end).skip(start) {
        let s = ds.get_augmented(i, mix(mix(cfg.seed, epoch), p as u64))?;
        frames.push(s.frames);
        intrinsics.push(s.intrinsics);
        flipped.push(s.flipped);
        if let Some(ps) = s.poses {
            let flat: Vec<f64> = ps
                .iter()
                .flat_map(|m| m.iter().copied().chain([0.0, 0.0, 0.0, 1.0]))
                .collect();
            poses.push(Tensor::from_slice(&flat).view([ps.len() as i64, 4, 4]));
        }
        if let Some(d) = s.depth {
            depth.push(d);
        }
        if let (Some(r), Some(b)) = (s.right_frames, s.baseline) {
            right.push(r);
            baselines.push(b as f32);
        }
    }
    let n = frames.len();
    let k = Tensor::stack(
        &intrinsics
            .iter()
            .map(|k| k.to_tensor(1, Device::Cpu))
            .collect::<Vec<_>>(),
        0,
    )
    .squeeze_dim(1);
    Ok(Batch {
        frames: Tensor::stack(&frames, 0),
        k,
        intrinsics,
        poses: (poses.len() == n).then(|| Tensor::stack(&poses, 0)),
        depth: (depth.len() == n).then(|| Tensor::stack(&depth, 0)),
        indices: order[start..end].to_vec(),
        flipped,
        right_frames: (right.len() == n).then(|| Tensor::stack(&right, 0)),
        baselines: (baselines.len() == n).then(|| Tensor::from_slice(&baselines)),
    })
}

/// The batches of one epoch, in order (see the module docs).
pub struct EpochIter {
    rx: Option<Receiver<(usize, Result<Batch>)>>,
    pending: BTreeMap<usize, Result<Batch>>,
    next: usize,
    total: usize,
    stop: Arc<AtomicBool>,
    handles: Vec<JoinHandle<()>>,
}

impl Iterator for EpochIter {
    type Item = Result<Batch>;

    fn next(&mut self) -> Option<Result<Batch>> {
        if self.next >= self.total {
            return None;
        }
        loop {
            if let Some(r) = self.pending.remove(&self.next) {
                self.next += 1;
                return Some(r);
            }
            match self.rx.as_ref().map(Receiver::recv) {
                Some(Ok((b, r))) => {
                    self.pending.insert(b, r);
                }
                _ => {
                    // Every worker ended without sending this batch (a worker panicked).
                    self.next = self.total;
                    return Some(Err(DataError::Config("data workers stopped early".into())));
                }
            }
        }
    }
}

impl Drop for EpochIter {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Dropping the receiver makes a worker blocked on a full queue return from `send` and exit.
        drop(self.rx.take());
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}
