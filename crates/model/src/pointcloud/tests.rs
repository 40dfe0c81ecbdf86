use burn::prelude::*;

use super::*;
use crate::pointconv::GeometryEngine;

fn head() -> HeadConfig {
    HeadConfig::new()
}

#[test]
fn parameter_counts_are_the_references() {
    let device = Device::flex();
    for (motion, want) in [(false, 153_236_177), (true, 158_527_185)] {
        let net = PointCloudModelConfig::new()
            .with_motion(motion)
            .init(&head(), &device)
            .unwrap();
        assert_eq!(net.parameter_count(), want, "motion = {motion}");
    }
    let backbone = PointConvConfig::new().init(&device).unwrap();
    assert_eq!(
        crate::backbone::keys::parameter_count(&backbone),
        18_901_713
    );
}

#[test]
fn the_full_rows_extra_parameters_add_up() {
    let device = Device::flex();
    let d = 1024;
    let mlp =
        |i, h, o| crate::backbone::keys::parameter_count(&MlpConfig::new(i, h, o).init(&device));
    let backbone =
        crate::backbone::keys::parameter_count(&PointConvConfig::new().init(&device).unwrap());
    let extra = backbone + mlp(d, d, d) + mlp(MOTION_FEATURES, 2 * d, d) + mlp(2 * d, d, d) + d * d;
    assert_eq!(extra, FULL_EXTRA_PARAMETERS);
}

/// `count` coordinates on the 1/1024 m grid in [-0.5, 0.5] from a fixed host generator
/// (splitmix64): every squared distance between them is exact in f32 (integers < 2^24 times
/// 2^-20), so farthest point sampling and kNN choose the same points in any engine on any CPU,
/// whatever its rounding, and whatever other tests draw from Burn's global generator meanwhile.
fn grid_coordinates(count: usize, seed: u64) -> Vec<f32> {
    let mut state = seed;
    (0..count)
        .map(|_| {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) % 1025) as f32 / 1024.0 - 0.5
        })
        .collect()
}

fn clip(batch: usize, frames: usize, n: usize, motion: bool, device: &Device) -> PointClip {
    let shape = [batch, frames, n, 3];
    let grid = |seed| {
        Tensor::<4>::from_data(
            TensorData::new(grid_coordinates(shape.iter().product(), seed), shape),
            device,
        )
    };
    PointClip {
        xyz: grid(1),
        colour: grid(2) + 0.5,
        motion: motion.then(|| {
            Tensor::random(
                [batch, frames, MOTION_FEATURES],
                burn::tensor::Distribution::Default,
                device,
            )
        }),
    }
}

fn small(motion: bool) -> PointCloudModelConfig {
    let mut config = PointCloudModelConfig::cpu_scale(16, motion);
    config.pointconv.sa1 = crate::pointconv::LevelConfig::new(32, 8, vec![8, 8, 16], 0.1);
    config.pointconv.sa2 = crate::pointconv::LevelConfig::new(8, 4, vec![16, 16, 16], 0.2);
    config
}

#[test]
fn a_clip_gives_scores_per_frame_in_both_modes_and_engines() {
    let head = HeadConfig::new().with_bins(32);
    for device in [Device::flex(), Device::flex().autodiff()] {
        for motion in [false, true] {
            let config = small(motion);
            let net = config.init(&head, &device).unwrap();
            let clip = clip(2, 3, 64, motion, &device);
            let mut outputs = Vec::new();
            for engine in [GeometryEngine::Kernels, GeometryEngine::Burn] {
                let pointconv = config.pointconv.clone().with_geometry(engine);
                let out = net.forward_clip(&clip, &pointconv).unwrap();
                assert_eq!(out.x.dims(), [2, 3, 32]);
                assert!(out.hand_x.is_none() && out.time.is_none());
                outputs.push(out.z);
            }
            // Train mode: both engines run and give finite scores. Their numbers are compared in
            // eval mode only: in train mode BatchNorm's batch statistics over a handful of
            // centroids divide by the spread of near-constant densities, so the engines' 1e-7
            // rounding differences (Cephes' exp on AVX2 vs Burn's) become percent-sized. The
            // geometry itself (indices, densities) is checked engine against engine in
            // `pointconv::tests::kernel_geometry_is_the_burn_reference_paths`.
            for out in &outputs {
                let values = out.clone().into_data().try_to_vec::<f32>().unwrap();
                assert!(values.iter().all(|v| v.is_finite()), "motion {motion}");
            }
            if !device.is_autodiff() {
                let diff = (outputs[0].clone() - outputs[1].clone())
                    .abs()
                    .max()
                    .into_scalar::<f32>();
                assert!(
                    diff < 1e-4,
                    "kernels vs burn geometry in eval mode: {diff} (motion {motion})"
                );
            }
        }
    }
}

#[test]
fn wrong_inputs_are_errors_naming_them() {
    let device = Device::flex();
    let head = HeadConfig::new().with_bins(32);
    let config = small(true);
    let net = config.init(&head, &device).unwrap();
    let without = clip(1, 2, 64, false, &device);
    let err = net.forward_clip(&without, &config.pointconv).unwrap_err();
    assert!(err.to_string().contains("motion"), "{err}");
    let mut bad = clip(1, 2, 64, true, &device);
    bad.colour = bad.colour.narrow(2, 0, 10);
    let err = net.forward_clip(&bad, &config.pointconv).unwrap_err();
    assert!(err.to_string().contains("point colour"), "{err}");
    // Fewer points than sa1's neighbourhoods.
    let few = clip(1, 2, 6, true, &device);
    let err = net.forward_clip(&few, &config.pointconv).unwrap_err();
    assert!(err.to_string().contains("sa1"), "{err}");
}

