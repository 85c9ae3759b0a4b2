//! `farm train` (the thesis' MVCNN on a farm dataset) and `farm eval` (a run's best model on a
//! split, beside the Random Assignment and Pick Any baselines).

use std::io::IsTerminal;
use std::path::PathBuf;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use farm_trainer::eval::{
    evaluate, evaluate_baselines, load, Evaluation, GroupReport, NamedReport,
};
use farm_trainer::metrics::{Calibration, ClassStats, Report};
use farm_trainer::model::{TargetKind, Task, Variant};
use farm_trainer::train::{train, EpochRow, Progress, TrainConfig, ViewMode};
use farm_worker::perceived::PerceptionNoise;

use farm_dataset::Location;

use super::choices::{DeviceArg, ModelArg, TargetArg, TaskArg, ViewsArg};

fn parse_location(s: &str) -> Result<Location, String> {
    Location::parse(s).map_err(|e| e.to_string())
}

/// Arguments of `farm train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Dataset root (a finished farm dataset: holds manifest.json): a directory, or
    /// s3://bucket/prefix, gs://bucket/prefix (credentials from AWS_* / GOOGLE_* variables).
    #[arg(long, value_name = "DIR|URL", value_parser = parse_location)]
    pub(super) data: Location,
    /// What to learn.
    #[arg(long, value_enum, default_value_t = TaskArg::Agnostic)]
    pub(super) task: TaskArg,
    /// What the outputs are trained towards: the nominal labels, or (agnostic, directions) each
    /// label's p_safe as a soft target — the dataset must be generated with [labels.ensemble].
    #[arg(long, value_enum, default_value_t = TargetArg::Nominal)]
    pub(super) target: TargetArg,
    /// Run directory to create (checkpoints, metrics.csv, curves.png, config.json).
    #[arg(long, value_name = "DIR")]
    pub(super) out: PathBuf,
    /// Network size.
    #[arg(long, value_enum, default_value_t = ModelArg::Small)]
    model: ModelArg,
    /// How views reach the network.
    #[arg(long, value_enum, default_value_t = ViewsArg::Multi)]
    views: ViewsArg,
    /// Most epochs.
    #[arg(long, default_value_t = 80)]
    pub(super) epochs: u32,
    /// Stop after this many minutes of training (the epoch in progress is evaluated).
    #[arg(long)]
    pub(super) minutes: Option<f64>,
    /// Scenarios per step.
    #[arg(long, default_value_t = 32)]
    pub(super) batch: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 1e-4)]
    pub(super) lr: f64,
    /// Seed of the weights and the shuffle.
    #[arg(long, default_value_t = 0)]
    pub(super) seed: u64,
    /// Let the learning rate fall linearly to 2 % over this final fraction of the run (of
    /// --minutes when given, else of --epochs); 0 keeps it constant (the thesis).
    #[arg(long, default_value_t = 0.0)]
    pub(super) decay: f64,
    /// Train without the scenarios whose labels for the task are borderline (near a threshold,
    /// or disputed by the MuJoCo referee); validation and test still score every scenario.
    #[arg(long)]
    drop_borderline: bool,
    /// Keep up to this many MiB of decoded shards per split (training, validation) in memory,
    /// so later epochs skip reading and decoding them; 0 reads every epoch from the shards.
    #[arg(long, value_name = "MIB", default_value_t = farm_trainer::run::DEFAULT_CACHE_MIB)]
    cache_mib: u64,
    /// Where to train.
    #[arg(long, value_enum, default_value_t = DeviceArg::Cpu)]
    pub(super) device: DeviceArg,
}

/// Which perception-noise levels `farm eval` runs the simulation-based baseline at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SimulationArg {
    /// True poses, half the default noise, the default, twice the default.
    Sweep,
    /// The default noise only.
    Default,
    /// Skip the simulation-based baseline.
    None,
}

