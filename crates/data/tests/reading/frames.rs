//! Frame decoding and resizing from HDF5 bytes (JPEG and PNG).

use egopat3d_data::{DEFAULT_FRAME_SIZE, Dataset};

use crate::fixture::{identity, recording, write_both};

#[test]
fn jpeg_and_png_frames_decode_to_size_squared_rgb() {
    let dir = tempfile::tempdir().unwrap();
    let recs = [recording(
        "desk",
        "desk_1",
        4,
        |_| identity(),
        vec![(
            "annotest",
            vec![[0.0, 1.0, 2.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0]],
        )],
    )];
    for source in write_both(dir.path(), &recs) {
        let ds = Dataset::open(&source).unwrap();
        assert_eq!(ds.frame_count("desk", "desk_1").unwrap(), 4);
        assert_eq!(
            ds.frame_numbers("desk", "desk_1").unwrap(),
            vec![1, 2, 3, 4]
        );
        let size = DEFAULT_FRAME_SIZE as usize;
        for frame in 1..=4 {
            let rgb = ds
                .frame_rgb("desk", "desk_1", frame, DEFAULT_FRAME_SIZE)
                .unwrap();
            assert_eq!(rgb.len(), size * size * 3);
            // The fixture's frame i has red = i*37 % 200 and blue = 255 - red everywhere,
            // green rising with x; PNG (even frames) is lossless, JPEG close.
            let red = (frame * 37 % 200) as i32;
            let tol = if frame % 2 == 0 { 1 } else { 8 };
            for px in rgb.chunks_exact(3) {
                assert!(
                    (px[0] as i32 - red).abs() <= tol,
                    "frame {frame}: red {}",
                    px[0]
                );
                assert!(
                    (px[2] as i32 - (255 - red)).abs() <= tol,
                    "frame {frame}: blue {}",
                    px[2]
                );
            }
            let row: Vec<u8> = rgb[..size * 3].chunks_exact(3).map(|p| p[1]).collect();
            assert!(row[size - 1] > row[0] + 100, "green should rise along x");
        }
        let small = ds.frame_rgb("desk", "desk_1", 2, 16).unwrap();
        assert_eq!(small.len(), 16 * 16 * 3);
        let png = ds.frame_bytes("desk", "desk_1", 2).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let jpeg = ds.frame_bytes("desk", "desk_1", 1).unwrap();
        assert_eq!(&jpeg[..2], &[0xFF, 0xD8]);
    }
}
