//! `repro synth`: the embedded synthetic foggy driving world, written in the KITTI odometry layout.
//!
//! Two trajectories (`--trajectory`):
//! - `kitti` (default): sequence NN is driven along KITTI odometry's ground-truth poses of NN ([`kitti`],
//!   embedded), at KITTI's timestamps, with that sequence's P2 intrinsics scaled to `--size`; the scene
//!   is generated around the driven path ([`town`], [`road`]: a street along the whole path, the ground
//!   following its height, facades, trees, poles and parked cars on both sides).
//! - `grid`: the earlier random drive on a Manhattan street grid ([`path`], [`scene`]).
//!
//! Both are ray cast on the CPU ([`render`], quincunx or 2x2 tent antialiasing by `--antialias`,
//! exact z-depth). Each frame gets an illumination change ([`illum`], `--illumination
//! kitti|hard|none`) and fog from `fogvo-haze` (the Foggy Cityscapes pipeline at `--beta`). Output,
//! per sequence `XX`:
//!
//! ```text
//! OUT/synth_settings.json                   the settings, written before any other file (resume check)
//! OUT/manifest.json                         generator settings, intrinsics, fog, per-sequence lengths
//! OUT/poses/XX.txt                          camera-to-world 3x4 per frame (KITTI), frame 0 = identity
//! OUT/sequences/XX/calib.txt                P0..P3 (stereo baseline 0.54 m) and Tr
//! OUT/sequences/XX/times.txt                timestamps (KITTI's for `kitti`, 10 Hz for `grid`)
//! OUT/sequences/XX/image_2/NNNNNN.png       foggy left image (the training input)
//! OUT/sequences/XX/image_2_clear/NNNNNN.png the clear image J with the same illumination (I = J t + A (1 - t))
//! OUT/sequences/XX/depth/NNNNNN.png         z-depth, KITTI 16-bit PNG (value / 256 = metres, 0 = sky)
//! OUT/sequences/XX/image_3/NNNNNN.png       optional foggy right image (--right)
//! ```
//!
//! Deterministic for a seed (each sequence draws from its own ChaCha8 stream); resumable (a frame whose
//! files exist is skipped; every file is written under a temporary name and renamed; the settings are
//! recorded first, and a rerun with other settings is refused).

pub mod geom;
pub mod illum;
pub mod kitti;
pub mod noise;
pub mod path;
pub mod render;
pub mod road;
pub mod scene;
pub mod town;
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

pub use illum::Illumination;
pub use kitti::KittiTrajectory;
pub use path::{CAMERA_HEIGHT, CamPose, CameraPath};
pub use render::Antialias;
pub use render::Camera;
pub use scene::Scene;

