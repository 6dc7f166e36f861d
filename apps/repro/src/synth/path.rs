//! The camera path: a random drive on the street grid, in the right-hand lane, with rounded turns and a
//! smooth speed profile.
//!
//! The street centreline visits grid intersections `(i, j)` (position `(i P, j P)` in X-Z, `P` the block
//! pitch), going straight, left or right at each; every turn is a quarter circle of centreline radius
//! [`TURN_RADIUS`] (a fillet), so the heading is continuous. The camera runs [`LANE_OFFSET`] to the right
//! of the centreline (so on arcs its radius is `R - s o`, `s = +1` right, `-1` left) at height
//! [`CAMERA_HEIGHT`], looking along the path tangent, level (no pitch or roll).
//! Speed per frame `v_k = 1 + 0.35 sin(2 pi k / T1 + p1) + 0.15 sin(2 pi k / T2 + p2)` metres, which lies
//! in [0.5, 1.5] by construction; positions are at camera arc length `s_k = s_0 + sum_{m<k} v_m`.

use std::f32::consts::FRAC_PI_2;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::geom::Vec3;
use super::scene::BLOCK_PITCH;

/// Camera height above the road (m), as KITTI's.
pub const CAMERA_HEIGHT: f32 = 1.65;
/// Camera offset to the right of the street centreline (m): the middle of the right-hand lane.
pub const LANE_OFFSET: f32 = 1.75;
/// Centreline radius of a turn (m).
pub const TURN_RADIUS: f32 = 10.0;
/// Mean, slow and fast amplitudes of the speed profile (m per frame).
const SPEED_MEAN: f32 = 1.0;
const SPEED_SLOW_AMP: f32 = 0.35;
const SPEED_FAST_AMP: f32 = 0.15;

/// A camera pose: world-from-camera rotation (rows) and camera centre (world frame, Y down).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CamPose {
    /// Row-major `R_world_cam`; its columns are the camera's x (right), y (down), z (forward) axes.
    pub rot: [[f32; 3]; 3],
    /// Camera centre in the world (m).
    pub pos: Vec3,
}

