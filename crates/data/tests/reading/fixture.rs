//! Writes real v1 and v2 HDF5 files in the documented layouts, for the tests.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use egopat3d_data::{DatasetSource, Layout};

/// A 4x4 matrix, row-major.
pub type Mat4 = [[f64; 4]; 4];

/// One recording to write.
pub struct Recording {
    pub scene: &'static str,
    pub recording: &'static str,
    /// Encoded frames, written as colour frames 1, 2, ...
    pub frames: Vec<Vec<u8>>,
    /// odometry[k] for k = 0, 1, ...
    pub odometry: Vec<Mat4>,
    /// (split, rows) annotation lines.
    pub annotations: Vec<(&'static str, Vec<[f64; 9]>)>,
    /// v1 only: IMU rows.
    pub imu: Vec<[f64; 7]>,
}

/// Opens or creates every group of `path` below the root.
pub fn group(file: &hdf5::File, path: &str) -> hdf5::Group {
    let mut g = file.group("/").unwrap();
    for part in path.split('/').filter(|p| !p.is_empty()) {
        g = if g.link_exists(part) {
            g.group(part).unwrap()
        } else {
            g.create_group(part).unwrap()
        };
    }
    g
}

fn split_path(path: &str) -> (&str, &str) {
    path.rsplit_once('/').unwrap_or(("", path))
}

/// Writes a float64 dataset of `shape` at `path`.
pub fn put_f64(file: &hdf5::File, path: &str, shape: &[usize], data: &[f64]) {
    let (parent, name) = split_path(path);
    let ds = group(file, parent)
        .new_dataset::<f64>()
        .shape(shape.to_vec())
        .create(name)
        .unwrap();
    ds.write_raw(data).unwrap();
}

/// Writes a 1-D dataset of `T` at `path`.
pub fn put_1d<T: hdf5::H5Type>(file: &hdf5::File, path: &str, data: &[T]) {
    let (parent, name) = split_path(path);
    let ds = group(file, parent)
        .new_dataset::<T>()
        .shape([data.len()])
        .create(name)
        .unwrap();
    ds.write_raw(data).unwrap();
}

fn flat(m: &Mat4) -> Vec<f64> {
    m.iter().flatten().copied().collect()
}

fn write_annotations(file: &hdf5::File, recs: &[Recording]) {
    for r in recs {
        for (split, rows) in &r.annotations {
            let data: Vec<f64> = rows.iter().flatten().copied().collect();
            put_f64(
                file,
                &Layout::annotation_path(split, r.scene, r.recording),
                &[rows.len(), 9],
                &data,
            );
        }
    }
}

fn write_frames_and_odometry(
    frames: &hdf5::File,
    meta: &hdf5::File,
    layout: Layout,
    recs: &[Recording],
) {
    for r in recs {
        group(frames, &layout.color_group(r.scene, r.recording));
        for (i, bytes) in r.frames.iter().enumerate() {
            put_1d(
                frames,
                &layout.color_path(r.scene, r.recording, i + 1),
                bytes,
            );
        }
        group(meta, &layout.odometry_group(r.scene, r.recording));
        for (k, m) in r.odometry.iter().enumerate() {
            put_f64(
                meta,
                &layout.odometry_path(r.scene, r.recording, k),
                &[4, 4],
                &flat(m),
            );
        }
    }
}

/// Writes a v1 file at `dir/dataset.hdf5`.
pub fn write_v1(dir: &Path, recs: &[Recording]) -> DatasetSource {
    let data = dir.join("dataset.hdf5");
    let file = hdf5::File::create(&data).unwrap();
    group(&file, "sequences");
    write_frames_and_odometry(&file, &file, Layout::V1, recs);
    for r in recs {
        if !r.imu.is_empty() {
            let rows: Vec<f64> = r.imu.iter().flatten().copied().collect();
            put_f64(
                &file,
                &Layout::imu_path(r.scene, r.recording),
                &[r.imu.len(), 7],
                &rows,
            );
        }
    }
    write_annotations(&file, recs);
    DatasetSource::V1 { data }
}

/// Writes v2 files at `dir/RGB_dataset.hdf5` and `dir/annotation_transformation.hdf5`.
pub fn write_v2(dir: &Path, recs: &[Recording]) -> DatasetSource {
    let rgb = dir.join("RGB_dataset.hdf5");
    let annotations = dir.join("annotation_transformation.hdf5");
    let frames = hdf5::File::create(&rgb).unwrap();
    let meta = hdf5::File::create(&annotations).unwrap();
    group(&frames, "color");
    group(&meta, "transformation");
    write_frames_and_odometry(&frames, &meta, Layout::V2, recs);
    write_annotations(&meta, recs);
    DatasetSource::V2 { rgb, annotations }
}

/// Writes both layouts of `recs` in sub-folders of `dir`.
pub fn write_both(dir: &Path, recs: &[Recording]) -> [DatasetSource; 2] {
    let (d1, d2): (PathBuf, PathBuf) = (dir.join("v1"), dir.join("v2"));
    std::fs::create_dir_all(&d1).unwrap();
    std::fs::create_dir_all(&d2).unwrap();
    [write_v1(&d1, recs), write_v2(&d2, recs)]
}

/// A w x h image whose pixel (x, y) is `colour(x, y)`, encoded as `format`.
pub fn encoded(
    w: u32,
    h: u32,
    format: image::ImageFormat,
    colour: impl Fn(u32, u32) -> [u8; 3],
) -> Vec<u8> {
    let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb(colour(x, y)));
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, format).unwrap();
    out.into_inner()
}

/// A small test frame: JPEG for odd frames, PNG for even ones, colour varying with `i`.
pub fn frame(i: usize) -> Vec<u8> {
    let format = if i % 2 == 1 {
        image::ImageFormat::Jpeg
    } else {
        image::ImageFormat::Png
    };
    let v = (i * 37 % 200) as u8;
    encoded(64, 36, format, move |x, _| [v, (x * 3) as u8, 255 - v])
}

/// The identity.
pub fn identity() -> Mat4 {
    std::array::from_fn(|i| std::array::from_fn(|j| f64::from(i == j)))
}

/// Rotation by `theta` about z, then translation `t`: [Rz(theta) | t].
pub fn rz_t(theta: f64, t: [f64; 3]) -> Mat4 {
    let (s, c) = theta.sin_cos();
    [
        [c, -s, 0.0, t[0]],
        [s, c, 0.0, t[1]],
        [0.0, 0.0, 1.0, t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// A recording with `n` frames (alternating JPEG/PNG), `n` odometry matrices `odo(k)` and
/// the given annotation lines.
pub fn recording(
    scene: &'static str,
    name: &'static str,
    n: usize,
    odo: impl Fn(usize) -> Mat4,
    annotations: Vec<(&'static str, Vec<[f64; 9]>)>,
) -> Recording {
    Recording {
        scene,
        recording: name,
        frames: (1..=n).map(frame).collect(),
        odometry: (0..n).map(odo).collect(),
        annotations,
        imu: Vec::new(),
    }
}
