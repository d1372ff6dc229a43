//! CLI subcommands of this layer: `ballista demos …` (recordings → data
//! sets) and `ballista learn …` (policies).

use crate::dataset::{Dataset, DatasetSummary, Demonstration};
use crate::eval::{evaluate, table, Evaluation};
use crate::mocap::{Recording, UpAxis};
use crate::policy::{train, Architecture, Policy, TrainConfig};
use crate::preprocess::{preprocess_recording, PreprocessConfig};
use crate::simulate::{simulate_session, Preset, SimulatorConfig};
use crate::sweep::{configurations, panels, run_one, SweepGrid};
use crate::throw_csv::Placement;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use nalgebra::Vector3;
use std::path::PathBuf;

/// Subcommands contributed to the `ballista` binary.
#[derive(Subcommand, Debug)]
pub enum LearnCommand {
    /// Motion-capture demonstrations: simulate sessions, pre-process recordings.
    Demos {
        /// What to do.
        #[command(subcommand)]
        command: DemosCommand,
    },
    /// Throwing policies learned from demonstrations.
    Learn {
        /// What to do.
        #[command(subcommand)]
        command: PolicyCommand,
    },
}

/// `ballista demos …`.
#[derive(Subcommand, Debug)]
pub enum DemosCommand {
    /// Turn raw recordings (raw observation CSV or Motive export) into a data set.
    Preprocess(PreprocessArgs),
    /// Simulate a recording session of a human thrower.
    Simulate(SimulateArgs),
}

/// `ballista learn …`.
#[derive(Subcommand, Debug)]
pub enum PolicyCommand {
    /// Train a policy on a data set.
    Train(TrainArgs),
    /// Generate a throw towards a target and write the throw CSV.
    Generate(GenerateArgs),
    /// Evaluate a policy on its training and validation demonstrations.
    Eval(EvalArgs),
    /// Train and evaluate a grid of hyperparameters; write a table, JSON and a figure.
    Sweep(SweepArgs),
    /// Cross-validate one configuration: one policy per block of held-out
    /// demonstrations, every demonstration held out once; per-fold table
    /// and the mean (`crossval.json`, `fold_K/` under the output directory).
    Crossval(CrossvalArgs),
}

/// Arguments of `ballista learn crossval`: the training options of `learn
/// train` (`--validation` is the fold size, `--seed` the permutation's),
/// `-o` the output directory.
#[derive(Args, Debug)]
pub struct CrossvalArgs {
    /// Training options, data set and output directory.
    #[command(flatten)]
    pub train: TrainArgs,
    /// Folds to run (default: all, n / validation).
    #[arg(long)]
    pub folds: Option<usize>,
}

/// Arguments of `ballista demos preprocess`.
#[derive(Args, Debug)]
pub struct PreprocessArgs {
    /// Recordings (raw observation CSV or Motive CSV export).
    #[arg(required = true)]
    pub raw: Vec<PathBuf>,
    /// Output data-set directory.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Pre-processing constants as JSON (fields of `PreprocessConfig`; missing ones default).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Vertical axis of Motive exports.
    #[arg(long, value_enum, default_value_t = UpAxis::Y)]
    pub motive_up: UpAxis,
    /// Write the pre-processing figure (SVG) of each recording here (`-N` appended for several).
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// Output layout of a simulated session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RecordingFormat {
    /// Raw observation CSV (bursty, as streamed).
    Raw,
    /// Motive CSV export (frame rows, z up).
    Motive,
}

/// Arguments of `ballista demos simulate`.
#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Which of the seed's data sets to imitate.
    #[arg(long, value_enum, default_value_t = Preset::SeedSmall)]
    pub preset: Preset,
    /// RNG seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Override the preset's number of demonstrations.
    #[arg(long)]
    pub demos: Option<usize>,
    /// Output recording file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Output layout.
    #[arg(long, value_enum, default_value_t = RecordingFormat::Raw)]
    pub format: RecordingFormat,
    /// Also write the ground truth (JSON) here.
    #[arg(long)]
    pub truth: Option<PathBuf>,
}

