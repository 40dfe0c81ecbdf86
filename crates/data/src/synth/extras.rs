//! The v1 file's extra per-recording data: IMU rows and per-frame point clouds.

use rand::Rng;

use super::camera::FPS;
use super::geometry::{Pose, v3};
use super::render::Frame;
use crate::intrinsics::Intrinsics;

/// IMU rows written per frame number.
const IMU_ROWS_PER_FRAME: usize = 3;
/// Standard gravity, m/s^2.
const GRAVITY: f64 = 9.81;

/// IMU rows (M, 7) `[frame, ax, ay, az, gx, gy, gz]` for frames 0..poses.len(): accelerometer
/// (specific force, m/s^2) and gyroscope (rad/s) in the camera frame, from the camera trajectory,
/// with a little sensor noise.
pub fn imu_rows(poses: &[Pose], rng: &mut impl Rng) -> Vec<f64> {
    let n = poses.len();
    let mut rows = Vec::with_capacity(n * IMU_ROWS_PER_FRAME * 7);
    for f in 0..n {
        let (prev, next) = (poses[f.saturating_sub(1)], poses[(f + 1).min(n - 1)]);
        let acc_world = (next.t - poses[f].t * 2.0 + prev.t) * (FPS * FPS) + v3(0.0, 0.0, GRAVITY);
        let acc = poses[f].r.apply_inverse(acc_world);
        let rel = poses[f].r.transpose().compose(&next.r);
        let c = &rel.cols;
        let gyro = v3(c[1].z - c[2].y, c[2].x - c[0].z, c[0].y - c[1].x) * (0.5 * FPS);
        for _ in 0..IMU_ROWS_PER_FRAME {
            let mut noise = || rng.random_range(-0.02..0.02);
            rows.extend([
                f as f64,
                acc.x + noise(),
                acc.y + noise(),
                acc.z + noise(),
                gyro.x + noise(),
                gyro.y + noise(),
                gyro.z + noise(),
            ]);
        }
    }
    rows
}

/// A point cloud from a rendered frame's depth: every `stride`-th pixel back-projected into the
/// camera frame, with its colour in [0, 1]. Returns (xyz, colour), each (P, 3) row-major.
pub fn point_cloud(frame: &Frame, k: &Intrinsics, stride: usize) -> (Vec<f32>, Vec<f32>) {
    let (mut xyz, mut rgb) = (Vec::new(), Vec::new());
    for py in (stride / 2..frame.height).step_by(stride) {
        for px in (stride / 2..frame.width).step_by(stride) {
            let z = f64::from(frame.depth[py * frame.width + px]);
            let uv = [
                (px as f64 + 0.5) / f64::from(k.width),
                (py as f64 + 0.5) / f64::from(k.height),
            ];
            xyz.extend(k.back_project_normalized(uv, z).map(|v| v as f32));
            let o = (py * frame.width + px) * 3;
            rgb.extend(frame.rgb[o..o + 3].iter().map(|&c| f32::from(c) / 255.0));
        }
    }
    (xyz, rgb)
}
