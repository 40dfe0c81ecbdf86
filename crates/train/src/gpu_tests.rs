//! flex against a GPU backend on the same weights and inputs (the `wgpu` feature; in CI Vulkan on
//! the CPU through Mesa's lavapipe): backbone features, head scores, decoded positions, the loss,
//! the train-mode loss and gradients, the weights after three Adam steps, and a `test` result
//! folder. The device is
//! `$EGOPAT3D_TEST_GPU` (default `wgpu`).

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::prelude::*;
use burn::tensor::{Distribution, TensorData};
use egopat3d_data::{Cache, Clip, Dataset};
use egopat3d_model::network::Network;
use egopat3d_runtime::{device, model_config};

use crate::input::Inputs;
use crate::test_support::{assert_close, difference, tensors, tiny, tiny_config};
use crate::{tester, trainer};

/// The largest difference of `a` and `b`, relative to `a`'s largest magnitude; asserted within
/// `relative`.
fn assert_data(a: TensorData, b: TensorData, relative: f32, what: &str) -> f32 {
    let (a, b) = (
        a.try_to_vec::<f32>().unwrap(),
        b.try_to_vec::<f32>().unwrap(),
    );
    let (worst, scale) = difference(&a, &b);
    assert!(
        worst <= relative * scale,
        "{what}: differs by {worst} of {scale}"
    );
    eprintln!(
        "{what}: within {:.1e} relative ({worst:.1e} absolute)",
        worst / scale
    );
    worst / scale
}

fn rgb(net: &Network) -> &egopat3d_model::model::Egopat3dNet {
    match net {
        Network::Rgb(m) => m,
        Network::PointCloud(_) => panic!("the default preset is the RGB network"),
    }
}

