//! Hash-based procedural noise: integer lattice hash, 2-D and 3-D value noise, a two-octave fractal sum.
//!
//! Value noise `n(p) = lerp(h(floor p + corners), smoothstep(fract p))` with `h` a 32-bit integer hash mapped
//! to [0, 1). Every function is pure: the same point and seed always give the same value (determinism).

/// Hash of a 3-D integer lattice point and a seed to [0, 1).
#[inline]
pub fn hash3(x: i32, y: i32, z: i32, seed: u32) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ (z as u32).wrapping_mul(0xcb1a_b31f)
        ^ seed.wrapping_mul(0x9e37_79b9);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 13;
    // `h >> 8 < 2^24` fits an i32 exactly; converting through i32 is one instruction (u32 -> f32 is not).
    (h >> 8) as i32 as f32 * (1.0 / 16_777_216.0)
}

/// Hash of a 2-D integer lattice point and a seed to [0, 1).
#[inline]
pub fn hash2(x: i32, y: i32, seed: u32) -> f32 {
    hash3(x, y, 0x51ed, seed)
}

/// `1.5 * 2^23`: adding it to an `f32` of magnitude below `2^22` rounds it to the nearest integer, which
/// then sits in the low mantissa bits.
const ROUND_MAGIC: f32 = 12_582_912.0;
/// Bit pattern of [`ROUND_MAGIC`].
const ROUND_MAGIC_BITS: i32 = 0x4b40_0000;

/// `floor(x)` as an integer without a libm call or a saturating float-to-int conversion (exact for
/// |x| < 2^22 = 4,194,304; world coordinates times texture frequencies stay far below that): `r =
/// round(x)` through [`ROUND_MAGIC`]'s bits, then `r - 1` where `r > x`.
#[inline(always)]
pub fn ifloor(x: f32) -> i32 {
    let r = ((x + ROUND_MAGIC).to_bits() as i32).wrapping_sub(ROUND_MAGIC_BITS);
    r - i32::from((r as f32) > x)
}

/// `floor` without a libm call, as a method (exact for |x| < 2^22).
pub trait FastFloor {
    /// `floor(self)`.
    fn ffloor(self) -> Self;
}

impl FastFloor for f32 {
    #[inline(always)]
    fn ffloor(self) -> f32 {
        ifloor(self) as f32
    }
}

#[inline]
fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

/// 2-D value noise in [0, 1) with unit lattice spacing.
#[inline(always)]
pub fn value2(x: f32, y: f32, seed: u32) -> f32 {
    let (ix, iy) = (ifloor(x), ifloor(y));
    let (fx, fy) = (ix as f32, iy as f32);
    let (tx, ty) = (smooth(x - fx), smooth(y - fy));
    let a = hash2(ix, iy, seed);
    let b = hash2(ix + 1, iy, seed);
    let c = hash2(ix, iy + 1, seed);
    let d = hash2(ix + 1, iy + 1, seed);
    let ab = a + (b - a) * tx;
    let cd = c + (d - c) * tx;
    ab + (cd - ab) * ty
}

/// [`value2`] along one row `y` of points visited left to right: the four lattice hashes are computed
/// once per lattice cell instead of once per point (the same arithmetic, so the same values).
pub struct Value2Row {
    iy: i32,
    ty: f32,
    seed: u32,
    /// The lattice column of `h`, `None` before the first point.
    ix: Option<i32>,
    h: [f32; 4],
}

impl Value2Row {
    /// The row `y` of the noise with seed `seed`.
    pub fn new(y: f32, seed: u32) -> Self {
        let iy = ifloor(y);
        Self {
            iy,
            ty: smooth(y - iy as f32),
            seed,
            ix: None,
            h: [0.0; 4],
        }
    }

    /// `value2(x, y, seed)`.
    #[inline(always)]
    pub fn at(&mut self, x: f32) -> f32 {
        let ix = ifloor(x);
        if self.ix != Some(ix) {
            let (iy, seed) = (self.iy, self.seed);
            self.h = [
                hash2(ix, iy, seed),
                hash2(ix + 1, iy, seed),
                hash2(ix, iy + 1, seed),
                hash2(ix + 1, iy + 1, seed),
            ];
            self.ix = Some(ix);
        }
        let tx = smooth(x - ix as f32);
        let [a, b, c, d] = self.h;
        let ab = a + (b - a) * tx;
        let cd = c + (d - c) * tx;
        ab + (cd - ab) * self.ty
    }
}