/// Stereo baseline of the KITTI colour cameras (m), used for P1/P3 and `image_3`.
pub const STEREO_BASELINE: f64 = 0.54;
/// Frame period (s) of the grid world: KITTI's 10 Hz.
pub const FRAME_PERIOD: f64 = 0.1;
/// Depth given to sky pixels for fog synthesis (m): far enough that `t = exp(-beta l)` is ~0.
pub const SKY_FOG_DEPTH: f32 = scene::FAR_DEPTH;
/// Name of the manifest file at the output root.
pub const MANIFEST: &str = "manifest.json";
/// Name of the settings file, written before any other output (what a resume is checked against).
pub const SETTINGS: &str = "synth_settings.json";
/// Largest image height accepted by `--size` (px).
pub const MAX_HEIGHT: usize = 2048;
/// Largest image width accepted by `--size` (px).
pub const MAX_WIDTH: usize = 4096;
/// Most sequences of the grid world (`--sequences`).
pub const MAX_GRID_SEQUENCES: usize = 100;
/// Most frames per sequence (`--frames`).
pub const MAX_FRAMES: usize = 100_000;
/// Frames per grid-world sequence when `--frames` is not given.
pub const GRID_DEFAULT_FRAMES: usize = 300;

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
        if height > MAX_HEIGHT || width > MAX_WIDTH {
            return Err(format!(
                "size `{s}`: at most {MAX_HEIGHT}x{MAX_WIDTH} (height x width) px"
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

/// Which camera path the world is rendered along.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Trajectory {
    /// KITTI odometry's ground-truth trajectories 00-10, the scene built around each.
    Kitti,
    /// The random drive on the Manhattan street grid.
    Grid,
}

/// `--sequences`: a count `N` (sequences 00 .. N-1) or a comma-separated list of names (`00,09,10`;
/// a single name is written with its leading zero, `05`, or a trailing comma, `10,`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SequenceSelection {
    /// The first `n` sequences.
    Count(usize),
    /// These sequences.
    List(Vec<usize>),
}

impl FromStr for SequenceSelection {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let t = s.trim();
        let is_list = t.contains(',') || (t.len() >= 2 && t.starts_with('0'));
        let num = |v: &str| -> std::result::Result<usize, String> {
            let v = v.trim();
            if v.is_empty() || v.len() > 7 || !v.bytes().all(|b| b.is_ascii_digit()) {
                return Err(format!("`{s}`: `{v}` is not a sequence number"));
            }
            v.parse()
                .map_err(|_| format!("`{s}`: `{v}` is not a sequence number"))
        };
        if is_list {
            let mut list = Vec::new();
            for part in t.split(',').filter(|p| !p.trim().is_empty()) {
                let n = num(part)?;
                if list.contains(&n) {
                    return Err(format!("`{s}`: sequence {n:02} listed twice"));
                }
                list.push(n);
            }
            if list.is_empty() {
                return Err(format!("`{s}`: no sequence listed"));
            }
            Ok(Self::List(list))
        } else {
            Ok(Self::Count(num(t)?))
        }
    }
}

