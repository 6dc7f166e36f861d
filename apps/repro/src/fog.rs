//! `repro fog`: foggy KITTI with the Foggy Cityscapes pipeline of `fogvo-haze`.
//!
//! Dataset mode (`--kitti ROOT --out OUT`): a foggy copy of an odometry or raw tree in the same
//! layout (every other command reads it unchanged). Per frame `<img_dir>/ID.png` it writes the foggy
//! image at the same relative path (gray stays gray), `<img_dir>_transmission/ID.png` (16-bit,
//! t * 65535) and `<img_dir>_airlight/ID.txt` (`r g b`, `[0, 1]`); calibration, times and poses are
//! copied; `OUT/fog_manifest.json` records beta, the methods, every parameter and the versions.
//! Depth: `--depth velodyne` projects each frame's scan (monodepth2's `generate_depth_map`) and
//! completes it (Ku et al.); `--depth DIR` reads KITTI 16-bit depth PNGs at the same relative path
//! under DIR (completed when sparse). Frames run in parallel (`--jobs`), a rerun skips finished
//! frames, and every file is written under a temporary name and renamed.
//!
//! Single-image mode (`--image CLEAR.png --out FOGGY.png`), depth from `--depth DEPTH.png` or from
//! `--velodyne SCAN.bin --calib-json CALIB.json` (the object-benchmark fixture), intrinsics from
//! `--intrinsics fx,fy,cx,cy` or the JSON's P2.

use crate::fsutil::{remove_stale_temps_tree, write_all_atomic, write_atomic};
use crate::kitti::calib::intrinsics_from_projection;
use crate::kitti::images::{
    depth_png_bytes, load_depth_png, load_rgb, rgb_png_bytes, unit_png16_bytes,
};
use crate::kitti::layout::{OdometrySequence, RawDrive};
use crate::kitti::object::ObjectCalib;
use crate::kitti::velodyne::{read_velodyne, sparse_depth};
use anyhow::{Context, Result, bail};
use clap::Args;
use fogvo_haze::{
    Airlight, AirlightMethod, DepthCompletion, FogParams, Guide, GuidedFilter, PlanarRgb, Plane,
    Refine, complete_depth, synthesize_fog,
};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Matrix3x4;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A depth map counts as sparse (and is completed) when fewer than this fraction of pixels hold a value.
const DENSE_FRACTION: f64 = 0.9;
/// Name of the manifest written at the dataset root.
pub const MANIFEST_NAME: &str = "fog_manifest.json";

/// Arguments of `repro fog`.
#[derive(Args, Debug, Clone)]
pub struct FogArgs {
    /// KITTI root (odometry: holds `sequences/`; raw: holds `DATE/` folders). Dataset mode.
    #[arg(long, conflicts_with = "image")]
    pub kitti: Option<PathBuf>,
    /// A clear image (PNG). Single-image mode.
    #[arg(long)]
    pub image: Option<PathBuf>,
    /// Output: a folder (dataset mode) or the foggy PNG (single-image mode).
    #[arg(long)]
    pub out: PathBuf,
    /// Attenuation coefficient beta, 1/m (0.005 / 0.01 / 0.02: visibility about 600 / 300 / 150 m).
    #[arg(long, default_value_t = fogvo_haze::BETA_DENSE)]
    pub beta: f32,
    /// Dataset mode: odometry sequences to process, comma separated (default: all).
    #[arg(long, value_delimiter = ',')]
    pub sequences: Option<Vec<String>>,
    /// Cameras to process, comma separated (default: every camera folder present).
    #[arg(long, value_delimiter = ',')]
    pub cameras: Option<Vec<usize>>,
    /// Depth source. Dataset mode: `velodyne` or a folder of KITTI 16-bit depth PNGs mirroring the
    /// image tree. Single-image mode: a KITTI 16-bit depth PNG.
    #[arg(long)]
    pub depth: Option<String>,
    /// Single-image mode: a velodyne scan to project for depth (with --calib-json).
    #[arg(long, requires = "calib_json")]
    pub velodyne: Option<PathBuf>,
    /// Single-image mode: object-benchmark calibration JSON (P2, R0_rect, Tr_velo_to_cam).
    #[arg(long)]
    pub calib_json: Option<PathBuf>,
    /// Single-image mode: intrinsics `fx,fy,cx,cy` in pixels.
    #[arg(long, value_delimiter = ',')]
    pub intrinsics: Option<Vec<f64>>,
    /// A fixed airlight `r,g,b` in [0, 1] instead of the estimated one.
    #[arg(long, value_delimiter = ',')]
    pub airlight: Option<Vec<f32>>,
    /// Airlight estimation method: `median` (Foggy Cityscapes) or `he` (He et al.).
    #[arg(long, default_value = "median")]
    pub airlight_method: AirlightMethod,
    /// Skip the guided-filter refinement of the transmission.
    #[arg(long)]
    pub no_refine: bool,
    /// Guide of the refinement: `color` or `gray`.
    #[arg(long, default_value = "color", value_parser = parse_guide)]
    pub guide: Guide,
    /// Worker threads in dataset mode (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Single-image mode: also write the (completed) depth as a KITTI 16-bit PNG here.
    #[arg(long)]
    pub save_depth: Option<PathBuf>,
    /// Single-image mode: also write the transmission as a 16-bit PNG here.
    #[arg(long)]
    pub save_transmission: Option<PathBuf>,
    /// Single-image mode: also write a before/after picture here (half resolution: clear image,
    /// completed depth, foggy image, stacked).
    #[arg(long)]
    pub compare: Option<PathBuf>,
}