/// Arguments of `farm eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Dataset root: a directory or an s3:// / gs:// prefix.
    #[arg(long, value_name = "DIR|URL", value_parser = parse_location)]
    data: Location,
    /// A run directory made by `farm train`. Without it, `--task` names the task and only the
    /// baselines are scored.
    #[arg(long, value_name = "DIR", required_unless_present = "task")]
    run: Option<PathBuf>,
    /// The task whose baselines to score when there is no `--run` (a run knows its task).
    #[arg(long, value_enum, conflicts_with = "run")]
    task: Option<TaskArg>,
    /// Split to evaluate.
    #[arg(long, default_value = "test")]
    split: String,
    /// Effect masks only: a deletion run (`farm train --task agnostic`) whose stable/unstable
    /// call gates the "every block above the target" rule (empty where it predicts stable).
    #[arg(long, value_name = "DIR")]
    gate: Option<PathBuf>,
    /// Print the figures as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Perception-noise levels of the simulation-based baseline (the farm's labeller run again
    /// on perturbed settled poses): `sweep` = true poses, half the default noise, the default
    /// and twice it; `default`; `none` skips it.
    #[arg(long, value_enum, default_value_t = SimulationArg::Sweep)]
    simulation: SimulationArg,
    /// Score the simulation-based baseline on a stratified sample of N scenarios, equal per
    /// scene type and size parameter (spread over each one's scenes, drawn from a fixed seed),
    /// not on every one: it labels each scenario again (15 extractions per directional one).
    #[arg(long, value_name = "N")]
    simulation_limit: Option<usize>,
    /// Where to evaluate.
    #[arg(long, value_enum, default_value_t = DeviceArg::Cpu)]
    device: DeviceArg,
}

struct Bars {
    bar: ProgressBar,
}

