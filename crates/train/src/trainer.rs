//! The training loop, top to bottom in [`train`]: open the run directory
//! ([`RunDir`]), start or resume the state ([`TrainState`]), then run epochs
//! ([`TrainState::run_epoch`]) and write checkpoints ([`TrainState::checkpoint`]).

use crate::log::write_log;
use crate::loss::{Batch, BatchGradients, LossWeights};
use crate::parallel::batch_gradients;
use crate::run_dir::RunDir;
use crate::{Dataset, Engine, EpochRecord, FusedStep, TrainConfig, TrainError, read_log};
use burn::module::Module;
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use idrag_model::{Checkpoint, CheckpointState, Decoder, Latents, ModelError};
use rand::{SeedableRng, rngs::StdRng, seq::SliceRandom};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What the loop reports as it goes (for progress bars; as JSON, `{"stage":
/// "epoch", "loss": …}`).
#[derive(Clone, Debug, serde::Serialize)]
#[serde(tag = "stage", rename_all = "snake_case")]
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
    /// The run ended early at [`TrainRun::stop`]'s request; [`TrainSummary::epochs`]
    /// is where it stopped (a checkpoint is there, so `resume` continues it).
    pub stopped: bool,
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

/// What a training run reads, writes and runs on.
#[derive(Clone, Copy)]
pub struct TrainRun<'a> {
    /// The dataset directory.
    pub data: &'a Path,
    /// The run directory (config, manifest, checkpoints, `train_log.csv`).
    pub run: &'a Path,
    pub config: &'a TrainConfig,
    /// Continue from the run's newest checkpoint, with the config saved there (only
    /// `epochs` may change); the result is the same as an uninterrupted run.
    pub resume: bool,
    /// Autodiff devices: the first holds the decoder and the latents, and with more
    /// than one the burn engine splits each batch's shapes across them
    /// ([`batch_gradients`]); the checkpoint is the same whatever their number.
    pub devices: &'a [Device],
    /// Read after every epoch: once set, the run writes a checkpoint of the epoch just
    /// finished and returns ([`TrainSummary::stopped`]). Stopping at an epoch's end
    /// keeps the run exact: resumed, it gives what an uninterrupted run gives.
    pub stop: Option<&'a AtomicBool>,
}

