//! v1 IMU rows and point clouds.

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
    }
    let ds = Dataset::open(&v1).unwrap();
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
