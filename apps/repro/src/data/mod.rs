//! The training data pipeline: snippets of `L` frames from any KITTI odometry-layout tree (the embedded
//! world of `repro synth`, real KITTI, a foggy KITTI copy made by `repro fog`), resized to the training
//! size with the intrinsics scaled to match, augmented, and batched by background workers.
//!
//! * [`Dataset::open`] indexes sequences (`ROOT/sequences/XX/image_N/*.png`, `calib.txt`, optional
//!   `ROOT/poses/XX.txt`, optional `depth/`), checking what can be checked up front: a missing folder,
//!   a sequence with fewer frames than a snippet needs, a pose file whose line count differs from the
//!   image count (each error names the file or folder).
//! * A snippet starting at frame `s` holds frames `s, s + stride, .., s + (L - 1) stride`; starts are
//!   `0, step, 2 step, ..` while the snippet fits, so a sequence of `N` frames gives
//!   `floor((N - 1 - (L - 1) stride) / step) + 1` snippets.
//! * Resizing: bilinear (triangle filter, centre-aligned) from the file's `W0 x H0` to `W x H`;
//!   intrinsics `fx *= W / W0`, `cx = (cx + 1/2) W / W0 - 1/2` and the same for `fy, cy` with
//!   `H / H0` (`fogvo_warp::Intrinsics::resized`; DESIGN.md's plain `cx *= W / W0` is half a pixel
//!   off for a centre-aligned resize, docs/METHOD.md item 14).
//! * Augmentation ([`Augment`]): one colour jitter (brightness, contrast, saturation, hue) for every
//!   frame of a snippet, and a horizontal flip of the whole snippet (`u' = W - 1 - u`) with
//!   `cx' = W - 1 - cx`. A flip mirrors the world through the camera's y-z plane, `S = diag(-1, 1, 1)`:
//!   every pose `T = [R | t]` becomes `S T S` (rotation about y and z negated, about x kept; `t_x`
//!   negated), which is what GT poses in a [`Snippet`] get; a pose network trained on flipped snippets
//!   learns exactly these mirrored motions.
//! * Stereo ([`DatasetConfig::stereo`]): each frame's right image from `image_3` (the same name, the
//!   same resize and the left camera's intrinsics) and the rig's baseline from `calib.txt`,
//!   `b = (P2[0,3] - P3[0,3]) / P3[0,0]` metres (the right camera at `+b` along the left camera's x).
//!   A flipped stereo snippet mirrors both images and swaps them (monodepth's rule): the mirror of the
//!   right image is the left view of the mirrored rig, whose right camera is again at `+b`. Its GT poses
//!   stay the mirrored left camera's (`S P S`; the rigid rig's relative rotations are the same, the
//!   relative translations differ by `(R - I) b`, they feed only the log's diagnostics); its GT depth
//!   (the left camera's, which is now the right view) is dropped.
//! * [`Loader`]: batches `(B, L, 3, H, W)` plus `K (B, 3, 3)` made by worker threads through a bounded
//!   queue, delivered in a deterministic order for a seed (epoch `e` is a ChaCha8 permutation seeded by
//!   `(seed, e)`; augmentation of position `p` is seeded by `(seed, e, p)`), whatever the worker count.

// The pipeline is the library API of the trainer (issue 7) and of `repro dataset`; some accessors are
// exercised only by the tests until every caller uses them.
#![allow(dead_code)]

mod augment;
mod command;
mod loader;

#[cfg(test)]
mod tests;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use fogvo_warp::Intrinsics;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{Kind, Tensor};

pub use augment::{Augment, ColourJitter};
pub use command::{DatasetArgs, run};
#[allow(unused_imports)] // re-exported for the trainer
pub use loader::{Batch, EpochIter, Loader, LoaderConfig};

use crate::kitti::calib::OdometryCalib;
use crate::kitti::layout::list_frames;
use crate::kitti::text::read_poses;

/// KITTI 16-bit depth PNG scale: metres = value / 256.
const DEPTH_SCALE: f32 = 256.0;

