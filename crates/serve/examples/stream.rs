//! Streams a folder of frames, a video file or a V4L2 camera to `egopat3d serve` and prints one
//! JSON prediction per line. Videos and cameras are read through the ffmpeg CLI, as MJPEG on a
//! pipe.
//!
//! ```text
//! cargo run -p egopat3d-serve --example stream -- ws://127.0.0.1:8765/stream --frames DIR
//! cargo run -p egopat3d-serve --example stream -- ws://127.0.0.1:8765/stream --video clip.mp4
//! cargo run -p egopat3d-serve --example stream -- ws://127.0.0.1:8765/stream --camera /dev/video0
//! ```
//!
//! Add `--fps N` (default 30) for the rate, and `--robot` to drive the server's robot. The token,
//! if any, comes from $EGOPAT3D_SERVE_TOKEN.

use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use egopat3d_serve::client::Client;
use egopat3d_serve::{ServerMessage, encode_frame};

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage =
        "usage: stream URL (--frames DIR | --video FILE | --camera DEVICE) [--fps N] [--robot]";
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let url = args
        .first()
        .filter(|u| u.starts_with("ws://"))
        .ok_or(usage)?;
    let fps: f64 = value("--fps").map_or(Ok(30.0), |v| v.parse().map_err(|_| "--fps: a number"))?;
    let url = if args.iter().any(|a| a == "--robot") {
        format!("{url}?robot=1")
    } else {
        url.clone()
    };
    let mut frames: Box<dyn Iterator<Item = Result<Vec<u8>, String>>> =
        match (value("--frames"), value("--video"), value("--camera")) {
            (Some(dir), _, _) => Box::new(folder(&dir)?),
            (None, Some(video), _) => Box::new(ffmpeg(&["-i", &video])?),
            (None, None, Some(device)) => Box::new(ffmpeg(&["-f", "v4l2", "-i", &device])?),
            _ => return Err(usage.into()),
        };
    let token = std::env::var("EGOPAT3D_SERVE_TOKEN").ok();
    let (mut client, hello) = Client::connect(&url, token.as_deref()).map_err(|e| e.to_string())?;
    eprintln!("server: {hello:?}");
    let start = Instant::now();
    let period = Duration::from_secs_f64(1.0 / fps);
    let mut next = start;
    let mut index = 0u64;
    let mut ended = None;
    loop {
        let now = Instant::now();
        if ended.is_none() && now >= next {
            match frames.next() {
                Some(image) => {
                    let t = now.duration_since(start).as_secs_f64();
                    let message = encode_frame(t, Some(index), None, &image?);
                    client.send_frame(message).map_err(|e| e.to_string())?;
                    index += 1;
                    next += period;
                }
                None => ended = Some(now),
            }
            continue;
        }
        // after the last frame, the replies still on their way
        if ended.is_some_and(|at| now.duration_since(at) > Duration::from_secs(2)) {
            break;
        }
        let wait = next
            .saturating_duration_since(now)
            .max(Duration::from_millis(1));
        match client.try_receive(wait).map_err(|e| e.to_string())? {
            Some(m @ ServerMessage::Prediction { .. }) => println!("{}", m.to_json()),
            Some(other) => eprintln!("server: {}", other.to_json()),
            None => {}
        }
    }
    client.close();
    Ok(())
}

/// The .png / .jpg files of `dir`, in name order.
fn folder(dir: &str) -> Result<impl Iterator<Item = Result<Vec<u8>, String>> + use<>, String> {
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| format!("{dir}: {e}"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|x| x.to_str())
                .is_some_and(|x| matches!(x.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"))
        })
        .collect();
    names.sort();
    Ok(names
        .into_iter()
        .map(|p| std::fs::read(&p).map_err(|e| format!("{}: {e}", p.display()))))
}

/// ffmpeg decoding `input` to MJPEG on its stdout, split into JPEG frames.
fn ffmpeg(input: &[&str]) -> Result<impl Iterator<Item = Result<Vec<u8>, String>> + use<>, String> {
    let mut child = Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error"])
        .args(input)
        .args(["-f", "image2pipe", "-c:v", "mjpeg", "-q:v", "3", "-"])
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| format!("ffmpeg: {e} (apt-get install -y ffmpeg)"))?;
    let mut out = child.stdout.take().ok_or("ffmpeg: no stdout")?;
    let mut buffer = Vec::new();
    let mut chunk = [0u8; 1 << 16];
    Ok(std::iter::from_fn(move || {
        loop {
            if let Some(end) = jpeg_end(&buffer) {
                let rest = buffer.split_off(end);
                return Some(Ok(std::mem::replace(&mut buffer, rest)));
            }
            match out.read(&mut chunk) {
                Ok(0) => {
                    let _ = child.wait();
                    return None;
                }
                Ok(n) => buffer.extend_from_slice(&chunk[..n]),
                Err(e) => return Some(Err(format!("ffmpeg's output: {e}"))),
            }
        }
    }))
}

/// The length of the whole JPEG at the start of `b`, once it is all there: segments are skipped
/// by their lengths, and the entropy-coded data after SOS ends at the first marker that is not a
/// stuffed FF 00 or a restart marker; the image ends at EOI (FF D9).
fn jpeg_end(b: &[u8]) -> Option<usize> {
    let mut i = 2; // after SOI
    loop {
        if *b.get(i)? != 0xFF {
            return None; // not a JPEG stream: wait for ffmpeg to end
        }
        let marker = *b.get(i + 1)?;
        match marker {
            0xD9 => return Some(i + 2),
            0xD0..=0xD7 | 0x01 | 0xFF => i += if marker == 0xFF { 1 } else { 2 },
            _ => {
                let len = usize::from(u16::from_be_bytes([*b.get(i + 2)?, *b.get(i + 3)?]));
                i += 2 + len;
                if marker == 0xDA {
                    // entropy-coded data up to the next real marker
                    loop {
                        if *b.get(i)? == 0xFF {
                            let next = *b.get(i + 1)?;
                            if next != 0x00 && !(0xD0..=0xD7).contains(&next) {
                                break;
                            }
                        }
                        i += 1;
                    }
                }
            }
        }
    }
}