/// `repro synth`: render the embedded synthetic foggy world in the KITTI odometry layout.
#[derive(clap::Args, Debug, Clone)]
pub struct SynthArgs {
    /// Output root (created if missing; an existing world with the same settings is resumed).
    #[arg(long)]
    pub out: PathBuf,
    /// Camera path: `kitti` (KITTI odometry's GT trajectories 00-10) or `grid` (random street-grid drive).
    #[arg(long, value_enum, default_value_t = Trajectory::Kitti)]
    pub trajectory: Trajectory,
    /// Which sequences: a count N (00 .. N-1; at most 11 for kitti, 100 for grid) or a list such as
    /// 00,09,10 (default: all 11 for kitti, 11 for grid).
    #[arg(long)]
    pub sequences: Option<SequenceSelection>,
    /// Frames per sequence: the first N frames (kitti: default all, a shorter sequence is rendered whole;
    /// grid: default 300).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Image size HEIGHTxWIDTH (at most 2048x4096).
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
    /// Illumination changes: `kitti` (slow, KITTI-sized), `hard` (strong, independent per frame), `none`.
    #[arg(long, value_enum, default_value_t = Illumination::Kitti, conflicts_with = "no_illumination")]
    pub illumination: Illumination,
    /// The same as `--illumination none`.
    #[arg(long)]
    pub no_illumination: bool,
    /// Antialiasing: `quincunx` (2 rays per pixel) or `tent` (2x2 supersampling, 4 rays per pixel; the
    /// pattern of worlds of revision 2).
    #[arg(long, value_enum, default_value_t = Antialias::Quincunx)]
    pub antialias: Antialias,
    /// Also write a sample picture (clear | foggy | depth of frame 0 of the first sequence) to this PNG.
    #[arg(long)]
    pub sample: Option<PathBuf>,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Everything that determines a rendered world (what `synth_settings.json` and the manifest record and
/// a resume must match).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthConfig {
    /// Camera path.
    pub trajectory: Trajectory,
    /// Sequence indices (names `{:02}`).
    pub sequences: Vec<usize>,
    /// The first N frames of each sequence (`None`: all of a KITTI sequence; 300 for grid).
    pub frames: Option<usize>,
    /// Image size.
    pub size: ImageSize,
    /// Fog attenuation (1/m).
    pub beta: f64,
    /// Seed.
    pub seed: u64,
    /// Right camera rendered.
    pub right: bool,
    /// Illumination changes.
    pub illumination: Illumination,
    /// How pixel colours are filtered from the rays around them.
    pub antialias: Antialias,
    /// Revision of the world generator ([`WORLD_REVISION`]): a folder rendered by another revision is
    /// refused on resume (its settings lack it or differ), so an old world is never extended or used as
    /// the current one.
    pub revision: u32,
}

/// The world generator's revision, recorded in [`SETTINGS`] and the manifest. 2: the KITTI-driven
/// world's ground follows each pass's camera line (docs/SYNTH.md, "Ground following the path's
/// height"); worlds written before have no revision. 3: the antialiasing pattern is a setting
/// (`--antialias`, quincunx by default; revision 2 rendered what `--antialias tent` renders).
pub const WORLD_REVISION: u32 = 3;

impl SynthConfig {
    /// The settings of `repro synth` arguments, with every limit checked (nothing is written yet).
    pub fn from_args(a: &SynthArgs) -> Result<Self> {
        let max_seq = match a.trajectory {
            Trajectory::Kitti => kitti::KITTI_SEQUENCES,
            Trajectory::Grid => MAX_GRID_SEQUENCES,
        };
        let sequences = match &a.sequences {
            None => (0..kitti::KITTI_SEQUENCES).collect(),
            Some(SequenceSelection::Count(n)) if *n > max_seq => bail!(
                "synth: --sequences {n}: --trajectory {} has at most {max_seq} sequences",
                match a.trajectory {
                    Trajectory::Kitti => "kitti",
                    Trajectory::Grid => "grid",
                }
            ),
            Some(SequenceSelection::Count(n)) => (0..*n).collect::<Vec<_>>(),
            Some(SequenceSelection::List(l)) => l.clone(),
        };
        let cfg = Self {
            trajectory: a.trajectory,
            sequences,
            frames: a.frames,
            size: a.size,
            beta: a.beta,
            seed: a.seed,
            right: a.right,
            illumination: if a.no_illumination {
                Illumination::None
            } else {
                a.illumination
            },
            antialias: a.antialias,
            revision: WORLD_REVISION,
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks every bound before anything is allocated or written; the message names the flag.
    pub fn validate(&self) -> Result<()> {
        let count = self.sequences.len();
        let max_seq = match self.trajectory {
            Trajectory::Kitti => kitti::KITTI_SEQUENCES,
            Trajectory::Grid => MAX_GRID_SEQUENCES,
        };
        if count == 0 {
            bail!("synth: --sequences selects no sequence");
        }
        if let Some(&bad) = self.sequences.iter().find(|&&s| s >= max_seq) {
            bail!(
                "synth: --sequences: sequence {bad:02} does not exist for --trajectory {} (00-{:02})",
                self.trajectory_name(),
                max_seq - 1
            );
        }
        if let Some(f) = self.frames {
            if f < 2 {
                bail!("synth: --frames must be at least 2 (got {f})");
            }
            if f > MAX_FRAMES {
                bail!("synth: --frames {f}: at most {MAX_FRAMES} frames per sequence");
            }
        }
        if self.size.height > MAX_HEIGHT
            || self.size.width > MAX_WIDTH
            || self.size.height < 8
            || self.size.width < 8
        {
            bail!(
                "synth: --size {}: between 8x8 and {MAX_HEIGHT}x{MAX_WIDTH} px",
                self.size
            );
        }
        if !(self.beta >= 0.0 && self.beta.is_finite()) {
            bail!("synth: --beta must be finite and >= 0 (got {})", self.beta);
        }
        Ok(())
    }

    fn trajectory_name(&self) -> &'static str {
        match self.trajectory {
            Trajectory::Kitti => "kitti",
            Trajectory::Grid => "grid",
        }
    }

    /// Frames rendered of sequence `seq`.
    pub fn frames_of(&self, seq: usize) -> usize {
        match self.trajectory {
            Trajectory::Kitti => {
                let n = kitti::FRAMES[seq.min(kitti::KITTI_SEQUENCES - 1)];
                self.frames.map_or(n, |f| f.min(n))
            }
            Trajectory::Grid => self.frames.unwrap_or(GRID_DEFAULT_FRAMES),
        }
    }
}

/// The grid world's settings (the form the crate's tests use): `sequences` 00 .. N-1 on the street
/// grid, `illumination` true = `hard`, false = `none`, [`Antialias::Tent`].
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
    /// Illumination changes applied (`hard`).
    pub illumination: bool,
}

impl From<&WorldConfig> for SynthConfig {
    fn from(w: &WorldConfig) -> Self {
        Self {
            trajectory: Trajectory::Grid,
            sequences: (0..w.sequences).collect(),
            frames: Some(w.frames),
            size: w.size,
            beta: w.beta,
            seed: w.seed,
            right: w.right,
            illumination: if w.illumination {
                Illumination::Hard
            } else {
                Illumination::None
            },
            // The tests' small grid worlds keep the tent (docs/SYNTH.md, "Speed").
            antialias: Antialias::Tent,
            revision: WORLD_REVISION,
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
    /// Left-camera intrinsics used (px): fx, fy, cx, cy.
    pub intrinsics: [f64; 4],
    /// Distance driven (m).
    pub length_m: f64,
    /// Smallest and largest frame-to-frame camera displacement (m).
    pub step_min_m: f64,
    /// See `step_min_m`.
    pub step_max_m: f64,
    /// Primitives in the scene.
    pub primitives: usize,
    /// Standard deviation of the frame-to-frame log ratio of the mean brightness of the clear
    /// (illuminated) frames, `image_2_clear` (issue 14's statistic).
    pub brightness_log_ratio_std: Option<f64>,
}

/// `manifest.json`: how the world was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `fogvo repro synth`.
    pub generator: String,
    /// Version of the generator.
    pub version: String,
    /// Settings.
    pub config: SynthConfig,
    /// Left-camera intrinsics of the first sequence at the output size (px): fx, fy, cx, cy (each
    /// sequence's own are in `sequences`).
    pub intrinsics: [f64; 4],
    /// How the intrinsics were obtained.
    pub intrinsics_note: String,
    /// What the poses are.
    pub poses_note: String,
    /// Stereo baseline (m).
    pub baseline_m: f64,
    /// Camera height above the road (m).
    pub camera_height_m: f64,
    /// Fog description.
    pub fog: String,
    /// Illumination change description.
    pub illumination: String,
    /// Antialiasing pattern description.
    #[serde(default)]
    pub antialias: String,
    /// Depth PNG encoding.
    pub depth_format: String,
    /// Sequences.
    pub sequences: Vec<SequenceInfo>,
}

/// The camera path of one sequence.
#[derive(Clone, Debug)]
pub enum Drive {
    /// A random street-grid drive.
    Grid(CameraPath),
    /// A KITTI GT trajectory.
    Kitti(KittiTrajectory),
}

impl Drive {
    /// Number of frames.
    pub fn frames(&self) -> usize {
        match self {
            Self::Grid(p) => p.frames(),
            Self::Kitti(k) => k.frames(),
        }
    }