/// Errors of the data pipeline; each names the file or folder concerned.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A folder the layout requires is missing.
    #[error("{path}: no such folder ({what})")]
    MissingDir { path: PathBuf, what: &'static str },
    /// A frame file is missing.
    #[error("{path}: missing frame")]
    MissingFrame { path: PathBuf },
    /// An image could not be decoded.
    #[error("{path}: cannot decode image: {source}")]
    Image {
        path: PathBuf,
        source: image::ImageError,
    },
    /// A frame's size differs from the sequence's first frame.
    #[error("{path}: image is {got_w}x{got_h}, the sequence's first frame is {want_w}x{want_h}")]
    ImageSize {
        path: PathBuf,
        got_w: u32,
        got_h: u32,
        want_w: u32,
        want_h: u32,
    },
    /// A depth PNG is not 16-bit single channel.
    #[error("{path}: expected a KITTI 16-bit depth PNG, got {got}")]
    DepthFormat { path: PathBuf, got: String },
    /// A sequence has fewer frames than one snippet needs.
    #[error(
        "{dir}: {frames} frames, fewer than a snippet of {len} frames with stride {stride} needs ({needed})"
    )]
    TooFewFrames {
        dir: PathBuf,
        frames: usize,
        len: usize,
        stride: usize,
        needed: usize,
    },
    /// The pose file's line count differs from the number of images.
    #[error("{file}: {poses} poses but {images} images in {dir}")]
    PoseCount {
        file: PathBuf,
        poses: usize,
        images: usize,
        dir: PathBuf,
    },
    /// A KITTI reader failed (its message names the file and line).
    #[error("{0:#}")]
    Reader(anyhow::Error),
    /// An invalid configuration value.
    #[error("invalid data config: {0}")]
    Config(String),
    /// An index beyond the dataset.
    #[error("snippet index {index} out of range ({len} snippets)")]
    Index { index: usize, len: usize },
    /// A tensor operation failed.
    #[error("tensor: {0}")]
    Tensor(#[from] tch::TchError),
}

/// Result of the data pipeline.
pub type Result<T> = std::result::Result<T, DataError>;

/// Which camera's frames to read: `image_N` with `P_N` from `calib.txt`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum CameraId {
    /// Left grayscale (`image_0`, P0); repeated to three channels.
    Gray0,
    /// Right grayscale (`image_1`, P1).
    Gray1,
    /// Left colour (`image_2`, P2): the paper's and DESIGN.md's camera.
    Left,
    /// Right colour (`image_3`, P3).
    Right,
}

impl CameraId {
    /// KITTI camera number 0..3.
    pub fn index(self) -> usize {
        match self {
            CameraId::Gray0 => 0,
            CameraId::Gray1 => 1,
            CameraId::Left => 2,
            CameraId::Right => 3,
        }
    }
}

/// Dataset settings.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetConfig {
    /// Sequence names under `ROOT/sequences` (default: the training split 00-08).
    pub sequences: Vec<String>,
    /// Frames per snippet `L` (>= 1; 3 by default, 5 for the ATE-5 protocol).
    pub snippet_len: usize,
    /// Frame stride inside a snippet (>= 1).
    pub stride: usize,
    /// Step between consecutive snippet starts (>= 1).
    pub step: usize,
    /// Camera.
    pub camera: CameraId,
    /// Image folder name overriding `image_N` (e.g. `image_2_clear` of the synthetic world); the
    /// intrinsics still come from `P_N`.
    pub image_dir: Option<String>,
    /// Training size `(height, width)` in pixels.
    pub size: (usize, usize),
    /// Augmentation; `None` for evaluation.
    pub augment: Option<Augment>,
    /// Seed of the augmentation draws of [`Dataset::get_augmented`].
    pub seed: u64,
    /// Keep decoded, resized frames in memory (u8, `3 H W` bytes each).
    pub cache: bool,
    /// Also load `sequences/XX/depth/*.png` (KITTI 16-bit) when present.
    pub load_depth: bool,
    /// Also load each frame's right image (`image_3`, see the module docs) and the baseline.
    pub stereo: bool,
}

impl Default for DatasetConfig {
    /// Train split 00-08, L = 3, stride 1, step 1, left colour camera, 128x416, default augmentation,
    /// seed 0, cache on, no depth.
    fn default() -> Self {
        Self {
            sequences: train_sequences(),
            snippet_len: 3,
            stride: 1,
            step: 1,
            camera: CameraId::Left,
            image_dir: None,
            size: (128, 416),
            augment: Some(Augment::default()),
            seed: 0,
            cache: true,
            load_depth: false,
            stereo: false,
        }
    }
}