impl Progress for Bars {
    fn epoch_start(&mut self, epoch: u32, scenarios: u64) {
        self.bar.set_length(scenarios);
        self.bar.set_position(0);
        self.bar.set_prefix(format!("epoch {epoch}"));
    }
    fn step(&mut self, done: u64, loss: f64) {
        self.bar.set_position(done);
        self.bar.set_message(format!("loss {loss:.4}"));
    }
    fn epoch_end(&mut self, r: &EpochRow, best: bool) {
        let line = format!(
            "epoch {:>3}  train loss {:.4}  val loss {:.4}  val weighted F1 {:.3}  hamming {:.3}  mse {:.4}  {:.0} s{}",
            r.epoch,
            r.train_loss,
            r.val_loss,
            r.val.mean_f1,
            r.val.hamming,
            r.val.mse,
            r.elapsed_s,
            if best { "  (best)" } else { "" }
        );
        if self.bar.is_hidden() {
            // No terminal (a log file, CI): the epoch lines still reach the user.
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }
}

/// `farm train`'s flags over a head's defaults: the one config every head takes (the head
/// refuses, by field name, a setting it cannot use).
fn config(mut cfg: TrainConfig, args: &TrainArgs) -> TrainConfig {
    cfg.variant = Variant::from(args.model);
    cfg.views = ViewMode::from(args.views);
    cfg.epochs = args.epochs;
    cfg.minutes = args.minutes;
    cfg.batch = args.batch;
    cfg.lr = args.lr;
    cfg.seed = args.seed;
    cfg.decay = args.decay;
    cfg.drop_borderline = args.drop_borderline;
    cfg.target = args.target.into();
    cfg.cache_mib = args.cache_mib;
    cfg
}

/// Runs `farm train`.
pub fn train_cmd(args: TrainArgs) -> anyhow::Result<()> {
    super::local_only(
        "--out",
        &args.out,
        "a run directory is local (the dataset, --data, may be a URL)",
    )?;
    let Some(task) = args.task.mvcnn() else {
        let cfg = config(
            TrainConfig::effect_mask(args.data.clone(), args.out.clone()),
            &args,
        );
        return super::effect::train_effect_cmd(&cfg, args.device.open()?);
    };
    let cfg = config(
        TrainConfig::new(args.data.clone(), args.out.clone(), task),
        &args,
    );
    let dev = args.device.open()?;
    super::tune_allocator();
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::new(0)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{prefix:>9} [{bar:30}] {pos}/{len} {msg} ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let mut bars = Bars { bar };
    let info = train(&cfg, &dev, &mut bars)?;
    bars.bar.finish_and_clear();
    println!(
        "trained {:.1} min; best epoch {} (val weighted F1 {:.3}); run in {}",
        info.train_seconds / 60.0,
        info.best_epoch,
        info.best_val.as_ref().map_or(0.0, |r| r.mean_f1),
        cfg.out.display()
    );
    if let Some(m) = &info.extraction_model {
        println!("directional labels from the `{m}` extraction model");
    }
    if !info.train.target.is_nominal() {
        println!(
            "trained towards {} targets (validation F1 against the nominal labels)",
            info.train.target.name()
        );
    }
    Ok(())
}

/// Width of the method column of `farm eval`'s table.
const METHOD_COLUMN: usize = 56;

fn row(name: &str, r: &Report, directions: bool) -> String {
    let mut s = format!("{name:<METHOD_COLUMN$} {:>8.3}", r.mean_f1);
    if directions {
        for f in &r.f1 {
            s.push_str(&format!(" {f:>6.3}"));
        }
    }
    s.push_str(&format!(" {:>8.3} {:>8.4}", r.hamming, r.mse));
    s
}

/// Prints a table of (method, figures) rows.
fn print_rows(split: &str, samples: usize, task: Task, rows: &[(String, &Report)]) {
    let directions = task != Task::Agnostic;
    let mut head = format!(
        "{:<METHOD_COLUMN$} {:>8}",
        format!("{split} split, {samples} scenarios"),
        "w-F1"
    );
    if directions {
        for d in ["UP", "FW", "BK", "LF", "RT"] {
            head.push_str(&format!(" {d:>6}"));
        }
    }
    head.push_str(&format!(" {:>8} {:>8}", "hamming", "mse"));
    println!("{head}");
    // A row scored on fewer scenarios than the table (`--simulation-limit`) says how many.
    let rows: Vec<(String, &Report)> = rows
        .iter()
        .map(|(name, r)| {
            let name = if r.samples == samples {
                name.clone()
            } else {
                format!("{name} [{}]", r.samples)
            };
            (name, *r)
        })
        .collect();
    for (name, r) in &rows {
        println!("{}", row(name, r, directions));
    }
    if task == Task::DirectionsContinuous {
        // Table 5.5 is laid out in mean squared error per direction.
        let mut head = format!(
            "{:<METHOD_COLUMN$} {:>8}",
            format!("{split} split, mean squared error"),
            "mean"
        );
        for d in ["UP", "FW", "BK", "LF", "RT"] {
            head.push_str(&format!(" {d:>6}"));
        }
        println!("\n{head}");
        for (name, r) in &rows {
            let mut s = format!("{name:<METHOD_COLUMN$} {:>8.4}", r.mse);
            for m in &r.mse_per_output {
                s.push_str(&format!(" {m:>6.4}"));
            }
            println!("{s}");
        }
    }
}

/// The thesis' SEA row's name (deletion only; [`farm_trainer::geometry::sea_deletable`]).
const SEA_ROW: &str = "SEA, thesis §5.3.1 (unsafe when anything rests on it)";

/// The farm's geometry-based row for `task`.
fn geometry_row_name(task: Task) -> &'static str {
    match task {
        Task::Agnostic => "geometry-based (farm balance rule)",
        Task::Directions | Task::DirectionsContinuous => {
            "geometry-based (nothing rests on it, the path is clear)"
        }
    }
}

/// The model-free rows every table ends with.
struct BaselineRows<'a> {
    task: Task,
    simulation: &'a [NamedReport],
    sea: Option<&'a Report>,
    geometry: &'a Report,
    random: &'a Report,
    pick_any: &'a Report,
}