    /// Camera pose of frame `k`.
    pub fn pose(&self, k: usize) -> CamPose {
        match self {
            Self::Grid(p) => p.pose(k),
            Self::Kitti(t) => t.pose(k),
        }
    }
}

/// One sequence ready to render: scene, path (the frames to write), camera, illumination.
pub struct SequenceWorld {
    /// Index (name `{:02}`).
    pub index: usize,
    /// The scene.
    pub scene: Scene,
    /// The frames to render.
    pub drive: Drive,
    /// Intrinsics at the output size.
    pub cam: Camera,
    /// Per-frame illumination.
    pub illum: illum::SequenceIllumination,
}

/// The scene and path of sequence `seq` of a grid world with seed `seed`.
pub fn build_sequence(seed: u64, seq: usize, frames: usize) -> (Scene, CameraPath) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(seq as u64);
    let path = CameraPath::generate(frames, &mut rng);
    let scene = Scene::generate(&path.visited, &mut rng);
    (scene, path)
}

/// The scene around KITTI sequence `seq`'s whole GT trajectory (the same whatever `frames`) and the
/// trajectory's first `frames` frames.
pub fn build_kitti_sequence(
    seed: u64,
    seq: usize,
    frames: usize,
) -> Result<(Scene, KittiTrajectory)> {
    let full = KittiTrajectory::load(seq, kitti::FRAMES[seq.min(kitti::KITTI_SEQUENCES - 1)])?;
    let cams: Vec<(geom::Vec3, geom::Vec3, geom::Vec3)> = (0..full.frames())
        .map(|k| {
            let p = full.pose(k);
            let col = |j: usize| geom::Vec3::new(p.rot[0][j], p.rot[1][j], p.rot[2][j]);
            (p.pos, col(0), col(2))
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(seq as u64);
    let scene = town::generate(&cams, &mut rng);
    let mut traj = full;
    traj.poses.truncate(frames);
    traj.times.truncate(frames);
    Ok((scene, traj))
}

/// Sequence name for index `i`: two digits, like KITTI.
pub fn sequence_name(i: usize) -> String {
    format!("{i:02}")
}

/// Builds sequence `seq` of the world `cfg`.
pub fn build_world_sequence(cfg: &SynthConfig, seq: usize) -> Result<SequenceWorld> {
    let frames = cfg.frames_of(seq);
    let (w, h) = (cfg.size.width, cfg.size.height);
    let (scene, drive, cam) = match cfg.trajectory {
        Trajectory::Grid => {
            let (scene, path) = build_sequence(cfg.seed, seq, frames);
            (scene, Drive::Grid(path), Camera::kitti_scaled(w, h))
        }
        Trajectory::Kitti => {
            let (scene, traj) = build_kitti_sequence(cfg.seed, seq, frames)?;
            (scene, Drive::Kitti(traj), Camera::kitti_sequence(seq, w, h))
        }
    };
    Ok(SequenceWorld {
        index: seq,
        scene,
        drive,
        cam,
        illum: illum::SequenceIllumination::new(cfg.illumination, cfg.seed, seq, frames),
    })
}

/// The differences between recorded and requested settings, `key: recorded vs requested`.
fn settings_diff(old: &serde_json::Value, new: &serde_json::Value) -> String {
    let mut out = Vec::new();
    if let (Some(a), Some(b)) = (old.as_object(), new.as_object()) {
        for (k, v) in b {
            let o = a.get(k).cloned().unwrap_or(serde_json::Value::Null);
            if &o != v {
                out.push(format!("{k}: {o} there, {v} requested"));
            }
        }
        for (k, v) in a {
            if !b.contains_key(k) {
                out.push(format!("{k}: {v} there, absent requested"));
            }
        }
    } else {
        out.push(format!("{old} there, {new} requested"));
    }
    out.join("; ")
}

/// Refuses an output folder that holds a world with other settings, then records `cfg` in
/// [`SETTINGS`] (before any other file is written).
fn claim_output(cfg: &SynthConfig, out: &Path) -> Result<()> {
    let want = serde_json::to_value(cfg)?;
    let settings_path = out.join(SETTINGS);
    let manifest_path = out.join(MANIFEST);
    let recorded = if settings_path.exists() {
        let text = std::fs::read_to_string(&settings_path)
            .with_context(|| format!("reading {}", settings_path.display()))?;
        Some((
            settings_path.clone(),
            serde_json::from_str::<serde_json::Value>(&text)
                .with_context(|| format!("parsing {}", settings_path.display()))?,
        ))
    } else if manifest_path.exists() {
        let text = std::fs::read_to_string(&manifest_path)
            .with_context(|| format!("reading {}", manifest_path.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("parsing {}", manifest_path.display()))?;
        Some((
            manifest_path.clone(),
            v.get("config").cloned().unwrap_or(serde_json::Value::Null),
        ))
    } else {
        None
    };
    // Revision 3 only added the antialiasing setting: a revision-2 world is what `--antialias tent`
    // renders, byte for byte, so it is read as that and can be resumed.
    let recorded = recorded.map(|(path, mut old)| {
        if let Some(o) = old.as_object_mut()
            && o.get("revision") == Some(&serde_json::json!(2))
            && !o.contains_key("antialias")
        {
            o.insert("antialias".into(), serde_json::json!("tent"));
            o.insert("revision".into(), serde_json::json!(3));
        }
        (path, old)
    });
    if let Some((path, old)) = recorded
        && old != want
    {
        bail!(
            "{} was made with different settings ({}); choose another --out or delete it",
            path.display(),
            settings_diff(&old, &want)
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    writer::write_atomic(
        &settings_path,
        serde_json::to_string_pretty(cfg)?.as_bytes(),
    )?;
    Ok(())
}

/// Removes the temporary files (`*.tmp`) a killed run left in the world's folders.
fn remove_stale_temps(out: &Path, names: &[String]) -> Result<usize> {
    let mut dirs = vec![out.to_path_buf(), out.join("poses")];
    for n in names {
        let d = out.join("sequences").join(n);
        for sub in ["image_2", "image_2_clear", "depth", "image_3"] {
            dirs.push(d.join(sub));
        }
        dirs.push(d);
    }
    let mut removed = 0;
    for d in dirs {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.extension().is_some_and(|x| x == "tmp") && p.is_file() {
                std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
                removed += 1;
            }
        }
    }
    Ok(removed)
}

/// Renders the grid world of `cfg` into `out` (see [`generate`]; the crate's tests use this form).
#[cfg_attr(not(test), allow(dead_code))]
pub fn generate_world(cfg: &WorldConfig, out: &Path, progress: bool) -> Result<Manifest> {
    if cfg.sequences == 0 || cfg.frames < 2 {
        bail!(
            "synth: need at least 1 sequence and 2 frames (got {} and {})",
            cfg.sequences,
            cfg.frames
        );
    }
    generate(&SynthConfig::from(cfg), out, progress)
}

/// Renders the whole world into `out` (the library form of `repro synth`).
pub fn generate(cfg: &SynthConfig, out: &Path, progress: bool) -> Result<Manifest> {
    cfg.validate()?;
    claim_output(cfg, out)?;
    let names: Vec<String> = cfg.sequences.iter().map(|&s| sequence_name(s)).collect();
    remove_stale_temps(out, &names)?;
    let seqs: Vec<SequenceWorld> = cfg
        .sequences
        .par_iter()
        .map(|&s| build_world_sequence(cfg, s))
        .collect::<Result<_>>()?;
    for w in &seqs {
        writer::write_sequence_files(out, &sequence_name(w.index), &w.cam, &w.drive, cfg.right)?;
    }
    let jobs: Vec<(usize, usize)> = seqs
        .iter()
        .enumerate()
        .flat_map(|(i, w)| (0..w.drive.frames()).map(move |k| (i, k)))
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
    let means: Vec<f64> = jobs
        .par_iter()
        .map(|&(i, k)| -> Result<f64> {
            let w = &seqs[i];
            let m = writer::write_frame(out, &sequence_name(w.index), w, cfg, k)?;
            bar.inc(1);
            Ok(m)
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();

    let mut offset = 0;
    let sequences = seqs
        .iter()
        .map(|w| {
            let n = w.drive.frames();
            let brightness = illum::log_brightness_ratio_std(&means[offset..offset + n]);
            offset += n;
            let steps: Vec<f64> = (1..w.drive.frames())
                .map(|k| f64::from((w.drive.pose(k).pos - w.drive.pose(k - 1).pos).norm()))
                .collect();
            SequenceInfo {
                name: sequence_name(w.index),
                frames: w.drive.frames(),
                intrinsics: [w.cam.fx, w.cam.fy, w.cam.cx, w.cam.cy],
                length_m: steps.iter().sum(),
                step_min_m: steps.iter().copied().fold(f64::INFINITY, f64::min),
                step_max_m: steps.iter().copied().fold(0.0, f64::max),
                primitives: w.scene.prims.len(),
                brightness_log_ratio_std: brightness,
            }
        })
        .collect::<Vec<_>>();
    let cam0 = seqs[0].cam;
    let manifest = Manifest {
        generator: "fogvo repro synth".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        config: cfg.clone(),
        intrinsics: [cam0.fx, cam0.fy, cam0.cx, cam0.cy],
        intrinsics_note: match cfg.trajectory {
            Trajectory::Kitti => "each sequence's KITTI odometry P2 (00-02: 718.856, 607.1928, 185.2157 at                  1241x376; 03: 721.5377, 609.5593, 172.854 at 1242x375; 04-10: 707.0912, 601.8873, 183.1104                  at 1226x370) scaled to the output size: fx' = s_x fx, fy' = s_y fy, c' = s (c + 1/2) - 1/2                  (fogvo_warp::Intrinsics::resized)"
                .into(),
            Trajectory::Grid => "KITTI P2 of sequences 00-02 (718.856, 607.1928, 185.2157 at 1241x376) scaled                  to the output size: fx' = s_x fx, fy' = s_y fy, c' = s (c + 1/2) - 1/2                  (fogvo_warp::Intrinsics::resized)"
                .into(),
        },
        poses_note: match cfg.trajectory {
            Trajectory::Kitti => "KITTI odometry ground truth (camera 0), the first lines of the official                  poses/XX.txt verbatim; the rendering camera (camera 2) is taken to coincide with camera 0                  (KITTI's camera 2 sits 0.06 m to its left); times.txt are KITTI's timestamps verbatim"
                .into(),
            Trajectory::Grid => "the random street-grid drive, P_k = inv(C_0) C_k; times k * 0.1 s".into(),
        },
        baseline_m: STEREO_BASELINE,
        camera_height_m: f64::from(CAMERA_HEIGHT),
        fog: writer::fog_description(cfg.beta),
        illumination: cfg.illumination.description(),
        antialias: cfg.antialias.description().into(),
        depth_format:
            "KITTI 16-bit PNG: metres = value / 256, 0 = no depth (sky or beyond 255.99 m)".into(),
        sequences,
    };
    let text = serde_json::to_string_pretty(&manifest)?;
    writer::write_atomic(&out.join(MANIFEST), text.as_bytes())?;
    Ok(manifest)
}

/// Entry point of `repro synth`.
pub fn run(args: &SynthArgs) -> Result<()> {
    let cfg = SynthConfig::from_args(args)?;
    let start = std::time::Instant::now();
    let manifest = generate(&cfg, &args.out, !args.quiet)?;
    let secs = start.elapsed().as_secs_f64();
    let frames: usize = manifest.sequences.iter().map(|s| s.frames).sum();
    println!(
        "synth: {} sequences, {} frames at {} in {:.1} s ({:.1} frames/s) -> {}",
        manifest.sequences.len(),
        frames,
        cfg.size,
        secs,
        frames as f64 / secs.max(1e-9),
        args.out.display()
    );
    for s in &manifest.sequences {
        println!(
            "  {}: {} frames, {:.0} m, steps {:.2}..{:.2} m/frame, {} primitives, brightness log-ratio std {}",
            s.name,
            s.frames,
            s.length_m,
            s.step_min_m,
            s.step_max_m,
            s.primitives,
            s.brightness_log_ratio_std
                .map_or("n/a".into(), |v| format!("{v:.4}"))
        );
    }
    if let Some(sample) = &args.sample {
        writer::write_sample(&args.out, &manifest.sequences[0].name, sample, cfg.size)?;
        println!("sample: {}", sample.display());
    }
    Ok(())
}