/// KITTI odometry training split: sequences 00-08.
pub fn train_sequences() -> Vec<String> {
    (0..=8).map(|i| format!("{i:02}")).collect()
}

/// KITTI odometry test split: sequences 09 and 10.
pub fn test_sequences() -> Vec<String> {
    vec!["09".into(), "10".into()]
}

/// One indexed sequence.
#[derive(Debug, Clone)]
struct Sequence {
    name: String,
    dir: PathBuf,
    images: Vec<PathBuf>,
    depth: Option<Vec<PathBuf>>,
    poses: Option<Vec<[f64; 12]>>,
    /// The right images (`image_3`) and the stereo baseline in metres, with `stereo`.
    right: Option<(Vec<PathBuf>, f64)>,
    /// Intrinsics at the training size.
    k: Intrinsics,
    /// Native image size (width, height).
    native: (u32, u32),
}

/// A snippet ready for a network.
#[derive(Debug)]
pub struct Snippet {
    /// Frames (L, 3, H, W), RGB in [0, 1], CPU `f32`.
    pub frames: Tensor,
    /// Intrinsics of the frames (pixels of H x W; mirrored when flipped).
    pub intrinsics: Intrinsics,
    /// Ground-truth camera-to-world poses (row-major 3x4) of the frames, when the tree has
    /// `poses/XX.txt` (`S P S` when flipped).
    pub poses: Option<Vec<[f64; 12]>>,
    /// Ground-truth depth (L, 1, H, W) in metres (0 = none), nearest-neighbour resized, when asked for
    /// and present.
    pub depth: Option<Tensor>,
    /// Sequence name.
    pub sequence: String,
    /// Frame numbers within the sequence.
    pub frame_indices: Vec<usize>,
    /// Whether the snippet was flipped horizontally.
    pub flipped: bool,
    /// The right images (L, 3, H, W) with [`DatasetConfig::stereo`] (swapped with the left ones when
    /// flipped, see the module docs; a flipped stereo snippet has no `depth`).
    pub right_frames: Option<Tensor>,
    /// The stereo baseline in metres (right camera at `+b` along x), with `stereo`.
    pub baseline: Option<f64>,
}

/// A decoded, resized frame: planar RGB u8, `3 x H x W`.
type Frame = Arc<Vec<u8>>;

/// Snippets over a KITTI odometry-layout tree.
#[derive(Debug)]
pub struct Dataset {
    root: PathBuf,
    cfg: DatasetConfig,
    seqs: Vec<Sequence>,
    /// (sequence, first frame) of each snippet.
    snippets: Vec<(usize, usize)>,
    /// Decoded frames by (sequence, frame, right image).
    cache: Mutex<HashMap<(usize, usize, bool), Frame>>,
}

/// The 12 numbers of a 4x4 pose's top 3 rows.
fn pose12(m: &nalgebra::Matrix4<f64>) -> [f64; 12] {
    let mut out = [0.0; 12];
    for r in 0..3 {
        for c in 0..4 {
            out[r * 4 + c] = m[(r, c)];
        }
    }
    out
}

/// Mirrors a camera-to-world 3x4 pose through the camera's y-z plane: `S P S`, `S = diag(-1, 1, 1, 1)`.
pub fn mirror_pose(p: &[f64; 12]) -> [f64; 12] {
    let mut out = *p;
    for r in 0..3 {
        for c in 0..4 {
            let s = if r == 0 { -1.0 } else { 1.0 } * if c == 0 { -1.0 } else { 1.0 };
            out[r * 4 + c] = p[r * 4 + c] * s;
        }
    }
    out
}

/// Whether a listed name is a finished frame (not a hidden temporary file of an atomic write).
fn is_frame_name(stem: &str) -> bool {
    !stem.starts_with('.')
}

