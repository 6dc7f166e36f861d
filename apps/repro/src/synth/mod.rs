//! `repro synth`: the embedded synthetic foggy driving world, written in the KITTI odometry layout.
//!
//! A procedural street scene ([`scene`]) is ray cast on the CPU ([`render`], 2x2 supersampling, exact
//! z-depth) along a random drive ([`path`], camera 1.65 m above the road, 0.5-1.5 m per frame, rounded
//! turns). Each frame gets a seeded illumination change (global gain plus a smooth local field) and fog
//! from `fogvo-haze` (the Foggy Cityscapes pipeline at `--beta`). Output, per sequence `XX`:
//!
//! ```text
//! OUT/manifest.json                         generator settings, intrinsics, fog, per-sequence lengths
//! OUT/poses/XX.txt                          camera-to-world 3x4 per frame (KITTI), frame 0 = identity
//! OUT/sequences/XX/calib.txt                P0..P3 (stereo baseline 0.54 m) and Tr
//! OUT/sequences/XX/times.txt                10 Hz timestamps
//! OUT/sequences/XX/image_2/NNNNNN.png       foggy left image (the training input)
//! OUT/sequences/XX/image_2_clear/NNNNNN.png the clear image J with the same illumination (I = J t + A (1 - t))
//! OUT/sequences/XX/depth/NNNNNN.png         z-depth, KITTI 16-bit PNG (value / 256 = metres, 0 = sky)
//! OUT/sequences/XX/image_3/NNNNNN.png       optional foggy right image (--right)
//! ```
//!
//! Deterministic for a seed (each sequence draws from its own ChaCha8 stream); resumable (a frame whose
//! files exist is skipped; every file is written under a temporary name and renamed).

pub mod geom;
pub mod noise;
pub mod path;
pub mod render;
pub mod scene;
mod writer;

#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use path::{CAMERA_HEIGHT, CameraPath};
pub use render::Camera;
pub use scene::Scene;

/// Stereo baseline of the KITTI colour cameras (m), used for P1/P3 and `image_3`.
pub const STEREO_BASELINE: f64 = 0.54;
/// Frame period (s): KITTI's 10 Hz.
pub const FRAME_PERIOD: f64 = 0.1;
/// Depth given to sky pixels for fog synthesis (m): far enough that `t = exp(-beta l)` is ~0.
pub const SKY_FOG_DEPTH: f32 = scene::FAR_DEPTH;
/// Name of the manifest file at the output root.
pub const MANIFEST: &str = "manifest.json";

/// Image size `HEIGHTxWIDTH` in pixels, e.g. `128x416`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageSize {
    /// Rows (px).
    pub height: usize,
    /// Columns (px).
    pub width: usize,
}

impl FromStr for ImageSize {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (h, w) = s
            .split_once(['x', 'X'])
            .ok_or_else(|| format!("size `{s}` is not HEIGHTxWIDTH (e.g. 128x416)"))?;
        let height: usize = h
            .trim()
            .parse()
            .map_err(|_| format!("size `{s}`: bad height `{h}`"))?;
        let width: usize = w
            .trim()
            .parse()
            .map_err(|_| format!("size `{s}`: bad width `{w}`"))?;
        if height < 8 || width < 8 {
            return Err(format!(
                "size `{s}`: height and width must be at least 8 px"
            ));
        }
        Ok(Self { height, width })
    }
}

impl std::fmt::Display for ImageSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.height, self.width)
    }
}

