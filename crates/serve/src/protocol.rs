//! The wire format of `egopat3d serve` (PROTOCOL.md): a client's frame messages and its control
//! messages, parsed without panicking on any bytes, and the JSON messages the server sends back.

use egopat3d_data::HandLandmarks;
use serde::{Deserialize, Serialize};

/// Version of the message format, sent in the server's `hello`.
pub const PROTOCOL_VERSION: u32 = 1;

/// Longest JSON header of a frame message, bytes.
pub const MAX_HEADER_BYTES: usize = 64 * 1024;

/// Where a frame's hand landmarks come from, as the client said.
#[derive(Debug, Clone, PartialEq)]
pub enum HandField {
    /// No `landmarks` field: the server runs MediaPipe Hands.
    Detect,
    /// `"landmarks": null`: the client saw no hand.
    NoHand,
    /// The client's landmarks.
    Given(Box<HandLandmarks>),
}

/// A frame message: its header's fields and the encoded image.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameMessage {
    /// Capture time, seconds on the client's clock; strictly increasing within a stream.
    pub t: f64,
    /// The client's frame number (a gap: frames the client dropped); strictly increasing.
    pub index: Option<u64>,
    /// This frame starts a new action (network state and post-processing start over).
    pub reset: bool,
    /// The hand landmarks.
    pub hand: HandField,
    /// JPEG or PNG bytes.
    pub image: Vec<u8>,
}

/// A control message (a text message).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Control {
    /// The next frame starts a new action.
    Reset,
}

/// Why a client's message was refused; the message names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct BadMessage(pub String);

/// The header of a frame message as JSON.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    t: f64,
    #[serde(default)]
    index: Option<u64>,
    #[serde(default)]
    reset: bool,
    /// Absent: detect; null: no hand; else 21 [x, y].
    #[serde(default, deserialize_with = "present")]
    landmarks: Option<Option<Vec<[f32; 2]>>>,
    #[serde(default)]
    world: Option<Vec<[f32; 3]>>,
    #[serde(default)]
    right: Option<bool>,
    #[serde(default)]
    score: Option<f32>,
}

/// Tells an absent field (None) from a null one (Some(None)).
fn present<'de, D, T>(d: D) -> Result<Option<Option<T>>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    Option::<T>::deserialize(d).map(Some)
}

/// Parses a binary frame message: a u32 little-endian header length, that many bytes of JSON
/// header, then the image bytes.
pub fn parse_frame(bytes: &[u8]) -> Result<FrameMessage, BadMessage> {
    let bad = |m: String| Err(BadMessage(m));
    let Some((len, rest)) = bytes.split_first_chunk::<4>() else {
        return bad(format!(
            "frame message of {} bytes: shorter than its 4-byte header length",
            bytes.len()
        ));
    };
    let len = u32::from_le_bytes(*len) as usize;
    if len > MAX_HEADER_BYTES {
        return bad(format!(
            "header length {len} bytes: more than the {MAX_HEADER_BYTES} allowed"
        ));
    }
    if len > rest.len() {
        return bad(format!(
            "header length {len} bytes, but only {} bytes follow",
            rest.len()
        ));
    }
    let (header, image) = rest.split_at(len);
    let header: Header =
        serde_json::from_slice(header).map_err(|e| BadMessage(format!("header: {e}")))?;
    if !header.t.is_finite() {
        return bad("header field t: not a finite number".into());
    }
    if image.is_empty() {
        return bad("no image bytes after the header".into());
    }
    Ok(FrameMessage {
        t: header.t,
        index: header.index,
        reset: header.reset,
        hand: hand_field(&header)?,
        image: image.to_vec(),
    })
}