impl Dataset {
    /// Indexes `cfg.sequences` under `root` (see the module docs for the checks).
    pub fn open(root: &Path, cfg: &DatasetConfig) -> Result<Self> {
        if cfg.snippet_len == 0 || cfg.stride == 0 || cfg.step == 0 {
            return Err(DataError::Config(format!(
                "snippet_len ({}), stride ({}) and step ({}) must be >= 1",
                cfg.snippet_len, cfg.stride, cfg.step
            )));
        }
        if cfg.size.0 == 0 || cfg.size.1 == 0 {
            return Err(DataError::Config(format!(
                "size {:?} must be positive",
                cfg.size
            )));
        }
        if cfg.sequences.is_empty() {
            return Err(DataError::Config("no sequences".into()));
        }
        let cam = cfg.camera.index();
        let span = (cfg.snippet_len - 1) * cfg.stride + 1;
        let mut seqs = Vec::new();
        let mut snippets = Vec::new();
        for name in &cfg.sequences {
            let dir = root.join("sequences").join(name);
            if !dir.is_dir() {
                return Err(DataError::MissingDir {
                    path: dir,
                    what: "sequence",
                });
            }
            let img_dir = dir.join(
                cfg.image_dir
                    .clone()
                    .unwrap_or_else(|| format!("image_{cam}")),
            );
            if !img_dir.is_dir() {
                return Err(DataError::MissingDir {
                    path: img_dir,
                    what: "image folder of the chosen camera",
                });
            }
            let ids: Vec<String> = list_frames(&img_dir)
                .map_err(DataError::Reader)?
                .into_iter()
                .filter(|s| is_frame_name(s))
                .collect();
            if ids.len() < span {
                return Err(DataError::TooFewFrames {
                    dir: img_dir,
                    frames: ids.len(),
                    len: cfg.snippet_len,
                    stride: cfg.stride,
                    needed: span,
                });
            }
            let images: Vec<PathBuf> = ids
                .iter()
                .map(|id| img_dir.join(format!("{id}.png")))
                .collect();
            let calib_path = dir.join("calib.txt");
            let calib = OdometryCalib::read(&calib_path).map_err(DataError::Reader)?;
            let k_native = calib
                .intrinsics(cam)
                .map_err(|e| DataError::Reader(e.context(format!("{}", calib_path.display()))))?;
            let native =
                image::image_dimensions(&images[0]).map_err(|source| DataError::Image {
                    path: images[0].clone(),
                    source,
                })?;
            let k = k_native
                .resized(native.0 as usize, native.1 as usize, cfg.size.1, cfg.size.0)
                .map_err(|e| DataError::Config(format!("{}: {e}", images[0].display())))?;
            let pose_file = root.join("poses").join(format!("{name}.txt"));
            let poses = if pose_file.is_file() {
                let p = read_poses(&pose_file).map_err(DataError::Reader)?;
                if p.len() != images.len() {
                    return Err(DataError::PoseCount {
                        file: pose_file,
                        poses: p.len(),
                        images: images.len(),
                        dir: img_dir,
                    });
                }
                Some(p.iter().map(pose12).collect())
            } else {
                None
            };
            let depth_dir = dir.join("depth");
            let depth = (cfg.load_depth && depth_dir.is_dir()).then(|| {
                ids.iter()
                    .map(|id| depth_dir.join(format!("{id}.png")))
                    .collect()
            });
            let right = if cfg.stereo {
                Some(stereo_images(&dir, &ids, &calib, &calib_path)?)
            } else {
                None
            };
            let si = seqs.len();
            let mut first = 0;
            while first + span <= images.len() {
                snippets.push((si, first));
                first += cfg.step;
            }
            seqs.push(Sequence {
                name: name.clone(),
                dir,
                images,
                depth,
                poses,
                right,
                k,
                native,
            });
        }
        Ok(Self {
            root: root.to_path_buf(),
            cfg: cfg.clone(),
            seqs,
            snippets,
            cache: Mutex::new(HashMap::new()),
        })
    }

    /// Number of snippets.
    pub fn len(&self) -> usize {
        self.snippets.len()
    }

    /// Whether there is no snippet (never true for an opened dataset).
    pub fn is_empty(&self) -> bool {
        self.snippets.is_empty()
    }

    /// The settings.
    pub fn config(&self) -> &DatasetConfig {
        &self.cfg
    }

    /// The tree's root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Intrinsics at the training size of sequence `name`.
    pub fn intrinsics(&self, name: &str) -> Option<Intrinsics> {
        self.seqs.iter().find(|s| s.name == name).map(|s| s.k)
    }

    /// (sequence name, frame numbers) of snippet `i`.
    pub fn snippet_frames(&self, i: usize) -> Result<(&str, Vec<usize>)> {
        let &(s, first) = self.snippets.get(i).ok_or(DataError::Index {
            index: i,
            len: self.len(),
        })?;
        Ok((
            &self.seqs[s].name,
            (0..self.cfg.snippet_len)
                .map(|j| first + j * self.cfg.stride)
                .collect(),
        ))
    }

