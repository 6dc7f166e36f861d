//! CPU image types: [`PlanarRgb`] (three planes) and [`Plane`] (one channel), `f32`, row-major.
//!
//! Layout: a [`Plane`] of `width x height` stores pixel `(x, y)` at `data[y * width + x]`.
//! A [`PlanarRgb`] stores three such planes one after the other (R, then G, then B):
//! channel `c` of pixel `(x, y)` is `data[c * width * height + y * width + x]`. This is exactly the
//! memory layout of a contiguous `(1, 3, H, W)` NCHW tensor, so conversions are a copy.
//! Colour values are in `[0, 1]`; planes hold whatever the map means (depth in metres,
//! transmission in `[0, 1]`, ...).

use crate::error::{HazeError, Result};
use tch::{Kind, Tensor};

/// ITU-R BT.601 luma weight of red, used for every "gray value" in this crate.
pub const LUMA_R: f32 = 0.299;
/// ITU-R BT.601 luma weight of green.
pub const LUMA_G: f32 = 0.587;
/// ITU-R BT.601 luma weight of blue.
pub const LUMA_B: f32 = 0.114;
/// Scale of an 8-bit channel.
const U8_MAX: f32 = 255.0;

fn check_len(arg: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(HazeError::BufferLength { arg, expected, got })
    }
}

fn check_nonempty(arg: &'static str, width: usize, height: usize) -> Result<()> {
    if width == 0 || height == 0 {
        Err(HazeError::Empty { arg, width, height })
    } else {
        Ok(())
    }
}

/// `Ok` when `got == expected` (both `(width, height)`), else [`HazeError::SizeMismatch`] naming `arg`.
fn check_size(arg: &'static str, expected: (usize, usize), got: (usize, usize)) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(HazeError::SizeMismatch {
            arg,
            expected_w: expected.0,
            expected_h: expected.1,
            got_w: got.0,
            got_h: got.1,
        })
    }
}

/// One `f32` channel of `width x height` pixels, row-major (`data[y * width + x]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl Plane {
    /// Wraps a row-major buffer of `width * height` values.
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        check_nonempty("plane", width, height)?;
        check_len("plane data", width * height, data.len())?;
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Internal constructor for buffers whose length is known to be `width * height`.
    pub(crate) fn from_parts(width: usize, height: usize, data: Vec<f32>) -> Self {
        debug_assert_eq!(data.len(), width * height);
        Self {
            width,
            height,
            data,
        }
    }

    /// A plane with every pixel set to `value`.
    pub fn filled(width: usize, height: usize, value: f32) -> Result<Self> {
        Self::new(width, height, vec![value; width * height])
    }

    /// A plane whose pixel `(x, y)` is `f(x, y)`.
    pub fn from_fn(
        width: usize,
        height: usize,
        mut f: impl FnMut(usize, usize) -> f32,
    ) -> Result<Self> {
        let mut data = Vec::with_capacity(width * height);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Self::new(width, height, data)
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The row-major values.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// The row-major values, mutable.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Consumes the plane, returning its buffer.
    pub fn into_data(self) -> Vec<f32> {
        self.data
    }

    /// Value at `(x, y)`, `None` outside the plane.
    pub fn get(&self, x: usize, y: usize) -> Option<f32> {
        if x < self.width && y < self.height {
            Some(self.data[y * self.width + x])
        } else {
            None
        }
    }

    /// Errors (naming `arg`) unless this plane is `width x height`.
    pub fn check_same_size(&self, arg: &'static str, width: usize, height: usize) -> Result<()> {
        check_size(arg, (width, height), (self.width, self.height))
    }

    /// A `(1, 1, H, W)` float CPU tensor with these values.
    pub fn to_tensor(&self) -> Tensor {
        Tensor::from_slice(&self.data).view([1, 1, self.height as i64, self.width as i64])
    }

    /// Reads a `(1, 1, H, W)`, `(1, H, W)` or `(H, W)` tensor (any device and float kind).
    pub fn from_tensor(t: &Tensor) -> Result<Self> {
        let size = t.size();
        let (h, w) = match size.as_slice() {
            [1, 1, h, w] | [1, h, w] | [h, w] => (*h, *w),
            _ => {
                return Err(HazeError::Shape {
                    arg: "plane tensor",
                    expected: "(1, 1, H, W), (1, H, W) or (H, W)".into(),
                    got: size,
                });
            }
        };
        Self::new(w as usize, h as usize, cpu_f32_values(t)?)
    }
}

