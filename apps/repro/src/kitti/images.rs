//! Image I/O: KITTI frames (8-bit gray or RGB PNG) to [`PlanarRgb`] in `[0, 1]` (gray repeated to
//! three channels), PNG writing, and KITTI 16-bit depth PNGs (value / 256 = metres, 0 = none).
//! Every write goes to a temporary name in the same folder and is renamed into place.

use crate::fsutil::{png_bytes, write_atomic};
use anyhow::{Context, Result, bail};
use fogvo_haze::{PlanarRgb, Plane};
use image::{DynamicImage, ImageBuffer, Luma, Rgb};
use std::path::Path;

/// Scale of KITTI depth PNGs: stored value = metres * 256.
pub const KITTI_DEPTH_SCALE: f32 = 256.0;

/// Whether a file is a single-channel image (as KITTI's `image_0` / `image_1`).
pub fn is_gray(img: &DynamicImage) -> bool {
    matches!(
        img.color(),
        image::ColorType::L8
            | image::ColorType::L16
            | image::ColorType::La8
            | image::ColorType::La16
    )
}

/// Loads an 8-bit gray or colour image as RGB `[0, 1]` planes; gray is repeated to 3 channels.
pub fn load_rgb(path: &Path) -> Result<PlanarRgb> {
    let img =
        image::open(path).with_context(|| format!("{}: cannot decode image", path.display()))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let out = if is_gray(&img) {
        PlanarRgb::from_gray_u8(w, h, img.to_luma8().as_raw())
    } else {
        PlanarRgb::from_interleaved_u8(w, h, img.to_rgb8().as_raw())
    };
    out.with_context(|| format!("{}: bad image", path.display()))
}

/// An RGB image as the bytes of an 8-bit colour PNG (or, with `gray`, an 8-bit luma PNG); `path`
/// names the file in errors.
pub fn rgb_png_bytes(path: &Path, img: &PlanarRgb, gray: bool) -> Result<Vec<u8>> {
    let (w, h) = (img.width() as u32, img.height() as u32);
    let dynimg = if gray {
        let buf: ImageBuffer<Luma<u8>, Vec<u8>> = ImageBuffer::from_raw(w, h, img.to_gray_u8())
            .with_context(|| format!("{}: buffer size", path.display()))?;
        DynamicImage::ImageLuma8(buf)
    } else {
        let buf: ImageBuffer<Rgb<u8>, Vec<u8>> =
            ImageBuffer::from_raw(w, h, img.to_interleaved_u8())
                .with_context(|| format!("{}: buffer size", path.display()))?;
        DynamicImage::ImageRgb8(buf)
    };
    png_bytes(&dynimg, path)
}

/// Writes an RGB image as an 8-bit colour PNG (or, with `gray`, an 8-bit luma PNG), atomically.
pub fn save_rgb_png(path: &Path, img: &PlanarRgb, gray: bool) -> Result<()> {
    write_atomic(path, &rgb_png_bytes(path, img, gray)?)
}

/// Writes a `[0, 1]` plane (a transmission map) as a 16-bit PNG, value = round(t * 65535).
pub fn save_unit_png16(path: &Path, plane: &Plane) -> Result<()> {
    write_atomic(path, &unit_png16_bytes(path, plane)?)
}

/// The bytes of [`save_unit_png16`]'s PNG.
pub fn unit_png16_bytes(path: &Path, plane: &Plane) -> Result<Vec<u8>> {
    let data: Vec<u16> = plane
        .data()
        .iter()
        .map(|&v| (v.clamp(0.0, 1.0) * 65535.0).round() as u16)
        .collect();
    let buf: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(plane.width() as u32, plane.height() as u32, data)
            .with_context(|| format!("{}: buffer size", path.display()))?;
    png_bytes(&DynamicImage::ImageLuma16(buf), path)
}

/// Writes a depth map (metres; <= 0 or non-finite = no value) as a KITTI 16-bit depth PNG:
/// stored value `round(d * 256)`, clamped to 65535 (255.99 m), 0 = no value.
pub fn save_depth_png(path: &Path, depth: &Plane) -> Result<()> {
    write_atomic(path, &depth_png_bytes(path, depth)?)
}

/// The bytes of [`save_depth_png`]'s PNG.
pub fn depth_png_bytes(path: &Path, depth: &Plane) -> Result<Vec<u8>> {
    let data: Vec<u16> = depth
        .data()
        .iter()
        .map(|&d| {
            if d.is_finite() && d > 0.0 {
                (d * KITTI_DEPTH_SCALE).round().clamp(1.0, 65535.0) as u16
            } else {
                0
            }
        })
        .collect();
    let buf: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(depth.width() as u32, depth.height() as u32, data)
            .with_context(|| format!("{}: buffer size", path.display()))?;
    png_bytes(&DynamicImage::ImageLuma16(buf), path)
}

/// Reads a KITTI 16-bit depth PNG to metres (0 = no value).
pub fn load_depth_png(path: &Path) -> Result<Plane> {
    let img = image::open(path)
        .with_context(|| format!("{}: cannot decode depth PNG", path.display()))?;
    if img.color() != image::ColorType::L16 {
        bail!(
            "{}: expected a 16-bit single-channel depth PNG, got {:?}",
            path.display(),
            img.color()
        );
    }
    let buf = img.to_luma16();
    let (w, h) = (buf.width() as usize, buf.height() as usize);
    let data = buf
        .as_raw()
        .iter()
        .map(|&v| f32::from(v) / KITTI_DEPTH_SCALE)
        .collect();
    Plane::new(w, h, data).with_context(|| format!("{}: bad depth map", path.display()))
}
