//! One recording's timeline: annotation lines (two clips each), the hand's reach per frame, the gaze.

use rand::Rng;

use super::camera::{FPS, HeadMotion};
use super::geometry::{Pose, Vec3, v3};
use super::hand::HandModel;
use super::scene::{Scene, SceneStyle};

/// Shortest and longest clip, frames (as in the released test sets).
pub const MIN_CLIP: usize = 8;
/// Longest clip, frames.
pub const MAX_CLIP: usize = 115;

/// Fastest fingertip speed between two frames, m/s: the human approach speed that ISO/TS 15066's
/// speed-and-separation monitoring assumes (and `robot`'s avoid radius with it). Human reaches
/// peak near 1-1.5 m/s; a shorter clip than its distance allows is lengthened, not sped up.
pub const MAX_HAND_SPEED: f64 = 1.6;

/// Frames the hand holds still at the end of each motion, at least.
const HOLD_FRAMES: usize = 2;

/// What a recording must contain.
#[derive(Debug, Clone)]
pub struct RecordingSpec {
    /// Annotation lines (two clips each).
    pub lines: usize,
    /// Objects on the table.
    pub objects: usize,
    /// Make the first clip longer than the 25-frame training cap.
    pub force_long_first: bool,
    /// Leave the last clip unannotated (target written as zeros).
    pub force_zero_last: bool,
}

/// One clip: colour frames start+1 ..= end, reaching one object.
#[derive(Debug, Clone)]
pub struct ClipPlan {
    pub start: usize,
    pub end: usize,
    /// Where the fingertip stops, world.
    pub target: Vec3,
    /// Written with a zero target (an unused clip, as in the released files).
    pub unannotated: bool,
}

/// The hand at one frame: fingertip position and the hand's downward pitch.
#[derive(Debug, Clone, Copy)]
pub struct HandState {
    pub tip: Vec3,
    pub pitch: f64,
}

/// Everything needed to render and annotate one recording.
#[derive(Debug, Clone)]
pub struct RecordingPlan {
    pub scene: Scene,
    pub hand: HandModel,
    pub head: HeadMotion,
    /// Clip pairs (A, B) of each annotation line; a.end == b.start.
    pub lines: Vec<(ClipPlan, ClipPlan)>,
    /// Hand per frame 0..=N (frame 0 is the virtual frame before the first colour frame).
    pub hand_states: Vec<HandState>,
    /// Camera-to-world pose per frame 0..=N.
    pub poses: Vec<Pose>,
}

/// Fraction of clips left unannotated besides the forced ones.
const P_UNANNOTATED: f64 = 0.04;

/// A clip length: log-normal around 21 frames, clamped to MIN_CLIP..=MAX_CLIP (mean about 24).
pub fn sample_clip_len(rng: &mut impl Rng) -> usize {
    let n = log_normal(rng, 21f64.ln(), 0.5).round();
    (n as usize).clamp(MIN_CLIP, MAX_CLIP)
}

/// Reach progress for normalized time u in [0, 1]: minimum-jerk on a skewed clock, so the hand
/// starts briskly, slows down and stops at 1 with zero speed.
pub fn reach_progress(u: f64) -> f64 {
    let w = u.clamp(0.0, 1.0).powf(0.75);
    w * w * w * (10.0 - 15.0 * w + 6.0 * w * w)
}

/// A fingertip path between two points with an arc of height `lift`.
fn arc(from: HandState, to: HandState, lift: f64, p: f64) -> HandState {
    HandState {
        tip: from.tip.lerp(to.tip, p) + v3(0.0, 0.0, lift * (std::f64::consts::PI * p).sin()),
        pitch: from.pitch + (to.pitch - from.pitch) * p,
    }
}

/// The fewest frames, `move_frames` or more, over which the motion from `from` to `to` keeps every
/// frame-to-frame fingertip step within MAX_HAND_SPEED.
fn human_move_frames(from: HandState, to: HandState, lift: f64, move_frames: usize) -> usize {
    let max_step = MAX_HAND_SPEED / FPS;
    let at = |i: usize, n: usize| arc(from, to, lift, reach_progress(i as f64 / n as f64)).tip;
    let mut n = move_frames.max(1);
    while (1..=n).any(|i| (at(i, n) - at(i - 1, n)).norm() > max_step) {
        n += 1;
    }
    n
}