/// An RGB image stored as three `f32` planes (R, G, B), values in `[0, 1]`;
/// channel `c` of pixel `(x, y)` is `data[c * width * height + y * width + x]`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarRgb {
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl PlanarRgb {
    /// Wraps a planar buffer of `3 * width * height` values (all R, then all G, then all B).
    pub fn new(width: usize, height: usize, data: Vec<f32>) -> Result<Self> {
        check_nonempty("image", width, height)?;
        check_len("image data", 3 * width * height, data.len())?;
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Internal constructor for buffers whose length is known to be `3 * width * height`.
    pub(crate) fn from_parts(width: usize, height: usize, data: Vec<f32>) -> Self {
        debug_assert_eq!(data.len(), 3 * width * height);
        Self {
            width,
            height,
            data,
        }
    }

    /// An image with every pixel set to `rgb`.
    pub fn filled(width: usize, height: usize, rgb: [f32; 3]) -> Result<Self> {
        let n = width * height;
        let mut data = Vec::with_capacity(3 * n);
        for v in rgb {
            data.extend(std::iter::repeat_n(v, n));
        }
        Self::new(width, height, data)
    }

    /// An image whose pixel `(x, y)` is `f(x, y)` (`[r, g, b]`).
    pub fn from_fn(
        width: usize,
        height: usize,
        mut f: impl FnMut(usize, usize) -> [f32; 3],
    ) -> Result<Self> {
        let n = width * height;
        let mut data = vec![0.0; 3 * n];
        for y in 0..height {
            for x in 0..width {
                let p = f(x, y);
                let i = y * width + x;
                data[i] = p[0];
                data[n + i] = p[1];
                data[2 * n + i] = p[2];
            }
        }
        Self::new(width, height, data)
    }

    /// Converts interleaved 8-bit RGB (`[r, g, b, r, g, b, ...]`, row-major) to `[0, 1]` planes.
    pub fn from_interleaved_u8(width: usize, height: usize, rgb: &[u8]) -> Result<Self> {
        check_len("interleaved rgb8", 3 * width * height, rgb.len())?;
        let n = width * height;
        let mut data = vec![0.0; 3 * n];
        for (i, px) in rgb.chunks_exact(3).enumerate() {
            for c in 0..3 {
                data[c * n + i] = f32::from(px[c]) / U8_MAX;
            }
        }
        Self::new(width, height, data)
    }

    /// Converts 8-bit gray (row-major) to `[0, 1]` planes, the gray value repeated to R, G and B.
    pub fn from_gray_u8(width: usize, height: usize, gray: &[u8]) -> Result<Self> {
        check_len("gray8", width * height, gray.len())?;
        let plane: Vec<f32> = gray.iter().map(|&v| f32::from(v) / U8_MAX).collect();
        let mut data = Vec::with_capacity(3 * plane.len());
        for _ in 0..3 {
            data.extend_from_slice(&plane);
        }
        Self::new(width, height, data)
    }

    /// Interleaved 8-bit RGB, values clamped to `[0, 1]` and rounded.
    pub fn to_interleaved_u8(&self) -> Vec<u8> {
        let n = self.width * self.height;
        let mut out = Vec::with_capacity(3 * n);
        for i in 0..n {
            for c in 0..3 {
                out.push(to_u8(self.data[c * n + i]));
            }
        }
        out
    }

    /// 8-bit gray of the luma (`LUMA_R R + LUMA_G G + LUMA_B B`), clamped and rounded.
    pub fn to_gray_u8(&self) -> Vec<u8> {
        self.gray().data.iter().map(|&v| to_u8(v)).collect()
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of pixels, `width * height`.
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// All values, planar (R plane, G plane, B plane).
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// All values, planar, mutable.
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }

    /// Channel `c` (0 = R, 1 = G, 2 = B) as a row-major slice; `c` is taken modulo 3.
    pub fn channel(&self, c: usize) -> &[f32] {
        let n = self.pixels();
        let c = c % 3;
        &self.data[c * n..(c + 1) * n]
    }

    /// Channel `c` (taken modulo 3) as a mutable row-major slice.
    pub fn channel_mut(&mut self, c: usize) -> &mut [f32] {
        let n = self.pixels();
        let c = c % 3;
        &mut self.data[c * n..(c + 1) * n]
    }

    /// Pixel `(x, y)` as `[r, g, b]`, `None` outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<[f32; 3]> {
        if x < self.width && y < self.height {
            let n = self.pixels();
            let i = y * self.width + x;
            Some([self.data[i], self.data[n + i], self.data[2 * n + i]])
        } else {
            None
        }
    }

    /// The gray (luma) plane `LUMA_R R + LUMA_G G + LUMA_B B`.
    pub fn gray(&self) -> Plane {
        let (r, g, b) = (self.channel(0), self.channel(1), self.channel(2));
        let data = r
            .iter()
            .zip(g)
            .zip(b)
            .map(|((&r, &g), &b)| LUMA_R * r + LUMA_G * g + LUMA_B * b)
            .collect();
        Plane {
            width: self.width,
            height: self.height,
            data,
        }
    }

    /// A `(1, 3, H, W)` float CPU tensor with these values.
    pub fn to_tensor(&self) -> Tensor {
        Tensor::from_slice(&self.data).view([1, 3, self.height as i64, self.width as i64])
    }

    /// Reads a `(1, 3, H, W)` or `(3, H, W)` tensor (any device and float kind).
    pub fn from_tensor(t: &Tensor) -> Result<Self> {
        let size = t.size();
        let (h, w) = match size.as_slice() {
            [1, 3, h, w] | [3, h, w] => (*h, *w),
            _ => {
                return Err(HazeError::Shape {
                    arg: "image tensor",
                    expected: "(1, 3, H, W) or (3, H, W)".into(),
                    got: size,
                });
            }
        };
        Self::new(w as usize, h as usize, cpu_f32_values(t)?)
    }

    /// Errors unless this image is `width x height`.
    pub fn check_same_size(&self, arg: &'static str, width: usize, height: usize) -> Result<()> {
        check_size(arg, (width, height), (self.width, self.height))
    }
}

/// `[0, 1]` float to a rounded, clamped 8-bit value.
fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * U8_MAX).round() as u8
}

/// The values of `t` as contiguous row-major `f32` on the CPU (any device and float kind).
fn cpu_f32_values(t: &Tensor) -> Result<Vec<f32>> {
    let flat = t
        .to_kind(Kind::Float)
        .to_device(tch::Device::Cpu)
        .contiguous()
        .view([-1]);
    Ok(Vec::<f32>::try_from(&flat)?)
}
