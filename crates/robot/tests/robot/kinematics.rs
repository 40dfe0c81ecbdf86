//! FK against an independent DH product, IK round trips over random reachable poses.

use egopat3d_robot::kinematics::{Arm, Model, pose_error};
use egopat3d_robot::pose::Transform;
use std::f64::consts::PI;

/// The standard-DH product written out with 4x4 matrices, independent of the crate's code.
fn dh_product(a: [f64; 6], d: [f64; 6], alpha: [f64; 6], q: [f64; 6]) -> [[f64; 4]; 4] {
    let mut m = [[0.0; 4]; 4];
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for i in 0..6 {
        let (st, ct) = q[i].sin_cos();
        let (sa, ca) = alpha[i].sin_cos();
        let l = [
            [ct, -st * ca, st * sa, a[i] * ct],
            [st, ct * ca, -ct * sa, a[i] * st],
            [0.0, sa, ca, d[i]],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let mut n = [[0.0; 4]; 4];
        for r in 0..4 {
            for c in 0..4 {
                n[r][c] = (0..4).map(|k| m[r][k] * l[k][c]).sum();
            }
        }
        m = n;
    }
    m
}

const UR10E_A: [f64; 6] = [0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0];
const UR10E_D: [f64; 6] = [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655];
const ALPHA: [f64; 6] = [PI / 2.0, 0.0, 0.0, PI / 2.0, -PI / 2.0, 0.0];

fn assert_matrix(got: [[f64; 4]; 4], want: [[f64; 4]; 4], what: &str) {
    for r in 0..4 {
        for c in 0..4 {
            assert!(
                (got[r][c] - want[r][c]).abs() < 1e-12,
                "{what}: [{r}][{c}] {} vs {}",
                got[r][c],
                want[r][c]
            );
        }
    }
}

#[test]
fn zero_pose_and_home_match_the_dh_product() {
    let arm = Arm::ur10e();
    let zero = [0.0; 6];
    assert_matrix(
        arm.fk(&zero).matrix(),
        dh_product(UR10E_A, UR10E_D, ALPHA, zero),
        "zero",
    );
    // the zero pose in closed form: arm stretched along -x, flange pointing along -y
    let t = arm.fk(&zero).trans;
    let want = [-0.6127 - 0.57155, -0.17415 - 0.11655, 0.1807 - 0.11985];
    for i in 0..3 {
        assert!(
            (t[i] - want[i]).abs() < 1e-12,
            "zero pose {t:?} vs {want:?}"
        );
    }
    // UR's home: upright
    let home = [0.0, -PI / 2.0, 0.0, -PI / 2.0, 0.0, 0.0];
    assert_matrix(
        arm.fk(&home).matrix(),
        dh_product(UR10E_A, UR10E_D, ALPHA, home),
        "home",
    );
    let t = arm.fk(&home).trans;
    let want = [0.0, -0.17415 - 0.11655, 0.1807 + 0.6127 + 0.57155 + 0.11985];
    for i in 0..3 {
        assert!((t[i] - want[i]).abs() < 1e-12, "home {t:?} vs {want:?}");
    }
}

/// A small deterministic generator (SplitMix64) for the random poses.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn joints(&mut self) -> [f64; 6] {
        std::array::from_fn(|_| (self.next() * 2.0 - 1.0) * PI)
    }
}

/// FK of every IK solution of FK(q) for `n` random q; returns (max position error, max
/// rotation error, solutions checked).
fn round_trip(arm: &Arm, n: usize, seed: u64) -> (f64, f64, usize) {
    let mut rng = Rng(seed);
    let (mut ep, mut er, mut count) = (0.0f64, 0.0f64, 0);
    for _ in 0..n {
        let q = rng.joints();
        let target = arm.fk(&q);
        let sols = arm.ik(&target, q[5]);
        assert!(
            !sols.is_empty(),
            "{:?}: no IK solution for the reachable q {q:?}",
            arm.model
        );
        // the generating joints are among the solutions (up to 2 pi)
        let near = arm
            .ik_nearest(&target, &q)
            .expect("a solution within the limits");
        let (p, r) = pose_error(&arm.fk(&near), &target);
        assert!(
            p < 1e-9 && r < 1e-9,
            "nearest solution off by {p} m {r} rad"
        );
        for s in &sols {
            let (p, r) = pose_error(&arm.fk(s), &target);
            ep = ep.max(p);
            er = er.max(r);
            count += 1;
        }
    }
    (ep, er, count)
}

#[test]
fn ik_round_trips_over_ten_thousand_random_ur10e_poses() {
    let (ep, er, count) = round_trip(&Arm::ur10e(), 10_000, 7);
    eprintln!("UR10e FK(IK): {count} solutions of 10000 poses, max error {ep:.3e} m, {er:.3e} rad");
    assert!(ep < 1e-9, "max position error {ep}");
    assert!(er < 1e-9, "max rotation error {er}");
}

#[test]
fn other_e_series_arms_round_trip_and_match_the_dh_product() {
    for (model, a, d) in [
        (
            Model::Ur3e,
            [0.0, -0.24355, -0.2132, 0.0, 0.0, 0.0],
            [0.15185, 0.0, 0.0, 0.13105, 0.08535, 0.0921],
        ),
        (
            Model::Ur5e,
            [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0],
            [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996],
        ),
        (
            Model::Ur16e,
            [0.0, -0.4784, -0.36, 0.0, 0.0, 0.0],
            [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655],
        ),
    ] {
        let arm = Arm::new(model);
        let q = [0.3, -1.1, 0.7, -0.4, 1.2, -2.0];
        assert_matrix(
            arm.fk(&q).matrix(),
            dh_product(a, d, ALPHA, q),
            &format!("{model:?}"),
        );
        let (ep, er, _) = round_trip(&arm, 1000, 11);
        assert!(ep < 1e-9 && er < 1e-9, "{model:?}: {ep} m {er} rad");
    }
}

#[test]
fn wrist_singularity_and_unreachable_targets() {
    let arm = Arm::ur10e();
    // q5 = 0: the wrist is singular; the solution keeps the hinted q6 and still reaches the pose
    let q = [0.2, -1.2, 1.0, -1.4, 0.0, 0.5];
    let target = arm.fk(&q);
    let s = arm
        .ik_nearest(&target, &q)
        .expect("a solution at the singularity");
    let (p, r) = pose_error(&arm.fk(&s), &target);
    assert!(p < 1e-9 && r < 1e-9, "{p} {r}");
    // 3 m away: no solution
    let far = Transform {
        trans: [3.0, 0.0, 0.5],
        ..arm.fk(&q)
    };
    assert!(arm.ik(&far, 0.0).is_empty());
    assert!(arm.ik_nearest(&far, &q).is_none());
}

#[test]
fn speed_limits_of_the_ur10e() {
    let arm = Arm::ur10e();
    let deg = PI / 180.0;
    assert_eq!(
        arm.qd_max.map(|v| (v / deg).round()),
        [120.0, 120.0, 180.0, 180.0, 180.0, 180.0]
    );
}
