//! The README's step-by-step flow as a user types it, through the `egopat3d` binary: synth ->
//! landmarks (from the set's ground-truth sidecar) -> train -> test -> eval -> predict, then
//! `demo --hri` with that model, at a tiny width so that it runs in seconds. Alone in its test binary: a child spawned while another
//! test holds an HDF5 file open inherits the descriptor and its lock, and that test's next open
//! of the file fails (errno 11).

use std::path::Path;
use std::process::Command;

/// MediaPipe's models, where the set-up fetches them.
const MODELS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../.cache/mediapipe-models");

/// Runs `egopat3d args...` with the cache at `cache`; its stdout, or a panic with its stderr.
fn egopat3d(cache: &Path, args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_egopat3d"))
        .args(args)
        .env("EGOPAT3D_CACHE", cache)
        .env("EGOPAT3D_MEDIAPIPE_MODELS", MODELS)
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

/// `synth --preset tiny` from `seed` into `set`; the flags that name it.
fn synth_tiny(cache: &Path, set: &Path, seed: u64) -> [String; 4] {
    let set = set.to_str().unwrap();
    let seed = seed.to_string();
    egopat3d(
        cache,
        &["synth", "--out", set, "--preset", "tiny", "--seed", &seed],
    );
    [
        "--rgb".into(),
        format!("{set}/RGB_dataset.hdf5"),
        "--annotations".into(),
        format!("{set}/annotation_transformation.hdf5"),
    ]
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
    let data = synth_tiny(&cache, &set, 3);
    let data = data.each_ref().map(String::as_str);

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

    // --set alone lays a key on the checkpoint's own config (a tiny model here, not the preset's)
    let hand_depth = egopat3d(
        &cache,
        &[
            &[
                "predict",
                "--checkpoint",
                &s(&run),
                "--set",
                "post.depth=hand",
            ][..],
            &data,
        ]
        .concat(),
    );
    assert_eq!(hand_depth.lines().count(), lines.lines().count());

    // `table` trains and scores each row over the seeds, adds Random, and writes its table and plot
    let table = dir.path().join("table");
    let rows: Vec<serde_json::Value> = egopat3d(
        &cache,
        &[
            &["table"][..],
            &config,
            &data,
            &["--seeds", "1", "--out", &s(&table), "--json"],
        ]
        .concat(),
    )
    .lines()
    .map(|l| serde_json::from_str(l).unwrap())
    .collect();
    let names: Vec<&str> = rows
        .iter()
        .map(|r| r["name"].as_str().unwrap_or("?"))
        .collect();
    assert_eq!(names, ["egopat3dv2", "random"], "{rows:?}");
    for file in ["eval.csv", "eval.json", "eval.png"] {
        assert!(table.join(file).is_file(), "{file}");
    }
    // as a Markdown table (the runs reused), with the paper's rows of the same names below it;
    // Hand+L^Hand+L^Time differs from EgoPAT3Dv2 only in post-processing, so it tests that run
    let printed = egopat3d(
        &cache,
        &[
            &["table"][..],
            &config,
            &["--preset", "hand+lhand+ltime"],
            &data,
            &["--seeds", "1", "--out", &s(&table)],
        ]
        .concat(),
    );
    let (ours, rest) = printed.split_once("Overall by seed").expect(&printed);
    let (by_seed, paper) = rest.split_once("The paper's Table I").expect(&printed);
    assert_eq!(ours.matches("| egopat3dv2 |").count(), 1, "{printed}");
    assert_eq!(ours.matches("| hand+lhand+ltime |").count(), 1, "{printed}");
    // each row's Overall on seed 1 again, its spread over one seed, and its ratio to Random's
    assert!(
        by_seed.contains("| Method | seed 1 | mean | spread | / Random |"),
        "{printed}"
    );
    let cells = |row: &str| -> Vec<String> {
        let line = by_seed
            .lines()
            .find(|l| l.starts_with(&format!("| {row} |")))
            .expect(&printed);
        line.split('|').map(|c| c.trim().to_string()).collect()
    };
    let (v2, random) = (cells("egopat3dv2"), cells("random"));
    assert_eq!((&v2[2], &v2[4]), (&v2[3], &"0.00".to_string()), "{v2:?}");
    let number = |c: &str| c.trim_end_matches('x').parse::<f64>().expect(c);
    let ratio = number(&v2[3]) / number(&random[3]);
    assert!((number(&v2[5]) - ratio).abs() < 0.002, "{v2:?} {random:?}");
    assert_eq!(random[5], "", "{random:?}");
    assert!(table.join("eval-seeds.csv").is_file());
    let shared = table.join("hand+lhand+ltime").join("seed-1");
    assert!(
        shared.join("test-annotest").is_dir(),
        "{}",
        shared.display()
    );
    assert!(!shared.join("checkpoints").exists(), "{}", shared.display());
    assert!(
        paper.contains("| egopat3dv2 | 20.36 | 19.07 |")
            && paper.contains("| hand+lhand+ltime | 20.38 |"),
        "{printed}"
    );
    assert!(paper.contains("| random | 50.83 |"), "{printed}");

    serve_equals_predict(&cache, &run, dir.path());
    video_equals_frames(&cache, &run, dir.path());
    recording_and_replay(&cache, &run, &data, dir.path());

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
            "--record",
            &s(&out.join("hri.mcap")),
        ],
    );
    // its recording holds every streamed frame with its true target
    let recorded = peer("mcap_summary.py", &[&s(&out.join("hri.mcap"))]);
    let predictions = recorded["/stream0/prediction"]["json"].as_array().unwrap();
    assert_eq!(
        recorded["/stream0/image"]["log_times"]
            .as_array()
            .unwrap()
            .len(),
        predictions.len()
    );
    assert!(
        !predictions.is_empty() && predictions.iter().all(|p| p["truth"].is_array()),
        "{}",
        recorded["/stream0/prediction"]
    );
    // and the simulated arm of setting 1, at about the camera's rate
    let arm = recorded["/robot/state"]["json"].as_array().unwrap();
    assert!(arm.len() >= predictions.len() / 2, "{}", arm.len());
    assert!(
        arm.iter()
            .all(|s| s["setting"] == "avoid" && s["tcp"].is_array())
    );
    assert_eq!(recorded["/robot/scene"]["schema"], "foxglove.SceneUpdate");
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