fn parse_guide(s: &str) -> std::result::Result<Guide, String> {
    match s {
        "color" | "colour" => Ok(Guide::Color),
        "gray" | "grey" => Ok(Guide::Gray),
        o => Err(format!("unknown guide `{o}` (expected `color` or `gray`)")),
    }
}

impl FogArgs {
    /// The fog parameters these arguments describe.
    pub fn fog_params(&self) -> Result<FogParams> {
        let mut p = FogParams::new(self.beta);
        p.airlight = match self.airlight.as_deref() {
            Some(&[r, g, b]) => Airlight::Fixed([r, g, b]),
            Some(a) => bail!(
                "--airlight: expected r,g,b (3 numbers), got {} numbers",
                a.len()
            ),
            None => Airlight::Auto(self.airlight_method),
        };
        p.refine = if self.no_refine {
            None
        } else {
            Some(Refine {
                filter: GuidedFilter::default(),
                guide: self.guide,
            })
        };
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            bail!("--beta {}: must be finite and >= 0 (1/m)", self.beta);
        }
        Ok(p)
    }
}

/// Runs `repro fog`.
pub fn run(args: &FogArgs) -> Result<()> {
    match (&args.kitti, &args.image) {
        (Some(root), None) => run_dataset(root, args),
        (None, Some(img)) => run_single(img, args),
        _ => bail!(
            "give either --kitti ROOT (dataset mode) or --image CLEAR.png (single-image mode)"
        ),
    }
}

/// Completes a depth map when it is sparse (fewer than 90% of pixels valid).
fn densify(depth: Plane) -> Result<Plane> {
    let valid = depth.data().iter().filter(|&&d| d > 0.0).count();
    if (valid as f64) < DENSE_FRACTION * depth.data().len() as f64 {
        Ok(complete_depth(&depth, &DepthCompletion::default())?)
    } else {
        Ok(depth)
    }
}

fn run_single(image: &Path, args: &FogArgs) -> Result<()> {
    let clear = load_rgb(image)?;
    let gray_input = image::open(image)
        .map(|i| crate::kitti::images::is_gray(&i))
        .unwrap_or(false);
    let (w, h) = (clear.width(), clear.height());
    let calib = args
        .calib_json
        .as_deref()
        .map(ObjectCalib::read_json)
        .transpose()?;
    let intr = match (args.intrinsics.as_deref(), &calib) {
        (Some(&[fx, fy, cx, cy]), _) => {
            let k = fogvo_warp::Intrinsics::new(fx, fy, cx, cy);
            k.validate()
                .map_err(|e| anyhow::anyhow!("--intrinsics: {e}"))?;
            k
        }
        (Some(k), _) => bail!(
            "--intrinsics: expected fx,fy,cx,cy (4 numbers), got {} numbers",
            k.len()
        ),
        (None, Some(c)) => intrinsics_from_projection(&c.p2)?,
        (None, None) => bail!("give --intrinsics fx,fy,cx,cy or --calib-json"),
    };
    let sparse = match (&args.depth, &args.velodyne, &calib) {
        (Some(d), None, _) => load_depth_png(Path::new(d))?,
        (None, Some(v), Some(c)) => sparse_depth(&read_velodyne(v)?, &c.velo_to_image(), w, h)?,
        _ => bail!("give --depth DEPTH.png, or --velodyne SCAN.bin with --calib-json"),
    };
    sparse
        .check_same_size("depth", w, h)
        .with_context(|| format!("depth does not match {}", image.display()))?;
    let depth = densify(sparse)?;
    let params = args.fog_params()?;
    let frame = synthesize_fog(&clear, &depth, &intr, &params)?;
    // Every output is encoded first and written as one group: an output that cannot be written
    // (say --save-depth into a read-only folder) leaves none of the others behind.
    let mut files = vec![(
        args.out.clone(),
        rgb_png_bytes(&args.out, &frame.foggy, gray_input)?,
    )];
    if let Some(p) = &args.save_depth {
        files.push((p.clone(), depth_png_bytes(p, &depth)?));
    }
    if let Some(p) = &args.save_transmission {
        files.push((p.clone(), unit_png16_bytes(p, &frame.transmission)?));
    }
    if let Some(p) = &args.compare {
        let panel = compare_panel(&clear, &depth, &frame.foggy)?;
        files.push((p.clone(), rgb_png_bytes(p, &panel, false)?));
    }
    write_all_atomic(&files)?;
    let [r, g, b] = frame.airlight;
    println!(
        "{} -> {}: beta {} 1/m, airlight [{r:.4}, {g:.4}, {b:.4}]",
        image.display(),
        args.out.display(),
        args.beta
    );
    Ok(())
}