impl CamPose {
    /// Level camera at `pos` with heading `psi` (radians; 0 looks along +Z, pi/2 along +X).
    pub fn level(pos: Vec3, psi: f32) -> Self {
        let (s, c) = psi.sin_cos();
        Self {
            rot: [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
            pos,
        }
    }

    /// Rotates a camera-frame vector into the world frame.
    #[inline]
    pub fn rotate(&self, v: Vec3) -> Vec3 {
        let r = &self.rot;
        Vec3::new(
            r[0][0] * v.x + r[0][1] * v.y + r[0][2] * v.z,
            r[1][0] * v.x + r[1][1] * v.y + r[1][2] * v.z,
            r[2][0] * v.x + r[2][1] * v.y + r[2][2] * v.z,
        )
    }

    /// The pose shifted by `dx` metres along its own x axis (the right camera of a stereo rig).
    pub fn shifted_right(&self, dx: f32) -> Self {
        let x_axis = Vec3::new(self.rot[0][0], self.rot[1][0], self.rot[2][0]);
        Self {
            rot: self.rot,
            pos: self.pos + x_axis * dx,
        }
    }

    /// The 4x4 world-from-camera matrix in f64.
    pub fn matrix(&self) -> [[f64; 4]; 4] {
        let mut m = [[0.0; 4]; 4];
        for (i, row) in m.iter_mut().take(3).enumerate() {
            for (j, v) in row.iter_mut().take(3).enumerate() {
                *v = f64::from(self.rot[i][j]);
            }
        }
        m[0][3] = f64::from(self.pos.x);
        m[1][3] = f64::from(self.pos.y);
        m[2][3] = f64::from(self.pos.z);
        m[3][3] = 1.0;
        m
    }
}

#[derive(Clone, Copy, Debug)]
enum Seg {
    /// Straight: camera start point (x, z), unit direction, length.
    Line {
        p0: (f32, f32),
        dir: (f32, f32),
        len: f32,
    },
    /// Turn: arc centre, camera radius, start heading, turn sign (+1 right), length.
    Arc {
        centre: (f32, f32),
        radius: f32,
        psi0: f32,
        sgn: f32,
        len: f32,
    },
}

impl Seg {
    fn len(&self) -> f32 {
        match *self {
            Seg::Line { len, .. } | Seg::Arc { len, .. } => len,
        }
    }
}

/// Unit direction of heading index `k` (0 north +Z, 1 east +X, 2 south, 3 west) in (x, z).
fn dir_of(k: i32) -> (f32, f32) {
    match k.rem_euclid(4) {
        0 => (0.0, 1.0),
        1 => (1.0, 0.0),
        2 => (0.0, -1.0),
        _ => (-1.0, 0.0),
    }
}

/// Camera right vector for a unit direction (x, z): `(dz, -dx)`.
fn right_of(d: (f32, f32)) -> (f32, f32) {
    (d.1, -d.0)
}

/// A drive through the street grid and the per-frame camera poses along it.
#[derive(Clone, Debug)]
pub struct CameraPath {
    segs: Vec<Seg>,
    /// Intersections the centreline passes, in order.
    pub visited: Vec<(i32, i32)>,
    /// Camera arc length of each frame (m).
    pub arc: Vec<f32>,
}

impl CameraPath {
    /// A random drive of `frames` frames.
    pub fn generate(frames: usize, rng: &mut ChaCha8Rng) -> Self {
        let t1 = rng.gen_range(80.0..160.0f32);
        let t2 = rng.gen_range(25.0..50.0f32);
        let (p1, p2) = (
            rng.gen_range(0.0..std::f32::consts::TAU),
            rng.gen_range(0.0..std::f32::consts::TAU),
        );
        let s0 = rng.gen_range(0.0..BLOCK_PITCH * 0.4);
        let mut arc = Vec::with_capacity(frames);
        let mut s = s0;
        for k in 0..frames {
            arc.push(s);
            s += speed(k as f32, t1, t2, p1, p2);
        }
        let needed = s + 2.0 * BLOCK_PITCH;

        let r = TURN_RADIUS;
        let o = LANE_OFFSET;
        let mut heading = rng.gen_range(0..4);
        let mut at = (0i32, 0i32);
        let mut visited = vec![at];
        let mut segs = Vec::new();
        let mut total = 0.0;
        let mut turned_in = false; // the current leg starts with a turn (its first R metres are on the arc)
        while total < needed {
            let d = dir_of(heading);
            let next = (at.0 + d.0 as i32, at.1 + d.1 as i32);
            let turn: i32 = match rng.gen_range(0..4) {
                0 => 1,
                1 => -1,
                _ => 0,
            };
            let a = (at.0 as f32 * BLOCK_PITCH, at.1 as f32 * BLOCK_PITCH);
            let b = (next.0 as f32 * BLOCK_PITCH, next.1 as f32 * BLOCK_PITCH);
            let start = if turned_in { r } else { 0.0 };
            let end = BLOCK_PITCH - if turn != 0 { r } else { 0.0 };
            let rt = right_of(d);
            let p0 = (a.0 + d.0 * start + rt.0 * o, a.1 + d.1 * start + rt.1 * o);
            segs.push(Seg::Line {
                p0,
                dir: d,
                len: end - start,
            });
            total += end - start;
            if turn != 0 {
                let sgn = turn as f32;
                let arc_start = (b.0 - d.0 * r, b.1 - d.1 * r);
                let centre = (arc_start.0 + sgn * r * rt.0, arc_start.1 + sgn * r * rt.1);
                let radius = r - sgn * o;
                let len = radius * FRAC_PI_2;
                segs.push(Seg::Arc {
                    centre,
                    radius,
                    psi0: heading as f32 * FRAC_PI_2,
                    sgn,
                    len,
                });
                total += len;
            }
            heading += turn;
            turned_in = turn != 0;
            at = next;
            visited.push(at);
        }
        Self { segs, visited, arc }
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.arc.len()
    }

