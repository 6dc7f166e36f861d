//! The few files of one KITTI odometry-layout sequence that evaluation reads: frames,
//! ground-truth poses, times and dense depth PNGs when present (the embedded
//! world writes `sequences/XX/depth/`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use tch::Tensor;

/// One sequence's files.
#[derive(Debug, Clone)]
pub struct SequenceFiles {
    /// Sequence name (`09`).
    pub name: String,
    /// Sorted frame images.
    pub images: Vec<PathBuf>,
    /// `sequences/XX/depth/` when it exists.
    pub depth_dir: Option<PathBuf>,
    /// `poses/XX.txt` when it exists.
    pub poses: Option<PathBuf>,
    /// `sequences/XX/times.txt` when it exists.
    pub times: Option<PathBuf>,
}

pub use crate::fsutil::list_files;

impl SequenceFiles {
    /// Opens `root/sequences/<name>/<camera>` (and its poses, times, depth).
    pub fn open(root: &Path, name: &str, camera: &str) -> Result<Self> {
        let seq_dir = root.join("sequences").join(name);
        let img_dir = seq_dir.join(camera);
        let images = list_files(&img_dir, "png")?;
        if images.is_empty() {
            bail!("{}: no PNG frames", img_dir.display());
        }
        let depth_dir = Some(seq_dir.join("depth")).filter(|d| d.is_dir());
        let poses = Some(root.join("poses").join(format!("{name}.txt"))).filter(|p| p.is_file());
        let times = Some(seq_dir.join("times.txt")).filter(|p| p.is_file());
        Ok(Self {
            name: name.to_string(),
            images,
            depth_dir,
            poses,
            times,
        })
    }
}

/// Loads a PNG as RGB (gray repeated) resized to `(height, width)`: a (3, H, W) f32 tensor in [0, 1].
pub fn load_image(path: &Path, height: usize, width: usize) -> Result<Tensor> {
    let img = image::open(path)
        .with_context(|| format!("reading image {}", path.display()))?
        .to_rgb8();
    let img = if img.width() as usize != width || img.height() as usize != height {
        image::imageops::resize(
            &img,
            width as u32,
            height as u32,
            image::imageops::FilterType::Triangle,
        )
    } else {
        img
    };
    let data: Vec<f32> = img.as_raw().iter().map(|&v| f32::from(v) / 255.0).collect();
    Ok(Tensor::from_slice(&data)
        .view([height as i64, width as i64, 3])
        .permute([2, 0, 1])
        .contiguous())
}

/// Writes a (3, H, W) tensor in [0, 1] as an RGB PNG (atomically).
pub fn save_rgb(path: &Path, t: &Tensor) -> Result<()> {
    let t = t.detach().to_device(tch::Device::Cpu).clamp(0.0, 1.0);
    let s = t.size();
    let (c, h, w) = (s[0], s[1], s[2]);
    let t = if c == 1 {
        t.expand([3, h, w], false)
    } else {
        t
    };
    let bytes: Vec<u8> =
        Vec::<f32>::try_from(&(t.permute([1, 2, 0]).contiguous().view([-1]) * 255.0).round())?
            .into_iter()
            .map(|v| v as u8)
            .collect();
    let img = image::RgbImage::from_raw(w as u32, h as u32, bytes).context("image buffer")?;
    save_png(path, &image::DynamicImage::ImageRgb8(img))
}

/// Saves a PNG under a temporary name and renames it ([`crate::fsutil::write_png`]).
pub fn save_png(path: &Path, img: &image::DynamicImage) -> Result<()> {
    crate::fsutil::write_png(path, img)
}
