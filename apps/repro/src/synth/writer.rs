//! Writing the world: per-frame images (illumination change, fog, PNGs) and per-sequence text files, all
//! written under a temporary name and renamed (an interrupted run leaves no half-written file).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use fogvo_haze::{FogParams, PlanarRgb, Plane, synthesize_fog};
use image::ImageEncoder;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};

use super::path::CameraPath;
use super::render::{Camera, render_aa};
use super::{
    Drive, FRAME_PERIOD, ImageSize, SKY_FOG_DEPTH, STEREO_BASELINE, SequenceWorld, SynthConfig,
    kitti,
};

/// KITTI depth PNG scale: stored value = metres x 256.
pub const DEPTH_PNG_SCALE: f32 = 256.0;

/// The manifest's fog description.
pub fn fog_description(beta: f64) -> String {
    format!(
        "fogvo_haze::synthesize_fog, FogParams::new({beta}): t = exp(-beta l) from the exact depth (sky at \
         {SKY_FOG_DEPTH} m), guided-filter refinement (window 41, eps 1e-3, colour guide), airlight from the \
         clear image (dark channel 15x15, median variant)"
    )
}

/// Writes `bytes` to `path` through `path.tmp` and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    {
        let mut f =
            std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        f.write_all(bytes)
            .with_context(|| format!("writing {}", tmp.display()))?;
    }
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

fn encode_png(
    width: usize,
    height: usize,
    data: &[u8],
    colour: image::ExtendedColorType,
) -> Result<Vec<u8>> {
    let mut buf = Vec::with_capacity(data.len() / 2);
    PngEncoder::new_with_quality(&mut buf, CompressionType::Fast, FilterType::Sub)
        .write_image(data, width as u32, height as u32, colour)
        .context("encoding PNG")?;
    Ok(buf)
}

/// 8-bit RGB PNG bytes of a planar image in [0, 1].
pub fn rgb_png(img: &PlanarRgb) -> Result<Vec<u8>> {
    Ok(rgb_png_mean(img)?.0)
}

/// [`rgb_png`] and the mean of the 8-bit values / 255 (the written image's mean brightness).
pub fn rgb_png_mean(img: &PlanarRgb) -> Result<(Vec<u8>, f64)> {
    let n = img.pixels();
    let (r, g, b) = (img.channel(0), img.channel(1), img.channel(2));
    // round(255 v) for v in [0, 1] (values are clipped to [0, 1] before).
    let q = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    let mut data = vec![0u8; 3 * n];
    for (((px, &r), &g), &b) in data.chunks_exact_mut(3).zip(r).zip(g).zip(b) {
        px[0] = q(r);
        px[1] = q(g);
        px[2] = q(b);
    }
    let mean =
        data.iter().map(|&v| u64::from(v)).sum::<u64>() as f64 / (255.0 * data.len().max(1) as f64);
    let png = encode_png(
        img.width(),
        img.height(),
        &data,
        image::ExtendedColorType::Rgb8,
    )?;
    Ok((png, mean))
}

/// KITTI 16-bit depth PNG bytes: `round(256 d)`, 0 where `d` is not finite or beyond 65535 / 256 m.
pub fn depth_png(width: usize, height: usize, depth: &[f32]) -> Result<Vec<u8>> {
    let mut be = vec![0u8; depth.len() * 2];
    for (px, &d) in be.chunks_exact_mut(2).zip(depth) {
        let v = d * DEPTH_PNG_SCALE;
        // round(v) for v > 0 is floor(v + 0.5), exact in f32 here (no libm call); the range test also
        // rejects NaN and infinity.
        let q = if v > 0.0 && v <= f32::from(u16::MAX) {
            (v + 0.5) as u16
        } else {
            0
        };
        px.copy_from_slice(&q.to_ne_bytes());
    }
    encode_png(width, height, &be, image::ExtendedColorType::L16)
}

/// C's `%.{prec}e` (KITTI's number format): `7.188560000000e+02`, `0.000000000000e+00`.
pub fn sci(v: f64, prec: usize) -> String {
    let r = format!("{v:.prec$e}");
    match r.split_once('e') {
        Some((m, e)) => {
            let exp: i32 = e.parse().unwrap_or(0);
            let sign = if exp < 0 { '-' } else { '+' };
            format!("{m}e{sign}{:02}", exp.abs())
        }
        None => r,
    }
}

fn frame_name(k: usize) -> String {
    format!("{k:06}.png")
}