/// `serve` with this model and the fake robot, fed by the Python example client (PyPI
/// `websockets`) over loopback, answers each frame of a folder with what `predict --frames`
/// gives for it; the driving stream's predictions reach the robot; the report counts them.
fn serve_equals_predict(cache: &Path, run: &Path, dir: &Path) {
    use std::io::BufRead;
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    for i in 0..6u32 {
        let image = image::RgbImage::from_fn(64, 48, |x, y| {
            image::Rgb([(x * 4 + i * 9) as u8, (y * 5) as u8, ((x + y) * 2) as u8])
        });
        image.save(frames.join(format!("{i:03}.png"))).unwrap();
    }
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let predicted = egopat3d(
        cache,
        &["predict", "--checkpoint", &s(run), "--frames", &s(&frames)],
    );
    let mut server = Command::new(env!("CARGO_BIN_EXE_egopat3d"))
        .args(["serve", "--checkpoint", &s(run), "--listen", "127.0.0.1:0"])
        .args([
            "--robot-fake",
            "--behaviour",
            "reach",
            "--duration",
            "120",
            "--json",
            "--record",
            &s(&dir.join("served.mcap")),
        ])
        .env("EGOPAT3D_MEDIAPIPE_MODELS", MODELS)
        .env("BURN_DEVICE", "flex")
        .env("EGOPAT3D_SERVE_TOKEN", "flow-token")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = std::io::BufReader::new(server.stdout.take().unwrap());
    let mut line = String::new();
    stdout.read_line(&mut line).unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .to_string();
    let served = dir.join("served.jsonl");
    let client = Command::new(venv_python())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../examples/serve_client.py"
        ))
        .args([
            &url,
            &s(&frames),
            "--lockstep",
            "--robot",
            "--out",
            &s(&served),
        ])
        .env("EGOPAT3D_SERVE_TOKEN", "flow-token")
        .output()
        .unwrap();
    assert!(
        client.status.success(),
        "{}",
        String::from_utf8_lossy(&client.stderr)
    );
    let stderr = String::from_utf8_lossy(&client.stderr);
    assert!(stderr.contains("\"drives_robot\":true"), "{stderr}");
    let lines = |text: &str| -> Vec<serde_json::Value> {
        text.lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let (want, got) = (
        lines(&predicted),
        lines(&std::fs::read_to_string(&served).unwrap()),
    );
    assert_eq!((want.len(), got.len()), (6, 6), "{stderr}");
    for (i, (w, g)) in want.iter().zip(&got).enumerate() {
        assert_eq!(g["index"], i, "{g}");
        for c in 0..3 {
            let (a, b) = (
                w["target"][c].as_f64().unwrap(),
                g["target"][c].as_f64().unwrap(),
            );
            assert!((a - b).abs() <= 1e-12, "frame {i}: predict {w} serve {g}");
        }
        assert_eq!(w["confidence"], g["confidence"], "frame {i}");
    }
    // the browser page's data, behind the same token: the stream closed, the robot's TCP shown
    let addr = url.trim_start_matches("ws://").split('/').next().unwrap();
    let get = |path: &str| -> String {
        use std::io::{Read, Write};
        let mut tcp = std::net::TcpStream::connect(addr).unwrap();
        write!(tcp, "GET {path} HTTP/1.1\r\nHost: {addr}\r\n\r\n").unwrap();
        let mut reply = String::new();
        tcp.read_to_string(&mut reply).unwrap();
        reply
    };
    assert!(get("/state.json").starts_with("HTTP/1.1 401"));
    let reply = get("/state.json?token=flow-token");
    let (head, body) = reply.split_once("\r\n\r\n").unwrap();
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    let state: serde_json::Value = serde_json::from_str(body).unwrap();
    assert!(state["robot"]["tcp"].is_array(), "{state}");
    let page = get("/?token=flow-token");
    assert!(
        page.starts_with("HTTP/1.1 200") && page.contains("state.json"),
        "{page}"
    );
    // Ctrl-C stops the server; its report and the robot's summary follow.
    let killed = Command::new("kill")
        .args(["-INT", &server.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = server.wait_with_output().unwrap();
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stdout, &mut rest).unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let report: serde_json::Value = serde_json::from_str(rest.trim()).unwrap();
    let stream = &report["streams"][0];
    assert_eq!(
        (&stream["received"], &stream["predicted"]),
        (&6.into(), &6.into()),
        "{report}"
    );
    assert!(err.contains("robot: 6 predictions taken"), "{err}");
    // its recording: the stream's frames and the robot, as the live view showed them
    let topics = peer("mcap_summary.py", &[&s(&dir.join("served.mcap"))]);
    assert_eq!(
        topics["/stream0/image"]["log_times"]
            .as_array()
            .unwrap()
            .len(),
        6
    );
    assert_eq!(topics["/robot/scene"]["schema"], "foxglove.SceneUpdate");
    let states = topics["/robot/state"]["json"].as_array().unwrap();
    assert!(
        !states.is_empty() && states[0]["actual_TCP_pose"].is_array(),
        "{}",
        topics["/robot/state"]
    );
}

/// `predict --video` on an MP4 that ffmpeg encodes from synthetic frames gives, frame for frame,
/// what `predict --frames` gives on the frames ffmpeg decodes from that file.
fn video_equals_frames(cache: &Path, run: &Path, dir: &Path) {
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (source, decoded, video) = (
        dir.join("video-src"),
        dir.join("video-frames"),
        dir.join("clip.mp4"),
    );
    for d in [&source, &decoded] {
        std::fs::create_dir_all(d).unwrap();
    }
    for i in 0..8u32 {
        let image = image::RgbImage::from_fn(96, 64, |x, y| {
            image::Rgb([
                (x * 2 + i * 11) as u8,
                (y * 3 + i) as u8,
                ((x ^ y) * 3) as u8,
            ])
        });
        image.save(source.join(format!("{i:06}.png"))).unwrap();
    }
    let ffmpeg = |args: &[&str]| {
        let out = Command::new("ffmpeg")
            .args(["-v", "error", "-nostdin", "-y"])
            .args(args)
            .output()
            .expect("ffmpeg runs (scripts/test-setup.sh installs it)");
        assert!(
            out.status.success(),
            "ffmpeg {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let pattern = s(&source.join("%06d.png"));
    ffmpeg(&[
        "-framerate",
        "30",
        "-i",
        &pattern,
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv420p",
        &s(&video),
    ]);
    ffmpeg(&[
        "-i",
        &s(&video),
        "-vsync",
        "0",
        "-f",
        "image2",
        &s(&decoded.join("%06d.png")),
    ]);
    let predict = |input: &[&str]| -> Vec<serde_json::Value> {
        egopat3d(
            cache,
            &[&["predict", "--checkpoint", &s(run)][..], input].concat(),
        )
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
    };
    let from_video = predict(&["--video", &s(&video)]);
    let from_frames = predict(&["--frames", &s(&decoded)]);
    assert_eq!((from_video.len(), from_frames.len()), (8, 8));
    for (v, f) in from_video.iter().zip(&from_frames) {
        assert!(v["target"].is_array(), "{v}");
        assert_eq!(
            (&v["target"], &v["raw"]),
            (&f["target"], &f["raw"]),
            "{v} vs {f}"
        );
    }
    // the video is not the source frames: x264 changed the pixels
    let first = image::open(decoded.join("000001.png")).unwrap().to_rgb8();
    let original = image::open(source.join("000000.png")).unwrap().to_rgb8();
    assert_ne!(first.as_raw(), original.as_raw());
}

/// `predict --record` on a dataset clip writes an MCAP file that Foxglove's own reader (the PyPI
/// `mcap`) reads: the view's four channels of stream 0 with their schemas, one message per frame
/// each at the camera's rate, the predictions as predict printed them; `replay` reads it all, a
/// copy cut short up to the cut (reported), and plays it to a Foxglove WebSocket peer.
fn recording_and_replay(cache: &Path, run: &Path, data: &[&str], dir: &Path) {
    use std::io::BufRead;
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let file = dir.join("clip.mcap");
    let lines: Vec<serde_json::Value> = egopat3d(
        cache,
        &[
            &["predict", "--checkpoint", &s(run), "--record", &s(&file)][..],
            data,
        ]
        .concat(),
    )
    .lines()
    .map(|l| serde_json::from_str(l).unwrap())
    .collect();
    let topics = peer("mcap_summary.py", &[&s(&file)]);
    let n = lines.len();
    for (topic, schema) in [
        ("/stream0/image", "foxglove.CompressedImage"),
        ("/stream0/scene", "foxglove.SceneUpdate"),
        ("/stream0/tf", "foxglove.FrameTransform"),
    ] {
        let t = &topics[topic];
        assert_eq!(t["schema"], schema, "{topic}");
        assert_eq!(t["encoding"], "protobuf", "{topic}");
        assert_eq!(t["log_times"].as_array().unwrap().len(), n, "{topic}");
    }
    let predictions = &topics["/stream0/prediction"];
    assert_eq!(predictions["encoding"], "json");
    let times: Vec<u64> = predictions["log_times"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_u64().unwrap())
        .collect();
    assert_eq!(times.len(), n);
    for w in times.windows(2) {
        assert_eq!(w[1] - w[0], 1_000_000_000 / 30, "{times:?}");
    }
    for (line, recorded) in lines.iter().zip(predictions["json"].as_array().unwrap()) {
        assert_eq!(line["target"], recorded["target"], "{recorded}");
        assert_eq!(line["ground_truth"], recorded["truth"], "{recorded}");
    }

    let replay = |path: &Path| -> serde_json::Value {
        serde_json::from_str(&egopat3d(cache, &["replay", &s(path), "--json"])).unwrap()
    };
    let whole = replay(&file);
    assert_eq!(whole["messages"], 4 * n, "{whole}");
    assert!(whole["cut_off"].is_null(), "{whole}");
    // a run killed while recording leaves a file without its summary and a torn last chunk
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).unwrap();
    let part = replay(&cut);
    let read = part["messages"].as_u64().unwrap();
    assert!(read > 0 && read < 4 * n as u64, "{part}");
    assert!(part["cut_off"].is_string(), "{part}");
    // a file that is no recording, and a recording into a folder that is not there
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file at all").unwrap();
    for (args, says) in [
        (vec!["replay".to_string(), s(&junk)], "junk.mcap"),
        (
            [
                &[
                    "predict",
                    "--checkpoint",
                    &s(run),
                    "--record",
                    "/nonexistent/x.mcap",
                ][..],
                data,
            ]
            .concat()
            .iter()
            .map(|a| a.to_string())
            .collect(),
            "--record: /nonexistent/x.mcap",
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_egopat3d"))
            .args(&args)
            .env("EGOPAT3D_CACHE", cache)
            .env("BURN_DEVICE", "flex")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(says),
            "{args:?}: {err}"
        );
    }

    let mut server = Command::new(env!("CARGO_BIN_EXE_egopat3d"))
        .args([
            "replay",
            &s(&file),
            "--foxglove",
            "127.0.0.1:0",
            "--times",
            "0",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(server.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .unwrap_or_else(|| panic!("no URL in {line:?}"))
        .to_string();
    let seen = peer("foxglove_peer.py", &[&url, "/stream0/prediction"]);
    server.kill().unwrap();
    let _ = server.wait();
    let channels = seen["channels"].as_array().unwrap();
    for topic in [
        "/stream0/image",
        "/stream0/scene",
        "/stream0/tf",
        "/stream0/prediction",
    ] {
        assert!(channels.iter().any(|c| c["topic"] == topic), "{seen}");
    }
    let image = channels
        .iter()
        .find(|c| c["topic"] == "/stream0/image")
        .unwrap();
    assert_eq!(image["schemaName"], "foxglove.CompressedImage", "{seen}");
    assert!(seen["message"]["target"].is_array(), "{seen}");
}

/// Runs the Python peer `tests/peers/SCRIPT` with `args` in the tests' venv; the JSON it prints.
fn peer(script: &str, args: &[&str]) -> serde_json::Value {
    let out = Command::new(venv_python())
        .arg(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/peers")
                .join(script),
        )
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The tests' venv python: `EGOPAT3D_TEST_VENV` or `<workspace>/.cache/test-venv`
/// (scripts/test-setup.sh makes it).
fn venv_python() -> std::path::PathBuf {
    let venv = std::env::var_os("EGOPAT3D_TEST_VENV")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.cache/test-venv"));
    venv.join("bin/python")
}

/// Every tensor of `run`'s newest checkpoint, exported under the authors' keys, as f32s.
#[cfg(feature = "mpi")]
fn exported(cache: &Path, run: &Path) -> Vec<(String, Vec<f32>)> {
    let file = run.join("exported.safetensors");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    // the newest epoch's folder: the run folder itself stands for its best epoch
    let newest = egopat3d_runtime::checkpoint::latest(run).unwrap().unwrap();
    egopat3d(
        cache,
        &[
            "weights",
            "export",
            "--checkpoint",
            &s(&newest),
            "--out",
            &s(&file),
        ],
    );
    let bytes = std::fs::read(&file).unwrap();
    let tensors = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut all: Vec<(String, Vec<f32>)> = tensors
        .tensors()
        .into_iter()
        .filter(|(_, t)| t.dtype() == safetensors::Dtype::F32)
        .map(|(name, t)| {
            let values = t
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            (name, values)
        })
        .collect();
    all.sort_by(|a, b| a.0.cmp(&b.0));
    all
}

/// Each tensor of `a` within `relative` of its largest magnitude from the same tensor of `b`;
/// returns the largest difference, so relative.
#[cfg(feature = "mpi")]
fn assert_within(
    a: &[(String, Vec<f32>)],
    b: &[(String, Vec<f32>)],
    relative: f32,
    what: &str,
) -> f32 {
    assert_eq!(a.len(), b.len(), "{what}: tensor counts");
    let mut largest = 0f32;
    for ((name, x), (other, y)) in a.iter().zip(b) {
        assert_eq!(name, other, "{what}");
        let scale = x.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-12);
        let worst = x.iter().zip(y).fold(0f32, |m, (p, q)| m.max((p - q).abs()));
        assert!(
            worst <= relative * scale,
            "{what}: {name} differs by {worst} of {scale}"
        );
        largest = largest.max(worst / scale);
    }
    eprintln!(
        "{what}: {} tensors within {largest:.1e} of their largest",
        a.len()
    );
    largest
}

/// The same files, byte for byte, under `a` and `b`.
#[cfg(feature = "mpi")]
fn assert_same_files(a: &Path, b: &Path) {
    fn walk(root: &Path, dir: &Path, files: &mut Vec<(String, Vec<u8>)>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(root, &path, files);
            } else {
                let name = path.strip_prefix(root).unwrap().display().to_string();
                files.push((name, std::fs::read(&path).unwrap()));
            }
        }
    }
    let [x, y] = [a, b].map(|root| {
        let mut files = Vec::new();
        walk(root, root, &mut files);
        files.sort();
        files
    });
    let names = |f: &[(String, Vec<u8>)]| f.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&x), names(&y), "{} vs {}", a.display(), b.display());
    assert!(x.len() > 1, "{}: {} files", a.display(), x.len());
    for ((name, p), (_, q)) in x.iter().zip(&y) {
        assert!(
            p == q,
            "{name} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// `mpirun -np 2` trains what one process accumulating two micro-batches a step trains, resumes
/// as a single run does, and refuses ranks started with different configs.
#[cfg(feature = "mpi")]
#[test]
fn two_mpi_ranks_train_as_one_process_accumulating_two_micro_batches() {
    let dir = tempfile::tempdir().unwrap();
    let (set, cache) = (dir.path().join("synth"), dir.path().join("cache"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let data = synth_tiny(&cache, &set, 5);
    let data = data.each_ref().map(String::as_str);
    egopat3d(
        &cache,
        &[&["landmarks", "--from-sidecar"][..], &data].concat(),
    );
    let config = |epochs: usize| -> Vec<String> {
        [
            "--preset=egopat3dv2",
            "--scale=cpu",
            "--set=hand.source=synthetic",
            "--set=input.size=32",
            "--set=model.width=8",
            "--set=head.bins=16",
            "--set=train.batch_size=2",
        ]
        .iter()
        .map(|a| a.to_string())
        .chain([format!("--set=train.epochs={epochs}")])
        .chain(data.iter().map(|a| a.to_string()))
        .collect()
    };
    // Open MPI refuses root without these; `--oversubscribe`: 2 ranks on any number of cores.
    let job_command = |ranks: &[Vec<String>]| {
        let mut command = Command::new("mpirun");
        command
            .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
            .env("EGOPAT3D_CACHE", &cache)
            .env("EGOPAT3D_MEDIAPIPE_MODELS", MODELS)
            .env("BURN_DEVICE", "flex")
            .args(["--oversubscribe", "--mca", "btl", "self,vader"]);
        for (i, args) in ranks.iter().enumerate() {
            if i > 0 {
                command.arg(":");
            }
            command
                .args(["-np", "1", env!("CARGO_BIN_EXE_egopat3d")])
                .args(args);
        }
        command
    };
    let mpirun = |ranks: &[Vec<String>]| {
        job_command(ranks)
            .output()
            .expect("mpirun runs (Open MPI's openmpi-bin)")
    };
    let train = |out: &Path, epochs: usize, extra: &[&str]| -> Vec<String> {
        let mut args = vec!["train".to_string(), "--out".into(), s(out)];
        args.extend(config(epochs));
        args.extend(extra.iter().map(|a| a.to_string()));
        args
    };
    let succeeded = |out: std::process::Output| {
        assert!(
            out.status.success(),
            "mpirun: {}\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };

    let (ranks, single) = (dir.path().join("ranks"), dir.path().join("single"));
    let job = train(&ranks, 2, &[]);
    let printed = succeeded(mpirun(&[job.clone(), job]));
    // Rank 0 alone writes and prints.
    assert_eq!(printed.matches("trained 2 epochs").count(), 1, "{printed}");
    let alone: Vec<String> = train(&single, 2, &["--set=train.accumulate=2"]);
    let alone: Vec<&str> = alone.iter().map(String::as_str).collect();
    egopat3d(&cache, &alone);
    let log = |run: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(run.join("metrics.jsonl"))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let (l_ranks, l_single) = (log(&ranks), log(&single));
    assert_eq!(l_ranks.len(), 2);
    let steps: u64 = l_ranks
        .iter()
        .map(|m| m["clips"].as_u64().unwrap().div_ceil(4))
        .sum();
    assert!(steps >= 3, "{steps} steps");
    for (a, b) in l_ranks.iter().zip(&l_single) {
        assert_eq!(a["clips"], b["clips"]);
        let (x, y) = (
            a["train_loss"].as_f64().unwrap(),
            b["train_loss"].as_f64().unwrap(),
        );
        assert!((x - y).abs() <= 1e-6 * x.abs(), "train loss {x} vs {y}");
    }
    // Parameters: BatchNorm's running statistics are per rank (rank 0's are kept, as DDP
    // broadcasts rank 0's buffers), so they are left out here.
    let parameters = |run: &Path| -> Vec<(String, Vec<f32>)> {
        exported(&cache, run)
            .into_iter()
            .filter(|(name, _)| !name.contains("running_"))
            .collect()
    };
    let p_ranks = parameters(&ranks);
    assert_within(
        &p_ranks,
        &parameters(&single),
        1e-5,
        "2 ranks vs accumulate = 2",
    );

    // One epoch, then --resume to two: the job continues as the straight job ran.
    let split = dir.path().join("split");
    let first = train(&split, 1, &[]);
    succeeded(mpirun(&[first.clone(), first]));
    // --resume to two epochs under 2 ranks gives what the straight job gave
    let resume_to_two = |run: &Path, what: &str| {
        let mut resumed = train(run, 2, &[]);
        resumed.push("--resume".into());
        succeeded(mpirun(&[resumed.clone(), resumed]));
        assert_eq!(log(run).len(), 2);
        assert_within(
            &exported(&cache, run),
            &exported(&cache, &ranks),
            1e-5,
            what,
        );
    };
    resume_to_two(&split, "resumed job");

    // A rank killed mid-epoch: mpirun ends the job and names the rank and the signal; the last
    // checkpoint is whole (written to a temp folder, then renamed), and --resume from it trains
    // what the straight job trained.
    let killed = dir.path().join("killed");
    let job = train(&killed, 2, &[]);
    let running = job_command(&[job.clone(), job])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let epoch_one = killed.join("checkpoints/epoch-001");
    let rank_one = || -> Option<u32> {
        // mpirun's children are the ranks; Open MPI gives each its rank in the environment
        let children =
            std::fs::read_to_string(format!("/proc/{0}/task/{0}/children", running.id())).ok()?;
        children.split_whitespace().find_map(|pid| {
            let environ = std::fs::read(format!("/proc/{pid}/environ")).ok()?;
            environ
                .split(|b| *b == 0)
                .any(|v| v == b"OMPI_COMM_WORLD_RANK=1")
                .then(|| pid.parse().ok())?
        })
    };
    let started = std::time::Instant::now();
    while !epoch_one.is_dir() {
        assert!(
            started.elapsed().as_secs() < 300,
            "no first checkpoint in {}",
            killed.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let victim = rank_one().expect("rank 1's process");
    assert!(
        Command::new("kill")
            .args(["-KILL", &victim.to_string()])
            .status()
            .unwrap()
            .success()
    );
    let out = running.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("rank 1") && stderr.contains("signal 9"),
        "{stderr}"
    );
    assert!(
        !killed.join("checkpoints/epoch-002").exists(),
        "the job finished before the kill"
    );
    resume_to_two(&killed, "resumed after a killed rank");

    // `test` and `landmarks` under 2 ranks write what one process writes.
    let tested = |out: &Path| -> Vec<String> {
        let mut args = vec!["test".to_string(), "--checkpoint".into(), s(&ranks)];
        args.extend(["--out".into(), s(out)]);
        args.extend(config(1));
        args
    };
    let (t_ranks, t_single) = (
        dir.path().join("test-ranks"),
        dir.path().join("test-single"),
    );
    let printed = succeeded(mpirun(&[tested(&t_ranks), tested(&t_ranks)]));
    assert_eq!(printed.matches(" clips, ").count(), 1, "{printed}");
    let alone = tested(&t_single);
    egopat3d(
        &cache,
        &alone.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    assert_same_files(&t_ranks, &t_single);
    let (c_ranks, c_single) = (
        dir.path().join("cache-ranks"),
        dir.path().join("cache-single"),
    );
    let landmarks = |cache: &Path| -> Vec<String> {
        let mut args = vec!["landmarks".to_string(), "--split=annotest".into()];
        args.extend(["--cache".into(), s(cache)]);
        args.extend(data.iter().map(|a| a.to_string()));
        args
    };
    succeeded(mpirun(&[landmarks(&c_ranks), landmarks(&c_ranks)]));
    let alone = landmarks(&c_single);
    egopat3d(
        &cache,
        &alone.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    assert_same_files(&c_ranks, &c_single);

    // Ranks started with different configs stop at start-up, naming the rank.
    let other = dir.path().join("other");
    let failed = mpirun(&[
        train(&other, 1, &[]),
        train(&other, 1, &["--set=train.lr=0.5"]),
    ]);
    let stderr = String::from_utf8_lossy(&failed.stderr);
    assert!(!failed.status.success(), "{stderr}");
    assert!(stderr.contains("ranks 1 have another config"), "{stderr}");
    assert!(!other.join("checkpoints").exists());
}

/// `demo --set` with a key no config has fails naming it before the synthetic set is written.
#[test]
fn demo_set_with_a_bad_key_fails_before_writing_anything() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let run = Command::new(env!("CARGO_BIN_EXE_egopat3d"))
        .args(["demo", "--train", "--set", "train.epoks=30", "--out"])
        .arg(&out)
        .env("EGOPAT3D_CACHE", dir.path().join("cache"))
        .env("BURN_DEVICE", "flex")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("epoks"), "{err}");
    assert!(!out.join("synth").exists(), "the set was written first");
}
