//! Ground-truth hand landmarks: projection with the rendering camera, realistic misses, and the
//! `landmarks.hdf5` sidecar (`landmarks/{scene}/{recording}/{xy,present,world,tip}`; `tip` is the
//! index fingertip's true 3D path, each frame in its own camera, for the robot demo).

use std::collections::BTreeMap;
use std::path::Path;

use super::error::SynthError;
use super::geometry::{Pose, Vec3};
use super::hand::{ArmPose, N_JOINTS};
use super::writer::H5Writer;
use crate::intrinsics::Intrinsics;
use crate::types::HandLandmarks;

/// Palm landmarks that must be in view for a detection (wrist and the four finger MCPs).
const PALM: [usize; 5] = [0, 5, 9, 13, 17];
/// At most this many landmarks may fall outside the image for a detection.
const MAX_OUTSIDE: usize = 3;

/// Group of one recording's landmarks in the sidecar.
pub fn sidecar_group(scene: &str, recording: &str) -> String {
    format!("landmarks/{scene}/{recording}")
}

/// What a detector would report for this arm pose: None when the hand is out of view or partly
/// cropped (a palm landmark outside the image, or more than 3 landmarks outside), or `missed`.
pub fn observe(arm: &ArmPose, cam: &Pose, k: &Intrinsics, missed: bool) -> Option<HandLandmarks> {
    if missed {
        return None;
    }
    let cam_pts: Vec<Vec3> = arm.joints.iter().map(|&p| cam.apply_inverse(p)).collect();
    let mut xy = [[0f32; 2]; N_JOINTS];
    let mut outside = Vec::new();
    for (j, p) in cam_pts.iter().enumerate() {
        let [u, v] = k.project_normalized(p.to_array()).filter(|_| p.z > 0.05)?;
        xy[j] = [u as f32, v as f32];
        if !((0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v)) {
            outside.push(j);
        }
    }
    if outside.len() > MAX_OUTSIDE || outside.iter().any(|j| PALM.contains(j)) {
        return None;
    }
    let centre =
        PALM.iter().fold(Vec3::default(), |a, &j| a + cam_pts[j]) * (1.0 / PALM.len() as f64);
    let world = std::array::from_fn(|j| {
        let d = cam_pts[j] - centre;
        [d.x as f32, d.y as f32, d.z as f32]
    });
    // The wearer's right hand in an un-mirrored image is "Left" in MediaPipe's convention.
    Some(HandLandmarks {
        xy,
        world,
        right: false,
        score: 1.0,
    })
}

/// Writes one recording's landmarks and fingertip path (index i = colour frame i + 1) into the
/// sidecar.
pub fn write_recording(
    out: &H5Writer,
    (scene, recording): (&str, &str),
    frames: &[Option<HandLandmarks>],
    tips: &[[f32; 3]],
) -> Result<(), SynthError> {
    let g = sidecar_group(scene, recording);
    let n = frames.len();
    let mut xy = Vec::with_capacity(n * N_JOINTS * 2);
    let mut world = Vec::with_capacity(n * N_JOINTS * 3);
    let mut present = Vec::with_capacity(n);
    for f in frames {
        match f {
            Some(h) => {
                xy.extend(h.xy.iter().flatten());
                world.extend(h.world.iter().flatten());
                present.push(1u8);
            }
            None => {
                xy.extend([0f32; N_JOINTS * 2]);
                world.extend([0f32; N_JOINTS * 3]);
                present.push(0u8);
            }
        }
    }
    out.write(&format!("{g}/xy"), &[n, N_JOINTS, 2], &xy)?;
    out.write(&format!("{g}/world"), &[n, N_JOINTS, 3], &world)?;
    out.write(&format!("{g}/tip"), &[tips.len(), 3], tips.as_flattened())?;
    out.write(&format!("{g}/present"), &[n], &present)
}