/// Arguments of `ballista learn train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Data-set directory.
    pub dataset: PathBuf,
    /// Output directory: the policy (`policy.safetensors`, `policy.json`);
    /// for `crossval`, one policy per fold (`fold_K/`) and `crossval.json`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Architecture.
    #[arg(long, value_enum, default_value_t = Architecture::Gru)]
    pub arch: Architecture,
    /// Hidden units (default: 256).
    #[arg(long)]
    pub hidden: Option<usize>,
    /// Epochs (default: 300 GRU, 60 feedforward).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Learning rate (default: 1e-3 GRU, 1e-4 feedforward).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Batch size (default: 32 GRU, 64 feedforward).
    #[arg(long)]
    pub batch: Option<usize>,
    /// Held-out demonstrations.
    #[arg(long, default_value_t = 5)]
    pub validation: usize,
    /// Seed of split, initialisation and shuffling.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Leave the time signal out of the inputs.
    #[arg(long)]
    pub no_time_signal: bool,
    /// Training input noise (standardised units).
    #[arg(long)]
    pub input_noise: Option<f64>,
    /// AdamW weight decay (default 0: Adam).
    #[arg(long, default_value_t = 0.0)]
    pub weight_decay: f64,
    /// Loss weight of the release channel (1: like each pose channel).
    #[arg(long, default_value_t = 1.0)]
    pub release_weight: f64,
    /// Learning rate at the last epoch of a cosine schedule (default: constant).
    #[arg(long)]
    pub final_lr: Option<f64>,
    /// Also train on the training demonstrations mirrored left-right (y → −y).
    #[arg(long)]
    pub mirror_y: bool,
    /// Hold out block K of `--validation` demonstrations of the seeded
    /// permutation (0: the default split; `learn crossval` runs them all).
    #[arg(long, default_value_t = 0)]
    pub fold: usize,
}

impl TrainArgs {
    fn config(&self) -> TrainConfig {
        let d = TrainConfig::defaults(self.arch);
        TrainConfig {
            hidden_units: self.hidden.unwrap_or(d.hidden_units),
            epochs: self.epochs.unwrap_or(d.epochs),
            learning_rate: self.lr.unwrap_or(d.learning_rate),
            batch_size: self.batch.unwrap_or(d.batch_size),
            validation_demos: self.validation,
            seed: self.seed,
            time_signal: !self.no_time_signal,
            input_noise: self.input_noise.unwrap_or(d.input_noise),
            weight_decay: self.weight_decay,
            release_weight: self.release_weight,
            final_learning_rate: self.final_lr,
            mirror_y: self.mirror_y,
            fold: self.fold,
            ..d
        }
    }
}

/// Arguments of `ballista learn generate`.
#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// Policy directory.
    pub model: PathBuf,
    /// Target x,y,z relative to the effector start, metres (z: the ground plane).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub target: Vector3<f64>,
    /// Samples to generate (default: the training set's median length).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Start orientation qx,qy,qz,qw (default: training mean).
    #[arg(long, value_parser = parse_vec4, allow_hyphen_values = true)]
    pub orientation: Option<[f64; 4]>,
    /// Offset added to every position in the CSV, metres (e.g. the robot's start point).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub origin: Option<Vector3<f64>>,
    /// Tool orientation qx,qy,qz,qw at the throw's start (e.g. the robot's
    /// start TCP orientation): the CSV then holds the demonstration's
    /// rotations applied to it instead of the hand's own orientation.
    #[arg(long, value_parser = parse_vec4, allow_hyphen_values = true)]
    pub tool_orientation: Option<[f64; 4]>,
    /// Output throw CSV.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Arguments of `ballista learn eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Policy directory.
    pub model: PathBuf,
    /// Data-set directory the policy was trained on.
    pub dataset: PathBuf,
    /// Write the metrics as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Arguments of `ballista learn sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Data-set directory.
    pub dataset: PathBuf,
    /// Output directory (`sweep.json`, `sweep.csv`, `sweep.svg`).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Architectures.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = vec![Architecture::Feedforward, Architecture::Gru])]
    pub arch: Vec<Architecture>,
    /// Hidden sizes.
    #[arg(long, value_delimiter = ',', default_values_t = vec![128, 256])]
    pub hidden: Vec<usize>,
    /// Epoch counts.
    #[arg(long, value_delimiter = ',', default_values_t = vec![50, 100])]
    pub epochs: Vec<usize>,
    /// Learning rates.
    #[arg(long, value_delimiter = ',', default_values_t = vec![1e-3, 1e-4])]
    pub lr: Vec<f64>,
    /// Time-signal settings to compare.
    #[arg(long, value_delimiter = ',', default_values_t = vec![true, false])]
    pub time_signal: Vec<bool>,
    /// AdamW weight decays to compare (0: plain Adam, the seed's optimiser).
    #[arg(long, value_delimiter = ',', default_values_t = vec![0.0])]
    pub weight_decay: Vec<f64>,
    /// Held-out demonstrations.
    #[arg(long, default_value_t = 5)]
    pub validation: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

