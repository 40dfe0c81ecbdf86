//! The protocol against hand-computed fixtures (eval.py's formula worked out by hand).

use egopat3d_eval::overall;
use egopat3d_eval::protocol::{
    STAGES, clip_stages, frame_errors, in_stage, mean_stages, normalized_time, stage_weights,
};

#[test]
fn paper_row_gives_overall_14_98() {
    let row = [
        20.36, 19.07, 18.34, 17.43, 15.66, 13.68, 11.57, 9.67, 7.50, 6.60,
    ];
    // w_b = 2 - b/9 = (18 - b)/9 and sum w = 15, so Overall = sum s_b (18 - b) / 135:
    // 366.48 + 324.19 + 293.44 + 261.45 + 219.24 + 177.84 + 138.84 + 106.37 + 75.00 + 59.40
    let by_hand = 2022.25 / 135.0; // 14.9796...
    let got = overall(&row);
    assert!((got - by_hand).abs() < 1e-9, "{got} vs {by_hand}");
    assert_eq!(format!("{got:.2}"), "14.98");
}

#[test]
fn weights_are_numpy_linspace_2_1_10() {
    // printed by numpy 2.4: np.linspace(2, 1, 10).tolist()
    let numpy = [
        2.0,
        1.8888888888888888,
        1.7777777777777777,
        1.6666666666666667,
        1.5555555555555556,
        1.4444444444444444,
        1.3333333333333335,
        1.2222222222222223,
        1.1111111111111112,
        1.0,
    ];
    assert_eq!(stage_weights(), numpy);
}

#[test]
fn two_frame_clip_fills_first_and_last_stage_only() {
    // x = 0/1 = 0 and 1/1 = 1: frame 0 in [0, 0.1] only, frame 1 in [0.9, 1] only
    let stages = clip_stages(&[0.25, 0.75]);
    assert_eq!(stages[0], Some(0.25));
    assert_eq!(stages[9], Some(0.75));
    for (b, stage) in stages.iter().enumerate().take(9).skip(1) {
        assert_eq!(*stage, None, "stage {b}");
    }
}

#[test]
fn one_frame_clip_reaches_no_stage() {
    // eval.py: np.arange(0, 1) / 0 = [nan], which no comparison admits
    assert_eq!(normalized_time(0, 1), None);
    assert_eq!(clip_stages(&[1.0]), [None; STAGES]);
}

#[test]
fn clip_of_115_frames_with_errors_5i() {
    // pred = gt + (3i, 0, 4i) gives e_i = 5i exactly. x_i = i/114; stage b holds
    // 11.4 b <= i <= 11.4 (b + 1), i.e. i in:
    // 0..=11, 12..=22, 23..=34, 35..=45, 46..=57, 57..=68, 69..=79, 80..=91, 92..=102, 103..=114
    let gt: Vec<[f64; 3]> = (0..115)
        .map(|i| [0.5, -1.0, 2.0 + i as f64 * 0.01])
        .collect();
    let pred: Vec<[f64; 3]> = gt
        .iter()
        .enumerate()
        .map(|(i, g)| [g[0] + 3.0 * i as f64, g[1], g[2] + 4.0 * i as f64])
        .collect();
    let errors = frame_errors(&pred, &gt);
    assert_eq!(errors.len(), 115);
    let stages = clip_stages(&errors);
    // mean of 5i over each range = 5 (first + last) / 2
    let by_hand = [
        5.0 * 5.5,
        5.0 * 17.0,
        5.0 * 28.5,
        5.0 * 40.0,
        5.0 * 51.5,
        5.0 * 62.5,
        5.0 * 74.0,
        5.0 * 85.5,
        5.0 * 97.0,
        5.0 * 108.5,
    ];
    for b in 0..STAGES {
        let got = stages[b].unwrap_or(f64::NAN);
        // gt z = 2 + 0.01 i is inexact, so e_i is 5i to within rounding
        assert!(
            (got - by_hand[b]).abs() < 1e-9,
            "stage {b}: {got} vs {}",
            by_hand[b]
        );
    }
}

#[test]
fn boundary_frames_count_in_two_stages() {
    // n = 11: x_i = i/10, so frame i (1..=9) lies on the edge of stages i-1 and i.
    for i in 1..10 {
        let x = normalized_time(i, 11).unwrap_or(f64::NAN);
        let stages: Vec<usize> = (0..STAGES).filter(|&b| in_stage(x, b)).collect();
        assert_eq!(stages, vec![i - 1, i], "frame {i} of 11");
    }
    // frame 3 of 11 alone (error 7) moves the means of stages 2 and 3 both
    let mut errors = vec![0.0; 11];
    errors[3] = 7.0;
    let stages = clip_stages(&errors);
    assert_eq!(stages[2], Some(3.5));
    assert_eq!(stages[3], Some(3.5));
    assert_eq!(stages[4], Some(0.0));
}

#[test]
fn stage_membership_equals_exact_rational_test() {
    // b/10 <= i/(n-1) <= (b+1)/10  <=>  b (n-1) <= 10 i <= (b+1)(n-1), in integers.
    for n in 2..=400usize {
        for i in 0..n {
            let x = normalized_time(i, n).unwrap_or(f64::NAN);
            for b in 0..STAGES {
                let exact = b * (n - 1) <= 10 * i && 10 * i <= (b + 1) * (n - 1);
                assert_eq!(in_stage(x, b), exact, "n {n} i {i} stage {b}");
            }
        }
    }
}

#[test]
fn means_skip_missing_stages() {
    let mut a = [Some(1.0); STAGES];
    a[4] = None;
    let b = [Some(4.0); STAGES];
    let m = mean_stages([&a, &b]);
    assert_eq!(m[0], Some(2.5));
    assert_eq!(m[4], Some(4.0));
    assert_eq!(mean_stages([&[None; STAGES]]), [None; STAGES]);
}
