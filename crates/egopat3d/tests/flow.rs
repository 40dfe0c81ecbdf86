//! The README's step-by-step flow as a user types it, through the `egopat3d` binary: synth ->
//! landmarks (from the set's ground-truth sidecar) -> train -> test -> eval -> predict, then
//! `demo --hri` with that model, at a tiny width so that it runs in seconds. Alone in its test binary: a child spawned while another
//! test holds an HDF5 file open inherits the descriptor and its lock, and that test's next open
//! of the file fails (errno 11).

use std::path::Path;
use std::process::Command;

/// Runs `egopat3d args...` with the cache at `cache`; its stdout, or a panic with its stderr.
fn egopat3d(cache: &Path, args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_egopat3d"))
        .args(args)
        .env("EGOPAT3D_CACHE", cache)
        .env("BURN_DEVICE", "flex")
        .output()
        .expect("the egopat3d binary runs");
    assert!(
        out.status.success(),
        "egopat3d {}: {}\n{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn synth_landmarks_train_test_eval_predict_as_the_readme_writes_them() {
    let dir = tempfile::tempdir().unwrap();
    let (set, cache, run, results) = (
        dir.path().join("synth"),
        dir.path().join("cache"),
        dir.path().join("run"),
        dir.path().join("results"),
    );
    let s = |p: &Path| p.to_str().unwrap().to_string();
    egopat3d(
        &cache,
        &[
            "synth",
            "--out",
            &s(&set),
            "--preset",
            "tiny",
            "--seed",
            "3",
        ],
    );
    let rgb = s(&set.join("RGB_dataset.hdf5"));
    let annotations = s(&set.join("annotation_transformation.hdf5"));
    let data = ["--rgb", rgb.as_str(), "--annotations", annotations.as_str()];

    // Without the landmark cache the trainer says which command fills it.
    let config = [
        "--preset",
        "egopat3dv2",
        "--scale",
        "cpu",
        "--set",
        "hand.source=synthetic",
        "--set",
        "input.size=32",
        "--set",
        "model.width=8",
        "--set",
        "head.bins=16",
        "--set",
        "train.epochs=1",
    ];
    let early = Command::new(env!("CARGO_BIN_EXE_egopat3d"))
        .args(["train", "--out", &s(&dir.path().join("early"))])
        .args(config)
        .args(data)
        .env("EGOPAT3D_CACHE", &cache)
        .output()
        .unwrap();
    assert!(!early.status.success());
    assert!(
        String::from_utf8_lossy(&early.stderr).contains("landmarks --from-sidecar"),
        "{}",
        String::from_utf8_lossy(&early.stderr)
    );

    let filled = egopat3d(
        &cache,
        &[&["landmarks", "--from-sidecar"][..], &data].concat(),
    );
    assert!(filled.contains("recordings copied"), "{filled}");
    let trained = egopat3d(
        &cache,
        &[&["train", "--out", &s(&run)][..], &config, &data].concat(),
    );
    assert!(trained.contains("trained 1 epochs"), "{trained}");
    egopat3d(
        &cache,
        &[
            &["test", "--checkpoint", &s(&run), "--out", &s(&results)][..],
            &config,
            &data,
        ]
        .concat(),
    );
    let json = egopat3d(&cache, &["eval", "--results", &s(&results), "--json"]);
    let row: serde_json::Value = serde_json::from_str(json.lines().next().unwrap()).unwrap();
    assert!(
        row["overall"].as_f64().is_some_and(f64::is_finite),
        "{json}"
    );
    let lines = egopat3d(
        &cache,
        &[&["predict", "--checkpoint", &s(&run)][..], &data].concat(),
    );
    let first: serde_json::Value = serde_json::from_str(lines.lines().next().unwrap()).unwrap();
    assert!(
        first["target"].is_array() && first["failed"].is_null(),
        "{first}"
    );
    assert!(
        first["error"].as_f64().is_some_and(f64::is_finite),
        "{first}"
    );

    // The robot demo streams this model over a synthetic set's test clips into the simulated
    // UR10e: one JSON object per setting, one figure per clip, and a picture of each setting.
    let out = dir.path().join("hri");
    let hri = egopat3d(
        &cache,
        &[
            "demo",
            "--hri",
            "--checkpoint",
            &s(&run),
            "--synth",
            "tiny",
            "--seed",
            "3",
            "--json",
            "--out",
            &s(&out),
        ],
    );
    let objects: Vec<serde_json::Value> = hri
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let [avoid, reach] = &objects[..] else {
        panic!("two objects expected: {hri}");
    };
    assert_eq!(
        (&avoid["setting"], &reach["setting"]),
        (&"avoid".into(), &"reach".into())
    );
    let clips = avoid["clips"].as_u64().unwrap();
    assert!(clips > 0 && reach["clips"].as_u64() == Some(clips), "{hri}");
    let per_clip = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_f64().unwrap())
            .collect()
    };
    let closest = per_clip(&avoid["closest_hand_tcp_m"]);
    let finals = per_clip(&reach["final_distance_m"]);
    assert_eq!(
        (closest.len(), finals.len()),
        (clips as usize, clips as usize)
    );
    assert!(
        closest
            .iter()
            .chain(&finals)
            .all(|d| d.is_finite() && *d >= 0.0),
        "{hri}"
    );
    let fraction = avoid["outside_ball_at_arrival"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&fraction), "{hri}");
    assert!(
        reach["model_100_stage_cm"]
            .as_f64()
            .is_some_and(|e| e > 0.0),
        "{hri}"
    );
    for picture in ["hri_avoid.png", "hri_reach.png"] {
        let bytes = std::fs::read(out.join("hri").join(picture)).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000,
            "{picture}"
        );
    }
}