fn parse_floats<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("`{x}`: {e}")))
        .collect::<Result<_, _>>()?;
    if v.len() != N || v.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "expected {N} finite comma-separated numbers, got `{s}`"
        ));
    }
    Ok(std::array::from_fn(|i| v[i]))
}

fn parse_vec3(s: &str) -> Result<Vector3<f64>, String> {
    parse_floats::<3>(s).map(Vector3::from)
}

fn parse_vec4(s: &str) -> Result<[f64; 4], String> {
    parse_floats::<4>(s)
}

impl LearnCommand {
    /// Runs the subcommand.
    pub fn run(self) -> Result<()> {
        match self {
            LearnCommand::Demos { command } => match command {
                DemosCommand::Preprocess(a) => preprocess(a),
                DemosCommand::Simulate(a) => simulate(a),
            },
            LearnCommand::Learn { command } => match command {
                PolicyCommand::Train(a) => train_cmd(a),
                PolicyCommand::Generate(a) => generate(a),
                PolicyCommand::Eval(a) => eval_cmd(a),
                PolicyCommand::Sweep(a) => sweep(a),
                PolicyCommand::Crossval(a) => crossval(a),
            },
        }
    }
}

fn preprocess(a: PreprocessArgs) -> Result<()> {
    // The same recording twice would put every demonstration in twice.
    for (i, p) in a.raw.iter().enumerate() {
        let same = |q: &std::path::PathBuf| {
            q == p
                || std::fs::canonicalize(q)
                    .ok()
                    .is_some_and(|c| std::fs::canonicalize(p).is_ok_and(|d| c == d))
        };
        if a.raw[..i].iter().any(same) {
            bail!("{} is given twice", p.display());
        }
    }
    let cfg: PreprocessConfig = match &a.config {
        Some(p) => serde_json::from_str(
            &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("parsing {}", p.display()))?,
        None => PreprocessConfig::default(),
    };
    let mut demos = Vec::new();
    let mut summaries = Vec::new();
    let mut rejected = Vec::new();
    // Figures are drawn once the data set is written, so a failure leaves neither.
    let mut figures = Vec::new();
    for (k, path) in a.raw.iter().enumerate() {
        let rec = Recording::read_any(path, a.motive_up)?;
        let out = preprocess_recording(&rec, &cfg, demos.len())?;
        if let Some(plot) = &a.plot {
            let p = if a.raw.len() > 1 {
                plot.with_file_name(format!(
                    "{}-{k}.svg",
                    plot.file_stem().unwrap_or_default().to_string_lossy()
                ))
            } else {
                plot.clone()
            };
            figures.push((out.clone(), p));
        }
        println!(
            "{}: {} observations, {} demonstrations, {} rejected",
            path.display(),
            rec.observations.len(),
            out.demos.len(),
            out.rejected.len()
        );
        for r in &out.rejected {
            println!("  rejected window at {:.2} s: {}", r.start_time_s, r.reason);
        }
        for (d, s) in out.demos {
            demos.push(d);
            summaries.push(s);
        }
        rejected.extend(out.rejected);
    }
    if demos.is_empty() {
        bail!("no demonstration found; check the datum and threshold constants (try --plot)");
    }
    let n = demos.len();
    let ds = Dataset {
        summary: DatasetSummary {
            rate_hz: cfg.rate_hz,
            config: cfg,
            demos: summaries,
            rejected,
        },
        demos,
    };
    ds.write(&a.output)?;
    for (out, p) in &figures {
        crate::plot::preprocessing_figure(out, ds.summary.rate_hz, p)?;
        println!("figure: {}", p.display());
    }
    let tx: Vec<f64> = ds.demos.iter().map(|d| d.target_m.x).collect();
    println!(
        "wrote {n} demonstrations to {} (target x {:.2}–{:.2} m, {:.0}–{:.0} samples)",
        a.output.display(),
        tx.iter().copied().fold(f64::INFINITY, f64::min),
        tx.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        ds.demos
            .iter()
            .map(|d| d.len() as f64)
            .fold(f64::INFINITY, f64::min),
        ds.demos.iter().map(|d| d.len() as f64).fold(0.0, f64::max),
    );
    Ok(())
}

