//! A right arm and a 21-joint hand in MediaPipe order (wrist, thumb 1-4, index 5-8, middle 9-12,
//! ring 13-16, pinky 17-20), posed so that the index fingertip (landmark 8) is at a given point.

use rand::Rng;

use super::geometry::{Rot3, Vec3, v3};
use super::scene::Solid;
use super::shapes::Shape;
use super::texture::{Rgb, Texture};

/// Number of hand landmarks.
pub const N_JOINTS: usize = 21;
/// The fingertip that touches the target.
pub const TIP: usize = 8;
/// `HandModel::solids` pushes the arm (upper arm, forearm) first, then the hand.
pub const ARM_SOLIDS: usize = 2;
/// Upper-arm and forearm lengths, metres.
const UPPER_ARM: f64 = 0.31;
const FOREARM: f64 = 0.27;

/// The wearer's arm and hand: sizes, finger curl, colours (fixed per recording or clip).
#[derive(Debug, Clone)]
pub struct HandModel {
    /// Joint positions in the hand frame (origin wrist, +y along the fingers, +z back of the hand, thumb at -x).
    pub local: [Vec3; N_JOINTS],
    pub skin: Rgb,
    pub sleeve: Rgb,
    /// Whether the forearm is bare (skin) or in the sleeve.
    pub short_sleeve: bool,
    /// Roll of the hand about its pointing direction, radians.
    pub roll: f64,
}

/// One frame's arm: 21 joints, elbow and shoulder, world coordinates.
#[derive(Debug, Clone)]
pub struct ArmPose {
    pub joints: [Vec3; N_JOINTS],
    pub elbow: Vec3,
    pub shoulder: Vec3,
}

/// A finger: MCP position in the hand frame, segment lengths, sideways splay.
struct Finger {
    mcp: Vec3,
    lengths: [f64; 3],
    splay: f64,
}

impl HandModel {
    /// A random adult hand with curled fingers and an extended index finger.
    pub fn random(rng: &mut impl Rng) -> HandModel {
        let s = rng.random_range(0.9..1.1);
        let curl: f64 = rng.random_range(0.25..0.6);
        let fingers = [
            Finger {
                mcp: v3(-0.03, 0.085, 0.0),
                lengths: [0.042, 0.025, 0.02],
                splay: -0.08,
            },
            Finger {
                mcp: v3(-0.008, 0.09, 0.0),
                lengths: [0.046, 0.028, 0.022],
                splay: 0.0,
            },
            Finger {
                mcp: v3(0.013, 0.085, 0.0),
                lengths: [0.043, 0.026, 0.021],
                splay: 0.07,
            },
            Finger {
                mcp: v3(0.031, 0.075, 0.0),
                lengths: [0.033, 0.02, 0.019],
                splay: 0.15,
            },
        ];
        let mut local = [Vec3::default(); N_JOINTS];
        let thumb = [
            v3(-0.025, 0.025, -0.008),
            v3(-0.045, 0.048, -0.015),
            v3(-0.058, 0.072, -0.02),
            v3(-0.066, 0.093, -0.024),
        ];
        for (i, p) in thumb.into_iter().enumerate() {
            local[1 + i] = p;
        }
        for (f, finger) in fingers.iter().enumerate() {
            // The index finger points; the others curl more.
            let c = if f == 0 { curl * 0.6 } else { curl * 1.8 };
            let base = 5 + 4 * f;
            local[base] = finger.mcp;
            let mut angle = c * 0.8;
            for j in 0..3 {
                let dir = v3(finger.splay, angle.cos(), -angle.sin()).normalized();
                local[base + j + 1] = local[base + j] + dir * finger.lengths[j];
                angle += c;
            }
        }
        let tone = rng.random_range(0.0..1.0f32);
        HandModel {
            local: local.map(|p| p * s),
            skin: [0.88 - 0.45 * tone, 0.68 - 0.38 * tone, 0.55 - 0.33 * tone],
            sleeve: super::texture::random_colour(rng, 0.2, 0.7),
            short_sleeve: rng.random_bool(0.5),
            roll: rng.random_range(-0.25..0.25),
        }
    }