/// Nearest and farthest depth of the picture's depth panel, metres (log scale in between).
const PANEL_DEPTH_RANGE: (f32, f32) = (2.0, 100.0);

/// A before/after picture at half resolution: the clear image, the (completed) depth as gray
/// (near = bright, log scale over [`PANEL_DEPTH_RANGE`]), and the foggy image, stacked vertically.
fn compare_panel(clear: &PlanarRgb, depth: &Plane, foggy: &PlanarRgb) -> Result<PlanarRgb> {
    let (w, h) = (clear.width(), clear.height());
    let (lo, hi) = (PANEL_DEPTH_RANGE.0.ln(), PANEL_DEPTH_RANGE.1.ln());
    let shade: Vec<f32> = depth
        .data()
        .iter()
        .map(|&d| 1.0 - ((d.max(1e-3).ln() - lo) / (hi - lo)).clamp(0.0, 1.0))
        .collect();
    let (hw, hh) = (w / 2, h / 2);
    let mut data = vec![0.0f32; 3 * hw * 3 * hh];
    let n_out = hw * 3 * hh;
    for (panel, src) in [0usize, 1, 2]
        .into_iter()
        .zip([Some(clear), None, Some(foggy)])
    {
        for c in 0..3 {
            let plane: &[f32] = match src {
                Some(img) => img.channel(c),
                None => &shade,
            };
            for y in 0..hh {
                for x in 0..hw {
                    let at = |dx: usize, dy: usize| plane[(2 * y + dy) * w + 2 * x + dx];
                    let v = 0.25 * (at(0, 0) + at(1, 0) + at(0, 1) + at(1, 1));
                    data[c * n_out + (panel * hh + y) * hw + x] = v;
                }
            }
        }
    }
    Ok(PlanarRgb::new(hw, 3 * hh, data)?)
}

/// Where one frame's depth comes from.
#[derive(Debug, Clone)]
enum DepthSource {
    Velodyne,
    Dir(PathBuf),
}

/// One frame to process.
#[derive(Debug, Clone)]
struct FrameJob {
    /// Image folder relative to the root, e.g. `sequences/06/image_0`.
    rel_dir: PathBuf,
    id: String,
    intrinsics: fogvo_warp::Intrinsics,
    /// Velodyne-to-image projection, when depth comes from velodyne.
    velo: Option<(PathBuf, Matrix3x4<f64>)>,
}

fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let name = dir.file_name().and_then(|n| n.to_str()).unwrap_or("image");
    dir.with_file_name(format!("{name}{suffix}"))
}

fn copy_file(src: &Path, dst: &Path) -> Result<()> {
    let bytes = std::fs::read(src).with_context(|| format!("{}: cannot read", src.display()))?;
    write_atomic(dst, &bytes)
}

/// What a dataset run will do, found before anything is written.
struct Plan {
    /// `odometry` or `raw`.
    layout: String,
    /// Every frame.
    jobs: Vec<FrameJob>,
    /// Calibration, times and poses to copy: (source, destination).
    copies: Vec<(PathBuf, PathBuf)>,
}