/// The rows every table ends with: simulation-based, SEA (deletion), geometry-based, Random,
/// Pick Any.
fn baseline_rows<'a>(b: &BaselineRows<'a>) -> Vec<(String, &'a Report)> {
    let mut rows: Vec<(String, &Report)> = b
        .simulation
        .iter()
        .map(|s| (s.name.clone(), &s.report))
        .collect();
    if let Some(sea) = b.sea {
        rows.push((SEA_ROW.into(), sea));
    }
    rows.push((geometry_row_name(b.task).into(), b.geometry));
    rows.push(("random assignment".into(), b.random));
    rows.push(("pick any".into(), b.pick_any));
    rows
}

/// The name of output `j` of `task`'s target.
fn output_name(task: Task, j: usize) -> String {
    match task {
        Task::Agnostic => "deletion".into(),
        Task::Directions | Task::DirectionsContinuous => ["UP", "FW", "BK", "LF", "RT"]
            .get(j)
            .map_or_else(|| format!("output {j}"), |d| (*d).to_string()),
    }
}

/// The multi-view network's confusion matrix and per-class precision and recall, per output
/// (binary tasks; nothing for an empty list).
fn class_lines(task: Task, classes: &[ClassStats]) -> Vec<String> {
    if classes.is_empty() {
        return Vec::new();
    }
    let mut out = vec![
        String::new(),
        "per class, multi-view (MVCNN): rows the truth, columns the prediction (safe = label 1, \
         a prediction ≥ 0.5):"
            .into(),
        format!(
            "  {:<8} {:<7} {:>9} {:>11} {:>9} {:>7}",
            "output", "truth", "pred safe", "pred unsafe", "precision", "recall"
        ),
    ];
    for c in classes {
        out.push(format!(
            "  {:<8} {:<7} {:>9} {:>11} {:>9.3} {:>7.3}",
            output_name(task, c.output),
            "safe",
            c.tp,
            c.fn_,
            c.precision_safe,
            c.recall_safe
        ));
        out.push(format!(
            "  {:<8} {:<7} {:>9} {:>11} {:>9.3} {:>7.3}",
            "", "unsafe", c.fp, c.tn, c.precision_unsafe, c.recall_unsafe
        ));
    }
    out
}

/// The "by parameter" block: weighted F1 per (scene type, size parameter), of the network when
/// `model`, and of the geometry-based baseline.
fn by_param_lines(task: Task, groups: &[GroupReport], model: bool) -> Vec<String> {
    if groups.is_empty() {
        return Vec::new();
    }
    let what = if task == Task::Agnostic {
        "weighted F1"
    } else {
        "weighted F1, mean over the directions"
    };
    let mut head = format!("  {:<8} {:>5} {:>8}", "kind", "param", "samples");
    if model {
        head.push_str(&format!(" {:>11}", "MVCNN w-F1"));
    }
    head.push_str(&format!(" {:>14}", "geometry w-F1"));
    let mut out = vec![String::new(), format!("by parameter ({what}):"), head];
    for g in groups {
        let mut line = format!("  {:<8} {:>5} {:>8}", g.kind, g.param, g.samples);
        if model {
            line.push_str(&format!(" {:>11.3}", g.multi_view.mean_f1));
        }
        line.push_str(&format!(" {:>14.3}", g.geometry.mean_f1));
        out.push(line);
    }
    out
}

fn print_table(e: &Evaluation) {
    let mut rows = vec![
        ("multi-view (MVCNN)".to_string(), &e.multi_view),
        ("multi-view (mean)".to_string(), &e.mean_aggregation),
    ];
    if let Some(best) = e.single_view.get(e.best_single_view) {
        rows.push((
            format!("single-view (best: cam {})", e.best_single_view),
            best,
        ));
    }
    rows.extend(baseline_rows(&BaselineRows {
        task: e.task,
        simulation: &e.simulation,
        sea: e.sea.as_ref(),
        geometry: &e.geometry,
        random: &e.random,
        pick_any: &e.pick_any,
    }));
    print_rows(&e.split, e.multi_view.samples, e.task, &rows);
    if let Some(c) = &e.calibration {
        for line in calibration_lines(c, e.trained_target) {
            println!("{line}");
        }
    }
    for line in class_lines(e.task, &e.classes)
        .into_iter()
        .chain(by_param_lines(e.task, &e.by_param, true))
    {
        println!("{line}");
    }
}

