//! Datasets and training runs as a front end starts them: which generator makes a
//! dataset (a procedural family, fonts, meshes), and the training config a run
//! uses (a config file or the defaults of docs/training.md for the data's dimension, with
//! overrides), and the run itself with its loss plot.

use crate::device::DeviceSpec;
use crate::source::load_procedural;
use crate::{Context, Result, invalid, refuse};
use idrag_datasets_gen::{GenerateOptions, Manifest, Progress};
use idrag_train::{Engine, TrainConfig, TrainEvent, TrainSummary};
use std::path::{Path, PathBuf};

/// What a dataset is made from.
#[derive(Clone, Debug)]
pub enum DatasetSource {
    /// `count` random instances of a built-in model or a model JSON file.
    Family { model: String, count: usize },
    /// One glyph per font file under `fonts`.
    Fonts { fonts: PathBuf, character: char },
    /// One shape per OBJ file (or directory of them).
    Meshes { inputs: Vec<PathBuf> },
}

/// Generates (or resumes) a dataset; `warn` is told of meshes it repairs or skips.
pub fn generate(
    source: &DatasetSource,
    o: &GenerateOptions,
    progress: Progress,
    warn: &mut dyn FnMut(String),
) -> Result<Manifest> {
    let out = o.out.display();
    match source {
        DatasetSource::Family { model, count } => {
            let m = load_procedural(model)?;
            idrag_datasets_gen::generate_family(&m, *count, o, progress)
                .with_context(|| format!("generating `{model}` samples into `{out}`"))
        }
        DatasetSource::Fonts { fonts, character } => {
            idrag_datasets_gen::generate_fonts(fonts, *character, o, progress)
                .with_context(|| format!("generating font samples into `{out}`"))
        }
        DatasetSource::Meshes { inputs } => {
            idrag_datasets_gen::generate_meshes(inputs, o, progress, warn)
                .with_context(|| format!("generating mesh samples into `{out}`"))
        }
    }
}

/// Overrides of a training config from the command line.
#[derive(Clone, Debug, Default)]
pub struct TrainOverrides {
    pub epochs: Option<usize>,
    pub seed: Option<u64>,
    pub engine: Option<Engine>,
}

/// The config a run on `data` uses: `file`, or the settings of docs/training.md for the data's
/// dimension, with the overrides applied.
pub fn train_config(
    data: &Path,
    file: Option<&Path>,
    overrides: &TrainOverrides,
) -> Result<TrainConfig> {
    let dim = Manifest::load(data)
        .with_context(|| format!("dataset `{}`", data.display()))?
        .dim as usize;
    let mut config = match file {
        Some(p) => {
            let text = idrag_files::read_text(p)
                .with_context(|| format!("cannot read config `{}`", p.display()))?;
            TrainConfig::from_json(&text, dim)
                .with_context(|| format!("config `{}`", p.display()))?
        }
        None => TrainConfig::new(dim),
    };
    overrides.apply(&mut config);
    Ok(config)
}

impl TrainOverrides {
    /// The options given on top of a config.
    fn apply(&self, config: &mut TrainConfig) {
        if let Some(e) = self.epochs {
            config.epochs = e;
        }
        if let Some(s) = self.seed {
            config.seed = s;
        }
        if let Some(e) = self.engine {
            config.engine = e;
        }
    }
}

/// [`train_config`] for training on `devices`: the fused engine computes on this CPU
/// alone, so a GPU device or several devices train with the burn engine. Given
/// explicitly, `--engine fused` is refused there; taken from a config, it is replaced
/// and the note says so.
pub fn train_config_on(
    data: &Path,
    file: Option<&Path>,
    overrides: &TrainOverrides,
    devices: &[DeviceSpec],
) -> Result<(TrainConfig, Option<String>)> {
    let mut config = train_config(data, file, overrides)?;
    let needs_burn = devices.len() > 1 || devices.iter().any(|d| !d.is_cpu());
    if !needs_burn || config.engine == Engine::Burn {
        return Ok((config, None));
    }
    let on = devices
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(",");
    if overrides.engine == Some(Engine::Fused) {
        return invalid!(
            "engine fused computes on this CPU alone (its own kernels); on device {on}, train with engine burn"
        );
    }
    config.engine = Engine::Burn;
    Ok((
        config,
        Some(format!(
            "training with the burn engine on {on}: the fused engine computes on this CPU alone"
        )),
    ))
}

/// The autodiff devices of a training run, brought up in order.
pub fn open_devices(devices: &[DeviceSpec]) -> Result<Vec<burn::tensor::Device>> {
    devices.iter().map(|d| d.device(true)).collect()
}

/// The autodiff device of a benchmark's training steps with `engine`.
pub fn training_device(device: DeviceSpec, engine: Engine) -> Result<burn::tensor::Device> {
    if engine == Engine::Fused && !device.is_cpu() {
        return invalid!(
            "engine fused computes on this CPU alone (its own kernels); on device {device}, use engine burn"
        );
    }
    device.device(true)
}