/// Appends frames moving from `from` to `to` over at least `move_frames` (more when the hand would
/// move faster than a human's), then holding for HOLD_FRAMES at least and until `total` frames;
/// returns the frames appended.
fn push_motion(
    states: &mut Vec<HandState>,
    from: HandState,
    to: HandState,
    move_frames: usize,
    total: usize,
    lift: f64,
) -> usize {
    let move_frames = human_move_frames(from, to, lift, move_frames);
    let total = total.max(move_frames + HOLD_FRAMES);
    for i in 1..=total {
        let p = reach_progress(i as f64 / move_frames as f64);
        states.push(arc(from, to, lift, p));
    }
    total
}

impl RecordingPlan {
    /// Plans a recording of the given scene style from `rng`.
    pub fn random(style: &SceneStyle, spec: &RecordingSpec, rng: &mut impl Rng) -> RecordingPlan {
        let scene = Scene::random(style, spec.objects, rng);
        let hand = HandModel::random(rng);
        let eye_height = scene.table_top + rng.random_range(0.44..0.52);
        let head = HeadMotion::random(rng, eye_height);
        let front = scene.focus.y - 0.25;
        let top = scene.table_top;
        let mut rest = rest_at(rng, front, top);
        let mut states = vec![rest; rng.random_range(3..6) + 1];
        let mut lines = Vec::with_capacity(spec.lines);
        let n_obj = scene.objects.len();
        for line in 0..spec.lines {
            let s = states.len() - 1;
            let mut len_a = sample_clip_len(rng);
            if spec.force_long_first && line == 0 {
                len_a = rng.random_range(26..=40);
            }
            let len_b = sample_clip_len(rng);
            let obj_a = rng.random_range(0..n_obj);
            let obj_b = (obj_a + rng.random_range(1..n_obj)) % n_obj;
            let mut clips = Vec::with_capacity(2);
            let mut from = rest;
            let mut start = s;
            for (obj, len) in [(obj_a, len_a), (obj_b, len_b)] {
                let target = scene.touch_point(obj, rng);
                let to = HandState {
                    tip: target,
                    pitch: rng.random_range(0.55..0.95),
                };
                let move_frames = ((len as f64 * rng.random_range(0.55..0.85)).round() as usize)
                    .clamp(4, len - HOLD_FRAMES);
                let lift = if from.tip.z < top { 0.1 } else { 0.05 };
                let len = push_motion(&mut states, from, to, move_frames, len, lift);
                clips.push(ClipPlan {
                    start,
                    end: start + len,
                    target,
                    unannotated: rng.random_bool(P_UNANNOTATED),
                });
                from = to;
                start += len;
            }
            let gap = rng.random_range(5..11);
            let next_rest = rest_at(rng, front, top);
            push_motion(&mut states, from, next_rest, gap - HOLD_FRAMES, gap, 0.04);
            rest = next_rest;
            let b = clips.pop();
            let a = clips.pop();
            if let (Some(a), Some(b)) = (a, b) {
                lines.push((a, b));
            }
        }
        if spec.force_zero_last
            && let Some((_, b)) = lines.last_mut()
        {
            b.unannotated = true;
        }
        let poses = gaze_poses(&scene, &head, &lines, states.len());
        RecordingPlan {
            scene,
            hand,
            head,
            lines,
            hand_states: states,
            poses,
        }
    }

    /// Number of colour frames N (frames 1..=N).
    pub fn frames(&self) -> usize {
        self.hand_states.len() - 1
    }

    /// A clip's target as annotated: in the camera frame of its start, zeros when unannotated.
    pub fn annotated_target(&self, clip: &ClipPlan) -> [f64; 3] {
        if clip.unannotated {
            [0.0; 3]
        } else {
            self.poses[clip.start].apply_inverse(clip.target).to_array()
        }
    }
}