/// Most demonstrations one `demos simulate` call records.
pub const MAX_SIMULATED_DEMOS: usize = 100_000;

fn simulate(a: SimulateArgs) -> Result<()> {
    let mut cfg = SimulatorConfig::preset(a.preset, a.seed);
    if let Some(n) = a.demos {
        anyhow::ensure!(
            (1..=MAX_SIMULATED_DEMOS).contains(&n),
            "--demos {n} must be 1..={MAX_SIMULATED_DEMOS}"
        );
        cfg.demos = n;
    }
    if a.format == RecordingFormat::Motive {
        // Motive exports whole frames at capture time: no bursts.
        cfg.max_burst_frames = 1;
    }
    let session = simulate_session(&cfg);
    let text = match a.format {
        RecordingFormat::Raw => session.recording.to_raw_csv(),
        RecordingFormat::Motive => {
            // Without bursts each observation arrives 1–4 ms after its frame: stamp it with the frame time.
            let mut rec = session.recording.clone();
            for o in &mut rec.observations {
                o.time_s = (o.time_s * cfg.frame_rate_hz).floor() / cfg.frame_rate_hz;
            }
            rec.to_motive_csv("simulated", cfg.frame_rate_hz)
        }
    };
    // The ground truth first: when the session cannot be written after it,
    // the truth is removed again, so neither file is left without the other.
    if let Some(t) = &a.truth {
        std::fs::write(t, serde_json::to_string_pretty(&session.truth)?)
            .with_context(|| format!("writing {}", t.display()))?;
    }
    if let Err(e) = std::fs::write(&a.output, text) {
        if let Some(t) = &a.truth {
            let _ = std::fs::remove_file(t);
        }
        return Err(e).with_context(|| format!("writing {}", a.output.display()));
    }
    println!(
        "{} demonstrations, {} observations → {}",
        cfg.demos,
        session.recording.observations.len(),
        a.output.display()
    );
    Ok(())
}

/// Refuses an output that exists and is not an empty folder, before any
/// work: a policy or a sweep must not mix with another run's files.
fn fresh_output(dir: &std::path::Path) -> Result<()> {
    crate::dataset::fresh_output(dir).with_context(|| format!("{}", dir.display()))?;
    Ok(())
}

