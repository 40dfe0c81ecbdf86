//! The live view as its users meet it: the browser page in Debian's headless Chromium
//! (scripts/test-setup.sh installs it) against a server fed by a test client, whose screenshot
//! shows the stream's frame with the target marker where the prediction's pixel says, the hand
//! where its landmarks say, and the top view's trail; and the Foxglove server as a Foxglove
//! WebSocket client meets it.

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use burn::prelude::Device;
use egopat3d_online::{Frame, Predictor, PredictorOptions, StreamId};
use egopat3d_runtime::config::ExperimentConfig;
use egopat3d_runtime::model_config::{init_model, post_config};
use image::{Rgb, RgbImage};

use crate::client::Client;
use crate::protocol::{ServerMessage, encode_frame};
use crate::tests::{config, hand};
use crate::{ServeOptions, View, ViewOptions, start};

/// Where the page draws the first stream's frame (its fixed layout).
const FRAME_AT: (u32, u32) = (8, 40);

fn chromium() -> PathBuf {
    std::env::var_os("EGOPAT3D_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"))
}

/// A dull frame: nothing in it is near the markers' colours.
fn frame_png(i: u32) -> Vec<u8> {
    let image = RgbImage::from_fn(320, 240, |x, y| {
        Rgb([60 + (x / 8 + i) as u8 % 40, 70 + (y / 8) as u8 % 40, 80])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    image.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

const FRAMES: u64 = 6;

fn seeded(seed: u64) -> ExperimentConfig {
    let mut c = config();
    c.train.seed = seed;
    c
}

fn predictor(config: &ExperimentConfig) -> Result<Predictor, String> {
    let device = Device::flex();
    let model = init_model(config, &device).map_err(|e| e.to_string())?;
    Predictor::new(config, model, PredictorOptions::default(), &device).map_err(|e| e.to_string())
}

/// The first seed whose random model puts the last frame's target well inside the image (a
/// random model's target is as often behind the camera as in front of it).
fn seed_in_view() -> u64 {
    (1..64)
        .find(|&seed| {
            let mut p = predictor(&seeded(seed)).unwrap();
            let last = (0..FRAMES)
                .map(|i| {
                    let image = image::load_from_memory(&frame_png(i as u32)).unwrap();
                    let frame = Frame::new(image)
                        .with_landmarks(Some(hand(0.1)))
                        .with_index(i);
                    p.predict(StreamId(0), frame).unwrap()
                })
                .last()
                .unwrap();
            last.projection
                .is_some_and(|[u, v]| (0.1..0.9).contains(&u) && (0.1..0.9).contains(&v))
                && (0.1..1.8).contains(&last.target[2])
        })
        .expect("a seed whose target is in view")
}

/// The centroid of the screenshot's pixels near `colour` inside `area` (x0, y0, x1, y1).
fn centroid(shot: &RgbImage, colour: [u8; 3], area: (u32, u32, u32, u32)) -> Option<(f64, f64)> {
    let (mut n, mut sx, mut sy) = (0u64, 0f64, 0f64);
    for y in area.1..area.3.min(shot.height()) {
        for x in area.0..area.2.min(shot.width()) {
            let p = shot.get_pixel(x, y).0;
            if (0..3).all(|c| (p[c] as i32 - colour[c] as i32).abs() <= 24) {
                n += 1;
                sx += x as f64;
                sy += y as f64;
            }
        }
    }
    (n >= 20).then(|| (sx / n as f64, sy / n as f64))
}

#[test]
fn the_page_shows_the_stream_in_headless_chromium() {
    let view = View::start(
        &ViewOptions {
            page: true,
            ..ViewOptions::default()
        },
        post_config(&config()).intrinsics,
    )
    .unwrap()
    .unwrap();
    let options = ServeOptions {
        listen: "127.0.0.1:0".parse().unwrap(),
        ..ServeOptions::default()
    };
    let config = seeded(seed_in_view());
    let server = start(
        options,
        move || predictor(&config),
        None,
        Some(view.sender()),
    )
    .unwrap();
    let addr = server.local_addr();
    let (mut client, _) = Client::connect(&format!("ws://{addr}/stream"), None).unwrap();
    let h = hand(0.1);
    let mut last = None;
    for i in 0..FRAMES {
        let frame = encode_frame(
            i as f64 / 30.0,
            Some(i),
            Some(Some(&h)),
            &frame_png(i as u32),
        );
        client.send_frame(frame).unwrap();
        last = Some(client.receive().unwrap());
        // the page's picture is renewed at most every 100 ms
        std::thread::sleep(Duration::from_millis(120));
    }
    let Some(ServerMessage::Prediction { pixel, hand, .. }) = last else {
        panic!("{last:?}")
    };
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("page.png");
    let out = Command::new(chromium())
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1000,600",
            "--virtual-time-budget=4000",
        ])
        .arg(format!(
            "--user-data-dir={}",
            dir.path().join("profile").display()
        ))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("http://{addr}/"))
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e} (scripts/test-setup.sh installs Debian's chromium)",
                chromium().display()
            )
        });
    assert!(
        shot.exists(),
        "no screenshot: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let shot = image::open(&shot).unwrap().to_rgb8();
    drop(client);
    server.stop();
    view.close().unwrap();

    let (x0, y0) = FRAME_AT;
    let frame_area = (x0, y0, x0 + 320, y0 + 240);
    let at = |p: [f64; 2]| (x0 as f64 + 320.0 * p[0], y0 as f64 + 240.0 * p[1]);
    // the hand (yellow square) where the hand position says
    let hand = at(hand.expect("a hand was given"));
    let seen = centroid(&shot, [0xff, 0xd6, 0x00], frame_area).expect("no hand marker on the page");
    assert!(
        (seen.0 - hand.0).abs() <= 2.0 && (seen.1 - hand.1).abs() <= 2.0,
        "hand marker at {seen:?}, the prediction says {hand:?}"
    );
    // the target (magenta disc) where its pixel says
    let pixel = pixel.expect("the target projects into the image");
    let target = at(pixel);
    let seen = centroid(&shot, [0xff, 0x00, 0xff], frame_area).expect("no target marker");
    assert!(
        (seen.0 - target.0).abs() <= 2.0 && (seen.1 - target.1).abs() <= 2.0,
        "target marker at {seen:?}, the prediction says {target:?}"
    );
    // the top view beside the frame shows the trail (orange)
    let top = (x0 + 320, y0, x0 + 320 + 8 + 300 + 8, y0 + 300);
    assert!(
        centroid(&shot, [0xff, 0x98, 0x00], top).is_some(),
        "no trail in the top view"
    );
}