    /// The arm posed with the fingertip at `tip`, the hand pointing along `heading` (horizontal),
    /// pitched down by `pitch` radians, rolled by `roll`, the shoulder at `shoulder` (moved forward
    /// when the point is out of reach, as a leaning wearer).
    pub fn pose(&self, tip: Vec3, heading: Vec3, pitch: f64, roll: f64, shoulder: Vec3) -> ArmPose {
        let up = v3(0.0, 0.0, 1.0);
        let h = v3(heading.x, heading.y, 0.0).normalized();
        let fwd = (h * pitch.cos() - up * pitch.sin()).normalized();
        let side = fwd.cross(up).normalized();
        let back = side.cross(fwd);
        let roll_r = Rot3::axis_angle(fwd, roll);
        let r = Rot3 {
            cols: [roll_r.apply(side), fwd, roll_r.apply(back)],
        };
        let wrist = tip - r.apply(self.local[TIP]);
        let joints = self.local.map(|p| wrist + r.apply(p));
        let reach = UPPER_ARM + FOREARM - 1e-3;
        let to_wrist = wrist - shoulder;
        let d = to_wrist.norm();
        let shoulder = if d > reach {
            wrist - to_wrist * (reach / d)
        } else {
            shoulder
        };
        let axis = (wrist - shoulder).normalized();
        let d = (wrist - shoulder).norm().max(1e-6);
        let a = (UPPER_ARM * UPPER_ARM - FOREARM * FOREARM + d * d) / (2.0 * d);
        let hgt = (UPPER_ARM * UPPER_ARM - a * a).max(0.0).sqrt();
        let pole = v3(0.7, 0.0, -1.0).normalized();
        let perp = (pole - axis * pole.dot(axis)).normalized();
        ArmPose {
            joints,
            elbow: shoulder + axis * a + perp * hgt,
            shoulder,
        }
    }

    /// Capsules and spheres drawing the arm and hand, appended to `out`.
    pub fn solids(&self, arm: &ArmPose, out: &mut Vec<Solid>) {
        let j = &arm.joints;
        let skin = |shape| Solid {
            shape,
            texture: Texture::Solid(self.skin),
            gloss: 0.2,
        };
        let cap = |a: Vec3, b: Vec3, radius| Shape::Capsule { a, b, radius };
        let sleeve = Texture::Solid(self.sleeve);
        out.push(Solid {
            shape: cap(arm.shoulder, arm.elbow, 0.048),
            texture: sleeve.clone(),
            gloss: 0.0,
        });
        let fore_end = j[0].lerp(arm.elbow, 0.08);
        let fore = cap(arm.elbow, fore_end, 0.032);
        out.push(if self.short_sleeve {
            skin(fore)
        } else {
            Solid {
                shape: fore,
                texture: sleeve,
                gloss: 0.0,
            }
        });
        let palm = (j[0] + j[5] + j[9] + j[13] + j[17]) * 0.2;
        out.push(skin(cap(
            j[0].lerp(palm, 0.35),
            palm.lerp(j[9], 0.45),
            0.026,
        )));
        for (a, b, r) in [(0, 5, 0.014), (0, 17, 0.014), (5, 17, 0.012), (0, 1, 0.016)] {
            out.push(skin(cap(j[a], j[b], r)));
        }
        for (f, radii) in [
            (1usize, [0.012, 0.011, 0.01]),
            (5, [0.01, 0.009, 0.008]),
            (9, [0.01, 0.009, 0.008]),
            (13, [0.0095, 0.0085, 0.0078]),
            (17, [0.0085, 0.0078, 0.007]),
        ] {
            for (k, r) in radii.into_iter().enumerate() {
                out.push(skin(cap(j[f + k], j[f + k + 1], r)));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn posed_fingertip_lands_on_the_point_and_arm_is_connected() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let hand = HandModel::random(&mut rng);
        let tip = v3(0.1, 0.5, 0.8);
        let arm = hand.pose(tip, v3(0.0, 1.0, 0.0), 0.5, 0.1, v3(0.2, -0.02, 1.0));
        assert!((arm.joints[TIP] - tip).norm() < 1e-12);
        assert!(((arm.elbow - arm.shoulder).norm() - UPPER_ARM).abs() < 1e-9);
        assert!(((arm.joints[0] - arm.elbow).norm() - FOREARM).abs() < 1e-6);
        // Thumb on the left of a right hand pointing forward, palm down.
        assert!(arm.joints[4].x < arm.joints[20].x);
    }
}