fn train_cmd(a: TrainArgs) -> Result<()> {
    fresh_output(&a.output)?;
    let ds = Dataset::read(&a.dataset)?;
    let cfg = a.config();
    println!(
        "training {:?} ({} units, {} epochs, lr {:e}, batch {}, time signal {}) on {} demonstrations, {} held out",
        cfg.architecture, cfg.hidden_units, cfg.epochs, cfg.learning_rate, cfg.batch_size, cfg.time_signal, ds.demos.len(), cfg.validation_demos
    );
    let every = (cfg.epochs / 20).max(1);
    let policy = train(&ds.demos, &cfg, &mut |e| {
        if e.epoch % every == 0 || e.epoch == 1 {
            println!(
                "epoch {:5}  train {:.5}  validation {}",
                e.epoch,
                e.train,
                e.validation.map_or("-".into(), |v| format!("{v:.5}"))
            );
        }
    })?;
    policy.save(&a.output)?;
    let t = &policy.file.training;
    println!(
        "best epoch {} (loss {:.5}); trained in {:.1} s; saved {}",
        t.best_epoch,
        t.best_loss,
        t.seconds,
        a.output.display()
    );
    Ok(())
}

fn generate(a: GenerateArgs) -> Result<()> {
    let policy = Policy::load(&a.model)?;
    let mut s0 = policy.default_initial_state();
    if let Some(q) = a.orientation {
        s0.orientation = quaternion("--orientation", q)?;
    }
    let steps = a.steps.unwrap_or(policy.config().typical_samples);
    let started = std::time::Instant::now();
    let states = policy.generate(&s0, &a.target, steps)?;
    let took = started.elapsed();
    let rate = policy.config().rate_hz;
    let placement = Placement {
        origin_m: a.origin.unwrap_or_else(Vector3::zeros),
        start_orientation: a
            .tool_orientation
            .map(|q| quaternion("--tool-orientation", q))
            .transpose()?,
    };
    std::fs::write(
        &a.output,
        crate::throw_csv::placed_throw_csv(&states, rate, &placement),
    )
    .with_context(|| format!("writing {}", a.output.display()))?;
    let target = a.target + placement.origin_m;
    match crate::eval::implied_landing(&placement.apply(&states), rate, target.z) {
        Some(hit) => println!(
            "{} samples in {:.2} ms; release at sample {}; ballistic landing ({:.3}, {:.3}, {:.3}) m, {:.3} m from the target ({:.3}, {:.3}, {:.3}) m",
            states.len(),
            took.as_secs_f64() * 1e3,
            states.iter().position(|s| s.release >= 0.5).unwrap_or(0),
            hit.x,
            hit.y,
            hit.z,
            (hit - target).norm(),
            target.x,
            target.y,
            target.z
        ),
        None => println!("{} samples in {:.2} ms; WARNING: the release never crosses 0.5", states.len(), took.as_secs_f64() * 1e3),
    }
    println!("wrote {}", a.output.display());
    Ok(())
}

/// A unit quaternion from `[qx, qy, qz, qw]`, refusing a zero one.
fn quaternion(what: &str, [x, y, z, w]: [f64; 4]) -> Result<nalgebra::UnitQuaternion<f64>> {
    let q = nalgebra::Quaternion::new(w, x, y, z);
    if q.norm() < 1e-9 {
        bail!("{what} has zero norm");
    }
    Ok(nalgebra::UnitQuaternion::from_quaternion(q))
}

fn select<'a>(ds: &'a Dataset, names: &[String]) -> Result<Vec<&'a Demonstration>> {
    names
        .iter()
        .map(|n| {
            ds.demos
                .iter()
                .find(|d| &d.name == n)
                .with_context(|| format!("demonstration {n} of the policy is not in the data set"))
        })
        .collect()
}

fn eval_cmd(a: EvalArgs) -> Result<()> {
    let policy = Policy::load(&a.model)?;
    let ds = Dataset::read(&a.dataset)?;
    let t = &policy.file.training;
    let train_m = evaluate(&policy, &select(&ds, &t.train_demos)?)?;
    let val = select(&ds, &t.validation_demos)?;
    let validation = if val.is_empty() {
        None
    } else {
        Some(evaluate(&policy, &val)?)
    };
    let e = Evaluation {
        train: train_m,
        validation,
    };
    print!("{}", table(&e));
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&e)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}

