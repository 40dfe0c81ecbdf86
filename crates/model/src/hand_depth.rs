//! The hand's own metric depth (`post.depth = "hand"`): MediaPipe's world landmarks are metric
//! and centred on the hand, in the camera's orientation, and its image landmarks are their
//! projection. The translation that carries the one onto the other solves a linear least-squares
//! problem (3 unknowns, 42 equations); a landmark's depth is its own z plus the translation's.

use egopat3d_data::Intrinsics;
use egopat3d_data::types::HandLandmarks;

/// The camera-frame position of the landmarks' origin (m); None when the world landmarks are
/// unknown (all zero) or the fit is degenerate or behind the camera.
pub fn hand_translation(k: &Intrinsics, hand: &HandLandmarks) -> Option<[f64; 3]> {
    if hand.world.iter().all(|p| p.iter().all(|c| *c == 0.0)) {
        return None;
    }
    let [w, h] = k.size();
    // x + Tx = a (z + Tz) and y + Ty = b (z + Tz), with a, b the rays through the pixels
    let (mut n, mut sa, mut sb, mut saa) = (0.0, 0.0, 0.0, 0.0);
    let (mut r1, mut r2, mut r3) = (0.0, 0.0, 0.0);
    for (xy, world) in hand.xy.iter().zip(&hand.world) {
        let a = (f64::from(xy[0]) * w - k.cx) / k.fx;
        let b = (f64::from(xy[1]) * h - k.cy) / k.fy;
        let [x, y, z] = world.map(f64::from);
        let (e1, e2) = (a * z - x, b * z - y);
        n += 1.0;
        sa += a;
        sb += b;
        saa += a * a + b * b;
        r1 += e1;
        r2 += e2;
        r3 -= a * e1 + b * e2;
    }
    // the normal equations [[n, 0, -sa], [0, n, -sb], [-sa, -sb, saa]] T = [r1, r2, r3]
    let det = n * (n * saa - sb * sb) - sa * sa * n;
    if !det.is_finite() || det.abs() <= 1e-12 {
        return None;
    }
    let tz = (n * r3 + sa * r1 + sb * r2) / (n * saa - sa * sa - sb * sb);
    let t = [(r1 + sa * tz) / n, (r2 + sb * tz) / n, tz];
    (t.iter().all(|c| c.is_finite()) && tz > 0.0).then_some(t)
}

/// The depth (camera z, m) of landmark `landmark` from [`hand_translation`].
pub fn landmark_depth(k: &Intrinsics, hand: &HandLandmarks, landmark: usize) -> Option<f64> {
    let t = hand_translation(k, hand)?;
    let z = t[2] + f64::from(hand.world.get(landmark)?[2]);
    (z > 0.0).then_some(z)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-sized skeleton (m) around its origin, projected by the pinhole formula.
    fn hand_at(t: [f64; 3], k: &Intrinsics) -> HandLandmarks {
        let world: [[f32; 3]; 21] = std::array::from_fn(|j| {
            let (f, s) = ((j / 4) as f64, (j % 4) as f64);
            [
                (0.02 * f - 0.04) as f32,
                (-0.025 * s + 0.01 * f) as f32,
                (0.01 * (f - s) * 0.5) as f32,
            ]
        });
        let xy = std::array::from_fn(|j| {
            let p = world[j].map(f64::from);
            let (x, y, z) = (p[0] + t[0], p[1] + t[1], p[2] + t[2]);
            let [w, h] = k.size();
            [
                ((k.fx * x / z + k.cx) / w) as f32,
                ((k.fy * y / z + k.cy) / h) as f32,
            ]
        });
        HandLandmarks {
            xy,
            world,
            right: false,
            score: 1.0,
        }
    }

    #[test]
    fn the_translation_of_a_projected_hand_is_recovered() {
        let k = Intrinsics::KINECT_4K;
        for t in [[0.1, -0.05, 0.6], [-0.2, 0.15, 0.35], [0.0, 0.0, 1.2]] {
            let hand = hand_at(t, &k);
            let got = hand_translation(&k, &hand).unwrap();
            // the image landmarks are f32: a few micrometres at most
            for c in 0..3 {
                assert!((got[c] - t[c]).abs() < 2e-4, "{got:?} vs {t:?}");
            }
            let tip = landmark_depth(&k, &hand, 8).unwrap();
            assert!((tip - (t[2] + f64::from(hand.world[8][2]))).abs() < 2e-4);
        }
    }

    #[test]
    fn unknown_world_landmarks_give_no_depth() {
        let k = Intrinsics::KINECT_4K;
        let mut hand = hand_at([0.0, 0.0, 0.5], &k);
        hand.world = [[0.0; 3]; 21];
        assert_eq!(hand_translation(&k, &hand), None);
        assert_eq!(landmark_depth(&k, &hand_at([0.0, 0.0, 0.5], &k), 99), None);
    }
}