/// `repro synth`: render the embedded synthetic foggy world in the KITTI odometry layout.
#[derive(clap::Args, Debug, Clone)]
pub struct SynthArgs {
    /// Output root (created if missing; an existing world with the same settings is resumed).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of sequences, named 00, 01, ... (11 gives KITTI's 00-08 train / 09-10 test split).
    #[arg(long, default_value_t = 11)]
    pub sequences: usize,
    /// Frames per sequence.
    #[arg(long, default_value_t = 300)]
    pub frames: usize,
    /// Image size HEIGHTxWIDTH.
    #[arg(long, default_value = "128x416")]
    pub size: ImageSize,
    /// Fog attenuation coefficient beta (1/m); 0 gives clear images in image_2.
    #[arg(long, default_value_t = 0.02)]
    pub beta: f64,
    /// Seed of everything (scene, path, illumination).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also render the right camera (`image_3`, 0.54 m to the right).
    #[arg(long)]
    pub right: bool,
    /// Turn off the per-frame illumination changes.
    #[arg(long)]
    pub no_illumination: bool,
    /// Also write a sample picture (clear | foggy | depth of frame 0 of sequence 00) to this PNG.
    #[arg(long)]
    pub sample: Option<PathBuf>,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Everything that determines the rendered world (what the manifest records and a resume must match).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldConfig {
    /// Number of sequences.
    pub sequences: usize,
    /// Frames per sequence.
    pub frames: usize,
    /// Image size.
    pub size: ImageSize,
    /// Fog attenuation (1/m).
    pub beta: f64,
    /// Seed.
    pub seed: u64,
    /// Right camera rendered.
    pub right: bool,
    /// Illumination changes applied.
    pub illumination: bool,
}

impl From<&SynthArgs> for WorldConfig {
    fn from(a: &SynthArgs) -> Self {
        Self {
            sequences: a.sequences,
            frames: a.frames,
            size: a.size,
            beta: a.beta,
            seed: a.seed,
            right: a.right,
            illumination: !a.no_illumination,
        }
    }
}

/// Per-sequence summary in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceInfo {
    /// Sequence name (`00`, `01`, ...).
    pub name: String,
    /// Frames written.
    pub frames: usize,
    /// Distance driven (m).
    pub length_m: f64,
    /// Smallest and largest frame-to-frame camera displacement (m).
    pub step_min_m: f64,
    /// See `step_min_m`.
    pub step_max_m: f64,
    /// Primitives in the scene.
    pub primitives: usize,
}

/// `manifest.json`: how the world was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `fogvo repro synth`.
    pub generator: String,
    /// Version of the generator.
    pub version: String,
    /// Settings.
    pub config: WorldConfig,
    /// Left-camera intrinsics at the output size (px): fx, fy, cx, cy.
    pub intrinsics: [f64; 4],
    /// Stereo baseline (m).
    pub baseline_m: f64,
    /// Camera height above the road (m).
    pub camera_height_m: f64,
    /// Fog description.
    pub fog: String,
    /// Illumination change description.
    pub illumination: String,
    /// Depth PNG encoding.
    pub depth_format: String,
    /// Sequences.
    pub sequences: Vec<SequenceInfo>,
}

/// The scene and path of sequence `seq` of a world with seed `seed`.
pub fn build_sequence(seed: u64, seq: usize, frames: usize) -> (Scene, CameraPath) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(seq as u64);
    let path = CameraPath::generate(frames, &mut rng);
    let scene = Scene::generate(&path.visited, &mut rng);
    (scene, path)
}

/// Sequence name for index `i`: two digits, like KITTI.
pub fn sequence_name(i: usize) -> String {
    format!("{i:02}")
}