/// Camera poses for frames 0..n: the gaze drifts toward the object being reached, back to the table when idle.
fn gaze_poses(
    scene: &Scene,
    head: &HeadMotion,
    lines: &[(ClipPlan, ClipPlan)],
    n: usize,
) -> Vec<Pose> {
    let mut goal = vec![scene.focus; n];
    for clip in lines.iter().flat_map(|(a, b)| [a, b]) {
        for g in goal.iter_mut().take(clip.end + 1).skip(clip.start + 1) {
            *g = clip.target;
        }
    }
    let mut gaze = scene.focus;
    goal.iter()
        .enumerate()
        .map(|(f, &g)| {
            gaze = gaze.lerp(g, 0.12);
            head.pose(f, scene.focus.lerp(gaze, 0.7))
        })
        .collect()
}

/// exp(N(mu, sigma^2)) by Box-Muller.
fn log_normal(rng: &mut impl Rng, mu: f64, sigma: f64) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random();
    let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
    (mu + sigma * z).exp()
}

/// Where the hand waits between reaches: below the table edge (out of view) or resting on the table's front.
fn rest_at(rng: &mut impl Rng, front: f64, top: f64) -> HandState {
    if rng.random_bool(0.5) {
        HandState {
            tip: v3(rng.random_range(0.15..0.3), front - 0.08, top - 0.15),
            pitch: 0.2,
        }
    } else {
        HandState {
            tip: v3(
                rng.random_range(0.2..0.32),
                front + rng.random_range(0.02..0.08),
                top + 0.006,
            ),
            pitch: 0.45,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn reach_slows_down_and_stops() {
        assert_eq!(reach_progress(0.0), 0.0);
        assert!((reach_progress(1.0) - 1.0).abs() < 1e-12);
        assert_eq!(reach_progress(1.5), reach_progress(1.0));
        let v = |u: f64| reach_progress(u + 0.01) - reach_progress(u);
        assert!(v(0.97) < v(0.5) * 0.1);
        assert!(v(0.3) > v(0.9));
    }

    #[test]
    fn clip_lengths_are_in_range_with_mean_about_24() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let lens: Vec<usize> = (0..4000).map(|_| sample_clip_len(&mut rng)).collect();
        assert!(lens.iter().all(|&n| (MIN_CLIP..=MAX_CLIP).contains(&n)));
        let mean = lens.iter().sum::<usize>() as f64 / lens.len() as f64;
        assert!((21.0..27.0).contains(&mean), "mean {mean}");
    }

    #[test]
    fn the_hand_never_moves_faster_than_a_human() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let spec = RecordingSpec {
            lines: 3,
            objects: 4,
            force_long_first: false,
            force_zero_last: false,
        };
        let (mut lens, mut peaks) = (Vec::new(), Vec::new());
        for _ in 0..200 {
            let style = SceneStyle::random(&mut rng);
            let plan = RecordingPlan::random(&style, &spec, &mut rng);
            let step = |f: usize| (plan.hand_states[f].tip - plan.hand_states[f - 1].tip).norm();
            for f in 1..plan.hand_states.len() {
                assert!(
                    step(f) * FPS <= MAX_HAND_SPEED + 1e-12,
                    "{} m/s",
                    step(f) * FPS
                );
            }
            for (a, b) in &plan.lines {
                for c in [a, b] {
                    lens.push(c.end - c.start);
                    peaks.push((c.start + 1..=c.end).map(step).fold(0.0, f64::max) * FPS);
                }
            }
        }
        // The cap lengthens some clips, not the distribution the released test sets have...
        assert!(lens.iter().all(|&n| (MIN_CLIP..=MAX_CLIP).contains(&n)));
        let mean = lens.iter().sum::<usize>() as f64 / lens.len() as f64;
        assert!((21.0..27.0).contains(&mean), "mean {mean}");
        // ... and many reaches still come near it.
        let near = peaks.iter().filter(|&&v| v > 0.8 * MAX_HAND_SPEED).count();
        assert!(
            near * 4 > peaks.len(),
            "{near} of {} near the cap",
            peaks.len()
        );
    }
}