/// Enumerates the frames of an odometry or raw tree and the calibration, times and poses to copy,
/// reading (and so checking) every calibration; writes nothing.
fn plan(root: &Path, out: &Path, args: &FogArgs, velodyne: bool) -> Result<Plan> {
    let mut jobs = Vec::new();
    let mut copies = Vec::new();
    let wanted = |c: usize| args.cameras.as_ref().is_none_or(|cs| cs.contains(&c));
    if root.join("sequences").is_dir() {
        let names = match &args.sequences {
            Some(s) => s.clone(),
            None => OdometrySequence::list(root)?,
        };
        for name in names {
            let seq = OdometrySequence::open(root, &name)?;
            let calib = seq.calib()?;
            let rel_seq = PathBuf::from("sequences").join(&name);
            for f in ["calib.txt", "times.txt"] {
                let src = seq.dir().join(f);
                if src.is_file() {
                    copies.push((src, out.join(&rel_seq).join(f)));
                }
            }
            if seq.poses_path().is_file() {
                copies.push((
                    seq.poses_path(),
                    out.join("poses").join(format!("{name}.txt")),
                ));
            }
            for cam in seq.cameras().into_iter().filter(|&c| wanted(c)) {
                let intrinsics = calib
                    .intrinsics(cam)
                    .with_context(|| format!("{}", seq.dir().join("calib.txt").display()))?;
                let velo_m = if velodyne {
                    Some(seq.velo_to_image(cam)?)
                } else {
                    None
                };
                for id in seq.frames(cam)? {
                    let velo = velo_m.map(|m| (seq.velodyne_path(&id), m));
                    jobs.push(FrameJob {
                        rel_dir: rel_seq.join(format!("image_{cam}")),
                        id,
                        intrinsics,
                        velo,
                    });
                }
            }
        }
        return Ok(Plan {
            layout: "odometry".into(),
            jobs,
            copies,
        });
    }
    let drives = RawDrive::list(root)?;
    if drives.is_empty() {
        bail!(
            "{}: neither an odometry root (no sequences/) nor a raw root (no DATE/*_sync with calib)",
            root.display()
        );
    }
    for drive in drives {
        let date = drive
            .date_dir
            .file_name()
            .map(PathBuf::from)
            .unwrap_or_default();
        for f in [
            "calib_cam_to_cam.txt",
            "calib_velo_to_cam.txt",
            "calib_imu_to_velo.txt",
        ] {
            let src = drive.date_dir.join(f);
            if src.is_file() {
                copies.push((src, out.join(&date).join(f)));
            }
        }
        if let Some(seqs) = &args.sequences {
            if !seqs.iter().any(|s| drive.name.contains(s.as_str())) {
                continue;
            }
        }
        for cam in drive.cameras().into_iter().filter(|&c| wanted(c)) {
            let rel = date.join(&drive.name).join(format!("image_0{cam}"));
            let ts = drive
                .dir()
                .join(format!("image_0{cam}"))
                .join("timestamps.txt");
            if ts.is_file() {
                copies.push((ts, out.join(&rel).join("timestamps.txt")));
            }
            let intrinsics = drive.intrinsics(cam)?;
            let velo_m = if velodyne {
                Some(drive.velo_to_image(cam)?)
            } else {
                None
            };
            for id in drive.frames(cam)? {
                let velo = velo_m.map(|m| (drive.velodyne_path(&id), m));
                jobs.push(FrameJob {
                    rel_dir: rel.join("data"),
                    id,
                    intrinsics,
                    velo,
                });
            }
        }
    }
    Ok(Plan {
        layout: "raw".into(),
        jobs,
        copies,
    })
}

/// Output paths of one frame: foggy image, transmission, airlight.
fn outputs(out: &Path, job: &FrameJob) -> [PathBuf; 3] {
    let dir = out.join(&job.rel_dir);
    [
        dir.join(format!("{}.png", job.id)),
        sibling(&dir, "_transmission").join(format!("{}.png", job.id)),
        sibling(&dir, "_airlight").join(format!("{}.txt", job.id)),
    ]
}

fn process(
    root: &Path,
    out: &Path,
    job: &FrameJob,
    source: &DepthSource,
    params: &FogParams,
) -> Result<()> {
    let src = root.join(&job.rel_dir).join(format!("{}.png", job.id));
    let clear = load_rgb(&src)?;
    let gray = image::open(&src)
        .map(|i| crate::kitti::images::is_gray(&i))
        .unwrap_or(false);
    let (w, h) = (clear.width(), clear.height());
    let sparse = match source {
        DepthSource::Velodyne => {
            let (bin, m) = job
                .velo
                .as_ref()
                .with_context(|| format!("{}: no velodyne projection", src.display()))?;
            sparse_depth(&read_velodyne(bin)?, m, w, h)?
        }
        DepthSource::Dir(d) => {
            let p = d.join(&job.rel_dir).join(format!("{}.png", job.id));
            let depth = load_depth_png(&p)?;
            depth
                .check_same_size("depth", w, h)
                .with_context(|| format!("{}: size differs from {}", p.display(), src.display()))?;
            depth
        }
    };
    let depth = densify(sparse)?;
    let frame = synthesize_fog(&clear, &depth, &job.intrinsics, params)
        .with_context(|| format!("{}", src.display()))?;
    let [img_p, t_p, a_p] = outputs(out, job);
    let [r, g, b] = frame.airlight;
    crate::fsutil::fault_point("fog.frame");
    // one group, renamed in this order: the airlight file comes last, its presence marks the frame
    // finished
    write_all_atomic(&[
        (img_p.clone(), rgb_png_bytes(&img_p, &frame.foggy, gray)?),
        (t_p.clone(), unit_png16_bytes(&t_p, &frame.transmission)?),
        (a_p, format!("{r:.6} {g:.6} {b:.6}\n").into_bytes()),
    ])
}

