//! Frames/s of the frame loader (decode + resize to 224x224 RGB): straight from the HDF5 file
//! vs from the disk cache. Part 1 runs on the synthetic `small` set (v1 layout), every frame
//! of every `annotrain` clip, as one training epoch reads them; part 2 on a few 3840x2160 JPEG
//! frames, the size of the released data.
//!
//! Run: `cargo bench -p egopat3d-data --bench loader` (set EGOPAT3D_BENCH_4K=0 to skip part 2).

use std::io::Cursor;
use std::path::Path;
use std::time::Instant;

use egopat3d_data::synth::{SynthConfig, SynthPreset, generate};
use egopat3d_data::{Cache, Clip, ClipPart, DEFAULT_FRAME_SIZE, Dataset, DatasetSource, Layout};

type Frame = (String, String, usize);

/// Loads every frame with `load`, returning frames/s.
fn rate(frames: &[Frame], mut load: impl FnMut(&Frame) -> usize) -> f64 {
    let t = Instant::now();
    let bytes: usize = frames.iter().map(&mut load).sum();
    assert_eq!(
        bytes,
        frames.len() * (DEFAULT_FRAME_SIZE as usize).pow(2) * 3
    );
    frames.len() as f64 / t.elapsed().as_secs_f64()
}

/// Prints raw, fill and cached rates for `frames` of `clips`.
fn measure(label: &str, ds: &Dataset, clips: &[Clip], frames: &[Frame], cache_root: &Path) {
    let size = DEFAULT_FRAME_SIZE;
    let raw = rate(frames, |(s, r, f)| {
        ds.frame_rgb(s, r, *f, size).expect("raw frame").len()
    });
    let cache = Cache::new(cache_root);
    let t = Instant::now();
    cache.fill_frames(ds, clips, size).expect("fill");
    let fill_s = t.elapsed().as_secs_f64();
    let mut recordings: Vec<(&str, &str)> = clips
        .iter()
        .map(|c| (c.scene.as_str(), c.recording.as_str()))
        .collect();
    recordings.sort();
    recordings.dedup();
    let filled: usize = recordings
        .iter()
        .map(|(s, r)| ds.frame_count(s, r).expect("count"))
        .sum();
    // A fresh cache object: every pack is opened and checked again, as in a new epoch/process.
    let warm = Cache::new(cache_root);
    let cached = rate(frames, |(s, r, f)| {
        warm.frame(ds, s, r, *f, size).expect("cached frame").len()
    });
    println!(
        "{label}: {} frame reads ({} recordings, {filled} frames filled)",
        frames.len(),
        recordings.len()
    );
    println!("  raw HDF5 decode+resize : {raw:10.1} frames/s (1 thread)");
    println!(
        "  cache fill pass        : {:10.1} frames/s ({} threads, {fill_s:.2} s)",
        filled as f64 / fill_s,
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    println!(
        "  from cache             : {cached:10.1} frames/s (1 thread), {:.1}x raw",
        cached / raw
    );
}

fn clip_frames(clips: &[Clip]) -> Vec<Frame> {
    clips
        .iter()
        .flat_map(|c| {
            c.frames()
                .map(move |f| (c.scene.clone(), c.recording.clone(), f))
        })
        .collect()
}

fn synth_small(dir: &Path) {
    let t = Instant::now();
    let out = generate(&SynthConfig {
        preset: SynthPreset::Small,
        seed: 7,
        layout: Layout::V1,
        out_dir: dir.join("synth"),
    })
    .expect("synth small");
    println!(
        "synth small (v1, {}x{} frames): generated in {:.1} s",
        out.width,
        out.height,
        t.elapsed().as_secs_f64()
    );
    let ds = Dataset::open(&out.source).expect("open synth");
    let clips = ds.clips("annotrain").expect("clips").clips;
    measure(
        "synth small, annotrain epoch",
        &ds,
        &clips,
        &clip_frames(&clips),
        &dir.join("cache-small"),
    );
}

/// Writes `n` 3840x2160 JPEG frames (textured, quality 90) as one v1 recording.
fn write_4k(path: &Path, n: usize) -> DatasetSource {
    let file = hdf5::File::create(path).expect("create");
    let color = file
        .create_group("sequences")
        .and_then(|g| g.create_group("bench"))
        .and_then(|g| g.create_group("bench_1"))
        .and_then(|g| g.create_group("color"))
        .expect("groups");
    for f in 1..=n {
        let img = image::RgbImage::from_fn(3840, 2160, |x, y| {
            let v = (x ^ y).wrapping_mul(f as u32 + 3);
            image::Rgb([(x / 15) as u8, (y / 9) as u8, (v >> 3) as u8])
        });
        let mut bytes = Cursor::new(Vec::new());
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, 90)
            .encode_image(&img)
            .expect("encode");
        let bytes = bytes.into_inner();
        color
            .new_dataset::<u8>()
            .shape([bytes.len()])
            .create(f.to_string().as_str())
            .and_then(|d| d.write_raw(&bytes))
            .expect("write frame");
    }
    DatasetSource::V1 {
        data: path.to_path_buf(),
    }
}

fn four_k(dir: &Path) {
    let n = 12;
    let source = write_4k(&dir.join("4k.hdf5"), n);
    let ds = Dataset::open(&source).expect("open 4k");
    let clip = Clip {
        split: "annotrain".into(),
        scene: "bench".into(),
        recording: "bench_1".into(),
        start: 0,
        end: n,
        target: [0.0, 0.0, 1.0],
        row: 0,
        part: ClipPart::A,
    };
    measure(
        "3840x2160 JPEG",
        &ds,
        std::slice::from_ref(&clip),
        &clip_frames(std::slice::from_ref(&clip)),
        &dir.join("cache-4k"),
    );
}

fn main() {
    let dir = tempfile::tempdir().expect("tempdir");
    synth_small(dir.path());
    if std::env::var("EGOPAT3D_BENCH_4K").as_deref() != Ok("0") {
        four_k(dir.path());
    }
}
