//! The head camera: a seated wearer looking at the table, with smooth small head motion every frame.

use rand::Rng;

use super::geometry::{Pose, Rot3, Vec3, v3};

/// Frames per second of the synthetic recordings.
pub const FPS: f64 = crate::layout::CAMERA_FPS;

/// A sum of sines: a smooth random signal of amplitude about `amp`.
#[derive(Debug, Clone)]
struct Wobble {
    terms: Vec<(f64, f64, f64)>,
}

impl Wobble {
    fn random(rng: &mut impl Rng, amp: f64) -> Wobble {
        let terms = (0..3)
            .map(|_| {
                (
                    amp * rng.random_range(0.3..0.6),
                    rng.random_range(0.15..0.9) * std::f64::consts::TAU,
                    rng.random_range(0.0..std::f64::consts::TAU),
                )
            })
            .collect();
        Wobble { terms }
    }

    fn at(&self, t: f64) -> f64 {
        self.terms
            .iter()
            .map(|&(a, w, p)| a * (w * t + p).sin())
            .sum()
    }
}

/// Per-recording head motion: base eye position plus translation and rotation wobbles.
#[derive(Debug, Clone)]
pub struct HeadMotion {
    eye: Vec3,
    shift: [Wobble; 3],
    turn: [Wobble; 3],
}

impl HeadMotion {
    /// A wearer seated at the origin, eyes `eye_height` above the floor.
    pub fn random(rng: &mut impl Rng, eye_height: f64) -> HeadMotion {
        HeadMotion {
            eye: v3(
                rng.random_range(-0.03..0.03),
                rng.random_range(-0.02..0.04),
                eye_height,
            ),
            shift: [
                Wobble::random(rng, 0.015),
                Wobble::random(rng, 0.015),
                Wobble::random(rng, 0.01),
            ],
            turn: [
                Wobble::random(rng, 0.012),
                Wobble::random(rng, 0.015),
                Wobble::random(rng, 0.01),
            ],
        }
    }

    /// The shoulder of the reaching (right) arm, world, fixed to the body.
    pub fn shoulder(&self) -> Vec3 {
        self.eye + v3(0.19, -0.04, -0.24)
    }

    /// Camera-to-world pose of frame `frame` looking at `gaze` (camera x right, y down, z forward).
    pub fn pose(&self, frame: usize, gaze: Vec3) -> Pose {
        let t = frame as f64 / FPS;
        let eye = self.eye
            + v3(
                self.shift[0].at(t),
                self.shift[1].at(t),
                self.shift[2].at(t),
            );
        let fwd = (gaze - eye).normalized();
        let right = fwd.cross(v3(0.0, 0.0, 1.0)).normalized();
        let down = fwd.cross(right);
        let look = Rot3 {
            cols: [right, down, fwd],
        };
        let jitter = Rot3::axis_angle(v3(1.0, 0.0, 0.0), self.turn[0].at(t))
            .compose(&Rot3::axis_angle(v3(0.0, 1.0, 0.0), self.turn[1].at(t)))
            .compose(&Rot3::axis_angle(v3(0.0, 0.0, 1.0), self.turn[2].at(t)));
        Pose {
            r: look.compose(&jitter),
            t: eye,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn camera_looks_at_gaze_with_y_down() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let head = HeadMotion::random(&mut rng, 1.25);
        let gaze = v3(0.0, 0.6, 0.75);
        let pose = head.pose(10, gaze);
        let p = pose.apply_inverse(gaze);
        // Within the small jitter of the optical axis, in front of the camera.
        assert!(p.z > 0.5 && (p.x / p.z).abs() < 0.08 && (p.y / p.z).abs() < 0.08);
        // A point above the gaze appears higher in the image (smaller y).
        let above = pose.apply_inverse(gaze + v3(0.0, 0.0, 0.1));
        assert!(above.y / above.z < p.y / p.z);
        let r = pose.r;
        assert!((r.cols[0].cross(r.cols[1]) - r.cols[2]).norm() < 1e-12);
    }
}
