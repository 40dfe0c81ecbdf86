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

/// A point cloud from a rendered frame's depth, as the authors' rgbd2pointcloud step makes one:
/// every pixel back-projected into the camera frame with its colour in [0, 1] (Open3D's RGB),
/// then voxel-downsampled (Open3D's `voxel_down_sample`: the mean position and colour of the
/// points in each cube of a grid anchored half a voxel below the cloud's minimum) with a voxel
/// size refined from 5 cm until at least `min_points` points remain (all pixels when the frame
/// has fewer). Voxels come in the order of their first pixel. Returns
/// (xyz, colour), each (P, 3) row-major.
pub fn point_cloud(frame: &Frame, k: &Intrinsics, min_points: usize) -> (Vec<f32>, Vec<f32>) {
    let mut xyz = Vec::with_capacity(frame.width * frame.height);
    for py in 0..frame.height {
        for px in 0..frame.width {
            let z = f64::from(frame.depth[py * frame.width + px]);
            let uv = [
                (px as f64 + 0.5) / f64::from(k.width),
                (py as f64 + 0.5) / f64::from(k.height),
            ];
            xyz.push(k.back_project_normalized(uv, z));
        }
    }
    let rgb: Vec<[f64; 3]> = frame
        .rgb
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]].map(|v| f64::from(v) / 255.0))
        .collect();
    let mut voxel = 0.05;
    let mut cloud = voxel_down_sample(&xyz, &rgb, voxel);
    for _ in 0..8 {
        let n = cloud.0.len() / 3;
        if n >= min_points || n == xyz.len() {
            break;
        }
        // A surface's voxel count grows as 1 / size^2; aim 5% past the target.
        voxel *= (n as f64 / (min_points as f64 * 1.05)).sqrt();
        cloud = voxel_down_sample(&xyz, &rgb, voxel);
    }
    if cloud.0.len() / 3 < min_points {
        let flat = |v: &[[f64; 3]]| v.iter().flatten().map(|&x| x as f32).collect();
        return (flat(&xyz), flat(&rgb));
    }
    cloud
}

/// Open3D's voxel downsampling of `xyz` with colours `rgb` at voxel edge `size` (metres).
fn voxel_down_sample(xyz: &[[f64; 3]], rgb: &[[f64; 3]], size: f64) -> (Vec<f32>, Vec<f32>) {
    let mut low = [f64::INFINITY; 3];
    for p in xyz {
        for (l, v) in low.iter_mut().zip(p) {
            *l = l.min(*v);
        }
    }
    let origin = low.map(|l| l - size * 0.5);
    let mut slot = std::collections::HashMap::with_capacity(xyz.len() / 4);
    let mut sums: Vec<VoxelSum> = Vec::new();
    for (p, c) in xyz.iter().zip(rgb) {
        let key = [0, 1, 2].map(|i| ((p[i] - origin[i]) / size).floor() as i64);
        let at = *slot.entry(key).or_insert_with(|| {
            sums.push(VoxelSum::default());
            sums.len() - 1
        });
        let s = &mut sums[at];
        for i in 0..3 {
            s.xyz[i] += p[i];
            s.rgb[i] += c[i];
        }
        s.count += 1.0;
    }
    let mean = |pick: fn(&VoxelSum) -> [f64; 3]| {
        sums.iter()
            .flat_map(|s| pick(s).map(|v| (v / s.count) as f32))
            .collect()
    };
    (mean(|s| s.xyz), mean(|s| s.rgb))
}

/// One voxel's sums: positions, colours, points.
#[derive(Default)]
struct VoxelSum {
    xyz: [f64; 3],
    rgb: [f64; 3],
    count: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxels_average_their_points_in_first_seen_order() {
        // Two points share the voxel [0, 0.1)^3 (anchored at min - 0.05), one is alone.
        let xyz = [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.04, 0.02, 0.0]];
        let rgb = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let (p, c) = voxel_down_sample(&xyz, &rgb, 0.1);
        assert_eq!(p.len(), 6);
        let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6);
        assert!(close(&p[..3], &[0.02, 0.01, 0.0]), "{p:?}");
        assert!(close(&c[..3], &[0.5, 0.0, 0.5]), "{c:?}");
        assert!(close(&p[3..], &[0.2, 0.0, 0.0]));
    }
}