/// EgoPAT3Dv2_Full at CPU scale on `device`: ConvNeXt-mini at D = 16 with the small encoder,
/// 32 bins.
fn full(motion: bool, device: &Device) -> crate::model::Egopat3dNet {
    crate::model::ModelConfig::new()
        .with_backbone(crate::backbone::BackboneName::ConvnextMini)
        .with_width(16)
        .with_pointcloud(Some(small(motion)))
        .init(&HeadConfig::new().with_bins(32), device)
        .unwrap()
}

fn frames(batch: usize, t: usize, device: &Device) -> (Tensor<5>, Tensor<3>) {
    let images = Tensor::random(
        [batch, t, 3, 32, 32],
        burn::tensor::Distribution::Normal(0.0, 1.0),
        device,
    );
    let landmarks = Tensor::random(
        [batch, t, crate::hand::LANDMARK_FEATURES],
        burn::tensor::Distribution::Default,
        device,
    );
    (images, landmarks)
}

#[test]
fn the_full_row_is_egopat3dv2_plus_its_point_cloud_encoder() {
    let device = Device::flex();
    let net = crate::model::ModelConfig::new()
        .with_pointcloud(Some(PointCloudModelConfig::new()))
        .init(&head(), &device)
        .unwrap();
    // EgoPAT3Dv2's 260,614,240 (model::tests) and the encoder with the wider fusion.
    assert_eq!(net.parameter_count(), 260_614_240 + FULL_EXTRA_PARAMETERS);
    let fine = net.fine.as_ref().unwrap();
    assert_eq!(
        crate::backbone::keys::parameter_count(fine),
        crate::backbone::keys::parameter_count(&MlpConfig::new(3 * 1024, 1024, 1024).init(&device))
    );
    let branch = net.pointcloud.as_ref().unwrap();
    assert!(branch.mlp_geometry.is_some() && branch.fine.is_some());
    // A width other than the network's is a config error.
    let err = crate::model::ModelConfig::new()
        .with_width(16)
        .with_pointcloud(Some(PointCloudModelConfig::cpu_scale(8, true)))
        .init(&head(), &device)
        .unwrap_err();
    assert!(err.to_string().contains("model.width"), "{err}");
}

#[test]
fn a_full_clip_reads_frames_hands_and_points_and_trains_the_encoder() {
    for motion in [false, true] {
        let device = Device::flex().autodiff();
        let net = full(motion, &device);
        let (images, landmarks) = frames(2, 3, &device);
        let points = clip(2, 3, 64, motion, &device);
        let out = net
            .forward_full_clip(
                images,
                landmarks,
                &points,
                crate::head::Heads::TargetHandTime,
            )
            .unwrap();
        assert_eq!(out.x.dims(), [2, 3, 32]);
        let loss = (out.x.sum() + out.hand_x.unwrap().sum() + out.time.unwrap().sum()).backward();
        let branch = net.pointcloud.as_ref().unwrap();
        let mut weights = vec![
            ("fine", net.fine.as_ref().unwrap().fc1.weight.val()),
            (
                "pointcloud.mlp_semantic",
                branch.mlp_semantic.fc1.weight.val(),
            ),
            (
                "pointcloud.backbone.sa1",
                branch.backbone.sa1.linear.weight.val(),
            ),
        ];
        if motion {
            let geometry = branch.mlp_geometry.as_ref().unwrap();
            weights.push(("pointcloud.mlp_geometry", geometry.fc1.weight.val()));
        }
        for (name, weight) in weights {
            let grad = weight
                .grad(&loss)
                .unwrap_or_else(|| panic!("no gradient for {name}"));
            assert!(
                grad.abs().sum().into_scalar::<f32>() > 0.0,
                "zero gradient for {name} (motion {motion})"
            );
        }
    }
}

#[test]
fn a_full_model_without_its_points_is_an_error_never_a_guess() {
    let device = Device::flex();
    let net = full(true, &device);
    let (images, landmarks) = frames(1, 2, &device);
    let heads = crate::head::Heads::Target;
    let err = net
        .forward_clip(images.clone(), landmarks.clone(), heads)
        .unwrap_err();
    assert!(err.to_string().contains("point cloud"), "{err}");
    let first = |x: Tensor<5>| x.narrow(1, 0, 1).squeeze_dim::<4>(1);
    let err = net
        .step(
            None,
            first(images.clone()),
            landmarks.clone().narrow(1, 0, 1).squeeze_dim(1),
            heads,
        )
        .unwrap_err();
    assert!(err.to_string().contains("point cloud"), "{err}");
    // Points of another clip length.
    let short = clip(1, 1, 64, true, &device);
    let err = net
        .forward_full_clip(images.clone(), landmarks.clone(), &short, heads)
        .unwrap_err();
    assert!(err.to_string().contains("point xyz"), "{err}");
    // The kernels engine does not run the encoder.
    let err = crate::fast::FastNet::from_model_owned(net, crate::fast::Precision::F32)
        .err()
        .unwrap();
    assert!(err.to_string().contains("point-cloud"), "{err}");
    // An RGB network given points.
    let rgb = crate::model::ModelConfig::new()
        .with_backbone(crate::backbone::BackboneName::ConvnextMini)
        .with_width(16)
        .init(&HeadConfig::new().with_bins(32), &device)
        .unwrap();
    let points = clip(1, 2, 64, true, &device);
    let err = rgb
        .forward_full_clip(images, landmarks, &points, heads)
        .unwrap_err();
    assert!(err.to_string().contains("no point-cloud encoder"), "{err}");
}
