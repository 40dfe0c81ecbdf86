//! The HRI harness on synthetic straight-line hand paths with exact predictions.

use egopat3d_robot::behaviour::Prediction;
use egopat3d_robot::hri::{Clip, HriOptions, evaluate_and_draw};

/// A hand moving in a straight line for 2 s from `from` to `target` (30 Hz), resting there
/// 0.5 s; a prediction per frame at the true target.
fn clip(from: [f64; 3], target: [f64; 3]) -> Clip {
    let frames = 75;
    let hand = (0..frames)
        .map(|k| {
            let t = k as f64 / 30.0;
            let f = (t / 2.0).min(1.0);
            (
                t,
                std::array::from_fn(|i| from[i] + (target[i] - from[i]) * f),
            )
        })
        .collect::<Vec<_>>();
    let predictions = hand
        .iter()
        .map(|(t, _)| Prediction {
            t: *t,
            target,
            confidence: 0.9,
        })
        .collect();
    Clip {
        predictions,
        hand,
        target,
    }
}

#[test]
fn exact_predictions_clear_the_ball_and_reach_the_target() {
    let opts = HriOptions::new(0.1).unwrap();
    let r = opts.behaviour.radius;
    // targets anywhere (a camera frame): the harness places the robot for each
    let clips: Vec<Clip> = (0..8)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 8.0;
            let target = [0.3 * k as f64, -0.2, 0.5 + 0.1 * k as f64];
            let from = [
                target[0] + 0.6 * a.cos(),
                target[1] + 0.6 * a.sin(),
                target[2] + 0.25,
            ];
            clip(from, target)
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let (avoid, reach, traces) = evaluate_and_draw(&clips, &opts, dir.path()).unwrap();
    assert_eq!(traces.len(), clips.len());
    if let Some(keep) = std::env::var_os("EGOPAT3D_KEEP_PICTURES") {
        for name in ["hri_avoid.png", "hri_reach.png"] {
            std::fs::copy(
                dir.path().join(name),
                std::path::Path::new(&keep).join(name),
            )
            .unwrap();
        }
    }
    let json = serde_json::to_value(&avoid).unwrap();
    eprintln!(
        "r = {r:.3} m\n{json}\n{}",
        serde_json::to_value(&reach).unwrap()
    );
    let table = egopat3d_robot::hri::table(&avoid, &reach, r);
    eprintln!("{table}");
    assert_eq!(table.lines().count(), 2 + 8 + 2 + 8);
    assert_eq!(json["setting"], "avoid");
    assert_eq!(json["clips"], 8);
    assert_eq!(avoid.outside_ball_at_arrival, 1.0);
    assert_eq!(avoid.closest_hand_tcp_m.len(), 8);
    assert_eq!(reach.setting, "reach");
    assert_eq!(reach.model_100_stage_cm, 0.0);
    assert!(
        reach.median_final_distance_m < 1e-6,
        "{}",
        reach.median_final_distance_m
    );
    assert!(
        reach.final_distance_m.iter().all(|d| *d < 1e-6),
        "{:?}",
        reach.final_distance_m
    );
    for name in ["hri_avoid.png", "hri_reach.png"] {
        let img = image::open(dir.path().join(name)).unwrap();
        assert_eq!((img.width(), img.height()), (1400, 700));
    }
}

#[test]
fn late_or_wrong_predictions_show_in_the_figures() {
    let opts = HriOptions::new(0.1).unwrap();
    let target = [0.0, 0.0, 0.0];
    // predictions 0.3 m off the true target: reach ends 0.3 m away, and the error shows
    let mut c = clip([0.6, 0.0, 0.2], target);
    for p in &mut c.predictions {
        p.target = [0.3, 0.0, 0.0];
    }
    let (_, reach) = egopat3d_robot::hri::evaluate(&[c], &opts)
        .map(|(a, r, _, _)| (a, r))
        .unwrap();
    assert!(
        (reach.final_distance_m[0] - 0.3).abs() < 1e-6,
        "{:?}",
        reach.final_distance_m
    );
    assert!((reach.model_100_stage_cm - 30.0).abs() < 1e-9);
    // no predictions at all: the robot never moves; the hand arrives inside the ball
    let mut c = clip([0.6, 0.0, 0.2], target);
    c.predictions.clear();
    let (avoid, _, _, _) = egopat3d_robot::hri::evaluate(&[c], &opts).unwrap();
    assert_eq!(avoid.outside_ball_at_arrival, 0.0);
    // bad input is named
    let mut c = clip([0.6, 0.0, 0.2], target);
    c.hand[3].1[0] = f64::NAN;
    let e = egopat3d_robot::hri::evaluate(&[c], &opts)
        .unwrap_err()
        .to_string();
    assert!(e.contains("clip 0") && e.contains("non-finite"), "{e}");
}

#[test]
fn noisy_converging_predictions_meet_the_issue_criteria() {
    let opts = HriOptions::new(0.1).unwrap();
    // a deterministic noise: errors shrinking from 30 cm to 3 cm over the clip
    let mut seed = 12345u64;
    let mut noise = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let clips: Vec<Clip> = (0..20)
        .map(|k| {
            let a = k as f64 * 0.9;
            let target = [0.0, 0.0, 0.0];
            let mut c = clip([0.6 * a.cos(), 0.6 * a.sin(), 0.3], target);
            let n = c.predictions.len() as f64;
            for (i, p) in c.predictions.iter_mut().enumerate() {
                let scale = 0.3 - 0.27 * (i as f64 / (n - 1.0)).min(1.0);
                let d = [noise(), noise(), noise()];
                p.target = std::array::from_fn(|j| target[j] + scale * d[j] / 3f64.sqrt());
            }
            c
        })
        .collect();
    let (avoid, reach, _, _) = egopat3d_robot::hri::evaluate(&clips, &opts).unwrap();
    let mut closest = avoid.closest_hand_tcp_m.clone();
    closest.sort_by(f64::total_cmp);
    eprintln!(
        "noisy: avoid outside {:.2}, closest hand-TCP min {:.3} median {:.3} max {:.3}; reach median {:.2} cm vs 100%-stage {:.2} cm",
        avoid.outside_ball_at_arrival,
        closest[0],
        closest[10],
        closest[19],
        100.0 * reach.median_final_distance_m,
        reach.model_100_stage_cm
    );
    assert!(avoid.outside_ball_at_arrival >= 0.95);
    assert!(100.0 * reach.median_final_distance_m <= reach.model_100_stage_cm + 1.0);
}
