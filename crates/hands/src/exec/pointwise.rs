//! Elementwise work done in place on an op's output as it is stored: fused activations, PRELU,
//! residual ADD and LOGISTIC, applied chunk by chunk while the chunk is still in cache.

use egopat3d_kernels::activation::prelu;

/// One in-place elementwise transform of a step's output.
pub enum Post {
    /// clamp(x, lo, hi): RELU (0, inf), RELU6 (0, 6), RELU_N1_TO_1 (-1, 1).
    Clamp(f32, f32),
    /// x if x >= 0 else alpha[c] x, alpha broadcast over the last axis.
    Prelu(Vec<f32>),
    /// x + other (a tensor of the same shape, by graph tensor index).
    Add(usize),
    /// PRELU of x + other: a residual ADD and the PRELU after it, in one pass.
    AddPrelu(usize, Vec<f32>),
    /// 1 / (1 + exp(-x)).
    Logistic,
}

/// Appends `post` to `posts`, merging a PRELU into the residual ADD just before it.
pub fn push(posts: &mut Vec<Post>, post: Post) {
    match (posts.last(), post) {
        (Some(Post::Add(t)), Post::Prelu(alpha)) => {
            let t = *t;
            posts.pop();
            posts.push(Post::AddPrelu(t, alpha));
        }
        (_, post) => posts.push(post),
    }
}

/// Floats per chunk the post ops run over together (a multiple of the channel count).
const CHUNK: usize = 2048;

impl Post {
    fn apply<'a>(&self, chunk: &mut [f32], start: usize, other: &dyn Fn(usize) -> &'a [f32]) {
        match self {
            Post::Clamp(lo, hi) => chunk.iter_mut().for_each(|v| *v = v.max(*lo).min(*hi)),
            Post::Prelu(alpha) => {
                for row in chunk.chunks_exact_mut(alpha.len()) {
                    row.iter_mut()
                        .zip(alpha)
                        .for_each(|(v, a)| *v = prelu(*v, *a));
                }
            }
            Post::Add(t) => {
                let other = &other(*t)[start..start + chunk.len()];
                chunk.iter_mut().zip(other).for_each(|(v, o)| *v += o);
            }
            Post::AddPrelu(t, alpha) => {
                let other = &other(*t)[start..start + chunk.len()];
                let rows = chunk.chunks_exact_mut(alpha.len());
                for (row, o) in rows.zip(other.chunks_exact(alpha.len())) {
                    for ((v, o), a) in row.iter_mut().zip(o).zip(alpha) {
                        *v = prelu(*v + o, *a);
                    }
                }
            }
            Post::Logistic => chunk
                .iter_mut()
                .for_each(|v| *v = 1.0 / (1.0 + (-*v).exp())),
        }
    }
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// Applies `posts` in order to `out`, chunk by chunk (chunks aligned to every PRELU's channel
/// count), reading Add operands through `other` (graph tensor index -> its values).
pub fn apply_all<'a>(posts: &[Post], out: &mut [f32], other: &dyn Fn(usize) -> &'a [f32]) {
    if posts.is_empty() {
        return;
    }
    let align = posts.iter().fold(1, |acc, p| match p {
        Post::Prelu(alpha) | Post::AddPrelu(_, alpha) => acc / gcd(acc, alpha.len()) * alpha.len(),
        _ => acc,
    });
    let chunk = align * (CHUNK / align).max(1);
    for (i, part) in out.chunks_mut(chunk).enumerate() {
        for post in posts {
            post.apply(part, i * chunk, other);
        }
    }
}
