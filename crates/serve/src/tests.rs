//! The server over real loopback sockets with a tiny random-init predictor: predictions equal the
//! predictor's own, and bad clients (floods, garbage, vanishing, idle, oversized, unauthorized)
//! affect no other.

use std::io::{Cursor, Write};
use std::sync::mpsc;
use std::time::Duration;

use burn::prelude::*;
use egopat3d_data::HandLandmarks;
use egopat3d_online::{Frame, Predictor, PredictorOptions, StreamId};
use egopat3d_runtime::config::{ConfigSources, ExperimentConfig, resolve};
use egopat3d_runtime::model_config::init_model;
use image::{DynamicImage, ImageFormat, RgbImage};

use crate::client::{Client, ClientError};
use crate::protocol::{ServerMessage, encode_frame};
use crate::{Published, Running, ServeOptions, start};

pub(crate) fn config() -> ExperimentConfig {
    resolve(&ConfigSources {
        overlays: vec!["cpu".into()],
        sets: [
            "input.size=32",
            "model.width=8",
            "head.bins=16",
            "post.warmup=2",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        ..Default::default()
    })
    .unwrap()
}

pub(crate) fn predictor() -> Result<Predictor, String> {
    let config = config();
    let device = Device::flex();
    let model = init_model(&config, &device).map_err(|e| e.to_string())?;
    Predictor::new(&config, model, PredictorOptions::default(), &device).map_err(|e| e.to_string())
}

fn serve(options: ServeOptions, drive: Option<mpsc::Sender<Published>>) -> Running {
    let options = ServeOptions {
        listen: "127.0.0.1:0".parse().unwrap(),
        ..options
    };
    start(options, predictor, drive, None).unwrap()
}

fn url(server: &Running, query: &str) -> String {
    format!("ws://{}/stream{query}", server.local_addr())
}

fn png(seed: u32) -> Vec<u8> {
    let image = RgbImage::from_fn(40, 30, |x, y| {
        image::Rgb([(x * seed) as u8, (y + seed) as u8, (x ^ y) as u8])
    });
    let mut out = Cursor::new(Vec::new());
    DynamicImage::ImageRgb8(image)
        .write_to(&mut out, ImageFormat::Png)
        .unwrap();
    out.into_inner()
}

pub(crate) fn hand(shift: f32) -> HandLandmarks {
    let mut xy = [[0.0; 2]; 21];
    for (i, p) in xy.iter_mut().enumerate() {
        *p = [0.3 + shift + i as f32 / 100.0, 0.4 + i as f32 / 200.0];
    }
    HandLandmarks {
        xy,
        world: [[0.0; 3]; 21],
        right: true,
        score: 0.9,
    }
}

fn frame_message(i: u64) -> Vec<u8> {
    let h = hand(i as f32 / 50.0);
    encode_frame(i as f64 / 30.0, Some(i), Some(Some(&h)), &png(i as u32 + 1))
}

/// The next message that is not an error of the rate limit.
fn prediction(c: &mut Client) -> ServerMessage {
    c.receive().unwrap()
}

#[test]
fn each_frame_gets_the_prediction_the_predictor_gives_in_process() {
    let server = serve(ServeOptions::default(), None);
    let (mut c, hello) = Client::connect(&url(&server, ""), None).unwrap();
    let ServerMessage::Hello {
        protocol, stream, ..
    } = hello
    else {
        panic!("{hello:?}")
    };
    assert_eq!((protocol, stream), (1, 0));
    let mut local = predictor().unwrap();
    for i in 0..6u64 {
        if i == 3 {
            c.send_text(r#"{"type":"reset"}"#).unwrap();
            local.reset(StreamId(0));
        }
        c.send_frame(frame_message(i)).unwrap();
        let image = image::load_from_memory(&png(i as u32 + 1)).unwrap();
        let want = local
            .predict(
                StreamId(0),
                Frame::new(image)
                    .with_landmarks(Some(hand(i as f32 / 50.0)))
                    .with_index(i),
            )
            .unwrap();
        match prediction(&mut c) {
            ServerMessage::Prediction {
                t,
                index,
                frame,
                target,
                raw,
                confidence,
                latency_ms,
                gap,
                drops,
                landmarks,
                ..
            } => {
                assert_eq!((t, index, frame), (i as f64 / 30.0, i, want.frame));
                assert_eq!(frame, if i < 3 { i as usize } else { i as usize - 3 });
                // serde_json's default float parser may miss the last bit of the exact JSON
                for (got, want) in [(target, want.target), (raw, want.raw)] {
                    for c in 0..3 {
                        assert!(
                            (got[c] - want[c]).abs() <= 1e-12,
                            "frame {i}: {got:?} {want:?}"
                        );
                    }
                }
                assert_eq!(confidence, want.confidence);
                assert_eq!(landmarks.unwrap().len(), 21);
                assert!(latency_ms > 0.0 && latency_ms < 5e3);
                assert_eq!((gap, drops), (0, Default::default()));
            }
            other => panic!("frame {i}: {other:?}"),
        }
    }
    c.close();
    let report = server.stop();
    assert_eq!(report.streams.len(), 1);
    assert_eq!(
        (report.streams[0].received, report.streams[0].predicted),
        (6, 6)
    );
}

#[test]
fn bad_messages_get_errors_naming_the_field_and_the_stream_goes_on() {
    let server = serve(ServeOptions::default(), None);
    let (mut c, _) = Client::connect(&url(&server, ""), None).unwrap();
    let expect_error = |c: &mut Client, code: &str, says: &str| match c.receive().unwrap() {
        ServerMessage::Error {
            code: got, message, ..
        } => {
            assert_eq!(got, code, "{message}");
            assert!(message.contains(says), "{message:?} should say {says:?}");
        }
        other => panic!("{other:?}"),
    };
    c.send_frame(vec![1, 2, 3]).unwrap();
    expect_error(&mut c, "bad_message", "shorter than its 4-byte header");
    c.send_frame(encode_frame(0.5, None, Some(None), b"not an image at all"))
        .unwrap();
    expect_error(&mut c, "bad_image", "not a JPEG or PNG");
    let mut truncated = png(3);
    truncated.truncate(truncated.len() / 2);
    c.send_frame(encode_frame(0.6, None, Some(None), &truncated))
        .unwrap();
    expect_error(&mut c, "bad_image", "image");
    c.send_text("{\"type\":\"launch\"}").unwrap();
    expect_error(&mut c, "bad_message", "unknown variant");
    c.send_frame(encode_frame(1.0, None, Some(None), &png(1)))
        .unwrap();
    assert!(matches!(
        c.receive().unwrap(),
        ServerMessage::Prediction { index: 0, .. }
    ));
    for t in [1.0, 0.9] {
        c.send_frame(encode_frame(t, None, Some(None), &png(1)))
            .unwrap();
        expect_error(
            &mut c,
            "out_of_order",
            "is not after the previous frame's t = 1",
        );
    }
    c.send_frame(encode_frame(2.0, None, Some(None), &png(2)))
        .unwrap();
    match c.receive().unwrap() {
        ServerMessage::Prediction {
            index,
            frame,
            drops,
            ..
        } => assert_eq!((index, frame, drops.rejected), (1, 1, 6)),
        other => panic!("{other:?}"),
    }
    // no landmarks, and no MediaPipe models in this predictor: that frame fails, clearly
    c.send_frame(encode_frame(3.0, None, None, &png(2)))
        .unwrap();
    expect_error(
        &mut c,
        "prediction_failed",
        "no MediaPipe Hands models are loaded",
    );
    c.close();
    server.stop();
}

#[test]
fn handshakes_are_checked_and_limits_close_only_the_offender() {
    let options = ServeOptions {
        token: Some("t0ken".into()),
        max_streams: 2,
        max_message_bytes: 64 * 1024,
        idle_timeout: Duration::from_millis(700),
        ..ServeOptions::default()
    };
    let server = serve(options, None);
    let refused = |url: &str, token: Option<&str>| match Client::connect(url, token) {
        Err(ClientError::WebSocket(e)) => e,
        Ok(_) => panic!("{url} was accepted"),
        Err(e) => panic!("{e}"),
    };
    assert!(refused(&url(&server, ""), None).contains("401"));
    assert!(refused(&url(&server, ""), Some("t0ke")).contains("401"));
    let wrong_path = format!("ws://{}/elsewhere", server.local_addr());
    assert!(refused(&wrong_path, Some("t0ken")).contains("404"));
    let (mut good, _) = Client::connect(&url(&server, ""), Some("t0ken")).unwrap();
    let (mut big, _) = Client::connect(&url(&server, "?token=t0ken"), None).unwrap();
    assert!(refused(&url(&server, ""), Some("t0ken")).contains("503"));
    // an oversized message closes that stream with 1009; the other goes on
    big.send_frame(vec![0; 100 * 1024]).unwrap();
    match big.receive() {
        Err(ClientError::Closed(why)) => assert!(why.starts_with("1009"), "{why}"),
        Err(ClientError::WebSocket(_)) => {} // the server may reset before the close is read
        other => panic!("{other:?}"),
    }
    good.send_frame(frame_message(0)).unwrap();
    assert!(matches!(
        good.receive().unwrap(),
        ServerMessage::Prediction { .. }
    ));
    // the freed place takes a new stream; a silent one is closed after the idle timeout
    std::thread::sleep(Duration::from_millis(200));
    let (mut idle, _) = Client::connect(&url(&server, ""), Some("t0ken")).unwrap();
    match idle.receive() {
        Err(ClientError::Closed(why)) => assert!(why.contains("idle timeout"), "{why}"),
        other => panic!("{other:?}"),
    }
    match good.receive() {
        Err(ClientError::Closed(why)) => assert!(why.contains("idle timeout"), "{why}"),
        other => panic!("{other:?}"),
    }
    server.stop();
}

#[test]
fn a_flood_is_bounded_and_a_vanishing_client_hurts_nobody() {
    let options = ServeOptions {
        max_fps: 1000.0,
        ..ServeOptions::default()
    };
    let server = serve(options, None);
    let flood_url = url(&server, "");
    let messages: Vec<Vec<u8>> = (0..60).map(frame_message).collect();
    // the flood: 60 frames at once, then it reads everything
    let flood = std::thread::spawn(move || {
        let (mut c, _) = Client::connect(&flood_url, None).unwrap();
        for m in messages {
            c.send_frame(m).unwrap();
        }
        c.set_timeout(Some(Duration::from_secs(3))).unwrap();
        let mut indices = Vec::new();
        while let Ok(ServerMessage::Prediction { index, .. }) = c.receive() {
            indices.push(index);
            if index == 59 {
                break;
            }
        }
        indices
    });
    // a client that vanishes in the middle of a frame
    {
        let (c, _) = Client::connect(&url(&server, ""), None).unwrap();
        let mut socket = c.into_socket();
        // a masked binary frame header announcing 1000 bytes, then 10 of them
        socket
            .write_all(&[0x82, 0xFE, 0x03, 0xE8, 1, 2, 3, 4])
            .unwrap();
        socket.write_all(&[0; 10]).unwrap();
    }
    // a steady client beside them gets every frame
    let (mut steady, _) = Client::connect(&url(&server, ""), None).unwrap();
    for i in 0..8 {
        steady.send_frame(frame_message(i)).unwrap();
        match steady.receive().unwrap() {
            ServerMessage::Prediction { index, gap, .. } => assert_eq!((index, gap), (i, 0)),
            other => panic!("{other:?}"),
        }
    }
    let indices = flood.join().unwrap();
    assert_eq!(
        indices.last(),
        Some(&59),
        "the newest frame is always predicted"
    );
    assert!(indices.windows(2).all(|w| w[0] < w[1]), "{indices:?}");
    steady.close();
    let report = server.stop();
    assert_eq!(report.streams.len(), 3);
    let flood = report.streams.iter().find(|s| s.received == 60).unwrap();
    assert!(
        flood.drops.replaced > 0,
        "60 frames at once must replace some"
    );
    assert_eq!(flood.predicted, indices.len() as u64);
    assert_eq!(flood.predicted + flood.drops.replaced, 60);
}

#[test]
fn the_stream_that_asks_drives_the_robot_and_no_other() {
    let (tx, rx) = mpsc::channel();
    let server = serve(ServeOptions::default(), Some(tx));
    let (mut driver, hello) = Client::connect(&url(&server, "?robot=1"), None).unwrap();
    assert!(matches!(
        hello,
        ServerMessage::Hello {
            drives_robot: true,
            ..
        }
    ));
    let (mut other, hello) = Client::connect(&url(&server, "?robot=1"), None).unwrap();
    assert!(matches!(
        hello,
        ServerMessage::Hello {
            drives_robot: false,
            ..
        }
    ));
    match other.receive().unwrap() {
        ServerMessage::Error { code, message, .. } => {
            assert_eq!(code, "robot");
            assert!(message.contains("another stream drives the robot"));
        }
        m => panic!("{m:?}"),
    }
    for i in 0..3 {
        for c in [&mut driver, &mut other] {
            c.send_frame(frame_message(i)).unwrap();
            assert!(matches!(
                c.receive().unwrap(),
                ServerMessage::Prediction { .. }
            ));
        }
    }
    let got: Vec<Published> = rx.try_iter().collect();
    assert_eq!(got.len(), 3, "only the driving stream's predictions");
    assert!(got.iter().all(|p| p.stream == StreamId(0)));
    assert_eq!(got[2].t, 2.0 / 30.0);
    driver.close();
    other.close();
    server.stop();
}
