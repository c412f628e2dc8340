//! Data parallelism: a batch's shapes split across burn devices.
//!
//! The loss of a batch (docs/training.md, "The model") is a mean over its rows, a mean over its shapes and a
//! term of the decoder alone. With the shapes split into parts `P_d`, one per device,
//!
//! ```text
//! L = Σ_d (|rows_d| / |rows|) L1_d  +  λ Σ_d (|P_d| / |P|) ‖z‖²_d  +  Lip(θ),
//! ```
//!
//! so each device computes its part's terms with those weights (the Lipschitz term on
//! the first only), and the batch's gradient is the sum of the parts' gradients.
//!
//! Each device gets a fork of the decoder and its part's codes, and runs forward and
//! backward in a thread of its own. The lead device (the first) sums the decoder's
//! gradients and places each part's code gradients in the table's rows; the optimisers
//! step there, so the decoder, the latent table and the optimiser states live on the
//! lead device alone and a checkpoint is the same for every device count.
//!
//! burn 0.22 also has collective operations (`burn::tensor::distributed::all_reduce`),
//! but its backends implement them for CUDA only (NCCL). Tried here, on lavapipe it
//! panics with "Can't use `all_reduce` on wgpu<wgsl>, which has no transport between
//! its devices", and on flex with "Distributed operations are not supported for device
//! Flex(Cpu)". Gathering the gradients on the lead device works on every backend, at
//! one transfer of the decoder's gradients per device and step.

use crate::loss::{Batch, BatchGradients, LossTerms, LossWeights, clamped_l1, scalar};
use burn::module::{Module, Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Int, Tensor, TensorData};
use idrag_model::{Decoder, Latents};
use std::ops::Range;

/// The parts of `shapes` shapes over `devices` devices: contiguous, sizes differing by
/// at most one, the first the largest (a device gets none when there are fewer shapes).
pub(crate) fn split(shapes: usize, devices: usize) -> Vec<Range<usize>> {
    let devices = devices.max(1);
    let (base, extra) = (shapes / devices, shapes % devices);
    (0..devices)
        .map(|d| {
            let start = d * base + d.min(extra);
            start..start + base + usize::from(d < extra)
        })
        .collect()
}

/// One device's share of a batch and what it sends back.
struct Part<'a> {
    decoder: Decoder,
    /// `[shapes, latent]` row-major, the part's codes in batch order.
    codes: Vec<f32>,
    shapes: usize,
    samples: usize,
    points: &'a [f32],
    sdf: &'a [f32],
    /// `|rows_d| / |rows|` and `|P_d| / |P|`.
    row_share: f64,
    shape_share: f64,
    /// Whether this part carries the decoder's Lipschitz term.
    lipschitz: bool,
    device: Device,
}

/// A part's loss terms and gradients, its codes' as `[shapes, latent]` row-major.
struct PartGradients {
    terms: LossTerms,
    decoder: GradientsParams,
    codes: Vec<f32>,
}

fn part_gradients(p: Part, loss: LossWeights) -> PartGradients {
    let rows = p.sdf.len();
    let dim = p.points.len() / rows.max(1);
    let latent = p.codes.len() / p.shapes.max(1);
    let table = Latents::from_values(p.codes, p.shapes, latent, &p.device);
    let ids: Vec<i64> = (0..p.shapes as i64)
        .flat_map(|s| std::iter::repeat_n(s, p.samples))
        .collect();
    let ids = Tensor::<1, Int>::from_data(TensorData::new(ids, [rows]), &p.device);
    let points = Tensor::<2>::from_data(TensorData::new(p.points.to_vec(), [rows, dim]), &p.device);
    let sdf = Tensor::<2>::from_data(TensorData::new(p.sdf.to_vec(), [rows, 1]), &p.device);

    let pred = p.decoder.forward(table.select(ids), points);
    let l1 = clamped_l1(pred, sdf, loss.clamp) * p.row_share;
    let reg = table.codes.val().powi_scalar(2).sum_dim(1).mean() * (loss.code_reg * p.shape_share);
    let mut total = l1.clone() + reg.clone();
    let mut lipschitz = 0.0;
    if p.lipschitz {
        let lip = p.decoder.lipschitz_penalty();
        total = total + lip.clone();
        lipschitz = scalar(lip);
    }
    let mut grads = total.backward();
    let decoder = GradientsParams::from_module(&mut grads, &p.decoder);
    let mut code_grads = GradientsParams::from_module(&mut grads, &table);
    let codes = code_grads
        .remove::<2>(table.codes.id)
        .map(idrag_model::values)
        .unwrap_or_else(|| vec![0.0; p.shapes * latent]);
    PartGradients {
        terms: LossTerms {
            l1: scalar(l1),
            code_reg: scalar(reg),
            lipschitz,
        },
        decoder,
        codes,
    }
}

