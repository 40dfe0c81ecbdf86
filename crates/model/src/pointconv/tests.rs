//! The kernels' geometry against the reference's tensor formulas (the Burn path).

use burn::prelude::*;

use super::*;

fn cloud(batch: usize, n: usize, device: &Device) -> Tensor<3> {
    Tensor::random(
        [batch, n, 3],
        burn::tensor::Distribution::Uniform(-0.6, 0.6),
        device,
    )
}

fn to_vec<const R: usize>(t: Tensor<R>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().unwrap()
}

fn max_diff(a: Vec<f32>, b: Vec<f32>) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn kernel_geometry_is_the_burn_reference_paths() {
    let device = Device::flex();
    let config = PointConvConfig::new()
        .with_sa1(LevelConfig::new(128, 16, vec![8], 0.1))
        .with_sa2(LevelConfig::new(32, 8, vec![8], 0.2));
    let xyz = cloud(2, 700, &device);
    let ours = Geometry::compute(xyz.clone(), &config, GeometryEngine::Kernels).unwrap();
    let theirs = Geometry::compute(xyz, &config, GeometryEngine::Burn).unwrap();
    for (level, (a, b)) in ours.levels.iter().zip(&theirs.levels).enumerate() {
        let d = max_diff(to_vec(a.centroids.clone()), to_vec(b.centroids.clone()));
        assert!(d < 1e-6, "level {level} centroids: {d}");
        // kNN order is free (the reference's topk is unsorted): compare per group, sorted.
        let sorted = |t: &LevelGeometry| {
            let [batch, s, k, _] = t.offsets.dims();
            let offsets = to_vec(t.offsets.clone());
            let density = to_vec(t.density.clone());
            let mut groups = Vec::new();
            for g in 0..batch * s {
                let mut rows: Vec<[f32; 4]> = (0..k)
                    .map(|j| {
                        let o = &offsets[3 * (g * k + j)..][..3];
                        [o[0], o[1], o[2], density[g * k + j]]
                    })
                    .collect();
                rows.sort_by(|x, y| x.partial_cmp(y).unwrap());
                groups.extend(rows.into_iter().flatten());
            }
            groups
        };
        let d = max_diff(sorted(a), sorted(b));
        assert!(d < 2e-5, "level {level} offsets / density: {d}");
    }
}

#[test]
fn density_sigmoid_changes_the_output_only_when_asked() {
    let device = Device::flex();
    let config = PointConvConfig::cpu_scale(16)
        .with_sa1(LevelConfig::new(16, 4, vec![8], 0.1))
        .with_sa2(LevelConfig::new(4, 2, vec![8], 0.2));
    let backbone = config.init(&device).unwrap();
    let xyz = cloud(1, 40, &device);
    let colour = cloud(1, 40, &device);
    let relu = backbone
        .forward(xyz.clone(), colour.clone(), &config)
        .unwrap();
    let sigmoid_config = config.clone().with_density_sigmoid(true);
    let sigmoid = sigmoid_config
        .init(&device)
        .unwrap()
        .load_record(backbone.clone().into_record());
    let a = backbone.forward(xyz.clone(), colour.clone(), &sigmoid_config);
    let b = sigmoid.forward(xyz, colour, &sigmoid_config).unwrap();
    assert_eq!(relu.dims(), [1, 16]);
    assert!(max_diff(to_vec(a.unwrap()), to_vec(relu.clone())) == 0.0);
    assert!(max_diff(to_vec(b), to_vec(relu)) > 0.0);
}