/// The header's landmark fields as a [`HandField`].
fn hand_field(h: &Header) -> Result<HandField, BadMessage> {
    let xy = match &h.landmarks {
        None => {
            return if h.world.is_some() {
                Err(BadMessage(
                    "header field world: given without landmarks".into(),
                ))
            } else {
                Ok(HandField::Detect)
            };
        }
        Some(None) => return Ok(HandField::NoHand),
        Some(Some(xy)) => xy,
    };
    let xy: [[f32; 2]; 21] = xy.as_slice().try_into().map_err(|_| {
        BadMessage(format!(
            "header field landmarks: {} points, MediaPipe has 21",
            xy.len()
        ))
    })?;
    if xy.iter().flatten().any(|v| !v.is_finite()) {
        return Err(BadMessage(
            "header field landmarks: a coordinate is not finite".into(),
        ));
    }
    let world: [[f32; 3]; 21] = match &h.world {
        None => [[0.0; 3]; 21],
        Some(w) => w.as_slice().try_into().map_err(|_| {
            BadMessage(format!(
                "header field world: {} points, MediaPipe has 21",
                w.len()
            ))
        })?,
    };
    Ok(HandField::Given(Box::new(HandLandmarks {
        xy,
        world,
        right: h.right.unwrap_or(true),
        score: h.score.unwrap_or(1.0),
    })))
}

/// Parses a text (control) message.
pub fn parse_control(text: &str) -> Result<Control, BadMessage> {
    serde_json::from_str(text).map_err(|e| BadMessage(format!("control message: {e}")))
}

/// Builds a frame message (clients, tests and the load bench use it).
pub fn encode_frame(
    t: f64,
    index: Option<u64>,
    landmarks: Option<Option<&HandLandmarks>>,
    image: &[u8],
) -> Vec<u8> {
    let mut header = serde_json::json!({ "t": t });
    if let Some(i) = index {
        header["index"] = i.into();
    }
    match landmarks {
        None => {}
        Some(None) => header["landmarks"] = serde_json::Value::Null,
        Some(Some(h)) => {
            header["landmarks"] = serde_json::json!(h.xy);
            header["world"] = serde_json::json!(h.world);
            header["right"] = h.right.into();
            header["score"] = h.score.into();
        }
    }
    let header = header.to_string().into_bytes();
    let mut out = Vec::with_capacity(4 + header.len() + image.len());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(image);
    out
}

/// What a stream has lost so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Drops {
    /// Frames replaced by a newer one while the stream was busy.
    pub replaced: u64,
    /// Frames refused by the per-client rate limit.
    pub rate_limited: u64,
    /// Frames refused as malformed, undecodable or out of order.
    pub rejected: u64,
    /// Server messages not sent because the client did not read them.
    pub unsent: u64,
}

/// A message from the server (a text message, JSON, tagged by `type`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage {
    /// Sent once when the stream opens.
    Hello {
        /// [`PROTOCOL_VERSION`].
        protocol: u32,
        /// This connection's stream number.
        stream: u64,
        /// Longest message accepted, bytes.
        max_message_bytes: usize,
        /// Frames per second accepted before the rate limit refuses them.
        max_fps: f64,
        /// The connection closes after this long without a message, seconds.
        idle_timeout_s: f64,
        /// Whether this stream's predictions drive the robot.
        drives_robot: bool,
    },
    /// The prediction of one frame.
    Prediction {
        /// The frame's capture time, as sent.
        t: f64,
        /// The frame's number (the client's, else the server's count of accepted frames).
        index: u64,
        /// Index of the frame in the current action.
        frame: usize,
        /// The 3D action target in the camera frame (m; x right, y down, z forward).
        target: [f64; 3],
        /// The network's decoded target before post-processing (m).
        raw: [f64; 3],
        /// `target` projected into the image, normalized (u, v); null behind the camera.
        pixel: Option<[f64; 2]>,
        /// The hand's 2D position, normalized (x, y); null without a hand.
        hand: Option<[f64; 2]>,
        /// The 21 hand landmarks the network saw, normalized (x, y); null without a hand.
        landmarks: Option<Vec<[f32; 2]>>,
        /// How peaked the heads are, in [0, 1].
        confidence: f64,
        /// From the message's arrival to this reply, milliseconds.
        latency_ms: f64,
        /// Frames missing before this one as the predictor saw them (client gaps and replaced
        /// frames).
        gap: u64,
        /// The stream's drops so far.
        drops: Drops,
    },
    /// A frame or message was refused, or a prediction failed.
    Error {
        /// Machine-readable reason: bad_message, bad_image, out_of_order, rate_limited,
        /// prediction_failed, robot.
        code: String,
        /// What was wrong, naming the field.
        message: String,
        /// The frame's capture time, when the error belongs to a frame.
        t: Option<f64>,
    },
}