/// Refuses a `--resume` given settings (a config file, `--seed`, `--engine`) that
/// differ from the run's own: a resumed run continues with what it was trained with,
/// and only `--epochs` may change.
pub fn check_resume(
    run: &Path,
    file: Option<&Path>,
    overrides: &TrainOverrides,
    config: &TrainConfig,
) -> Result<()> {
    if file.is_none() && overrides.seed.is_none() && overrides.engine.is_none() {
        return Ok(());
    }
    let saved = saved_config(run)?;
    let differ = saved.differences(config);
    if !differ.is_empty() {
        return refuse!(
            "resume",
            "continues `{}` with its own settings (only the epochs may change); the given ones differ (the run's → given): {}",
            run.display(),
            differ.join(", ")
        );
    }
    Ok(())
}

/// What a front end asks a training run for: the dataset, the run directory, a config
/// file, overrides, the devices and whether to resume.
#[derive(Clone, Debug)]
pub struct TrainRequest {
    pub data: PathBuf,
    pub run: PathBuf,
    pub config: Option<PathBuf>,
    pub overrides: TrainOverrides,
    /// The devices, in order (the first holds the model).
    pub devices: Vec<DeviceSpec>,
    pub resume: bool,
}

/// A request checked and resolved: the config the run uses, its devices brought up,
/// and a note for the user when the engine was changed to suit the devices.
pub struct TrainPlan {
    pub config: TrainConfig,
    pub devices: Vec<burn::tensor::Device>,
    pub note: Option<String>,
}

impl TrainPlan {
    /// The run of `request` by this plan; `stop` is read after every epoch
    /// ([`TrainRun::stop`]).
    pub fn run<'a>(
        &'a self,
        request: &'a TrainRequest,
        stop: Option<&'a std::sync::atomic::AtomicBool>,
    ) -> TrainRun<'a> {
        TrainRun {
            data: &request.data,
            run: &request.run,
            config: &self.config,
            resume: request.resume,
            devices: &self.devices,
            stop,
        }
    }
}

impl TrainRequest {
    /// The config ([`train_config_on`]; a resumed run keeps the engine of its
    /// `config.json`, which the trainer reads, and is refused settings that differ
    /// from its own, [`check_resume`]) and the devices.
    pub fn plan(&self) -> Result<TrainPlan> {
        let file = self.config.as_deref();
        let (config, note) = if self.resume {
            // Resumed without a config file, a run continues with its own, and the
            // options given are compared with it (not with the defaults): a run
            // trains to its own end unless `epochs` says otherwise.
            let config = match file {
                Some(_) => train_config(&self.data, file, &self.overrides)?,
                None => {
                    let mut config = saved_config(&self.run)?;
                    self.overrides.apply(&mut config);
                    config
                }
            };
            (config, None)
        } else {
            train_config_on(&self.data, file, &self.overrides, &self.devices)?
        };
        let devices = open_devices(&self.devices)?;
        if self.resume {
            check_resume(&self.run, file, &self.overrides, &config)?;
        }
        Ok(TrainPlan {
            config,
            devices,
            note,
        })
    }
}

/// The config a run directory was trained with (its `config.json`).
fn saved_config(run: &Path) -> Result<TrainConfig> {
    let path = run.join("config.json");
    let text = idrag_files::read_text(&path)
        .with_context(|| format!("resume: cannot read `{}`", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("resume: `{}`", path.display()))
}

pub use idrag_train::TrainRun;

/// Trains ([`idrag_train::train`]) and draws `RUN/loss.png` (beside the run's
/// checkpoints) from the run's log at
/// each checkpoint. A plot that cannot be written does not stop the training: its
/// error is returned once the run has ended, with the checkpoints kept.
pub fn train(r: &TrainRun<'_>, on_event: &mut dyn FnMut(TrainEvent)) -> Result<TrainSummary> {
    let mut plot_error = None;
    let summary = idrag_train::train(r, &mut |ev| {
        if matches!(ev, TrainEvent::Checkpoint { .. }) && plot_error.is_none() {
            plot_error = plot_loss(r.run).err();
        }
        on_event(ev)
    })
    .with_context(|| {
        format!(
            "training on `{}` into `{}`",
            r.data.display(),
            r.run.display()
        )
    })?;
    match plot_error {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

/// `RUN/loss.png` from `RUN/train_log.csv` (`idrag plot RUN`; training redraws it
/// at each checkpoint). Returns the picture's path.
pub fn plot_loss(run: &Path) -> Result<std::path::PathBuf> {
    if !run.is_dir() {
        return crate::invalid!(
            "`{}` is not a run directory (no such directory): give the directory `idrag train` wrote",
            run.display()
        );
    }
    let log = run.join("train_log.csv");
    if !log.exists() {
        return crate::invalid!(
            "`{}` has no train_log.csv: it is not a training run, or one that has not finished an epoch",
            run.display()
        );
    }
    let rows = idrag_train::read_log(&log)?;
    if rows.is_empty() {
        return crate::invalid!(
            "`{}` has no epoch yet: nothing to plot",
            run.join("train_log.csv").display()
        );
    }
    let curve = |f: fn(&idrag_train::EpochRecord) -> f64| {
        rows.iter().map(|r| (r.epoch as f64, f(r))).collect()
    };
    let img = idrag_render::loss_plot(curve(|r| r.loss), curve(|r| r.l1));
    let path = run.join("loss.png");
    crate::bundle::save_png(&img, &path)?;
    Ok(path)
}