fn fmt_row(m: &[[f64; 4]; 4]) -> String {
    let mut s = String::new();
    for (i, row) in m.iter().take(3).enumerate() {
        for (j, v) in row.iter().enumerate() {
            if i + j > 0 {
                s.push(' ');
            }
            s.push_str(&sci(*v, 12));
        }
    }
    s
}

fn invert_rigid(m: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = m[j][i];
        }
        out[i][3] = -(0..3).map(|j| m[j][i] * m[j][3]).sum::<f64>();
    }
    out[3][3] = 1.0;
    out
}

fn matmul(a: &[[f64; 4]; 4], b: &[[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            out[i][j] = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// KITTI poses of a path: `P_k = inv(C_0) C_k` (camera-to-world, world = first camera), 4x4.
pub fn kitti_poses(path: &CameraPath) -> Vec<[[f64; 4]; 4]> {
    let c0 = invert_rigid(&path.pose(0).matrix());
    (0..path.frames())
        .map(|k| matmul(&c0, &path.pose(k).matrix()))
        .collect()
}

/// `calib.txt`, `times.txt` and `poses/XX.txt` of one sequence.
pub fn write_sequence_files(
    out: &Path,
    seq: &str,
    cam: &Camera,
    drive: &Drive,
    right: bool,
) -> Result<()> {
    let dir = out.join("sequences").join(seq);
    let subs: &[&str] = if right {
        &["image_2", "image_2_clear", "depth", "image_3"]
    } else {
        &["image_2", "image_2_clear", "depth"]
    };
    for sub in subs {
        std::fs::create_dir_all(dir.join(sub))
            .with_context(|| format!("creating {}", dir.join(sub).display()))?;
    }
    let poses_dir = out.join("poses");
    std::fs::create_dir_all(&poses_dir)
        .with_context(|| format!("creating {}", poses_dir.display()))?;
    // P = K [I | t], t = (-fx b, 0, 0) for the right cameras; cameras 0 and 2 coincide (as do 1 and 3).
    let p = |tx: f64| -> String {
        let v = [
            cam.fx, 0.0, cam.cx, tx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ];
        v.iter().map(|x| sci(*x, 12)).collect::<Vec<_>>().join(" ")
    };
    let left = p(0.0);
    let right = p(-cam.fx * STEREO_BASELINE);
    // Tr (velodyne to camera 0): the usual axis permutation, LiDAR x forward, y left, z up.
    let tr = "0.000000000000e+00 -1.000000000000e+00 0.000000000000e+00 0.000000000000e+00 \
              0.000000000000e+00 0.000000000000e+00 -1.000000000000e+00 0.000000000000e+00 \
              1.000000000000e+00 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00";
    let calib = format!("P0: {left}\nP1: {right}\nP2: {left}\nP3: {right}\nTr: {tr}\n");
    write_atomic(&dir.join("calib.txt"), calib.as_bytes())?;
    let (times, poses): (String, String) = match drive {
        Drive::Grid(path) => (
            (0..path.frames())
                .map(|k| sci(k as f64 * FRAME_PERIOD, 6) + "\n")
                .collect(),
            kitti_poses(path)
                .iter()
                .map(|m| fmt_row(m) + "\n")
                .collect(),
        ),
        // KITTI's own lines, verbatim: the written poses and times are the ground truth.
        Drive::Kitti(t) => (
            kitti::first_lines(kitti::TIMES_TXT[t.seq], t.frames()).to_string(),
            kitti::first_lines(kitti::POSES_TXT[t.seq], t.frames()).to_string(),
        ),
    };
    write_atomic(&dir.join("times.txt"), times.as_bytes())?;
    write_atomic(&poses_dir.join(format!("{seq}.txt")), poses.as_bytes())
}

/// Illumination change, then fog: `(J', I)` with `J' = illum(J)` and `I = J' t + A (1 - t)`.
pub fn degrade(
    clear: PlanarRgb,
    depth: &[f32],
    w: &SequenceWorld,
    beta: f64,
    k: usize,
) -> Result<(PlanarRgb, PlanarRgb)> {
    let cam = &w.cam;
    let lit = w.illum.apply(clear, k)?;
    if beta == 0.0 {
        return Ok((lit.clone(), lit));
    }
    let fog_depth: Vec<f32> = depth
        .iter()
        .map(|&d| if d.is_finite() { d } else { SKY_FOG_DEPTH })
        .collect();
    let depth = Plane::new(cam.width, cam.height, fog_depth)?;
    let fog = synthesize_fog(
        &lit,
        &depth,
        &cam.intrinsics(),
        &FogParams::new(beta as f32),
    )?;
    Ok((lit, fog.foggy))
}

/// Renders, degrades and writes frame `k` of sequence `seq` (skipped when all its files exist); returns
/// the mean brightness of its clear (illuminated) image, all pixels and channels, as written.
pub fn write_frame(
    out: &Path,
    seq: &str,
    w: &SequenceWorld,
    cfg: &SynthConfig,
    k: usize,
) -> Result<f64> {
    let (scene, cam) = (&w.scene, &w.cam);
    let dir = out.join("sequences").join(seq);
    let name = frame_name(k);
    let mut targets = vec![
        dir.join("image_2").join(&name),
        dir.join("image_2_clear").join(&name),
        dir.join("depth").join(&name),
    ];
    if cfg.right {
        targets.push(dir.join("image_3").join(&name));
    }
    if targets.iter().all(|p| p.exists()) {
        return super::illum::mean_brightness(&targets[1]);
    }
    let pose = w.drive.pose(k);
    let frame = render_aa(scene, cam, &pose, cfg.antialias);
    let clear = PlanarRgb::new(frame.width, frame.height, frame.rgb)?;
    let (lit, foggy) = degrade(clear, &frame.depth, w, cfg.beta, k)?;
    write_atomic(&targets[0], &rgb_png(&foggy)?)?;
    let (clear_png, mean) = rgb_png_mean(&lit)?;
    write_atomic(&targets[1], &clear_png)?;
    write_atomic(
        &targets[2],
        &depth_png(cam.width, cam.height, &frame.depth)?,
    )?;
    if cfg.right {
        let right = render_aa(
            scene,
            cam,
            &pose.shifted_right(STEREO_BASELINE as f32),
            cfg.antialias,
        );
        let clear = PlanarRgb::new(right.width, right.height, right.rgb)?;
        let (_, foggy) = degrade(clear, &right.depth, w, cfg.beta, k)?;
        write_atomic(&targets[3], &rgb_png(&foggy)?)?;
    }
    Ok(mean)
}

/// Depth range of the sample picture's colour map (m).
const SAMPLE_NEAR: f32 = 2.0;
const SAMPLE_FAR: f32 = 120.0;

/// Colour for a normalised inverse depth `x` in [0, 1] (dark blue far, yellow near).
fn depth_colour(x: f32) -> [u8; 3] {
    let x = x.clamp(0.0, 1.0);
    let r = (1.5 * x).min(1.0);
    let g = (x * x * 1.2).min(1.0);
    let b = (0.5 + 0.5 * (1.0 - x)) * (1.0 - x * x);
    [(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8]
}

/// The README picture: clear, foggy and colour-mapped depth of frame 0 of sequence `seq`, stacked.
pub fn write_sample(world: &Path, seq: &str, out: &Path, size: ImageSize) -> Result<()> {
    let dir = world.join("sequences").join(seq);
    let name = frame_name(0);
    let load_rgb = |sub: &str| -> Result<image::RgbImage> {
        let p = dir.join(sub).join(&name);
        Ok(image::open(&p)
            .with_context(|| format!("reading {}", p.display()))?
            .to_rgb8())
    };
    let clear = load_rgb("image_2_clear")?;
    let foggy = load_rgb("image_2")?;
    let dp = dir.join("depth").join(&name);
    let depth = image::open(&dp)
        .with_context(|| format!("reading {}", dp.display()))?
        .to_luma16();
    let (w, h) = (size.width as u32, size.height as u32);
    let mut canvas = image::RgbImage::new(w, 3 * h);
    for y in 0..h {
        for x in 0..w {
            canvas.put_pixel(x, y, *clear.get_pixel(x, y));
            canvas.put_pixel(x, y + h, *foggy.get_pixel(x, y));
            let d = f32::from(depth.get_pixel(x, y)[0]) / DEPTH_PNG_SCALE;
            // Log depth between SAMPLE_NEAR and SAMPLE_FAR metres, near = bright.
            let t = ((SAMPLE_FAR.ln() - d.max(1e-3).ln()) / (SAMPLE_FAR.ln() - SAMPLE_NEAR.ln()))
                .clamp(0.0, 1.0);
            let c = if d > 0.0 { depth_colour(t) } else { [0, 0, 0] };
            canvas.put_pixel(x, y + 2 * h, image::Rgb(c));
        }
    }
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    let bytes = encode_png(
        w as usize,
        3 * h as usize,
        canvas.as_raw(),
        image::ExtendedColorType::Rgb8,
    )?;
    write_atomic(out, &bytes)
}