/// Reads a dataset of type T and the given shape (`None` = any length) from the sidecar.
fn read_checked<T: hdf5::H5Type>(
    file: &hdf5::File,
    path_on_disk: &Path,
    path: &str,
    shape: [Option<usize>; 3],
    rank: usize,
) -> Result<(Vec<T>, usize), SynthError> {
    let ds = file
        .dataset(path)
        .map_err(SynthError::hdf5(path_on_disk, path))?;
    let dtype = ds.dtype().map_err(SynthError::hdf5(path_on_disk, path))?;
    let found_shape = ds.shape();
    let shape_ok = found_shape.len() == rank
        && shape
            .iter()
            .take(rank)
            .zip(&found_shape)
            .all(|(want, &got)| want.is_none_or(|w| w == got));
    if !dtype.is::<T>() || !shape_ok {
        let want: Vec<String> = shape
            .iter()
            .take(rank)
            .map(|d| d.map_or("N".to_string(), |v| v.to_string()))
            .collect();
        return Err(SynthError::Format {
            file: path_on_disk.to_path_buf(),
            path: path.to_string(),
            expected: format!(
                "{} of shape ({})",
                std::any::type_name::<T>(),
                want.join(", ")
            ),
            found: format!("{:?} of shape {found_shape:?}", dtype.to_descriptor().ok()),
        });
    }
    let n = found_shape.first().copied().unwrap_or(0);
    Ok((
        ds.read_raw::<T>()
            .map_err(SynthError::hdf5(path_on_disk, path))?,
        n,
    ))
}

/// The true index-fingertip path of one recording: one point per colour frame (index i = colour
/// frame i + 1), each in that frame's camera (metres; x right, y down, z forward).
pub fn read_hand_path(
    path: &Path,
    scene: &str,
    recording: &str,
) -> Result<Vec<[f64; 3]>, SynthError> {
    let file = hdf5::File::open(path).map_err(SynthError::hdf5(path, "/"))?;
    let tip = format!("{}/tip", sidecar_group(scene, recording));
    let (xyz, _) = read_checked::<f32>(&file, path, &tip, [None, Some(3), None], 2)?;
    let points: Vec<[f64; 3]> = xyz
        .chunks_exact(3)
        .map(|p| [p[0], p[1], p[2]].map(f64::from))
        .collect();
    if let Some(i) = points.iter().position(|p| p.iter().any(|v| !v.is_finite())) {
        return Err(SynthError::Format {
            file: path.to_path_buf(),
            path: tip,
            expected: "finite fingertip coordinates".into(),
            found: format!("NaN or infinity at colour frame {}", i + 1),
        });
    }
    Ok(points)
}

/// The ground-truth landmarks of one recording, keyed by 1-based colour frame (None = no hand detected).
pub fn read_landmarks_sidecar(
    path: &Path,
    scene: &str,
    recording: &str,
) -> Result<BTreeMap<usize, Option<HandLandmarks>>, SynthError> {
    let file = hdf5::File::open(path).map_err(SynthError::hdf5(path, "/"))?;
    let g = sidecar_group(scene, recording);
    let (present, n) =
        read_checked::<u8>(&file, path, &format!("{g}/present"), [None, None, None], 1)?;
    let (xy, _) = read_checked::<f32>(
        &file,
        path,
        &format!("{g}/xy"),
        [Some(n), Some(N_JOINTS), Some(2)],
        3,
    )?;
    let (world, _) = read_checked::<f32>(
        &file,
        path,
        &format!("{g}/world"),
        [Some(n), Some(N_JOINTS), Some(3)],
        3,
    )?;
    let mut frames = BTreeMap::new();
    for (i, &p) in present.iter().enumerate() {
        let lm = (p != 0).then(|| HandLandmarks {
            xy: std::array::from_fn(|j| {
                [xy[(i * N_JOINTS + j) * 2], xy[(i * N_JOINTS + j) * 2 + 1]]
            }),
            world: std::array::from_fn(|j| {
                std::array::from_fn(|c| world[(i * N_JOINTS + j) * 3 + c])
            }),
            right: false,
            score: 1.0,
        });
        if lm
            .as_ref()
            .is_some_and(|h| h.xy.iter().flatten().any(|v| !v.is_finite()))
        {
            return Err(SynthError::Format {
                file: path.to_path_buf(),
                path: format!("{g}/xy"),
                expected: "finite landmark coordinates".into(),
                found: format!("NaN or infinity at colour frame {}", i + 1),
            });
        }
        frames.insert(i + 1, lm);
    }
    Ok(frames)
}