    /// Camera position (X, Z) and heading at camera arc length `s`.
    pub fn at_arc(&self, s: f32) -> (f32, f32, f32) {
        let mut s = s.max(0.0);
        let last = self.segs.len().saturating_sub(1);
        for (n, seg) in self.segs.iter().enumerate() {
            if s <= seg.len() || n == last {
                return match *seg {
                    Seg::Line { p0, dir, .. } => {
                        (p0.0 + dir.0 * s, p0.1 + dir.1 * s, dir.0.atan2(dir.1))
                    }
                    Seg::Arc {
                        centre,
                        radius,
                        psi0,
                        sgn,
                        ..
                    } => {
                        let psi = psi0 + sgn * s / radius;
                        let rt = (psi.cos(), -psi.sin());
                        (
                            centre.0 - sgn * radius * rt.0,
                            centre.1 - sgn * radius * rt.1,
                            psi,
                        )
                    }
                };
            }
            s -= seg.len();
        }
        (0.0, 0.0, 0.0)
    }

    /// Pose of frame `k` (world from camera).
    pub fn pose(&self, k: usize) -> CamPose {
        let (x, z, psi) = self.at_arc(self.arc[k.min(self.arc.len().saturating_sub(1))]);
        CamPose::level(Vec3::new(x, -CAMERA_HEIGHT, z), psi)
    }
}

/// Speed of frame `k` (m per frame), in [0.5, 1.5].
fn speed(k: f32, t1: f32, t2: f32, p1: f32, p2: f32) -> f32 {
    use std::f32::consts::TAU;
    SPEED_MEAN
        + SPEED_SLOW_AMP * (TAU * k / t1 + p1).sin()
        + SPEED_FAST_AMP * (TAU * k / t2 + p2).sin()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn path_is_continuous_with_bounded_speed_and_smooth_heading() {
        for seed in 0..6 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let path = CameraPath::generate(400, &mut rng);
            for k in 1..path.frames() {
                let a = path.pose(k - 1);
                let b = path.pose(k);
                let step = (b.pos - a.pos).norm();
                assert!(
                    (0.49..=1.5).contains(&step),
                    "seed {seed} frame {k}: step {step}"
                );
                let psi_a = a.rot[0][2].atan2(a.rot[0][0]);
                let psi_b = b.rot[0][2].atan2(b.rot[0][0]);
                let mut dpsi = psi_b - psi_a;
                dpsi = (dpsi + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU)
                    - std::f32::consts::PI;
                // At most 1.5 m of arc on the tightest camera radius per frame: no jumps.
                assert!(
                    dpsi.abs() <= 1.5 / (TURN_RADIUS - LANE_OFFSET) + 1e-4,
                    "heading jump {dpsi}"
                );
                assert_eq!(b.pos.y, -CAMERA_HEIGHT);
            }
        }
    }

    #[test]
    fn segment_joints_are_continuous() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let path = CameraPath::generate(600, &mut rng);
        let mut s = 0.0;
        for seg in &path.segs {
            s += seg.len();
            let (x0, z0, p0) = path.at_arc(s - 1e-3);
            let (x1, z1, p1) = path.at_arc(s + 1e-3);
            assert!(
                ((x1 - x0).powi(2) + (z1 - z0).powi(2)).sqrt() < 1e-2,
                "position jump at {s}"
            );
            let dp = (p1 - p0 + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU)
                - std::f32::consts::PI;
            assert!(dp.abs() < 1e-2, "heading jump at {s}: {p0} -> {p1}");
        }
        // The drive turns at least once in 600 frames for this seed and every turn is a quarter circle.
        assert!(path.segs.iter().any(|s| matches!(s, Seg::Arc { .. })));
    }
}