fn crossval(a: CrossvalArgs) -> Result<()> {
    if a.train.fold != 0 {
        bail!("--fold picks one split for `learn train`; crossval runs every fold (--folds N limits them)");
    }
    fresh_output(&a.train.output)?;
    let ds = Dataset::read(&a.train.dataset)?;
    let cfg = a.train.config();
    // Refused folds or settings leave no output directory behind.
    cfg.check(ds.demos.len())?;
    crate::crossval::folds_to_run(ds.demos.len(), cfg.validation_demos, a.folds)?;
    std::fs::create_dir_all(&a.train.output)
        .with_context(|| format!("creating {}", a.train.output.display()))?;
    let fmt = |m: Option<f64>| m.map_or("inf".to_string(), |v| format!("{v:.4}"));
    println!("fold  validation demonstrations                          cosine  throw error (m)  valid  train s");
    let out = a.train.output.clone();
    let cv = crate::crossval::run(&ds.demos, &cfg, a.folds, &mut |f, policy| {
        println!(
            "{:>4}  {:<48} {:.4}  {:>15}  {}/{}  {:7.1}",
            f.fold,
            f.validation_demos.join(","),
            f.validation.cosine_similarity,
            fmt(f.validation.mean_throw_error_m),
            f.validation.valid_releases,
            f.validation.demos,
            f.train_seconds
        );
        // Each fold's policy, for `learn eval` and `learn generate`.
        policy.save(&out.join(format!("fold_{}", f.fold)))
    })?;
    let c = cv.cosine_similarity;
    println!(
        "mean over {} folds: cosine {:.4} (sd {:.4}, {:.4}–{:.4}); throw error {}; valid releases {}/{}",
        cv.folds.len(),
        c.mean,
        c.std,
        c.min,
        c.max,
        cv.mean_throw_error_m.map_or("inf (a fold never releases)".to_string(), |t| format!(
            "{:.4} m (sd {:.4}, {:.4}–{:.4})",
            t.mean, t.std, t.min, t.max
        )),
        cv.valid_releases,
        cv.validation_throws
    );
    let json = a.train.output.join("crossval.json");
    std::fs::write(&json, serde_json::to_string_pretty(&cv)?)
        .with_context(|| format!("writing {}", json.display()))?;
    println!("wrote {}", json.display());
    Ok(())
}

