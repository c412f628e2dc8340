//! The training loop.

use crate::log::write_log;
use crate::parallel::{LossWeights, batch_gradients};
use crate::{
    Batch, Dataset, Engine, EpochRecord, FusedStep, LossTerms, TrainConfig, TrainError, io,
    read_log,
};
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use idrag_model::{Checkpoint, CheckpointState, Decoder, Latents, ModelError};
use rand::{SeedableRng, rngs::StdRng, seq::SliceRandom};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What the loop reports as it goes (for progress bars).
#[derive(Clone, Debug)]
pub enum TrainEvent {
    Start {
        first_epoch: usize,
        epochs: usize,
        steps_per_epoch: usize,
        shapes: usize,
        params: usize,
    },
    Step {
        epoch: usize,
        step: usize,
        loss: f64,
        samples_per_second: f64,
    },
    Epoch(EpochRecord),
    Checkpoint {
        epoch: usize,
        dir: PathBuf,
    },
}

/// The end state of a run.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    pub last: EpochRecord,
    pub epochs: usize,
    pub seconds: f64,
    pub checkpoint: PathBuf,
}

/// An RNG per epoch, so a resumed run draws the same batches as an uninterrupted one.
fn epoch_rng(seed: u64, epoch: usize) -> StdRng {
    StdRng::seed_from_u64(seed ^ (epoch as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// The Adam of training and reconstruction (docs/training.md, "The model").
pub fn adam() -> ModuleOptimizer {
    // Optax/PyTorch ε (burn's default is 1e-5).
    AdamConfig::new().with_epsilon(1e-8).init()
}

/// Trains a decoder on `data` into `run` (see the crate docs for the loop).
///
/// With `resume`, continues from `run`'s newest checkpoint, with the config saved
/// there (only `epochs` may change); the result is the same as an uninterrupted run.
/// `devices` are autodiff devices: the first holds the decoder and the latents, and
/// with more than one the burn engine splits each batch's shapes across them
/// ([`batch_gradients`]); the checkpoint is the same whatever their number.
pub fn train(
    data: &Path,
    run: &Path,
    config: &TrainConfig,
    resume: bool,
    devices: &[Device],
    on_event: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary, TrainError> {
    let Some(device) = devices.first() else {
        return Err(TrainError::Config(
            "training needs at least one device".into(),
        ));
    };
    let dataset = Dataset::load(data)?;
    let config_path = run.join("config.json");
    let mut config = config.clone();
    if resume {
        let saved: TrainConfig =
            serde_json::from_str(&idrag_files::read_text(&config_path).map_err(io(&config_path))?)
                .map_err(|e| TrainError::Input {
                    path: config_path.clone(),
                    message: e.to_string(),
                })?;
        config = TrainConfig {
            epochs: config.epochs,
            ..saved
        };
    } else if Checkpoint::latest_dir(run).ok().flatten().is_some() {
        return Err(TrainError::Input {
            path: run.into(),
            message:
                "already holds a checkpoint: resume it (`resume`), or choose another run directory"
                    .into(),
        });
    }
    config.validate()?;
    if devices.len() > 1 && config.engine == Engine::Fused {
        return Err(TrainError::Config(format!(
            "the fused engine computes on this CPU alone; training on {} devices needs the burn engine",
            devices.len()
        )));
    }
    if config.decoder.dim != dataset.dim {
        return Err(TrainError::Input {
            path: data.join("manifest.json"),
            message: format!(
                "is a {}D dataset; the decoder config is {}D",
                dataset.dim, config.decoder.dim
            ),
        });
    }
    std::fs::create_dir_all(run).map_err(io(run))?;
    let _lock = RunLock::take(run)?;
    if resume {
        let done = Checkpoint::latest_dir(run)?.map(|(e, _)| e).unwrap_or(0);
        if config.epochs < done {
            return Err(TrainError::Input {
                path: run.into(),
                message: format!(
                    "has trained {done} epochs; `epochs` = {} would end before it starts (give at least {done})",
                    config.epochs
                ),
            });
        }
    }
    // The run's own files are written as new files: a link planted at one of them is
    // replaced, never written through (it could name the user's config).
    let text = serde_json::to_string_pretty(&config).expect("config serialises");
    idrag_files::write_new(&config_path, text.as_bytes()).map_err(io(&config_path))?;
    let manifest_copy =
        serde_json::to_string_pretty(&dataset.manifest).expect("manifest serialises");
    let manifest_path = run.join("manifest.json");
    idrag_files::write_new(&manifest_path, manifest_copy.as_bytes()).map_err(io(&manifest_path))?;

    let names = dataset.names();
    let n = dataset.len();
    let dim = dataset.dim;
    let (mut decoder, mut latents, mut opt_w, mut opt_z, first_epoch, mut log) = if resume {
        let ck = Checkpoint::load(run, device)?;
        if ck.state.names != names {
            return Err(TrainError::Input {
                path: data.into(),
                message: format!(
                    "holds other shapes than the run `{}` was trained on",
                    run.display()
                ),
            });
        }
        let load_opt = |name: &str| -> Result<ModuleOptimizer, TrainError> {
            let p = ck.dir.join(name);
            adam().load(&p).map_err(|e| {
                ModelError::File {
                    path: p,
                    message: format!("optimiser state: {e}"),
                }
                .into()
            })
        };
        let (ow, oz) = (
            load_opt("optim-weights.bpk")?,
            load_opt("optim-latents.bpk")?,
        );
        let mut log = read_log(&run.join("train_log.csv"))?;
        log.retain(|r| r.epoch <= ck.state.epoch);
        (ck.decoder, ck.latents, ow, oz, ck.state.epoch, log)
    } else {
        let decoder = config.decoder.init(device, config.seed);
        let latents = Latents::new(
            n,
            config.decoder.latent,
            config.latent_sigma,
            device,
            config.seed ^ 0xC0DE,
        );
        (decoder, latents, adam(), adam(), 0, Vec::new())
    };
    let mut fused = (config.engine == Engine::Fused).then(|| FusedStep::new(&config.decoder));
    let steps_per_epoch = n.div_ceil(config.shapes_per_batch);
    on_event(TrainEvent::Start {
        first_epoch,
        epochs: config.epochs,
        steps_per_epoch,
        shapes: n,
        params: decoder.num_params(),
    });
    let started = Instant::now();
    let mut last_dir = Checkpoint::latest_dir(run)?
        .map(|(_, d)| d)
        .unwrap_or_default();
    // The newest checkpoint on disk: a resumed run starts from one.
    let mut last_good = (first_epoch > 0).then_some(first_epoch);
    let delta = config.clamp;
    let loss = LossWeights {
        clamp: delta,
        code_reg: config.code_reg,
    };
    for epoch in first_epoch..config.epochs {
        let t0 = Instant::now();
        let (lr_w, lr_z) = config.learning_rates(epoch);
        let mut rng = epoch_rng(config.seed, epoch);
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(&mut rng);
        let (mut sum, mut sum_l1, mut sum_reg, mut sum_lip, mut samples) =
            (0.0, 0.0, 0.0, 0.0, 0usize);
        for (step, shapes) in order.chunks(config.shapes_per_batch).enumerate() {
            let (points, sdf) =
                draw_batch(&dataset, shapes, config.samples_per_shape, dim, &mut rng);
            let batch = Batch {
                shapes,
                samples: config.samples_per_shape,
                points: &points,
                sdf: &sdf,
            };
            let (terms, gw, gz) = match &mut fused {
                Some(fused) => {
                    fused.gradients(&decoder, &latents, batch, delta, config.code_reg, device)
                }
                None => batch_gradients(&decoder, &latents, batch, loss, devices),
            };
            let value = terms.total();
            if !value.is_finite() {
                return Err(TrainError::NonFinite {
                    epoch,
                    value,
                    kept: last_good,
                });
            }
            decoder = opt_w.step(lr_w, decoder, gw);
            latents = opt_z.step(lr_z, latents, gz);
            let rows = sdf.len();

            sum += value;
            sum_l1 += terms.l1;
            sum_reg += terms.code_reg;
            sum_lip += terms.lipschitz;
            samples += rows;
            on_event(TrainEvent::Step {
                epoch,
                step,
                loss: value,
                samples_per_second: samples as f64 / t0.elapsed().as_secs_f64(),
            });
        }
        let steps = steps_per_epoch as f64;
        let seconds = t0.elapsed().as_secs_f64();
        let record = EpochRecord {
            epoch: epoch + 1,
            loss: sum / steps,
            l1: sum_l1 / steps,
            code_reg: sum_reg / steps,
            lipschitz: sum_lip / steps,
            lr_weights: lr_w,
            lr_latents: lr_z,
            seconds,
            samples_per_second: samples as f64 / seconds,
            lipschitz_bound: decoder.valid().lipschitz_bound(),
        };
        log.push(record.clone());
        on_event(TrainEvent::Epoch(record));
        let done = epoch + 1;
        if done.is_multiple_of(config.checkpoint_every) || done == config.epochs {
            // A checkpoint of diverged weights would be "good" only by its finite
            // (clamped) loss: refuse it, keeping the one before.
            let largest = largest_parameter(&decoder, &latents);
            if largest.is_nan() || largest > MAX_PARAMETER {
                return Err(TrainError::Diverged {
                    epoch: done,
                    detail: format!(
                        "a weight or code reached {largest:e} (trained ones stay below {MAX_PARAMETER:e})"
                    ),
                    kept: last_good,
                });
            }
            let state = CheckpointState {
                epoch: done,
                names: names.clone(),
                extra: serde_json::json!({}),
                ..Default::default()
            };
            last_dir = Checkpoint::save(run, &decoder, &latents, &state, &mut |dir| {
                let save = |o: &ModuleOptimizer, name: &str| {
                    let p = dir.join(name);
                    o.save(&p).map_err(|e| ModelError::File {
                        path: p,
                        message: e.to_string(),
                    })
                };
                save(&opt_w, "optim-weights.bpk")?;
                save(&opt_z, "optim-latents.bpk")
            })?;
            write_log(&run.join("train_log.csv"), &log)?;
            last_good = Some(done);
            on_event(TrainEvent::Checkpoint {
                epoch: done,
                dir: last_dir.clone(),
            });
        }
    }
    let last = log.last().cloned().ok_or_else(|| {
        TrainError::Config(format!(
            "nothing to do: the run is already at epoch {first_epoch} of {}",
            config.epochs
        ))
    })?;
    Ok(TrainSummary {
        last,
        epochs: config.epochs,
        seconds: started.elapsed().as_secs_f64(),
        checkpoint: last_dir,
    })
}

/// The largest magnitude a checkpointed weight, bias, bound or code may have. SIREN
/// weights are O(1) (ω₀ is applied separately) and codes O(σ); 10⁴ is far past any
/// trained value and far below where a diverging step sends them (10⁹ at a learning
/// rate of 10⁹).
const MAX_PARAMETER: f64 = 1e4;

/// `max |θ|` over the decoder's parameters and the codes (NaN if any is NaN).
fn largest_parameter(decoder: &Decoder, latents: &Latents) -> f64 {
    let max_abs = |t: Tensor<1>| scalar(t.abs().max());
    let mut m = max_abs(latents.codes.val().flatten(0, 1));
    for l in &decoder.layers {
        for v in [
            max_abs(l.weight.val().flatten(0, 1)),
            max_abs(l.bias.val()),
            max_abs(l.bound.val()),
        ] {
            m = if v.is_nan() || m.is_nan() {
                f64::NAN
            } else {
                m.max(v)
            };
        }
    }
    m
}

/// A run directory's lock (`RUN/train.lock`, holding the trainer's process id), so
/// that two trainers never write one run. A lock whose process is gone (killed) is
/// taken over.
struct RunLock(PathBuf);

impl RunLock {
    fn take(run: &Path) -> Result<RunLock, TrainError> {
        let path = run.join("train.lock");
        for _ in 0..2 {
            let created = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path);
            match created {
                Ok(mut f) => {
                    use std::io::Write;
                    write!(f, "{}", std::process::id()).map_err(io(&path))?;
                    return Ok(RunLock(path));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|t| t.trim().parse::<u32>().ok());
                    match holder {
                        Some(pid) if idrag_files::process_alive(pid) => {
                            return Err(TrainError::Input {
                                path: run.into(),
                                message: format!(
                                    "is being trained by process {pid} (lock file `{}`); wait for it to end, or choose another run directory",
                                    path.display()
                                ),
                            });
                        }
                        // Stale (or half-written by a trainer killed at once).
                        _ => {
                            let _ = std::fs::remove_file(&path);
                        }
                    }
                }
                Err(e) => return Err(io(&path)(e)),
            }
        }
        Err(TrainError::Input {
            path: run.into(),
            message: "another trainer took its lock file at the same moment".into(),
        })
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// `mean |clamp(f, ±δ) − clamp(s, ±δ)|` (docs/training.md, "The model"), with a straight-through clamp
/// of the prediction: the value is exactly the clamped loss, but a prediction beyond
/// ±δ on the wrong side of its target still gets a gradient. With a plain clamp such
/// predictions get none, and a 3D decoder that overshoots early (all outside) never
/// recovers (seen here on the tables: L1 stuck at 0.114).
pub fn clamped_l1(pred: Tensor<2>, sdf: Tensor<2>, delta: f64) -> Tensor<1> {
    let p = pred.clone().detach();
    // Beyond ±δ on the wrong side of the (clamped) target: let the gradient through.
    let above = p.clone().greater_elem(delta).float() * sdf.clone().lower_elem(delta).float();
    let below = p.lower_elem(-delta).float() * sdf.clone().greater_elem(-delta).float();
    let clamped =
        pred.clone().clamp(-delta, delta) + (pred.clone() - pred.detach()) * (above + below);
    (clamped - sdf.clamp(-delta, delta)).abs().mean()
}

pub(crate) fn scalar(t: Tensor<1>) -> f64 {
    t.into_data()
        .convert::<f64>()
        .try_to_vec::<f64>()
        .ok()
        .and_then(|v| v.first().copied())
        .unwrap_or(f64::NAN)
}

/// The loss terms of a batch and their gradients by burn's autodiff on one device (the
/// reference engine; [`FusedStep`] computes the same by hand).
pub fn burn_gradients(
    decoder: &Decoder,
    latents: &Latents,
    batch: Batch,
    delta: f64,
    code_reg: f64,
    device: &Device,
) -> (LossTerms, GradientsParams, GradientsParams) {
    let loss = LossWeights {
        clamp: delta,
        code_reg,
    };
    batch_gradients(decoder, latents, batch, loss, std::slice::from_ref(device))
}

/// `samples` rows per shape of `shapes`: half from `pos`, half from `neg`, with
/// replacement (all from one side if the other is empty).
fn draw_batch(
    dataset: &Dataset,
    shapes: &[usize],
    samples: usize,
    dim: usize,
    rng: &mut StdRng,
) -> (Vec<f32>, Vec<f32>) {
    let mut points = Vec::with_capacity(shapes.len() * samples * dim);
    let mut sdf = Vec::with_capacity(shapes.len() * samples);
    for &s in shapes {
        dataset.shapes[s].draw(samples, dim, rng, &mut points, &mut sdf);
    }
    (points, sdf)
}

/// The decoder of a run on a plain (inference) device.
pub fn load_for_inference(run: &Path, device: &Device) -> Result<(Decoder, Latents), TrainError> {
    let ck = Checkpoint::load(run, device)?;
    Ok((ck.decoder, ck.latents))
}

#[cfg(test)]
mod tests {
    use super::*;
    use idrag_dataset::{Array, Manifest, ShapeEntry, write_npz};
    use idrag_model::DecoderConfig;
    use std::collections::BTreeMap;

    /// Two circles (radii 0.3 and 0.6) as a tiny 2D dataset with exact distances.
    pub(crate) fn circles(dir: &Path) {
        std::fs::create_dir_all(dir).unwrap();
        let mut m = Manifest::new(2, 400, 0, "test");
        for (k, r) in [0.3f32, 0.6].iter().enumerate() {
            let (mut pos, mut neg) = (Vec::new(), Vec::new());
            for i in 0..400 {
                let a = i as f32 * 2.399;
                let rad = (i as f32 / 400.0) * 1.2;
                let (x, y) = (rad * a.cos(), rad * a.sin());
                let d = (x * x + y * y).sqrt() - r;
                let row = [x, y, d];
                if d >= 0.0 {
                    pos.extend(row)
                } else {
                    neg.extend(row)
                }
            }
            let name = format!("circle{k}");
            let (np, nn) = (pos.len() / 3, neg.len() / 3);
            write_npz(
                &dir.join(format!("{name}.npz")),
                &[
                    ("pos", &Array::new(vec![np, 3], pos)),
                    ("neg", &Array::new(vec![nn, 3], neg)),
                ],
            )
            .unwrap();
            m.shapes.push(ShapeEntry {
                crc32: None,
                name: name.clone(),
                family: "circle".into(),
                params: BTreeMap::new(),
                source: None,
                character: None,
                file: format!("{name}.npz"),
                pos: np,
                neg: nn,
                surface_points: 0,
                uniform: 0,
                normalisation: None,
            });
        }
        m.save(dir).unwrap();
    }

    fn tiny(epochs: usize) -> TrainConfig {
        TrainConfig {
            decoder: DecoderConfig::new(2)
                .with_hidden(16)
                .with_layers(2)
                .with_latent(4),
            epochs,
            shapes_per_batch: 1,
            samples_per_shape: 64,
            checkpoint_every: 2,
            lr_half_every: 3,
            ..TrainConfig::new(2)
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("idrag-train-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_resumed_run_matches_an_uninterrupted_one() {
        let data = tmp("data");
        circles(&data);
        let device = Device::flex().autodiff();
        for engine in [Engine::Fused, Engine::Burn] {
            let cfg = |epochs| TrainConfig {
                engine,
                ..tiny(epochs)
            };
            let (full, part) = (tmp("full"), tmp("part"));
            let a = train(
                &data,
                &full,
                &cfg(4),
                false,
                std::slice::from_ref(&device),
                &mut |_| {},
            )
            .unwrap();
            train(
                &data,
                &part,
                &cfg(2),
                false,
                std::slice::from_ref(&device),
                &mut |_| {},
            )
            .unwrap();
            // A fresh start on a run that has a checkpoint is refused.
            assert!(
                train(
                    &data,
                    &part,
                    &cfg(4),
                    false,
                    std::slice::from_ref(&device),
                    &mut |_| {}
                )
                .is_err()
            );
            let b = train(
                &data,
                &part,
                &cfg(4),
                true,
                std::slice::from_ref(&device),
                &mut |_| {},
            )
            .unwrap();
            assert_eq!(a.last.loss, b.last.loss, "{engine:?}");
            let (ca, cb) = (
                Checkpoint::load(&full, &device).unwrap(),
                Checkpoint::load(&part, &device).unwrap(),
            );
            assert_eq!(ca.latents.rows(), cb.latents.rows());
            assert_eq!(ca.decoder.to_plain(), cb.decoder.to_plain());
            assert_eq!(read_log(&part.join("train_log.csv")).unwrap().len(), 4);
            for d in [full, part] {
                let _ = std::fs::remove_dir_all(d);
            }
        }
        let _ = std::fs::remove_dir_all(data);
    }

    /// A run on two devices trains as a run on one (the split only reorders sums), and
    /// its checkpoints are the same format: a run started on two devices resumes on one
    /// and ends where a one-device run does.
    #[test]
    fn two_devices_train_as_one_and_resume_on_one() {
        let data = tmp("data-dp");
        circles(&data);
        let one = vec![Device::flex().autodiff()];
        let two = vec![Device::flex().autodiff(); 2];
        let cfg = |epochs| TrainConfig {
            engine: Engine::Burn,
            shapes_per_batch: 2,
            ..tiny(epochs)
        };
        let (a, b, c) = (tmp("dp-one"), tmp("dp-two"), tmp("dp-mixed"));
        train(&data, &a, &cfg(4), false, &one, &mut |_| {}).unwrap();
        train(&data, &b, &cfg(4), false, &two, &mut |_| {}).unwrap();
        train(&data, &c, &cfg(2), false, &two, &mut |_| {}).unwrap();
        train(&data, &c, &cfg(4), true, &one, &mut |_| {}).unwrap();
        let log_a = read_log(&a.join("train_log.csv")).unwrap();
        for run in [&b, &c] {
            let log = read_log(&run.join("train_log.csv")).unwrap();
            assert_eq!(log.len(), 4);
            for (x, y) in log.iter().zip(&log_a) {
                assert!(
                    (x.loss - y.loss).abs() <= 1e-5 * y.loss,
                    "{}: epoch {} loss {} against one device's {}",
                    run.display(),
                    x.epoch,
                    x.loss,
                    y.loss
                );
            }
            let (ca, cb) = (
                Checkpoint::load(&a, &one[0]).unwrap(),
                Checkpoint::load(run, &one[0]).unwrap(),
            );
            let (pa, pb) = (ca.decoder.to_plain(), cb.decoder.to_plain());
            for (la, lb) in pa.layers.iter().zip(&pb.layers) {
                for (x, y) in la.w.iter().zip(&lb.w) {
                    assert!((x - y).abs() < 1e-5, "weights {x} against {y}");
                }
            }
            for (ra, rb) in ca.latents.rows().iter().zip(cb.latents.rows()) {
                for (x, y) in ra.iter().zip(&rb) {
                    assert!((x - y).abs() < 1e-5, "codes {x} against {y}");
                }
            }
        }
        // The fused engine computes on this CPU alone.
        let fused = TrainConfig {
            engine: Engine::Fused,
            ..cfg(1)
        };
        let e = train(&data, &tmp("dp-fused"), &fused, false, &two, &mut |_| {}).unwrap_err();
        assert!(e.to_string().contains("burn engine"), "{e}");
        for d in [a, b, c, data] {
            let _ = std::fs::remove_dir_all(d);
        }
    }

    /// Both engines train the same: the fused step is only a faster way to the same
    /// gradients, so over a few epochs the logged losses stay within f32 rounding's drift.
    #[test]
    fn the_fused_and_burn_engines_train_alike() {
        let data = tmp("data5");
        circles(&data);
        let device = Device::flex().autodiff();
        let mut logs = Vec::new();
        for engine in [Engine::Fused, Engine::Burn] {
            let run = tmp(&format!("engine-{engine:?}"));
            let cfg = TrainConfig {
                engine,
                checkpoint_every: 10,
                ..tiny(10)
            };
            train(
                &data,
                &run,
                &cfg,
                false,
                std::slice::from_ref(&device),
                &mut |_| {},
            )
            .unwrap();
            logs.push(read_log(&run.join("train_log.csv")).unwrap());
            let _ = std::fs::remove_dir_all(&run);
        }
        for (f, b) in logs[0].iter().zip(&logs[1]) {
            let rel = (f.loss - b.loss).abs() / b.loss;
            assert!(
                rel < 1e-3,
                "epoch {}: fused {} vs burn {}",
                f.epoch,
                f.loss,
                b.loss
            );
            assert!((f.lipschitz_bound / b.lipschitz_bound - 1.0).abs() < 1e-3);
        }
        assert!(logs[0][9].l1 < logs[0][0].l1);
        let _ = std::fs::remove_dir_all(&data);
    }

    #[test]
    fn training_lowers_the_loss() {
        let data = tmp("data2");
        circles(&data);
        let run = tmp("lower");
        let cfg = TrainConfig {
            epochs: 60,
            checkpoint_every: 60,
            lr_weights: 2e-3,
            lr_latents: 2e-3,
            lr_half_every: 1000,
            ..tiny(60)
        };
        train(
            &data,
            &run,
            &cfg,
            false,
            &[Device::flex().autodiff()],
            &mut |_| {},
        )
        .unwrap();
        let log = read_log(&run.join("train_log.csv")).unwrap();
        assert!(
            log[59].l1 < 0.5 * log[0].l1,
            "{} -> {}",
            log[0].l1,
            log[59].l1
        );
        let _ = std::fs::remove_dir_all(&data);
        let _ = std::fs::remove_dir_all(&run);
    }

    #[test]
    fn a_diverging_run_stops_with_a_clear_error_and_keeps_its_checkpoint() {
        let data = tmp("data4");
        circles(&data);
        let run = tmp("nan");
        let device = Device::flex().autodiff();
        train(
            &data,
            &run,
            &tiny(2),
            false,
            std::slice::from_ref(&device),
            &mut |_| {},
        )
        .unwrap();
        // An absurd learning rate drives the Lipschitz bounds to softplus(c) = 0: log 0 = −∞.
        let wild = TrainConfig {
            epochs: 40,
            ..tiny(40)
        };
        std::fs::write(
            run.join("config.json"),
            serde_json::to_string(&TrainConfig {
                lr_weights: 1e9,
                ..wild.clone()
            })
            .unwrap(),
        )
        .unwrap();
        let e = train(
            &data,
            &run,
            &wild,
            true,
            std::slice::from_ref(&device),
            &mut |_| {},
        )
        .unwrap_err();
        assert!(
            matches!(
                e,
                TrainError::NonFinite { .. } | TrainError::Diverged { .. }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("last good checkpoint"), "{e}");
        let ck = Checkpoint::load(&run, &device).unwrap();
        assert!(ck.state.epoch >= 2);
        // Diverging before the first checkpoint: nothing to resume, and it says so.
        let fresh = tmp("nan-fresh");
        let e = train(
            &data,
            &fresh,
            &TrainConfig {
                lr_weights: 1e9,
                checkpoint_every: 1000,
                ..wild.clone()
            },
            false,
            std::slice::from_ref(&device),
            &mut |_| {},
        )
        .unwrap_err();
        assert!(e.to_string().contains("checkpoint was written yet"), "{e}");
        let _ = std::fs::remove_dir_all(&fresh);
        let _ = std::fs::remove_dir_all(&data);
        let _ = std::fs::remove_dir_all(&run);
    }

    #[test]
    fn bad_inputs_are_named() {
        let device = Device::flex().autodiff();
        let empty = tmp("empty");
        std::fs::create_dir_all(&empty).unwrap();
        let e = train(
            &empty,
            &tmp("x"),
            &tiny(1),
            false,
            std::slice::from_ref(&device),
            &mut |_| {},
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("manifest"), "{e}");
        let data = tmp("data3");
        circles(&data);
        let three = TrainConfig {
            decoder: DecoderConfig::new(3),
            ..tiny(1)
        };
        let e = train(
            &data,
            &tmp("y"),
            &three,
            false,
            std::slice::from_ref(&device),
            &mut |_| {},
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("2D dataset"), "{e}");
        let zero = TrainConfig {
            decoder: DecoderConfig::new(2).with_layers(0),
            ..tiny(1)
        };
        let e = train(
            &data,
            &tmp("z"),
            &zero,
            false,
            std::slice::from_ref(&device),
            &mut |_| {},
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("layers"), "{e}");
        // An npz without `neg`.
        write_npz(
            &data.join("circle1.npz"),
            &[("pos", &Array::new(vec![1, 3], vec![0.0, 0.0, 0.1]))],
        )
        .unwrap();
        let e = train(
            &data,
            &tmp("w"),
            &tiny(1),
            false,
            std::slice::from_ref(&device),
            &mut |_| {},
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("neg") && e.contains("circle1.npz"), "{e}");
        let _ = std::fs::remove_dir_all(&data);
        let _ = std::fs::remove_dir_all(&empty);
    }
}

#[cfg(test)]
mod loss_tests {
    use super::clamped_l1;
    use burn::tensor::{Device, Tensor, TensorData};

    #[test]
    fn the_clamped_loss_has_its_value_and_a_gradient_on_the_wrong_side() {
        let device = Device::flex().autodiff();
        // f = 0.5 beyond δ, target −0.05: loss |0.1 − (−0.05)| = 0.15, and f must be pushed down.
        let f = Tensor::<2>::from_data(TensorData::new(vec![0.5f32, 0.3], [2, 1]), &device)
            .require_grad();
        let s = Tensor::<2>::from_data(TensorData::new(vec![-0.05f32, 0.4], [2, 1]), &device);
        let loss = clamped_l1(f.clone(), s, 0.1);
        let v = idrag_model::values(loss.clone())[0];
        assert!((v - 0.075).abs() < 1e-6, "{v}");
        let g = idrag_model::values(f.grad(&loss.backward()).unwrap());
        assert!(g[0] > 0.0, "{g:?}");
        assert_eq!(g[1], 0.0);
    }
}
