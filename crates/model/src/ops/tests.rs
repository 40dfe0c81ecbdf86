//! The extensions against Burn's own modules: the same output, and the same gradients of the
//! input and every parameter under autodiff (<= 1e-4 of each tensor's largest entry), on the
//! shapes of the CPU-scale and full-size ConvNeXt stages.

use super::{channel_mlp_forward, depthwise_forward, layer_norm_forward};
use burn::module::Param;
use burn::nn::conv::Conv2dConfig;
use burn::nn::{LayerNormConfig, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::gelu;
use burn::tensor::{Device, Distribution, Tensor};

fn flat<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

/// Largest |a - b| over the largest |b| (1 when b is all zeros).
fn relative(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-30);
    a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// Runs `extension` and `burn` (the same layer both ways) on `x` under the loss sum(y * weights)
/// and asserts equal outputs and equal gradients of `x` and of each parameter `params` reads.
fn assert_same_as_burn<const D: usize>(
    what: &str,
    x: Tensor<4>,
    weights: Tensor<D>,
    extension: impl Fn(Tensor<4>) -> Tensor<D>,
    burn: impl Fn(Tensor<4>) -> Tensor<D>,
    params: impl Fn(&burn::tensor::Gradients) -> Vec<(&'static str, Vec<f32>)>,
) {
    let x = x.require_grad();
    let run = |forward: &dyn Fn(Tensor<4>) -> Tensor<D>| {
        let y = forward(x.clone());
        let g = (y.clone() * weights.clone()).sum().backward();
        let mut grads = vec![("input", flat(x.grad(&g).unwrap()))];
        grads.extend(params(&g));
        (flat(y), grads)
    };
    let (ours, our_grads) = run(&extension);
    let (theirs, their_grads) = run(&burn);
    let r = relative(&ours, &theirs);
    assert!(r < 1e-6, "{what} output: {r:e} relative");
    for ((name, a), (_, b)) in our_grads.iter().zip(&their_grads) {
        let r = relative(a, b);
        assert!(r <= 1e-4, "{what} {name} gradient: {r:e} relative");
    }
}

#[test]
fn extension_matches_burn_conv2d_forward_and_gradients() {
    let device = Device::flex().autodiff();
    assert!(
        super::on_flex(&device),
        "the extension path is the one tested"
    );
    for [b, c, h, w] in [[6, 16, 16, 16], [2, 96, 14, 12], [3, 8, 2, 2]] {
        let conv = Conv2dConfig::new([c, c], [7, 7])
            .with_groups(c)
            .with_padding(PaddingConfig2d::Explicit(3, 3, 3, 3))
            .init(&device);
        let x = Tensor::<4>::random([b, c, h, w], Distribution::Uniform(-1.0, 1.0), &device);
        // A loss that weighs each output differently, so that every gradient entry matters.
        let weights = Tensor::<4>::random([b, c, h, w], Distribution::Uniform(-1.0, 1.0), &device);
        assert_same_as_burn(
            &format!("depthwise {:?}", [b, c, h, w]),
            x,
            weights,
            |x| depthwise_forward(&conv, x),
            |x| conv.forward(x),
            |g| {
                let bias = conv.bias.as_ref().unwrap();
                vec![
                    ("weight", flat(conv.weight.grad(g).unwrap())),
                    ("bias", flat(bias.grad(g).unwrap())),
                ]
            },
        );
    }
}

#[test]
fn layer_norm_extension_matches_burn_layer_norm_forward_and_gradients() {
    let device = Device::flex().autodiff();
    assert!(
        super::on_flex(&device),
        "the extension path is the one tested"
    );
    let eps = 1e-6;
    for [b, c, h, w] in [[6, 16, 16, 16], [2, 96, 7, 5], [4, 128, 1, 1]] {
        let mut norm = LayerNormConfig::new(c).with_epsilon(eps).init(&device);
        // Parameters away from their ones / zeros start, so that their gradients are tested.
        norm.gamma = Param::from_tensor(Tensor::random(
            [c],
            Distribution::Uniform(0.5, 1.5),
            &device,
        ));
        norm.beta = Some(Param::from_tensor(Tensor::random(
            [c],
            Distribution::Uniform(-0.5, 0.5),
            &device,
        )));
        let x = Tensor::<4>::random([b, c, h, w], Distribution::Uniform(-2.0, 3.0), &device);
        let weights = Tensor::<4>::random([b, h, w, c], Distribution::Uniform(-1.0, 1.0), &device);
        // Channels last through a permutation, as ConvNeXt's LayerNorm2d: a strided input.
        let last = |x: Tensor<4>| x.permute([0, 2, 3, 1]);
        assert_same_as_burn(
            &format!("layer norm {:?}", [b, c, h, w]),
            x,
            weights,
            |x| layer_norm_forward(&norm, eps, last(x)),
            |x| norm.forward(last(x)),
            |g| {
                let beta = norm.beta.as_ref().unwrap();
                vec![
                    ("gamma", flat(norm.gamma.grad(g).unwrap())),
                    ("beta", flat(beta.grad(g).unwrap())),
                ]
            },
        );
    }
}

#[test]
fn channel_mlp_extension_matches_burn_linears_forward_and_gradients() {
    let device = Device::flex().autodiff();
    assert!(
        super::on_flex(&device),
        "the extension path is the one tested"
    );
    // CPU-scale stage 0 (more rows than a block), a full-size stage-3 width, a ragged one.
    for [b, h, w, c] in [[8, 16, 16, 16], [2, 7, 5, 96], [3, 2, 3, 5]] {
        let uniform = |len: usize, scale: f64| {
            Tensor::<1>::random([len], Distribution::Uniform(-scale, scale), &device)
        };
        let mut pw1 = LinearConfig::new(c, 4 * c).init(&device);
        let mut pw2 = LinearConfig::new(4 * c, c).init(&device);
        // Biases and a layer scale away from their zero / 1e-6 start, so that all gradients count.
        pw1.bias = Some(Param::from_tensor(uniform(4 * c, 0.5)));
        pw2.bias = Some(Param::from_tensor(uniform(c, 0.5)));
        let scale = Param::from_tensor(uniform(c, 1.0).reshape([c, 1, 1]));
        let x = Tensor::<4>::random([b, h, w, c], Distribution::Uniform(-2.0, 2.0), &device);
        let weights = Tensor::<4>::random([b, h, w, c], Distribution::Uniform(-1.0, 1.0), &device);
        assert_same_as_burn(
            &format!("channel MLP {:?}", [b, h, w, c]),
            x,
            weights,
            |x| channel_mlp_forward(&pw1, &pw2, scale.val(), x),
            |x| pw2.forward(gelu(pw1.forward(x))) * scale.val().reshape([1, 1, 1, c]),
            |g| {
                let grad = |p: &Param<Tensor<1>>| flat(p.grad(g).unwrap());
                vec![
                    ("W1", flat(pw1.weight.grad(g).unwrap())),
                    ("b1", grad(pw1.bias.as_ref().unwrap())),
                    ("W2", flat(pw2.weight.grad(g).unwrap())),
                    ("b2", grad(pw2.bias.as_ref().unwrap())),
                    ("layer scale", flat(scale.grad(g).unwrap())),
                ]
            },
        );
    }
}

#[test]
fn other_convolutions_take_burns_path() {
    // Stride 2 and a dense convolution are not the extension's: the result is Conv2d's own.
    let device = Device::flex();
    let x = Tensor::<4>::random([1, 4, 9, 9], Distribution::Default, &device);
    for conv in [
        Conv2dConfig::new([4, 4], [3, 3])
            .with_groups(4)
            .with_stride([2, 2])
            .init(&device),
        Conv2dConfig::new([4, 4], [3, 3]).init(&device),
    ] {
        let want = flat(conv.forward(x.clone()));
        assert_eq!(flat(depthwise_forward(&conv, x.clone())), want);
    }
}