/// 3-D value noise in [0, 1) with unit lattice spacing.
#[inline(always)]
pub fn value3(x: f32, y: f32, z: f32, seed: u32) -> f32 {
    let (ix, iy, iz) = (ifloor(x), ifloor(y), ifloor(z));
    let (fx, fy, fz) = (ix as f32, iy as f32, iz as f32);
    let (tx, ty, tz) = (smooth(x - fx), smooth(y - fy), smooth(z - fz));
    let mut layer = [0.0f32; 2];
    for (k, l) in layer.iter_mut().enumerate() {
        let zk = iz + k as i32;
        let a = hash3(ix, iy, zk, seed);
        let b = hash3(ix + 1, iy, zk, seed);
        let c = hash3(ix, iy + 1, zk, seed);
        let d = hash3(ix + 1, iy + 1, zk, seed);
        let ab = a + (b - a) * tx;
        let cd = c + (d - c) * tx;
        *l = ab + (cd - ab) * ty;
    }
    layer[0] + (layer[1] - layer[0]) * tz
}

/// Two octaves of 2-D value noise, `(2 n(p) + n(2.7 p)) / 3`, in [0, 1).
#[inline]
pub fn fbm2(x: f32, y: f32, seed: u32) -> f32 {
    (2.0 * value2(x, y, seed) + value2(2.7 * x + 11.3, 2.7 * y - 7.1, seed ^ 0xa5a5)) * (1.0 / 3.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value2_row_matches_value2_bit_for_bit() {
        for (y, seed) in [(0.3f32, 7u32), (-2.75, 11), (5.0, 0xdead_beef), (0.0104, 3)] {
            let mut row = Value2Row::new(y, seed);
            for k in 0..2000 {
                let x = k as f32 * (1.0 / 96.0) + 0.004 * 37.0 - 3.0;
                assert_eq!(
                    row.at(x).to_bits(),
                    value2(x, y, seed).to_bits(),
                    "x {x} y {y}"
                );
            }
        }
    }

    #[test]
    fn noise_is_in_unit_range_and_deterministic() {
        for i in 0..2000 {
            let x = i as f32 * 0.137 - 50.0;
            let y = i as f32 * 0.291 + 3.0;
            let a = value2(x, y, 7);
            assert!((0.0..1.0).contains(&a));
            assert_eq!(a, value2(x, y, 7));
            let b = value3(x, y, -x, 3);
            assert!((0.0..1.0).contains(&b));
            assert!((0.0..1.0).contains(&fbm2(x, y, 1)));
        }
        // Different seeds give different fields; the hash is not constant.
        let mean: f32 = (0..1000).map(|i| hash2(i, 3 * i, 1)).sum::<f32>() / 1000.0;
        assert!((mean - 0.5).abs() < 0.05, "hash mean {mean}");
        assert_ne!(value2(0.5, 0.5, 1), value2(0.5, 0.5, 2));
    }

    #[test]
    fn ifloor_matches_floor() {
        let mut vals = vec![
            0.0f32,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            4_194_303.5,
            -4_194_303.5,
        ];
        vals.extend((-20_000..20_000).map(|i| i as f32 * 0.0731 + 0.013));
        vals.extend((-2000..2000).map(|i| i as f32));
        vals.extend(
            (0..200).map(|i| (i as f32 * 20_971.4).copysign(if i % 2 == 0 { 1.0 } else { -1.0 })),
        );
        for x in vals {
            for y in [
                x,
                f32::from_bits(x.to_bits() + 1),
                f32::from_bits(x.to_bits().wrapping_sub(1)),
            ]
            .into_iter()
            .filter(|y| y.is_finite())
            {
                assert_eq!(ifloor(y), y.floor() as i32, "floor({y})");
                assert_eq!(y.ffloor(), y.floor(), "ffloor({y})");
            }
        }
    }

    #[test]
    fn value_noise_is_continuous_across_lattice_lines() {
        let e = 1e-4;
        for i in -5..5 {
            let x = i as f32;
            let l = value2(x - e, 0.3, 9);
            let r = value2(x + e, 0.3, 9);
            assert!((l - r).abs() < 1e-2, "jump at {x}: {l} vs {r}");
        }
    }
}