/// Trains a decoder on `r.data` into `r.run` (see the crate docs for the loop),
/// telling `on_event` of each step, epoch and checkpoint.
pub fn train(
    r: &TrainRun<'_>,
    on_event: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary, TrainError> {
    let TrainRun {
        data,
        run,
        config,
        resume,
        devices,
        stop,
    } = *r;
    let Some(device) = devices.first() else {
        return Err(TrainError::Config(
            "training needs at least one device".into(),
        ));
    };
    let dataset = Dataset::load(data)?;
    let (run, config) = RunDir::open(run, data, &dataset, config, resume, devices.len())?;
    let mut state = if resume {
        TrainState::resume(&run, data, &dataset, device)?
    } else {
        TrainState::fresh(&config, dataset.len(), device)
    };
    let mut engine = match config.engine {
        Engine::Fused => GradientEngine::Fused(Box::new(FusedStep::new(&config.decoder)), device),
        Engine::Burn => GradientEngine::Burn(devices),
    };
    let first_epoch = state.epoch;
    on_event(TrainEvent::Start {
        first_epoch,
        epochs: config.epochs,
        steps_per_epoch: dataset.len().div_ceil(config.shapes_per_batch),
        shapes: dataset.len(),
        params: state.decoder.num_params(),
    });
    let started = Instant::now();
    let mut last_dir = Checkpoint::latest_dir(&run.path)?
        .map(|(_, d)| d)
        .unwrap_or_default();
    let mut stopped = false;
    while state.epoch < config.epochs && !stopped {
        let record;
        (state, record) = state.run_epoch(&dataset, &config, &mut engine, on_event)?;
        on_event(TrainEvent::Epoch(record));
        stopped = stop.is_some_and(|s| s.load(Ordering::Relaxed));
        if stopped
            || state.epoch.is_multiple_of(config.checkpoint_every)
            || state.epoch == config.epochs
        {
            last_dir = state.checkpoint(&run, &dataset.names())?;
            on_event(TrainEvent::Checkpoint {
                epoch: state.epoch,
                dir: last_dir.clone(),
            });
        }
    }
    let last = state.log.last().cloned().ok_or_else(|| {
        TrainError::Config(format!(
            "nothing to do: the run is already at epoch {first_epoch} of {}",
            config.epochs
        ))
    })?;
    Ok(TrainSummary {
        last,
        epochs: state.epoch,
        seconds: started.elapsed().as_secs_f64(),
        checkpoint: last_dir,
        stopped,
    })
}

/// Where a batch's gradients come from (the config's [`Engine`]).
enum GradientEngine<'a> {
    /// The hand-written step; its gradients go to the optimisers on this device.
    Fused(Box<FusedStep>, &'a Device),
    /// burn's autodiff, the batch's shapes split across these devices.
    Burn(&'a [Device]),
}

impl GradientEngine<'_> {
    fn gradients(
        &mut self,
        decoder: &Decoder,
        latents: &Latents,
        batch: Batch,
        loss: LossWeights,
    ) -> BatchGradients {
        match self {
            GradientEngine::Fused(step, device) => {
                step.gradients(decoder, latents, batch, loss, device)
            }
            GradientEngine::Burn(devices) => {
                batch_gradients(decoder, latents, batch, loss, devices)
            }
        }
    }
}

/// What a run trains and has trained: the decoder, the latent table, their
/// optimisers, the epochs done and their log.
struct TrainState {
    decoder: Decoder,
    latents: Latents,
    opt_weights: ModuleOptimizer,
    opt_latents: ModuleOptimizer,
    /// Epochs done.
    epoch: usize,
    log: Vec<EpochRecord>,
    /// The newest checkpoint on disk, if any (a resumed run starts from one).
    saved: Option<usize>,
}

impl TrainState {
    /// A new decoder and latent table, from the config's seed.
    fn fresh(config: &TrainConfig, shapes: usize, device: &Device) -> TrainState {
        TrainState {
            decoder: config.decoder.init(device, config.seed),
            latents: Latents::new(
                shapes,
                config.decoder.latent,
                config.latent_sigma,
                device,
                config.seed ^ 0xC0DE,
            ),
            opt_weights: adam(),
            opt_latents: adam(),
            epoch: 0,
            log: Vec::new(),
            saved: None,
        }
    }

    /// The run's newest checkpoint, with its optimiser states and the log up to it.
    fn resume(
        run: &RunDir,
        data: &Path,
        dataset: &Dataset,
        device: &Device,
    ) -> Result<TrainState, TrainError> {
        let ck = Checkpoint::load(&run.path, device)?;
        if ck.state.names != dataset.names() {
            return Err(TrainError::Input {
                path: data.into(),
                message: format!(
                    "holds other shapes than the run `{}` was trained on",
                    run.path.display()
                ),
            });
        }
        let load = |name: &str| -> Result<ModuleOptimizer, TrainError> {
            let p = ck.dir.join(name);
            adam().load(&p).map_err(|e| {
                ModelError::File {
                    path: p,
                    message: format!("optimiser state: {e}"),
                }
                .into()
            })
        };
        let (opt_weights, opt_latents) = (load(OPT_WEIGHTS)?, load(OPT_LATENTS)?);
        let mut log = read_log(&run.log())?;
        log.retain(|r| r.epoch <= ck.state.epoch);
        Ok(TrainState {
            decoder: ck.decoder,
            latents: ck.latents,
            opt_weights,
            opt_latents,
            epoch: ck.state.epoch,
            log,
            saved: Some(ck.state.epoch),
        })
    }

    /// One epoch: the shapes shuffled, then per batch of shapes the samples drawn,
    /// the gradients taken and both optimisers stepped. The state is taken and given
    /// back so that the optimisers own the parameters they step (and may update them
    /// in place).
    fn run_epoch(
        mut self,
        dataset: &Dataset,
        config: &TrainConfig,
        engine: &mut GradientEngine,
        on_event: &mut dyn FnMut(TrainEvent),
    ) -> Result<(TrainState, EpochRecord), TrainError> {
        let (epoch, t0) = (self.epoch, Instant::now());
        let (lr_w, lr_z) = config.learning_rates(epoch);
        let mut rng = epoch_rng(config.seed, epoch);
        let mut order: Vec<usize> = (0..dataset.len()).collect();
        order.shuffle(&mut rng);
        let loss = LossWeights::of(config);
        let mut sums = crate::LossTerms::default();
        let (mut total, mut samples, mut steps) = (0.0, 0usize, 0usize);
        for (step, shapes) in order.chunks(config.shapes_per_batch).enumerate() {
            let (points, sdf) = draw_batch(dataset, shapes, config.samples_per_shape, &mut rng);
            let batch = Batch {
                shapes,
                samples: config.samples_per_shape,
                points: &points,
                sdf: &sdf,
            };
            let g = engine.gradients(&self.decoder, &self.latents, batch, loss);
            let value = g.terms.total();
            if !value.is_finite() {
                return Err(TrainError::NonFinite {
                    epoch,
                    value,
                    kept: self.saved,
                });
            }
            self.decoder = self.opt_weights.step(lr_w, self.decoder, g.decoder);
            self.latents = self.opt_latents.step(lr_z, self.latents, g.codes);
            total += value;
            sums.l1 += g.terms.l1;
            sums.code_reg += g.terms.code_reg;
            sums.lipschitz += g.terms.lipschitz;
            samples += sdf.len();
            steps += 1;
            on_event(TrainEvent::Step {
                epoch,
                step,
                loss: value,
                samples_per_second: samples as f64 / t0.elapsed().as_secs_f64(),
            });
        }
        let steps = steps as f64;
        let seconds = t0.elapsed().as_secs_f64();
        let record = EpochRecord {
            epoch: epoch + 1,
            loss: total / steps,
            l1: sums.l1 / steps,
            code_reg: sums.code_reg / steps,
            lipschitz: sums.lipschitz / steps,
            lr_weights: lr_w,
            lr_latents: lr_z,
            seconds,
            samples_per_second: samples as f64 / seconds,
            lipschitz_bound: self.decoder.valid().lipschitz_bound(),
        };
        self.log.push(record.clone());
        self.epoch += 1;
        Ok((self, record))
    }

    /// Writes a checkpoint of the epochs done (weights, codes, optimiser states) and
    /// the log; refuses diverged weights, keeping the checkpoint before.
    fn checkpoint(&mut self, run: &RunDir, names: &[String]) -> Result<PathBuf, TrainError> {
        // A checkpoint of diverged weights would be "good" only by its finite
        // (clamped) loss.
        let largest = largest_parameter(&self.decoder, &self.latents);
        if largest.is_nan() || largest > MAX_PARAMETER {
            return Err(TrainError::Diverged {
                epoch: self.epoch,
                detail: format!(
                    "a weight or code reached {largest:e} (trained ones stay below {MAX_PARAMETER:e})"
                ),
                kept: self.saved,
            });
        }
        let state = CheckpointState {
            epoch: self.epoch,
            names: names.to_vec(),
            extra: serde_json::json!({}),
            ..Default::default()
        };
        let (ow, oz) = (&self.opt_weights, &self.opt_latents);
        let dir = Checkpoint::save(
            &run.path,
            &self.decoder,
            &self.latents,
            &state,
            &mut |dir| {
                let save = |o: &ModuleOptimizer, name: &str| {
                    let p = dir.join(name);
                    o.save(&p).map_err(|e| ModelError::File {
                        path: p,
                        message: e.to_string(),
                    })
                };
                save(ow, OPT_WEIGHTS)?;
                save(oz, OPT_LATENTS)
            },
        )?;
        write_log(&run.log(), &self.log)?;
        self.saved = Some(self.epoch);
        Ok(dir)
    }
}

/// The optimiser states' files in a checkpoint.
const OPT_WEIGHTS: &str = "optim-weights.bpk";
const OPT_LATENTS: &str = "optim-latents.bpk";

/// The largest magnitude a checkpointed weight, bias, bound or code may have. SIREN
/// weights are O(1) (ω₀ is applied separately) and codes O(σ); 10⁴ is far past any
/// trained value and far below where a diverging step sends them (10⁹ at a learning
/// rate of 10⁹).
const MAX_PARAMETER: f64 = 1e4;

/// `max |θ|` over the decoder's parameters and the codes (NaN if any is NaN).
fn largest_parameter(decoder: &Decoder, latents: &Latents) -> f64 {
    let max_abs = |t: Tensor<1>| crate::loss::scalar(t.abs().max());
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

/// `samples` rows per shape of `shapes`: half from `pos`, half from `neg`, with
/// replacement (all from one side if the other is empty).
fn draw_batch(
    dataset: &Dataset,
    shapes: &[usize],
    samples: usize,
    rng: &mut StdRng,
) -> (Vec<f32>, Vec<f32>) {
    let dim = dataset.dim;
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

    /// [`train`] with no one told of its progress.
    fn quietly(
        data: &Path,
        run: &Path,
        config: &TrainConfig,
        resume: bool,
        devices: &[Device],
    ) -> Result<TrainSummary, TrainError> {
        let r = TrainRun {
            data,
            run,
            config,
            resume,
            devices,
            stop: None,
        };
        train(&r, &mut |_| {})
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
            let a = quietly(&data, &full, &cfg(4), false, &[device.clone()]).unwrap();
            quietly(&data, &part, &cfg(2), false, &[device.clone()]).unwrap();
            // A fresh start on a run that has a checkpoint is refused.
            assert!(quietly(&data, &part, &cfg(4), false, &[device.clone()]).is_err());
            let b = quietly(&data, &part, &cfg(4), true, &[device.clone()]).unwrap();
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

    /// A stop asked for mid-run ends the run at the end of that epoch with a checkpoint
    /// there, and the run resumed ends where an uninterrupted one does.
    #[test]
    fn a_stopped_run_checkpoints_its_epoch_and_resumes_exactly() {
        let data = tmp("data-stop");
        circles(&data);
        let device = Device::flex().autodiff();
        let (full, part) = (tmp("full-stop"), tmp("part-stop"));
        let cfg = TrainConfig {
            checkpoint_every: 10,
            ..tiny(4)
        };
        let a = quietly(&data, &full, &cfg, false, &[device.clone()]).unwrap();
        let stop = AtomicBool::new(false);
        let r = TrainRun {
            data: &data,
            run: &part,
            config: &cfg,
            resume: false,
            devices: &[device.clone()],
            stop: Some(&stop),
        };
        let stopped = train(&r, &mut |ev| {
            if let TrainEvent::Step { epoch: 1, .. } = ev {
                stop.store(true, Ordering::Relaxed);
            }
        })
        .unwrap();
        assert!(stopped.stopped);
        assert_eq!(stopped.epochs, 2, "the epoch in progress is finished");
        assert_eq!(Checkpoint::latest_dir(&part).unwrap().unwrap().0, 2);
        let b = quietly(&data, &part, &cfg, true, &[device.clone()]).unwrap();
        assert!(!b.stopped);
        assert_eq!(a.last.loss, b.last.loss);
        assert_eq!(
            Checkpoint::load(&full, &device).unwrap().decoder.to_plain(),
            Checkpoint::load(&part, &device).unwrap().decoder.to_plain()
        );
        for d in [full, part, data] {
            let _ = std::fs::remove_dir_all(d);
        }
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
        quietly(&data, &a, &cfg(4), false, &one).unwrap();
        quietly(&data, &b, &cfg(4), false, &two).unwrap();
        quietly(&data, &c, &cfg(2), false, &two).unwrap();
        quietly(&data, &c, &cfg(4), true, &one).unwrap();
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
        let e = quietly(&data, &tmp("dp-fused"), &fused, false, &two).unwrap_err();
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
            quietly(&data, &run, &cfg, false, &[device.clone()]).unwrap();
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
        quietly(&data, &run, &cfg, false, &[Device::flex().autodiff()]).unwrap();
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
        quietly(&data, &run, &tiny(2), false, &[device.clone()]).unwrap();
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
        let e = quietly(&data, &run, &wild, true, &[device.clone()]).unwrap_err();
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
        let e = quietly(
            &data,
            &fresh,
            &TrainConfig {
                lr_weights: 1e9,
                checkpoint_every: 1000,
                ..wild.clone()
            },
            false,
            &[device.clone()],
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
        let e = quietly(&empty, &tmp("x"), &tiny(1), false, &[device.clone()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("manifest"), "{e}");
        let data = tmp("data3");
        circles(&data);
        let three = TrainConfig {
            decoder: DecoderConfig::new(3),
            ..tiny(1)
        };
        let e = quietly(&data, &tmp("y"), &three, false, &[device.clone()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("2D dataset"), "{e}");
        let zero = TrainConfig {
            decoder: DecoderConfig::new(2).with_layers(0),
            ..tiny(1)
        };
        let e = quietly(&data, &tmp("z"), &zero, false, &[device.clone()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("layers"), "{e}");
        // An npz without `neg`.
        write_npz(
            &data.join("circle1.npz"),
            &[("pos", &Array::new(vec![1, 3], vec![0.0, 0.0, 0.1]))],
        )
        .unwrap();
        let e = quietly(&data, &tmp("w"), &tiny(1), false, &[device.clone()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("neg") && e.contains("circle1.npz"), "{e}");
        let _ = std::fs::remove_dir_all(&data);
        let _ = std::fs::remove_dir_all(&empty);
    }
}