/// The live view's Foxglove server, as Foxglove's app meets it (subprotocol `foxglove.sdk.v1`):
/// it advertises each stream's channels with their schemas once the stream's first frame is
/// shown, and a subscriber gets that stream's prediction.
#[test]
fn the_live_view_speaks_foxglove_to_a_subscriber() {
    use tokio_tungstenite::tungstenite::{self, Message, client::IntoClientRequest};

    let view = View::start(
        &ViewOptions {
            foxglove: Some("127.0.0.1:0".parse().unwrap()),
            ..ViewOptions::default()
        },
        post_config(&config()).intrinsics,
    )
    .unwrap()
    .unwrap();
    let port = view.port().expect("a Foxglove port");
    let mut request = format!("ws://127.0.0.1:{port}")
        .into_client_request()
        .unwrap();
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, _) = tungstenite::connect(request).unwrap();
    if let tungstenite::stream::MaybeTlsStream::Plain(tcp) = ws.get_ref() {
        tcp.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    }
    let mut p = predictor(&config()).unwrap();
    let image = image::load_from_memory(&frame_png(0)).unwrap();
    let prediction = p
        .predict(
            StreamId(3),
            Frame::new(image.clone())
                .with_landmarks(Some(hand(0.1)))
                .with_index(0),
        )
        .unwrap();
    let show = || {
        view.sender().frame(crate::FrameView {
            stream: 3,
            time_ns: 1_700_000_000_000_000_000,
            image: image.to_rgb8(),
            prediction: prediction.clone(),
            truth: Some([0.1, 0.0, 0.5]),
            latency_ms: None,
            drops: None,
        })
    };
    show();
    let mut channels = serde_json::Map::new();
    let mut got = None;
    for _ in 0..200 {
        match ws.read().unwrap() {
            Message::Text(text) => {
                let op: serde_json::Value = serde_json::from_str(text.as_str()).unwrap();
                if op["op"] == "advertise" {
                    for c in op["channels"].as_array().unwrap() {
                        channels.insert(c["topic"].as_str().unwrap().into(), c.clone());
                    }
                    if let Some(c) = channels.get("/stream3/prediction") {
                        let subscribe = serde_json::json!({"op": "subscribe",
                            "subscriptions": [{"id": 7, "channelId": c["id"]}]});
                        ws.send(Message::text(subscribe.to_string())).unwrap();
                        // a frame after the subscription reaches the subscriber
                        std::thread::sleep(Duration::from_millis(200));
                        show();
                    }
                }
            }
            Message::Binary(bytes) if bytes.first() == Some(&1) => {
                let sub = u32::from_le_bytes(bytes[1..5].try_into().unwrap());
                let time = u64::from_le_bytes(bytes[5..13].try_into().unwrap());
                assert_eq!((sub, time), (7, 1_700_000_000_000_000_000));
                got = Some(serde_json::from_slice::<serde_json::Value>(&bytes[13..]).unwrap());
                break;
            }
            _ => {}
        }
    }
    for (topic, schema) in [
        ("/stream3/image", "foxglove.CompressedImage"),
        ("/stream3/scene", "foxglove.SceneUpdate"),
        ("/stream3/tf", "foxglove.FrameTransform"),
    ] {
        assert_eq!(channels[topic]["schemaName"], schema, "{topic}");
    }
    let got = got.expect("the subscriber got no message");
    // serde_json's default float parser may miss the last bit
    for c in 0..3 {
        let recorded = got["target"][c].as_f64().unwrap();
        assert!((recorded - prediction.target[c]).abs() <= 1e-12, "{got}");
    }
    assert_eq!(got["truth"], serde_json::json!([0.1, 0.0, 0.5]));
    drop(ws);
    view.close().unwrap();
}
