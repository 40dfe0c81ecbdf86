//! v1 IMU rows and point clouds.

use egopat3d_data::sensors::{DrawSeed, PointCloudConfig, PointSampling};
use egopat3d_data::{Clip, ClipPart, Dataset};

use crate::fixture::{identity, put_f64, recording, write_both};

#[test]
fn imu_rows_per_step_and_point_clouds_in_v1() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = recording(
        "sofa",
        "sofa_1",
        6,
        |_| identity(),
        vec![(
            "annotest",
            vec![[1.0, 3.0, 5.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0]],
        )],
    );
    // Frames 2 and 3 have runs of rows; frame 1 none (-> the first row); frame 2 appears again later.
    let tag = |f: f64, t: f64| [f, t, 0.0, 0.0, 0.0, 0.0, 0.0];
    rec.imu = vec![
        tag(0.0, 1.0),
        tag(2.0, 2.0),
        tag(2.0, 3.0),
        tag(3.0, 4.0),
        tag(4.0, 5.0),
        tag(2.0, 6.0),
    ];
    let [v1, v2] = write_both(dir.path(), &[rec]);
    {
        let file = hdf5::File::open_rw(match &v1 {
            egopat3d_data::DatasetSource::V1 { data } => data,
            _ => unreachable!(),
        })
        .unwrap();
        put_f64(
            &file,
            "sequences/sofa/sofa_1/pointcloud/pointxyz2",
            &[2, 3],
            &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        );
        put_f64(
            &file,
            "sequences/sofa/sofa_1/pointcloud/pointcolor2",
            &[2, 3],
            &[0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        );
        put_f64(
            &file,
            "sequences/sofa/sofa_1/pointcloud/pointxyz3",
            &[2, 3],
            &[0.0; 6],
        );
        put_f64(
            &file,
            "sequences/sofa/sofa_1/pointcloud/pointcolor3",
            &[1, 3],
            &[0.0; 3],
        );
        put_f64(
            &file,
            "sequences/sofa/sofa_1/pointcloud/pointxyz5",
            &[2, 3],
            &[0.0, 0.0, 1.0, f64::NAN, 0.0, 1.0],
        );
        put_f64(
            &file,
            "sequences/sofa/sofa_1/pointcloud/pointcolor5",
            &[2, 3],
            &[0.5; 6],
        );
    }
    let ds = Dataset::open(&v1).unwrap();
    sampled_clouds_and_motion(&ds);
    let clip = Clip {
        split: "annotest".into(),
        scene: "sofa".into(),
        recording: "sofa_1".into(),
        start: 1,
        end: 5,
        target: [0.0, 0.0, 1.0],
        row: 0,
        part: ClipPart::A,
    };
    // Steps ask for frames s+i = 1, 2, 3, 4.
    let tags: Vec<f64> = ds.clip_imu(&clip).unwrap().iter().map(|r| r[1]).collect();
    assert_eq!(tags, vec![1.0, 3.0, 4.0, 5.0]);
    assert_eq!(ds.imu("sofa", "sofa_1").unwrap().len(), 6);

    let cloud = ds.pointcloud("sofa", "sofa_1", 2).unwrap();
    assert_eq!(cloud.xyz, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    assert_eq!(cloud.color[1], [0.4, 0.5, 0.6]);
    let err = ds.pointcloud("sofa", "sofa_1", 3).unwrap_err().to_string();
    assert!(
        err.contains("sequences/sofa/sofa_1/pointcloud/pointcolor3"),
        "{err}"
    );
    let err = ds.pointcloud("sofa", "sofa_1", 4).unwrap_err().to_string();
    assert!(
        err.contains("missing dataset `sequences/sofa/sofa_1/pointcloud/pointxyz4`"),
        "{err}"
    );

    let v2 = Dataset::open(&v2).unwrap();
    let err = v2.imu("sofa", "sofa_1").unwrap_err().to_string();
    assert!(err.contains("only the v1 layout"), "{err}");
}

#[test]
fn dataset_is_send_and_sync() {
    fn shared<T: Send + Sync>() {}
    shared::<Dataset>();
    shared::<egopat3d_data::Cache>();
}

/// The recording of `imu_rows_per_step_and_point_clouds_in_v1`: drawn clouds, motion vectors and
/// their errors.
fn sampled_clouds_and_motion(ds: &Dataset) {
    let clip = |start: usize| Clip {
        split: "annotest".into(),
        scene: "sofa".into(),
        recording: "sofa_1".into(),
        start,
        end: 5,
        target: [0.0, 0.0, 1.0],
        row: 0,
        part: ClipPart::A,
    };
    let seed = |epoch| DrawSeed {
        seed: 3,
        epoch,
        clip: 0,
    };
    let random = PointCloudConfig {
        points: 16,
        sampling: PointSampling::Random,
    };
    // Step 0 of a clip from s = 1 is colour frame 2 (pointxyz2: two points).
    let a = ds
        .sampled_pointcloud(&clip(1), 0, &random, seed(0))
        .unwrap();
    assert_eq!(a.xyz.len(), 16 * 3);
    assert!(
        a.xyz
            .chunks(3)
            .all(|p| p == [1.0, 2.0, 3.0] || p == [4.0, 5.0, 6.0])
    );
    assert!(a.xyz.chunks(3).any(|p| p[0] == 1.0) && a.xyz.chunks(3).any(|p| p[0] == 4.0));
    // Each point keeps its own colour.
    for (p, c) in a.xyz.chunks(3).zip(a.colour.chunks(3)) {
        assert_eq!(c[0], if p[0] == 1.0 { 0.1 } else { 0.4 });
    }
    assert_eq!(
        a,
        ds.sampled_pointcloud(&clip(1), 0, &random, seed(0))
            .unwrap()
    );
    assert_ne!(
        a,
        ds.sampled_pointcloud(&clip(1), 0, &random, seed(1))
            .unwrap()
    );
    let sample = |step| ds.sampled_pointcloud(&clip(1), step, &random, seed(0));
    let stored = |points| PointCloudConfig {
        points,
        sampling: PointSampling::Stored,
    };
    let s = ds
        .sampled_pointcloud(&clip(1), 0, &stored(2), seed(0))
        .unwrap();
    assert_eq!(s.xyz, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    let err = ds
        .sampled_pointcloud(&clip(1), 0, &stored(3), seed(0))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("pointcloud/pointxyz2")
            && err.contains("frame 2")
            && err.contains("2 points stored"),
        "{err}"
    );
    // Frame 3: xyz and colour of different lengths; frame 4: missing; frame 5: NaN.
    let err = sample(1).unwrap_err().to_string();
    assert!(err.contains("pointcloud/pointcolor3"), "{err}");
    let err = sample(2).unwrap_err().to_string();
    assert!(
        err.contains("missing dataset `sequences/sofa/sofa_1/pointcloud/pointxyz4`"),
        "{err}"
    );
    let err = sample(3).unwrap_err().to_string();
    assert!(
        err.contains("pointcloud/pointxyz5") && err.contains("frame 5: point 1 is not finite"),
        "{err}"
    );

    // Motion of frames 2, 3, 4: identity odometry rows, then the IMU row's six values.
    let motion = ds.clip_motion(&clip(2)).unwrap();
    assert_eq!(motion.len(), 3);
    assert_eq!(
        &motion[0][..12],
        &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    );
    assert_eq!(motion[0][12], 3.0);
    assert_eq!(motion[1][12], 4.0);
    // Frame 1 has no IMU row of its own.
    let err = ds.clip_motion(&clip(1)).unwrap_err().to_string();
    assert!(err.contains("dataset `sequences/sofa/sofa_1/imu`"), "{err}");
    assert!(err.contains("no IMU row for frame 1"), "{err}");
}