    /// Decoded, resized frame `f` of sequence `s` (planar u8; its right image with `right`), from the
    /// cache when enabled.
    fn frame(&self, s: usize, f: usize, right: bool) -> Result<Frame> {
        if self.cfg.cache {
            if let Some(fr) = self
                .cache
                .lock()
                .ok()
                .and_then(|c| c.get(&(s, f, right)).cloned())
            {
                return Ok(fr);
            }
        }
        let seq = &self.seqs[s];
        let path = match (&seq.right, right) {
            (Some((r, _)), true) => &r[f],
            _ => &seq.images[f],
        };
        let img = open_frame(path)?;
        if (img.width(), img.height()) != seq.native {
            return Err(DataError::ImageSize {
                path: path.clone(),
                got_w: img.width(),
                got_h: img.height(),
                want_w: seq.native.0,
                want_h: seq.native.1,
            });
        }
        let rgb = img.to_rgb8(); // gray is repeated to three channels
        let (h, w) = self.cfg.size;
        let rgb = if (rgb.width() as usize, rgb.height() as usize) == (w, h) {
            rgb
        } else {
            image::imageops::resize(
                &rgb,
                w as u32,
                h as u32,
                image::imageops::FilterType::Triangle,
            )
        };
        let raw = rgb.as_raw();
        let n = w * h;
        let mut planar = vec![0u8; 3 * n];
        for i in 0..n {
            for c in 0..3 {
                planar[c * n + i] = raw[3 * i + c];
            }
        }
        let fr = Arc::new(planar);
        if self.cfg.cache {
            if let Ok(mut c) = self.cache.lock() {
                c.insert((s, f, right), fr.clone());
            }
        }
        Ok(fr)
    }

    /// Depth of frame `f` of sequence `s` at the training size (nearest neighbour), metres.
    fn depth(&self, s: usize, f: usize) -> Result<Option<Vec<f32>>> {
        let Some(paths) = &self.seqs[s].depth else {
            return Ok(None);
        };
        let path = &paths[f];
        let img = open_frame(path)?;
        let image::DynamicImage::ImageLuma16(d) = img else {
            return Err(DataError::DepthFormat {
                path: path.clone(),
                got: format!("{:?}", img.color()),
            });
        };
        let (h, w) = self.cfg.size;
        let (w0, h0) = (d.width() as usize, d.height() as usize);
        let mut out = vec![0.0f32; w * h];
        for v in 0..h {
            let sv = ((2 * v + 1) * h0 / (2 * h)).min(h0 - 1);
            for u in 0..w {
                let su = ((2 * u + 1) * w0 / (2 * w)).min(w0 - 1);
                out[v * w + u] = f32::from(d.get_pixel(su as u32, sv as u32)[0]) / DEPTH_SCALE;
            }
        }
        Ok(Some(out))
    }

    /// Snippet `i` without augmentation.
    pub fn get(&self, i: usize) -> Result<Snippet> {
        self.build(i, None)
    }

    /// Snippet `i` with the configured augmentation drawn from `ChaCha8(draw)` (no augmentation when
    /// the config has none). The same `draw` always gives the same snippet.
    pub fn get_augmented(&self, i: usize, draw: u64) -> Result<Snippet> {
        match &self.cfg.augment {
            Some(a) => {
                let mut rng = ChaCha8Rng::seed_from_u64(draw);
                let flip = rng.gen_bool(a.flip_prob.clamp(0.0, 1.0));
                let jitter = a.draw_jitter(&mut rng);
                self.build(i, Some((flip, jitter)))
            }
            None => self.build(i, None),
        }
    }

