//! A decoder with a fixed code, as a field evaluated in batches.

use burn::tensor::{Device, Tensor, TensorData};
use idrag_model::Decoder;
use idrag_render::Sdf;

/// Rows per forward pass: bounds memory (a 4 × 256 net holds ~5 activations of
/// `BATCH × 256` floats, about 80 MB) while keeping matmuls large.
const BATCH: usize = 16_384;

/// `f(z, x)` at every point (`[f32; 3]`, the first `dim` coordinates used).
pub fn decode_points(
    decoder: &Decoder,
    code: &[f32],
    points: &[[f32; 3]],
    device: &Device,
) -> Vec<f32> {
    let dim = decoder.config.dim;
    let latent = code.len();
    let mut out = Vec::with_capacity(points.len());
    for chunk in points.chunks(BATCH) {
        let n = chunk.len();
        let mut u = Vec::with_capacity(n * (latent + dim));
        for p in chunk {
            u.extend_from_slice(code);
            u.extend_from_slice(&p[..dim]);
        }
        let input = Tensor::<2>::from_data(TensorData::new(u, [n, latent + dim]), device);
        out.extend(idrag_model::values(decoder.forward_input(input)));
    }
    out
}

/// `f(z, ·)` on the regular grid of `res + 1` points per axis over `[-1, 1]^dim`,
/// x fastest (the layout of `idrag_mesh::Grid` and of marching squares).
pub fn decode_grid(decoder: &Decoder, code: &[f32], res: usize, device: &Device) -> Vec<f32> {
    let n = res + 1;
    let h = 2.0 / res as f32;
    let c = |i: usize| -1.0 + h * i as f32;
    let count = if decoder.config.dim == 2 {
        n * n
    } else {
        n * n * n
    };
    let points: Vec<[f32; 3]> = (0..count)
        .map(|i| [c(i % n), c((i / n) % n), c(i / (n * n))])
        .collect();
    decode_points(decoder, code, &points, device)
}

/// A decoder and one code, as an [`Sdf`] for meshing and rendering.
pub struct DecoderField {
    pub decoder: Decoder,
    pub code: Vec<f32>,
    pub device: Device,
}

impl Sdf for DecoderField {
    fn dim(&self) -> u8 {
        self.decoder.config.dim as u8
    }
    fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32]) {
        out.copy_from_slice(&decode_points(
            &self.decoder,
            &self.code,
            points,
            &self.device,
        ));
    }
}