#[test]
fn the_gpu_backend_computes_what_flex_computes() {
    let name = std::env::var("EGOPAT3D_TEST_GPU").unwrap_or_else(|_| "wgpu".into());
    let gpu = device::parse(&name).unwrap();
    let flex = Device::flex();
    eprintln!("flex against {name}: {gpu:?}");
    let config = tiny_config(1, &["train.batch_size=2"]);
    let (dir, set) = tiny();
    let dataset = Dataset::open(&set.source).unwrap();
    let cache = Cache::new(dir.path().join("cache"));
    let clips: Vec<Clip> = dataset.clips(&config.data.train_split).unwrap().clips;
    let clips: Vec<(usize, &Clip)> = clips
        .iter()
        .filter(|c| c.len() <= config.train.clip_frames)
        .enumerate()
        .collect();
    assert!(clips.len() >= 2, "{} train clips", clips.len());

    // The same weights on both: made on flex, copied to the GPU.
    let start = model_config::init_network(&config, &flex.clone().autodiff()).unwrap();
    let on_gpu = start.clone().fork(&gpu.clone().autodiff());
    let (valid_flex, valid_gpu) = (start.clone().valid(), on_gpu.clone().valid());

    let images = Tensor::<4>::random([2, 3, 32, 32], Distribution::Uniform(-2.0, 2.0), &flex);
    let features = |net: &Network, d: &Device| {
        rgb(net)
            .rgb_backbone
            .forward(images.clone().to_device(d))
            .into_data()
    };
    assert_data(
        features(&valid_flex, &flex),
        features(&valid_gpu, &gpu),
        1e-4,
        "backbone features",
    );

    let head = model_config::head_config(&config);
    let loss = model_config::loss_config(&config);
    let mut inputs = Inputs::new(&dataset, &cache, &config).unwrap();
    let shape = (0, config.train.clip_frames);
    let outputs = [(&valid_flex, &flex), (&valid_gpu, &gpu)].map(|(net, d)| {
        let (output, targets, _) = inputs.forward(net, &clips[..2], shape, &config, d).unwrap();
        let decoder = head.decoder(d).unwrap();
        let total = loss.loss(&output, &targets, &decoder).unwrap().total;
        (
            output.x.clone().into_data(),
            output.position(&decoder).into_data(),
            total.into_data(),
        )
    });
    let [(x_f, p_f, l_f), (x_g, p_g, l_g)] = outputs;
    assert_data(x_f, x_g, 1e-4, "x head scores");
    let metres = |p: TensorData| p.try_to_vec::<f32>().unwrap();
    let (worst, _) = difference(&metres(p_f), &metres(p_g));
    assert!(worst <= 1e-3, "decoded positions differ by {worst} m");
    eprintln!("decoded positions: within {worst:.1e} m");
    assert_data(l_f, l_g, 1e-4, "loss");

    // Training: the train-mode loss and its gradients on both, then three Adam steps on the
    // same gradients. Each tensor's gradient is held to 1e-4 of the model's largest: a bias
    // before a normalization has a true gradient of 0 and a computed one of rounding noise,
    // which Adam would turn into a step of lr either way, so parameters are compared after
    // steps on the same gradients (those flex computed, copied to the GPU).
    let (mut net_f, mut net_g) = (start, on_gpu);
    let (ad_f, ad_g) = (flex.clone().autodiff(), gpu.clone().autodiff());
    let (dec_f, dec_g) = (head.decoder(&flex).unwrap(), head.decoder(&gpu).unwrap());
    let (mut optim_f, mut optim_g) = (
        egopat3d_runtime::optimizer::optimizer(&config),
        egopat3d_runtime::optimizer::optimizer(&config),
    );
    let lr = config.train.lr;
    for step in 0..3 {
        let batch = [2 * step, 2 * step + 1].map(|i| clips[i % clips.len()]);
        let mut train_step = |net: &Network, d: &Device, decoder| {
            let (output, targets, _) = inputs.forward(net, &batch, shape, &config, d).unwrap();
            let total = loss.loss(&output, &targets, decoder).unwrap().total;
            let value = total.clone().into_data();
            (value, GradientsParams::from_grads(total.backward(), net))
        };
        let (loss_f, grads_f) = train_step(&net_f, &ad_f, &dec_f);
        let (loss_g, grads_g) = train_step(&net_g, &ad_g, &dec_g);
        if step == 0 {
            assert_data(loss_f, loss_g, 1e-4, "train-mode loss");
            let (g_f, g_g) = (gradients(&grads_f, &net_f), gradients(&grads_g, &net_g));
            assert_eq!(g_f.len(), g_g.len());
            let (worst, largest) = difference(&g_f.concat(), &g_g.concat());
            assert!(
                worst <= 1e-4 * largest,
                "gradients differ by {worst} of {largest}"
            );
            eprintln!(
                "first gradients: {} tensors within {:.1e} of the largest gradient",
                g_f.len(),
                worst / largest
            );
        }
        let copied = copy_to(&grads_f, &net_f, &ad_g);
        net_f = trainer::optimizer_step(&mut optim_f, lr, net_f, grads_f);
        net_g = trainer::optimizer_step(&mut optim_g, lr, net_g, copied);
    }
    let (after_f, after_g) = (tensors(rgb(&net_f.valid())), tensors(rgb(&net_g.valid())));
    let worst = assert_close(&after_f, &after_g, 1e-4, "weights after 3 Adam steps");
    eprintln!("weights after 3 Adam steps on the same gradients: within {worst:.1e} relative");

    // `test` on the GPU writes the folder flex writes, to 1e-3 m a frame.
    let run = dir.path().join("gpu-run");
    let options = trainer::TrainOptions {
        out: run.clone(),
        ..Default::default()
    };
    trainer::train(&config, &dataset, &cache, &options, &flex).unwrap();
    let folders = [("flex", &flex), ("gpu", &gpu)].map(|(tag, d)| {
        let out = dir.path().join(format!("gpu-test-{tag}"));
        let options = tester::TestOptions {
            checkpoint: run.clone(),
            split: "annotest".into(),
            out: out.clone(),
            overwrite: true,
            ..Default::default()
        };
        tester::test(&config, &dataset, &cache, &options, d).unwrap();
        egopat3d_eval::list_clips(&out).unwrap()
    });
    assert_eq!(folders[0].len(), folders[1].len());
    assert!(!folders[0].is_empty());
    let mut worst = 0f64;
    for (a, b) in folders[0].iter().zip(&folders[1]) {
        let ((pa, _), (pb, _)) = (
            egopat3d_eval::read_clip(a).unwrap(),
            egopat3d_eval::read_clip(b).unwrap(),
        );
        assert_eq!(pa.len(), pb.len());
        for (p, q) in pa.iter().zip(&pb) {
            let d = (0..3).map(|i| (p[i] - q[i]).powi(2)).sum::<f64>().sqrt();
            worst = worst.max(d);
        }
    }
    assert!(worst <= 1e-3, "test results differ by {worst} m");
    eprintln!(
        "test folders: {} clips within {worst:.1e} m a frame",
        folders[0].len()
    );
}

/// Every gradient of `net` in `grads`, in the module's order, as f32s.
fn gradients(grads: &GradientsParams, net: &Network) -> Vec<Vec<f32>> {
    struct Seen<'a>(&'a GradientsParams, Vec<Vec<f32>>);
    impl ModuleVisitor for Seen<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.0.get::<D>(param.id) {
                self.1
                    .push(g.into_data().convert::<f32>().iter::<f32>().collect());
            }
        }
    }
    let mut seen = Seen(grads, Vec::new());
    net.visit(&mut seen);
    seen.1
}

/// `grads` of `net`, copied to `device`.
fn copy_to(grads: &GradientsParams, net: &Network, device: &Device) -> GradientsParams {
    struct Copy<'a>(&'a GradientsParams, GradientsParams, &'a Device);
    impl ModuleVisitor for Copy<'_> {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            if let Some(g) = self.0.get::<D>(param.id) {
                self.1.register::<D>(param.id, g.to_device(self.2));
            }
        }
    }
    let mut copy = Copy(grads, GradientsParams::new(), device);
    net.visit(&mut copy);
    copy.1
}