/// The calibration block under `farm eval`'s table (binary tasks).
fn calibration_lines(c: &Calibration, trained: TargetKind) -> Vec<String> {
    let mut out = vec![
        String::new(),
        format!(
            "calibration of multi-view (MVCNN), trained towards {} targets ({} entries, {} bins):",
            trained.name(),
            c.entries,
            c.bins
        ),
        format!("  ECE against the nominal label {:>8.4}", c.ece),
    ];
    match (c.ece_p_safe, c.brier_p_safe) {
        (Some(ece), Some(brier)) => {
            out.push(format!("  ECE against p_safe            {ece:>8.4}"));
            out.push(format!("  Brier against p_safe          {brier:>8.4}"));
        }
        _ => out.push("  (no p_safe on the split's labels: no figures against it)".into()),
    }
    out
}

/// Runs `farm eval`.
pub fn eval_cmd(args: EvalArgs) -> anyhow::Result<()> {
    let noises: Vec<PerceptionNoise> = match args.simulation {
        SimulationArg::Sweep => PerceptionNoise::sweep().to_vec(),
        SimulationArg::Default => vec![PerceptionNoise::DEFAULT],
        SimulationArg::None => Vec::new(),
    };
    // A dataset the labeller cannot regenerate (made from scene files, or by a farm whose job
    // spec this one does not read) still gets every other row: the rows are skipped, with why.
    let simulation = |task: Task| -> anyhow::Result<Vec<NamedReport>> {
        match super::baselines::simulation_rows(
            &args.data,
            &args.split,
            task,
            &noises,
            args.simulation_limit,
        ) {
            Ok(rows) => Ok(rows.into_iter().map(|r| r.named).collect()),
            Err(e) if e.downcast_ref::<farm_trainer::TrainerError>().is_some() => Err(e),
            Err(e) => {
                eprintln!("farm eval: the simulation-based baseline is skipped: {e:#}");
                Ok(Vec::new())
            }
        }
    };
    let effect_run = args
        .run
        .as_deref()
        .is_some_and(farm_trainer::effect_run::is_effect_run);
    if effect_run || args.task == Some(TaskArg::EffectMask) {
        return super::effect::eval_effect_cmd(
            &args.data,
            args.run.as_deref(),
            args.gate.as_deref(),
            &args.split,
            args.json,
            args.device.open()?,
        );
    }
    let Some(run) = &args.run else {
        // No model: the baselines alone (clap requires --task without --run).
        let task = args.task.and_then(TaskArg::mvcnn).unwrap_or(Task::Agnostic);
        let mut b = evaluate_baselines(&args.data, &args.split, task)?;
        b.simulation = simulation(task)?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&b)?);
        } else {
            let rows = baseline_rows(&BaselineRows {
                task: b.task,
                simulation: &b.simulation,
                sea: b.sea.as_ref(),
                geometry: &b.geometry,
                random: &b.random,
                pick_any: &b.pick_any,
            });
            print_rows(&b.split, b.samples, b.task, &rows);
            for line in by_param_lines(b.task, &b.by_param, false) {
                println!("{line}");
            }
        }
        return Ok(());
    };
    let dev = args.device.open()?;
    super::tune_allocator();
    let (model, info) = load(run, &dev)?;
    let mut e = evaluate(&model, &info, &args.data, &args.split, &dev)?;
    e.simulation = simulation(e.task)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&e)?);
    } else {
        print_table(&e);
    }
    Ok(())
}