    fn build(&self, i: usize, aug: Option<(bool, Option<ColourJitter>)>) -> Result<Snippet> {
        let &(s, first) = self.snippets.get(i).ok_or(DataError::Index {
            index: i,
            len: self.len(),
        })?;
        let seq = &self.seqs[s];
        let (h, w) = self.cfg.size;
        let l = self.cfg.snippet_len;
        let idx: Vec<usize> = (0..l).map(|j| first + j * self.cfg.stride).collect();
        let (flip, jitter) = aug.unwrap_or((false, None));
        let n = w * h;
        // One camera's frames of the snippet, jittered and flipped as configured.
        let images = |right: bool| -> Result<Tensor> {
            let mut data = vec![0.0f32; l * 3 * n];
            for (j, &f) in idx.iter().enumerate() {
                let fr = self.frame(s, f, right)?;
                let out = &mut data[j * 3 * n..(j + 1) * 3 * n];
                for (o, &b) in out.iter_mut().zip(fr.iter()) {
                    *o = f32::from(b) * (1.0 / 255.0);
                }
                if let Some(jt) = &jitter {
                    jt.apply(out, n);
                }
                if flip {
                    augment::flip_planar(out, w, h, 3);
                }
            }
            Ok(Tensor::from_slice(&data)
                .view([l as i64, 3, h as i64, w as i64])
                .to_kind(Kind::Float))
        };
        let mut frames = images(false)?;
        let mut right_frames = None;
        if seq.right.is_some() {
            let r = images(true)?;
            // Mirrored, the right image is the left view of the mirrored rig (module docs).
            if flip {
                right_frames = Some(frames);
                frames = r;
            } else {
                right_frames = Some(r);
            }
        }
        let mut depth_data = Vec::new();
        let mut any_depth = false;
        for &f in &idx {
            if let Some(mut d) = self.depth(s, f)? {
                if flip {
                    augment::flip_planar(&mut d, w, h, 1);
                }
                depth_data.extend_from_slice(&d);
                any_depth = true;
            }
        }
        // The GT depth is the left camera's: after a stereo flip it belongs to the new right view.
        let any_depth = any_depth && !(flip && seq.right.is_some());
        let depth = any_depth
            .then(|| Tensor::from_slice(&depth_data).view([l as i64, 1, h as i64, w as i64]));
        let poses = seq.poses.as_ref().map(|p| {
            idx.iter()
                .map(|&f| if flip { mirror_pose(&p[f]) } else { p[f] })
                .collect::<Vec<_>>()
        });
        let intrinsics = if flip { seq.k.mirrored(w) } else { seq.k };
        Ok(Snippet {
            frames,
            intrinsics,
            poses,
            depth,
            sequence: seq.name.clone(),
            frame_indices: idx,
            flipped: flip,
            right_frames,
            baseline: seq.right.as_ref().map(|(_, b)| *b),
        })
    }

    /// The folder of sequence `name` (for messages).
    pub fn sequence_dir(&self, name: &str) -> Option<&Path> {
        self.seqs
            .iter()
            .find(|s| s.name == name)
            .map(|s| s.dir.as_path())
    }
}

/// The right images of a sequence (`image_3/<id>.png` for each left frame id, each checked) and the
/// rig's baseline `(P2[0,3] - P3[0,3]) / P3[0,0]` from its `calib.txt` (positive: right of the left).
fn stereo_images(
    dir: &Path,
    ids: &[String],
    calib: &OdometryCalib,
    calib_path: &Path,
) -> Result<(Vec<PathBuf>, f64)> {
    let right_dir = dir.join("image_3");
    if !right_dir.is_dir() {
        return Err(DataError::MissingDir {
            path: right_dir,
            what: "right camera's image folder ([data] stereo = true)",
        });
    }
    let images: Vec<PathBuf> = ids
        .iter()
        .map(|id| right_dir.join(format!("{id}.png")))
        .collect();
    if let Some(missing) = images.iter().find(|p| !p.is_file()) {
        return Err(DataError::MissingFrame {
            path: missing.clone(),
        });
    }
    let projection = |cam: usize| {
        calib
            .projection(cam)
            .map_err(|e| DataError::Reader(e.context(format!("{}", calib_path.display()))))
    };
    let (p2, p3) = (projection(2)?, projection(3)?);
    let baseline = (p2[(0, 3)] - p3[(0, 3)]) / p3[(0, 0)];
    if !(baseline.is_finite() && baseline > 0.0) {
        return Err(DataError::Config(format!(
            "{}: stereo baseline (P2[0,3] - P3[0,3]) / P3[0,0] = {baseline}, expected > 0",
            calib_path.display()
        )));
    }
    Ok((images, baseline))
}

/// Opens one frame file: [`DataError::MissingFrame`] if it is absent, [`DataError::Image`] if it does not decode.
fn open_frame(path: &Path) -> Result<image::DynamicImage> {
    if !path.is_file() {
        return Err(DataError::MissingFrame {
            path: path.to_path_buf(),
        });
    }
    image::open(path).map_err(|source| DataError::Image {
        path: path.to_path_buf(),
        source,
    })
}
