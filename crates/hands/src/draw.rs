//! Drawing hands onto an image (`egopat3d hands --draw`): the 21 landmarks and MediaPipe's connections.

use image::{Rgb, RgbImage};

use crate::detected_hand::Hand;

/// mp.solutions.hands.HAND_CONNECTIONS.
pub const HAND_CONNECTIONS: [(usize, usize); 21] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 4),
    (0, 5),
    (5, 6),
    (6, 7),
    (7, 8),
    (5, 9),
    (9, 10),
    (10, 11),
    (11, 12),
    (9, 13),
    (13, 14),
    (14, 15),
    (15, 16),
    (13, 17),
    (0, 17),
    (17, 18),
    (18, 19),
    (19, 20),
];

fn put(img: &mut RgbImage, x: i64, y: i64, colour: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, colour);
    }
}

fn line(img: &mut RgbImage, a: [f32; 2], b: [f32; 2], colour: Rgb<u8>) {
    let steps = (b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil().max(1.0) as usize;
    for s in 0..=steps {
        let t = s as f32 / steps as f32;
        let (x, y) = (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t);
        for (dx, dy) in [(0, 0), (1, 0), (0, 1)] {
            put(img, x.round() as i64 + dx, y.round() as i64 + dy, colour);
        }
    }
}

fn dot(img: &mut RgbImage, c: [f32; 2], radius: i64, colour: Rgb<u8>) {
    let (cx, cy) = (c[0].round() as i64, c[1].round() as i64);
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            if dx * dx + dy * dy <= radius * radius {
                put(img, cx + dx, cy + dy, colour);
            }
        }
    }
}

/// Draws every hand: white connections, red landmarks.
pub fn draw_hands(img: &mut RgbImage, hands: &[Hand]) {
    let (w, h) = (img.width() as f32, img.height() as f32);
    let radius = ((w.min(h) / 150.0).round() as i64).max(2);
    for hand in hands {
        let px: Vec<[f32; 2]> = hand
            .landmarks
            .iter()
            .map(|l| [l[0] * w, l[1] * h])
            .collect();
        for &(a, b) in &HAND_CONNECTIONS {
            line(img, px[a], px[b], Rgb([255, 255, 255]));
        }
        for &p in &px {
            dot(img, p, radius, Rgb([255, 0, 0]));
        }
    }
}