/// The inputs a frame will read besides its image: its depth PNG or velodyne scan.
fn depth_input(job: &FrameJob, source: &DepthSource) -> Option<PathBuf> {
    match source {
        DepthSource::Velodyne => job.velo.as_ref().map(|(bin, _)| bin.clone()),
        DepthSource::Dir(d) => Some(d.join(&job.rel_dir).join(format!("{}.png", job.id))),
    }
}

/// The manifest keys that describe how frames are fogged: a tree holds frames of one setting only.
const SETTING_KEYS: [&str; 5] = ["layout", "beta_per_m", "airlight", "refine", "depth"];

/// `v` with every non-integer number rounded to `f32` and written in its shortest form (the settings
/// are `f32`; earlier builds recorded them widened, `0.019999999552965164` for 0.02).
fn f32_numbers(v: &serde_json::Value) -> serde_json::Value {
    use serde_json::Value;
    match v {
        Value::Number(n) if !(n.is_i64() || n.is_u64()) => n
            .as_f64()
            .and_then(|x| (x as f32).to_string().parse::<f64>().ok())
            .and_then(serde_json::Number::from_f64)
            .map_or_else(|| v.clone(), Value::Number),
        Value::Array(a) => Value::Array(a.iter().map(f32_numbers).collect()),
        Value::Object(o) => {
            Value::Object(o.iter().map(|(k, x)| (k.clone(), f32_numbers(x))).collect())
        }
        _ => v.clone(),
    }
}