impl ServerMessage {
    /// An error message.
    pub fn error(code: &str, message: impl Into<String>, t: Option<f64>) -> Self {
        ServerMessage::Error {
            code: code.into(),
            message: message.into(),
            t,
        }
    }

    /// As JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| {
            format!(r#"{{"type":"error","code":"internal","message":"{e}","t":null}}"#)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn hand() -> HandLandmarks {
        let mut xy = [[0.0; 2]; 21];
        for (i, p) in xy.iter_mut().enumerate() {
            *p = [i as f32 / 21.0, 0.5];
        }
        HandLandmarks {
            xy,
            world: [[0.01; 3]; 21],
            right: false,
            score: 0.75,
        }
    }

    #[test]
    fn frames_round_trip_with_each_kind_of_landmarks() {
        let h = hand();
        for (landmarks, want) in [
            (None, HandField::Detect),
            (Some(None), HandField::NoHand),
            (Some(Some(&h)), HandField::Given(Box::new(h.clone()))),
        ] {
            let bytes = encode_frame(1.25, Some(7), landmarks, b"\x89PNG....");
            let m = parse_frame(&bytes).unwrap();
            assert_eq!(m.t, 1.25);
            assert_eq!(m.index, Some(7));
            assert!(!m.reset);
            assert_eq!(m.hand, want);
            assert_eq!(m.image, b"\x89PNG....");
        }
    }

    #[test]
    fn bad_frames_name_what_is_wrong() {
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (vec![1, 0], "shorter than its 4-byte header length"),
            (
                [&100u32.to_le_bytes()[..], b"{}"].concat(),
                "only 2 bytes follow",
            ),
            (
                [&(1u32 << 30).to_le_bytes()[..], b"{}"].concat(),
                "more than the 65536 allowed",
            ),
            (encode_frame(1.0, None, None, b""), "no image bytes"),
            (
                [&9u32.to_le_bytes()[..], b"{\"t\":\"x\"}img"].concat(),
                "header: invalid type",
            ),
            (
                [&16u32.to_le_bytes()[..], b"{\"t\":1,\"tt\":2}  img"].concat(),
                "unknown field `tt`",
            ),
            (
                [
                    &27u32.to_le_bytes()[..],
                    b"{\"t\":1,\"landmarks\":[[1,2]]}img",
                ]
                .concat(),
                "landmarks: 1 points, MediaPipe has 21",
            ),
        ];
        for (bytes, want) in cases {
            let e = parse_frame(&bytes).unwrap_err().0;
            assert!(e.contains(want), "{e:?} should say {want:?}");
        }
        assert_eq!(parse_control(r#"{"type":"reset"}"#), Ok(Control::Reset));
        let e = parse_control(r#"{"type":"explode"}"#).unwrap_err().0;
        assert!(e.contains("unknown variant `explode`"), "{e}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        /// Any bytes: an error or a message, never a panic.
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
            let _ = parse_frame(&bytes);
            let _ = parse_control(&String::from_utf8_lossy(&bytes));
        }

        /// A valid header with random bytes spliced in: never a panic.
        #[test]
        fn corrupted_frames_never_panic(at in 0usize..200, junk in any::<u8>()) {
            let h = hand();
            let mut bytes = encode_frame(3.0, Some(1), Some(Some(&h)), b"img");
            let at = at % bytes.len();
            bytes[at] = junk;
            let _ = parse_frame(&bytes);
        }
    }
}