fn sweep(a: SweepArgs) -> Result<()> {
    fresh_output(&a.output)?;
    let ds = Dataset::read(&a.dataset)?;
    let grid = SweepGrid {
        architectures: a.arch,
        hidden_units: a.hidden,
        epochs: a.epochs,
        learning_rates: a.lr,
        time_signal: a.time_signal,
        weight_decays: a.weight_decay,
    };
    let base = TrainConfig {
        validation_demos: a.validation,
        seed: a.seed,
        ..TrainConfig::defaults(Architecture::Gru)
    };
    let configs = configurations(&grid, &base);
    // Every configuration of the grid is checked before the first trains,
    // so a bad value leaves no folder and no partial table.
    for c in &configs {
        c.check(ds.demos.len())?;
    }
    std::fs::create_dir_all(&a.output)
        .with_context(|| format!("creating {}", a.output.display()))?;
    let mut rows = Vec::new();
    let mut csv = String::from("architecture,hidden_units,epochs,learning_rate,time_signal,weight_decay,train_s,cosine_train,cosine_val,throw_train_m,throw_val_m,valid_val\n");
    let fmt = |m: Option<f64>| m.map_or("inf".to_string(), |v| format!("{v:.4}"));
    for (k, c) in configs.iter().enumerate() {
        let row = run_one(&ds.demos, c)?;
        let v = row
            .evaluation
            .validation
            .as_ref()
            .unwrap_or(&row.evaluation.train);
        let line = format!(
            "{:?},{},{},{:e},{},{},{:.1},{:.4},{:.4},{},{},{}/{}",
            c.architecture,
            c.hidden_units,
            c.epochs,
            c.learning_rate,
            c.time_signal,
            c.weight_decay,
            row.train_seconds,
            row.evaluation.train.cosine_similarity,
            v.cosine_similarity,
            fmt(row.evaluation.train.mean_throw_error_m),
            fmt(v.mean_throw_error_m),
            v.valid_releases,
            v.demos
        );
        println!("[{}/{}] {line}", k + 1, configs.len());
        csv.push_str(&line);
        csv.push('\n');
        rows.push(row);
        // Partial results survive an interrupted sweep.
        std::fs::write(a.output.join("sweep.csv"), &csv)?;
        std::fs::write(
            a.output.join("sweep.json"),
            serde_json::to_string_pretty(&rows)?,
        )?;
    }
    let svg = a.output.join("sweep.svg");
    crate::plot::sweep_figure(&panels(&rows), "best mean throw error (m)", &svg)?;
    println!("wrote {}, sweep.csv, sweep.json", svg.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{CommandFactory, Parser};

    #[derive(Parser, Debug)]
    struct Cli {
        #[command(subcommand)]
        command: LearnCommand,
    }

    #[test]
    fn command_line_is_consistent_and_parses_the_documented_forms() {
        Cli::command().debug_assert();
        let c = Cli::try_parse_from([
            "ballista",
            "learn",
            "generate",
            "gru/",
            "--target",
            "1.6,-0.1,-1.0",
            "-o",
            "t.csv",
        ])
        .unwrap();
        match c.command {
            LearnCommand::Learn {
                command: PolicyCommand::Generate(g),
            } => assert_eq!(g.target, Vector3::new(1.6, -0.1, -1.0)),
            other => panic!("{other:?}"),
        }
        let c = Cli::try_parse_from([
            "ballista",
            "learn",
            "generate",
            "gru/",
            "--target",
            "1.7,0,-1",
            "--origin",
            "0,-0.4,0.4",
            "--tool-orientation",
            "1,0,0,0",
            "-o",
            "t.csv",
        ])
        .unwrap();
        match c.command {
            LearnCommand::Learn {
                command: PolicyCommand::Generate(g),
            } => {
                assert_eq!(g.origin, Some(Vector3::new(0.0, -0.4, 0.4)));
                assert_eq!(g.tool_orientation, Some([1.0, 0.0, 0.0, 0.0]));
            }
            other => panic!("{other:?}"),
        }
        let c = Cli::try_parse_from([
            "ballista",
            "learn",
            "sweep",
            "ds",
            "-o",
            "s",
            "--arch",
            "feedforward,gru",
            "--time-signal",
            "true,false",
        ])
        .unwrap();
        assert!(
            matches!(c.command, LearnCommand::Learn { command: PolicyCommand::Sweep(ref s) } if s.arch.len() == 2 && s.time_signal == vec![true, false])
        );
        let c = Cli::try_parse_from([
            "ballista",
            "learn",
            "crossval",
            "ds",
            "-o",
            "cv",
            "--hidden",
            "128",
            "--mirror-y",
            "--folds",
            "3",
        ])
        .unwrap();
        match c.command {
            LearnCommand::Learn {
                command: PolicyCommand::Crossval(a),
            } => {
                assert_eq!(a.folds, Some(3));
                let cfg = a.train.config();
                assert!(cfg.mirror_y);
                assert_eq!(
                    (cfg.hidden_units, cfg.validation_demos, cfg.fold),
                    (128, 5, 0)
                );
            }
            other => panic!("{other:?}"),
        }
        assert!(Cli::try_parse_from([
            "ballista",
            "demos",
            "preprocess",
            "a.csv",
            "b.csv",
            "-o",
            "ds",
            "--plot",
            "f.svg"
        ])
        .is_ok());
        assert!(Cli::try_parse_from([
            "ballista",
            "demos",
            "simulate",
            "--preset",
            "seed-large",
            "-o",
            "r.csv"
        ])
        .is_ok());
        let bad = Cli::try_parse_from([
            "ballista", "learn", "generate", "m", "--target", "1,NaN,0", "-o", "t.csv",
        ])
        .unwrap_err();
        assert!(bad.to_string().contains("finite"), "{bad}");
    }
}