/// Refuses to add frames to `out` when its manifest records other settings (naming each key with
/// both values), or when it holds finished frames but no manifest (their settings are unknown).
fn check_settings(out: &Path, manifest: &serde_json::Value, done_frames: usize) -> Result<()> {
    let path = out.join(MANIFEST_NAME);
    if !path.is_file() {
        if done_frames > 0 {
            bail!(
                "{}: {done_frames} frames are already fogged but there is no {MANIFEST_NAME}, so their \
                 settings are unknown; remove the folder or use another --out",
                out.display()
            );
        }
        return Ok(());
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let old: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let old = f32_numbers(&old);
    // the new settings go through the same text round trip as the recorded ones
    let new = f32_numbers(&serde_json::from_str(&serde_json::to_string(manifest)?)?);
    let diffs: Vec<String> = SETTING_KEYS
        .iter()
        .filter(|k| old.get(**k) != new.get(**k))
        .map(|k| {
            let show = |v: Option<&serde_json::Value>| {
                v.map_or_else(|| "(absent)".to_string(), |v| v.to_string())
            };
            format!(
                "{k}: recorded {}, this run {}",
                show(old.get(*k)),
                show(new.get(*k))
            )
        })
        .collect();
    if !diffs.is_empty() {
        bail!(
            "{}: this tree was fogged with other settings ({}); rerun with the recorded settings, \
             or use another --out",
            path.display(),
            diffs.join("; ")
        );
    }
    Ok(())
}

fn run_dataset(root: &Path, args: &FogArgs) -> Result<()> {
    let params = args.fog_params()?;
    let source = match args.depth.as_deref() {
        None | Some("velodyne") => DepthSource::Velodyne,
        Some(d) => {
            let d = PathBuf::from(d);
            if !d.is_dir() {
                bail!(
                    "--depth {}: not a folder (give `velodyne` or a folder of depth PNGs)",
                    d.display()
                );
            }
            DepthSource::Dir(d)
        }
    };
    let out = &args.out;
    // Everything is read and checked before the first write: the layout, every calibration, and
    // that each frame's depth input exists.
    let Plan {
        layout,
        jobs,
        copies,
    } = plan(root, out, args, matches!(source, DepthSource::Velodyne))?;
    if jobs.is_empty() {
        bail!("{}: no frames found", root.display());
    }
    for job in &jobs {
        if let Some(p) = depth_input(job, &source) {
            if !p.is_file() {
                let img = root.join(&job.rel_dir).join(format!("{}.png", job.id));
                bail!(
                    "{}: no depth input for {} (nothing written)",
                    p.display(),
                    img.display()
                );
            }
        }
    }
    let done_before = |jobs: &[FrameJob]| {
        jobs.iter()
            .filter(|j| outputs(out, j).iter().all(|p| p.is_file()))
            .count()
    };
    let mut manifest = serde_json::json!({
        "tool": "repro fog",
        "version": env!("CARGO_PKG_VERSION"),
        "fogvo_haze": "fogvo-haze (workspace version above)",
        "source": root.display().to_string(),
        "layout": layout,
        "beta_per_m": args.beta,
        "method": "Foggy Cityscapes (Sakaridis et al. 2018): l = d sqrt(fx^2+(u-cx)^2+(v-cy)^2)/fx, t = exp(-beta l), guided-filter refinement, clip, I = J t + A (1 - t)",
        "airlight": match params.airlight {
            Airlight::Fixed(a) => serde_json::json!({"fixed": a}),
            Airlight::Auto(m) => serde_json::json!({"auto": m.to_string(), "dark_patch": params.dark_patch, "top_fraction": fogvo_haze::AIRLIGHT_TOP_FRACTION}),
        },
        "refine": params.refine.map(|r| serde_json::json!({
            "radius": r.filter.radius, "window": 2 * r.filter.radius + 1, "eps": r.filter.eps,
            "guide": match r.guide { Guide::Color => "color", Guide::Gray => "gray" },
        })),
        "depth": match &source {
            DepthSource::Velodyne => "velodyne (monodepth2 generate_depth_map)".to_string(),
            DepthSource::Dir(d) => format!("depth PNGs under {}", d.display()),
        },
        "depth_completion": {
            "method": "Ku et al. 2018 (IP-Basic fill_in_fast): diamond 5x5 dilate, 5x5 close, 7x7 and 31x31 hole fill, 5x5 median, 5x5 gaussian; empty pixels at sky_depth",
            "applied_when_valid_fraction_below": DENSE_FRACTION,
            "max_depth_m": DepthCompletion::default().max_depth,
            "sky_depth_m": DepthCompletion::default().sky_depth,
        },
        "outputs": {"foggy": "<image_dir>/ID.png", "transmission": "<image_dir>_transmission/ID.png (16-bit, t*65535)", "airlight": "<image_dir>_airlight/ID.txt (r g b)"},
        "frames": jobs.len(),
        "complete": false,
    });
    check_settings(out, &manifest, done_before(&jobs))?;
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    for p in remove_stale_temps_tree(out)? {
        eprintln!("repro fog: removed {}, left by a killed run", p.display());
    }
    // The settings are recorded before the first output file, so an interrupted run can only be
    // continued with the same settings.
    write_atomic(
        &out.join(MANIFEST_NAME),
        serde_json::to_string_pretty(&manifest)?.as_bytes(),
    )?;
    for (src, dst) in &copies {
        copy_file(src, dst)?;
    }
    let todo: Vec<&FrameJob> = jobs
        .iter()
        .filter(|j| !outputs(out, j).iter().all(|p| p.is_file()))
        .collect();
    let skipped = jobs.len() - todo.len();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs.unwrap_or(0))
        .build()
        .context("cannot start worker threads")?;
    let bar = ProgressBar::new(todo.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("fog {bar:40} {pos}/{len} frames {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let done = AtomicUsize::new(0);
    pool.install(|| {
        todo.par_iter().try_for_each(|job| {
            process(root, out, job, &source, &params)?;
            done.fetch_add(1, Ordering::Relaxed);
            bar.inc(1);
            Ok::<(), anyhow::Error>(())
        })
    })?;
    bar.finish_and_clear();
    manifest["complete"] = serde_json::json!(true);
    manifest["processed_this_run"] = serde_json::json!(done.load(Ordering::Relaxed));
    manifest["skipped_already_done"] = serde_json::json!(skipped);
    write_atomic(
        &out.join(MANIFEST_NAME),
        serde_json::to_string_pretty(&manifest)?.as_bytes(),
    )?;
    println!(
        "fog: {} frames ({} new, {} already done) -> {}",
        jobs.len(),
        done.load(Ordering::Relaxed),
        skipped,
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kitti::images::save_depth_png;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        fog: FogArgs,
    }

    fn args(list: &[&str]) -> FogArgs {
        let mut v = vec!["fog"];
        v.extend_from_slice(list);
        Cli::try_parse_from(v).unwrap_or_else(|e| panic!("{e}")).fog
    }

    fn object_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/kitti/object_000008")
    }

    fn mean(img: &PlanarRgb) -> f32 {
        img.data().iter().sum::<f32>() / img.data().len() as f32
    }

    #[test]
    fn single_image_on_the_real_object_frame_with_lidar_depth() {
        let dir = tempfile::tempdir().unwrap();
        let o = object_dir();
        let out = dir.path().join("foggy.png");
        let depth = dir.path().join("depth.png");
        let a = args(&[
            "--image",
            o.join("000008.png").to_str().unwrap(),
            "--velodyne",
            o.join("000008.bin").to_str().unwrap(),
            "--calib-json",
            o.join("000008_calib_from_pkl.json").to_str().unwrap(),
            "--beta",
            "0.02",
            "--airlight",
            "0.8,0.8,0.8",
            "--out",
            out.to_str().unwrap(),
            "--save-depth",
            depth.to_str().unwrap(),
        ]);
        run(&a).unwrap();
        let clear = load_rgb(&o.join("000008.png")).unwrap();
        let foggy = load_rgb(&out).unwrap();
        assert_eq!((foggy.width(), foggy.height()), (1242, 375));
        // fog pulls every pixel towards A = 0.8: the mean moves towards it and the contrast drops
        let (mc, mf) = (mean(&clear), mean(&foggy));
        assert!(
            (mf - 0.8).abs() < (mc - 0.8).abs() - 0.1,
            "clear {mc} foggy {mf}"
        );
        let dense = load_depth_png(&depth).unwrap();
        assert!(
            dense.data().iter().all(|&d| d > 0.0),
            "completed depth has holes"
        );
        // a near road pixel (bottom centre) keeps more of its colour than the far sky rows
        let d_near = dense.get(620, 370).unwrap();
        let d_top = dense.get(620, 5).unwrap();
        assert!(d_near < 10.0 && d_top >= 50.0, "near {d_near} top {d_top}");
        let dev = |img: &PlanarRgb, x, y| {
            let p = img.get(x, y).unwrap();
            (p[0] - 0.8).abs() + (p[1] - 0.8).abs() + (p[2] - 0.8).abs()
        };
        assert!(dev(&foggy, 620, 370) > 0.25 * dev(&clear, 620, 370));
        // wrong usage is an error, not a panic
        let bad = args(&[
            "--image",
            o.join("000008.png").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(run(&bad).is_err());
    }

    #[test]
    fn dataset_mode_on_odometry_is_resumable_and_keeps_gray() {
        let root =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/kitti/odometry_seq06");
        let dir = tempfile::tempdir().unwrap();
        // dense depth PNGs mirroring the image tree: a ground plane below a far band
        let depth_root = dir.path().join("depth");
        let ddir = depth_root.join("sequences/06/image_0");
        for id in ["000000", "000001", "000002", "000003", "000004"] {
            let d = Plane::from_fn(1226, 370, |_, y| {
                if y < 180 {
                    80.0
                } else {
                    1.65 * 707.0 / (y as f32 - 183.0).max(1.0)
                }
            })
            .unwrap();
            save_depth_png(&ddir.join(format!("{id}.png")), &d).unwrap();
        }
        let out = dir.path().join("foggy");
        let a = args(&[
            "--kitti",
            root.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--beta",
            "0.01",
            "--depth",
            depth_root.to_str().unwrap(),
            "--jobs",
            "2",
        ]);
        run(&a).unwrap();
        let img = out.join("sequences/06/image_0/000003.png");
        let decoded = image::open(&img).unwrap();
        assert_eq!(decoded.color(), image::ColorType::L8);
        assert_eq!((decoded.width(), decoded.height()), (1226, 370));
        assert!(
            out.join("sequences/06/image_0_transmission/000003.png")
                .is_file()
        );
        let air =
            std::fs::read_to_string(out.join("sequences/06/image_0_airlight/000003.txt")).unwrap();
        let vals: Vec<f32> = air.split_whitespace().map(|v| v.parse().unwrap()).collect();
        assert_eq!(vals.len(), 3);
        assert_eq!(vals[0], vals[1]); // gray input: gray airlight
        assert_eq!(
            std::fs::read(out.join("sequences/06/calib.txt")).unwrap(),
            std::fs::read(root.join("sequences/06/calib.txt")).unwrap()
        );
        assert!(out.join("poses/06.txt").is_file() && out.join("sequences/06/times.txt").is_file());
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(MANIFEST_NAME)).unwrap())
                .unwrap();
        assert_eq!(m["beta_per_m"].as_f64().unwrap() as f32, 0.01);
        assert_eq!(m["frames"], 5);
        assert_eq!(m["processed_this_run"], 5);
        // the foggy copy reads back with the same readers
        let seq = OdometrySequence::open(&out, "06").unwrap();
        assert_eq!(seq.frames(0).unwrap().len(), 5);
        assert_eq!(seq.calib().unwrap().intrinsics(0).unwrap().fx, 707.0912);
        // rerun: everything is skipped; remove one frame's airlight and only it is redone
        let before = std::fs::read(&img).unwrap();
        run(&a).unwrap();
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(MANIFEST_NAME)).unwrap())
                .unwrap();
        assert_eq!(m["processed_this_run"], 0);
        assert_eq!(m["skipped_already_done"], 5);
        std::fs::remove_file(out.join("sequences/06/image_0_airlight/000001.txt")).unwrap();
        run(&a).unwrap();
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(MANIFEST_NAME)).unwrap())
                .unwrap();
        assert_eq!(m["processed_this_run"], 1);
        assert_eq!(std::fs::read(&img).unwrap(), before);
        // no temporary files anywhere
        let mut stack = vec![out.clone()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                assert!(
                    !p.to_string_lossy().contains(".part.")
                        && crate::fsutil::temp_pid(&p.file_name().unwrap().to_string_lossy())
                            .is_none(),
                    "left {}",
                    p.display()
                );
                if p.is_dir() {
                    stack.push(p);
                }
            }
        }
    }

    #[test]
    fn dataset_mode_with_velodyne_on_an_odometry_tree_of_the_object_frame() {
        // an odometry-layout tree around the real object frame: calib.txt holds P2 and
        // Tr = R0_rect * Tr_velo_to_cam (odometry calibrations are already rectified)
        let o = object_dir();
        let obj = ObjectCalib::read_json(&o.join("000008_calib_from_pkl.json")).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let seq = dir.path().join("kitti/sequences/00");
        std::fs::create_dir_all(seq.join("image_2")).unwrap();
        std::fs::create_dir_all(seq.join("velodyne")).unwrap();
        std::fs::copy(o.join("000008.png"), seq.join("image_2/000000.png")).unwrap();
        std::fs::copy(o.join("000008.bin"), seq.join("velodyne/000000.bin")).unwrap();
        let tr = (obj.r0_rect * obj.tr_velo_to_cam)
            .fixed_view::<3, 4>(0, 0)
            .into_owned();
        let row = |m: &Matrix3x4<f64>| {
            (0..3)
                .flat_map(|r| (0..4).map(move |c| (r, c)))
                .map(|(r, c)| format!("{:e}", m[(r, c)]))
                .collect::<Vec<_>>()
                .join(" ")
        };
        std::fs::write(
            seq.join("calib.txt"),
            format!("P2: {}\nTr: {}\n", row(&obj.p2), row(&tr)),
        )
        .unwrap();
        std::fs::write(seq.join("times.txt"), "0\n").unwrap();
        let out = dir.path().join("foggy");
        let a = args(&[
            "--kitti",
            dir.path().join("kitti").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--depth",
            "velodyne",
        ]);
        run(&a).unwrap();
        let foggy = load_rgb(&out.join("sequences/00/image_2/000000.png")).unwrap();
        let clear = load_rgb(&seq.join("image_2/000000.png")).unwrap();
        assert_eq!((foggy.width(), foggy.height()), (1242, 375));
        // the same frame as single-image mode with the object calibration
        let single = dir.path().join("single.png");
        run(&args(&[
            "--image",
            o.join("000008.png").to_str().unwrap(),
            "--velodyne",
            o.join("000008.bin").to_str().unwrap(),
            "--calib-json",
            o.join("000008_calib_from_pkl.json").to_str().unwrap(),
            "--out",
            single.to_str().unwrap(),
        ]))
        .unwrap();
        let s = load_rgb(&single).unwrap();
        let diff = s
            .data()
            .iter()
            .zip(foggy.data())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            diff <= 1.5 / 255.0,
            "dataset and single-image modes differ by {diff}"
        );
        assert!(mean(&foggy) > mean(&clear));
    }

    #[test]
    fn dataset_mode_on_a_raw_tree_writes_the_raw_layout() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("raw");
        crate::kitti::tests::raw_tree(&root);
        let depth_root = dir.path().join("depth");
        for id in ["0000000000", "0000000001"] {
            let d = Plane::from_fn(64, 24, |x, _| 5.0 + x as f32).unwrap();
            save_depth_png(
                &depth_root
                    .join("2011_09_26/2011_09_26_drive_0001_sync/image_02/data")
                    .join(format!("{id}.png")),
                &d,
            )
            .unwrap();
        }
        let out = dir.path().join("out");
        let a = args(&[
            "--kitti",
            root.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--depth",
            depth_root.to_str().unwrap(),
            "--airlight",
            "0.9,0.9,0.9",
        ]);
        run(&a).unwrap();
        let cam = out.join("2011_09_26/2011_09_26_drive_0001_sync/image_02");
        let foggy = load_rgb(&cam.join("data/0000000001.png")).unwrap();
        let clear = load_rgb(
            &root.join("2011_09_26/2011_09_26_drive_0001_sync/image_02/data/0000000001.png"),
        )
        .unwrap();
        assert!(
            cam.join("timestamps.txt").is_file()
                && out.join("2011_09_26/calib_cam_to_cam.txt").is_file()
        );
        assert!(cam.join("data_transmission/0000000001.png").is_file());
        // farther columns (larger x) are foggier: closer to the airlight 0.9
        let dev = |img: &PlanarRgb, x| (img.get(x, 12).unwrap()[2] - 0.9).abs();
        assert!(dev(&foggy, 60) < dev(&clear, 60));
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join(MANIFEST_NAME)).unwrap())
                .unwrap();
        assert_eq!(m["layout"], "raw");
        assert_eq!(m["frames"], 2);
        // the foggy raw tree reads back with the raw readers
        let drives = RawDrive::list(&out).unwrap();
        assert_eq!(drives.len(), 1);
        assert_eq!(drives[0].frames(2).unwrap().len(), 2);
    }
}