/// Renders the whole world into `out` (the library form of `repro synth`).
pub fn generate_world(cfg: &WorldConfig, out: &Path, progress: bool) -> Result<Manifest> {
    if cfg.sequences == 0 || cfg.frames < 2 {
        bail!(
            "synth: need at least 1 sequence and 2 frames (got {} and {})",
            cfg.sequences,
            cfg.frames
        );
    }
    if !(cfg.beta >= 0.0 && cfg.beta.is_finite()) {
        bail!("synth: --beta must be finite and >= 0 (got {})", cfg.beta);
    }
    let manifest_path = out.join(MANIFEST);
    if manifest_path.exists() {
        let text = std::fs::read_to_string(&manifest_path)
            .with_context(|| format!("reading {}", manifest_path.display()))?;
        let old: Manifest = serde_json::from_str(&text)
            .with_context(|| format!("parsing {}", manifest_path.display()))?;
        if old.config != *cfg {
            bail!(
                "{} was made with different settings ({:?}); choose another --out or delete it",
                manifest_path.display(),
                old.config
            );
        }
    }
    let cam = Camera::kitti_scaled(cfg.size.width, cfg.size.height);
    let seqs: Vec<(Scene, CameraPath)> = (0..cfg.sequences)
        .into_par_iter()
        .map(|s| build_sequence(cfg.seed, s, cfg.frames))
        .collect();
    for (s, (_, path)) in seqs.iter().enumerate() {
        writer::write_sequence_files(out, &sequence_name(s), &cam, path, cfg.right)?;
    }
    let jobs: Vec<(usize, usize)> = (0..cfg.sequences)
        .flat_map(|s| (0..cfg.frames).map(move |k| (s, k)))
        .collect();
    let bar = if progress {
        let b = ProgressBar::new(jobs.len() as u64);
        b.set_style(
            ProgressStyle::with_template("synth {bar:40} {pos}/{len} frames {per_sec} eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    } else {
        ProgressBar::hidden()
    };
    jobs.par_iter().try_for_each(|&(s, k)| -> Result<()> {
        let (scene, path) = &seqs[s];
        writer::write_frame(out, &sequence_name(s), scene, path, &cam, cfg, s, k)?;
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();

    let sequences = seqs
        .iter()
        .enumerate()
        .map(|(s, (scene, path))| {
            let steps: Vec<f64> = (1..path.frames())
                .map(|k| f64::from((path.pose(k).pos - path.pose(k - 1).pos).norm()))
                .collect();
            SequenceInfo {
                name: sequence_name(s),
                frames: path.frames(),
                length_m: steps.iter().sum(),
                step_min_m: steps.iter().copied().fold(f64::INFINITY, f64::min),
                step_max_m: steps.iter().copied().fold(0.0, f64::max),
                primitives: scene.prims.len(),
            }
        })
        .collect();
    let manifest = Manifest {
        generator: "fogvo repro synth".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        config: cfg.clone(),
        intrinsics: [cam.fx, cam.fy, cam.cx, cam.cy],
        baseline_m: STEREO_BASELINE,
        camera_height_m: f64::from(CAMERA_HEIGHT),
        fog: writer::fog_description(cfg.beta),
        illumination: if cfg.illumination {
            writer::ILLUMINATION_DESCRIPTION.into()
        } else {
            "none".into()
        },
        depth_format:
            "KITTI 16-bit PNG: metres = value / 256, 0 = no depth (sky or beyond 255.99 m)".into(),
        sequences,
    };
    let text = serde_json::to_string_pretty(&manifest)?;
    writer::write_atomic(&manifest_path, text.as_bytes())?;
    Ok(manifest)
}

/// glibc `mallopt` parameters (`malloc.h`).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
mod malloc_tuning {
    use std::os::raw::c_int;

    const M_TRIM_THRESHOLD: c_int = -1;
    const M_MMAP_THRESHOLD: c_int = -3;
    /// Blocks up to this size come from the heap, not from a fresh `mmap` (glibc's maximum, 32 MiB).
    const MMAP_THRESHOLD_BYTES: c_int = 32 << 20;
    /// Free memory kept at the top of the heap instead of being returned to the kernel (256 MiB).
    const TRIM_THRESHOLD_BYTES: c_int = 256 << 20;

    unsafe extern "C" {
        fn mallopt(param: c_int, value: c_int) -> c_int;
    }

    /// Every frame allocates and frees a few image-sized buffers (0.1-1 MB: render output, fog planes,
    /// PNG bytes). With glibc's defaults many of them are `mmap`ed and unmapped, or trimmed, each time,
    /// so every frame pays page faults and zeroing for fresh pages (about 8 % of the CPU time of
    /// `repro synth`); keeping them in the heap lets the allocator reuse the same pages.
    pub fn keep_frame_buffers_in_heap() {
        // SAFETY: `mallopt` only changes allocator tuning parameters; it is called before the
        // rendering threads start and takes no pointers.
        unsafe {
            mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES);
            mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES);
        }
    }
}

/// Entry point of `repro synth`.
pub fn run(args: &SynthArgs) -> Result<()> {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    malloc_tuning::keep_frame_buffers_in_heap();
    let cfg = WorldConfig::from(args);
    let start = std::time::Instant::now();
    let manifest = generate_world(&cfg, &args.out, !args.quiet)?;
    let secs = start.elapsed().as_secs_f64();
    let frames = cfg.sequences * cfg.frames;
    println!(
        "synth: {} sequences x {} frames at {} in {:.1} s ({:.1} frames/s) -> {}",
        cfg.sequences,
        cfg.frames,
        cfg.size,
        secs,
        frames as f64 / secs.max(1e-9),
        args.out.display()
    );
    for s in &manifest.sequences {
        println!(
            "  {}: {:.0} m, steps {:.2}..{:.2} m/frame, {} primitives",
            s.name, s.length_m, s.step_min_m, s.step_max_m, s.primitives
        );
    }
    if let Some(sample) = &args.sample {
        writer::write_sample(&args.out, sample, cfg.size)?;
        println!("sample: {}", sample.display());
    }
    Ok(())
}