/// The loss terms of a batch and their gradients by burn's autodiff, with the batch's
/// shapes split across `devices` (the first leads: the decoder and the latents live
/// there, and the gradients are returned there). One device is the plain step.
pub fn batch_gradients(
    decoder: &Decoder,
    latents: &Latents,
    batch: Batch,
    loss: LossWeights,
    devices: &[Device],
) -> BatchGradients {
    let lead = &devices[0];
    let rows = batch.sdf.len();
    let dim = batch.points.len() / rows.max(1);
    let all_codes = latents.rows();
    let latent = latents.codes.val().dims()[1];
    let n = batch.shapes.len();
    let parts: Vec<Part> = split(n, devices.len())
        .into_iter()
        .zip(devices)
        .filter(|(r, _)| !r.is_empty())
        .enumerate()
        .map(|(k, (r, device))| {
            let (first, last) = (r.start * batch.samples, r.end * batch.samples);
            Part {
                decoder: if k == 0 && device == lead {
                    decoder.clone()
                } else {
                    decoder.clone().fork(device)
                },
                codes: batch.shapes[r.clone()]
                    .iter()
                    .flat_map(|&s| all_codes[s].iter().copied())
                    .collect(),
                shapes: r.len(),
                samples: batch.samples,
                points: &batch.points[first * dim..last * dim],
                sdf: &batch.sdf[first..last],
                row_share: (last - first) as f64 / rows as f64,
                shape_share: r.len() as f64 / n as f64,
                lipschitz: k == 0,
                device: device.clone(),
            }
        })
        .collect();
    let results: Vec<PartGradients> = if parts.len() == 1 {
        parts.into_iter().map(|p| part_gradients(p, loss)).collect()
    } else {
        std::thread::scope(|s| {
            let running: Vec<_> = parts
                .into_iter()
                .map(|p| s.spawn(move || part_gradients(p, loss)))
                .collect();
            running
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
                .collect()
        })
    };

    let mut terms = LossTerms::default();
    let mut gw = GradientsParams::new();
    let mut table = vec![0.0f32; latents.len() * latent];
    let mut row = 0;
    for part in results {
        terms.l1 += part.terms.l1;
        terms.code_reg += part.terms.code_reg;
        terms.lipschitz += part.terms.lipschitz;
        let mut g = part.decoder;
        for layer in &decoder.layers {
            accumulate(&mut gw, &mut g, &layer.weight, lead);
            accumulate(&mut gw, &mut g, &layer.bias, lead);
            accumulate(&mut gw, &mut g, &layer.bound, lead);
        }
        for code in part.codes.chunks(latent) {
            let s = batch.shapes[row];
            for (t, v) in table[s * latent..(s + 1) * latent].iter_mut().zip(code) {
                *t += v;
            }
            row += 1;
        }
    }
    let mut gz = GradientsParams::new();
    let inner = lead.clone().inner();
    gz.register(
        latents.codes.id,
        Tensor::<2>::from_data(TensorData::new(table, [latents.len(), latent]), &inner),
    );
    BatchGradients {
        terms,
        decoder: gw,
        codes: gz,
    }
}

/// [`batch_gradients`] on one device: burn's autodiff, the reference engine
/// ([`crate::FusedStep`] computes the same by hand).
pub fn burn_gradients(
    decoder: &Decoder,
    latents: &Latents,
    batch: Batch,
    loss: LossWeights,
    device: &Device,
) -> BatchGradients {
    batch_gradients(decoder, latents, batch, loss, std::slice::from_ref(device))
}

/// Adds a part's gradient of `param` (moved to the lead device) into `sum`.
fn accumulate<const D: usize>(
    sum: &mut GradientsParams,
    part: &mut GradientsParams,
    param: &Param<Tensor<D>>,
    lead: &Device,
) {
    let id: ParamId = param.id;
    let Some(g) = part.remove::<D>(id) else {
        return;
    };
    let g = g.to_device(&lead.clone().inner());
    let g = match sum.remove::<D>(id) {
        Some(before) => before + g,
        None => g,
    };
    sum.register(id, g);
}

#[cfg(test)]
mod tests {
    use super::*;
    use idrag_model::DecoderConfig;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    fn grads_of<const D: usize>(g: &GradientsParams, p: &Param<Tensor<D>>) -> Vec<f32> {
        idrag_model::values(g.get::<D>(p.id).expect("a gradient for every parameter"))
    }

    /// The batch's gradient is the same whether one device computes it or its shapes
    /// are split over two or four (four devices for three shapes leaves one idle), to
    /// float rounding: the split only reorders sums.
    #[test]
    fn a_split_batch_has_the_whole_batchs_gradient() {
        let device = Device::flex().autodiff();
        let config = DecoderConfig::new(3)
            .with_hidden(24)
            .with_layers(3)
            .with_latent(6);
        let decoder = config.init(&device, 7);
        let latents = Latents::new(5, 6, 0.1, &device, 3);
        let (shapes, samples) = (vec![4, 0, 2], 40);
        let mut rng = StdRng::seed_from_u64(1);
        let points: Vec<f32> = (0..shapes.len() * samples * 3)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let sdf: Vec<f32> = (0..shapes.len() * samples)
            .map(|_| rng.random_range(-0.2..0.2))
            .collect();
        let batch = Batch {
            shapes: &shapes,
            samples,
            points: &points,
            sdf: &sdf,
        };
        let loss = LossWeights {
            clamp: 0.1,
            code_reg: 1e-2,
        };
        let run =
            |n: usize| batch_gradients(&decoder, &latents, batch, loss, &vec![device.clone(); n]);
        let BatchGradients {
            terms,
            decoder: gw,
            codes: gz,
        } = run(1);
        assert!(terms.l1 > 0.0 && terms.code_reg > 0.0 && terms.lipschitz != 0.0);
        for n in [2, 4] {
            let BatchGradients {
                terms: t,
                decoder: w,
                codes: z,
            } = run(n);
            for (a, b) in [
                (t.l1, terms.l1),
                (t.code_reg, terms.code_reg),
                (t.lipschitz, terms.lipschitz),
            ] {
                assert!(
                    (a - b).abs() <= 1e-6 * b.abs(),
                    "{n} devices: {a} against {b}"
                );
            }
            let close = |a: Vec<f32>, b: Vec<f32>, what: &str| {
                let scale = b.iter().fold(0f32, |m, v| m.max(v.abs()));
                assert!(scale > 0.0, "{what}: a zero gradient tests nothing");
                for (x, y) in a.iter().zip(&b) {
                    assert!(
                        (x - y).abs() <= 1e-5 * scale,
                        "{n} devices, {what}: {x} against {y}"
                    );
                }
            };
            for (k, l) in decoder.layers.iter().enumerate() {
                let weight = &l.weight;
                close(
                    grads_of(&w, weight),
                    grads_of(&gw, weight),
                    &format!("W{k}"),
                );
                for (p, what) in [(&l.bias, "b"), (&l.bound, "c")] {
                    close(grads_of(&w, p), grads_of(&gw, p), &format!("{what}{k}"));
                }
            }
            let codes = &latents.codes;
            close(grads_of(&z, codes), grads_of(&gz, codes), "codes");
        }
        // Shapes outside the batch get no code gradient.
        let codes = grads_of(&gz, &latents.codes);
        for s in [1, 3] {
            assert!(codes[s * 6..(s + 1) * 6].iter().all(|&v| v == 0.0));
        }
    }

    #[test]
    fn parts_are_contiguous_and_cover_the_batch() {
        assert_eq!(split(5, 2), vec![0..3, 3..5]);
        assert_eq!(split(3, 4), vec![0..1, 1..2, 2..3, 3..3]);
        assert_eq!(split(4, 1), vec![0..4]);
    }
}
