//! `farm suite run|render|compare` (docs/evaluation.md): one command per thesis table. `run`
//! regenerates the suite's data at today's generator version (kept in its work directory and
//! reused while the resolved job is the same), trains one model per seed for exactly the
//! suite's epochs, evaluates each beside the baselines, and writes `results/<name>.json`;
//! `render` regenerates the docs' tables from those files; `compare` says whether a re-run
//! landed inside a committed run's intervals.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand};

use farm_dataset::{Location, Manifest};
use farm_plan::results::{DataFacts, SuiteResults, Walls};
use farm_plan::suite::SuiteSpec;
use farm_plan::JobSpec;
use farm_trainer::eval::{evaluate, load, Evaluation};
use farm_trainer::model::{TargetKind, Task, Variant};
use farm_trainer::train::{train, EpochRow, Progress, TrainConfig, ViewMode};
use farm_worker::generate;

mod docs;
mod effect;
mod git;
mod set;
mod sizes;

use super::choices::DeviceArg;
use super::InputError;

/// Arguments of `farm suite`.
#[derive(Debug, Args)]
pub struct SuiteArgs {
    #[command(subcommand)]
    command: SuiteCommand,
}

#[derive(Debug, Subcommand)]
enum SuiteCommand {
    /// Regenerate a suite's data, train every seed for its epochs, evaluate, write
    /// results/<name>.json; several suites (`suites/*.toml`) run one after another.
    Run(RunArgs),
    /// Regenerate the tables of a markdown file from results documents (between each suite's
    /// `<!-- suite NAME -->` markers).
    Render(RenderArgs),
    /// Whether a re-run's headline figures fall inside a committed run's 95 % intervals.
    Compare(CompareArgs),
}

#[derive(Debug, Clone, Args)]
pub(super) struct RunArgs {
    /// The suite files (suites/*.toml): every one is read and checked before any runs.
    #[arg(required = true)]
    suites: Vec<PathBuf>,
    /// Work directory: the data, the held-out data and one run per seed (default
    /// out/suites/<name>; with several suites, DIR/<name>; suites with the same data and
    /// held-out jobs share the first one's). Data and runs already there are reused while
    /// their settings match.
    #[arg(long, value_name = "DIR")]
    work: Option<PathBuf>,
    /// Where results/<name>.json goes.
    #[arg(long, value_name = "DIR", default_value = "results")]
    results: PathBuf,
    /// Labelling and rendering threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Train and evaluate here instead of the suite's `train.device` (`cpu`, `cuda`): e.g.
    /// a GPU suite tried on the CPU.
    #[arg(long)]
    device: Option<String>,
    /// Run from a checkout with uncommitted changes: the results document records their
    /// sha256 and its table says it names no reproducible commit.
    #[arg(long)]
    allow_dirty: bool,
}

#[derive(Debug, Args)]
struct RenderArgs {
    /// Results documents (results/*.json).
    #[arg(required = true)]
    results: Vec<PathBuf>,
    /// The markdown files whose blocks to regenerate (repeat the flag for several).
    #[arg(long, value_name = "FILE", required = true)]
    doc: Vec<PathBuf>,
    /// Change nothing; exit 1 when a block differs from its results document.
    #[arg(long)]
    check: bool,
}

#[derive(Debug, Args)]
struct CompareArgs {
    /// The committed results document.
    committed: PathBuf,
    /// The re-run's.
    rerun: PathBuf,
}

/// Runs `farm suite`.
pub fn run(args: SuiteArgs) -> anyhow::Result<()> {
    match args.command {
        SuiteCommand::Run(a) => set::run(a),
        SuiteCommand::Render(a) => docs::render(a),
        SuiteCommand::Compare(a) => docs::compare(a),
    }
}

/// Prints one line per epoch to stderr.
pub(super) struct EpochLines {
    pub(super) seed: u64,
}

impl Progress for EpochLines {
    fn epoch_end(&mut self, r: &EpochRow, best: bool) {
        eprintln!(
            "farm suite: seed {} epoch {:>3}  train loss {:.4}  val loss {:.4}  val w-F1 {:.3}  {:.0} s{}",
            self.seed,
            r.epoch,
            r.train_loss,
            r.val_loss,
            r.val.mean_f1,
            r.elapsed_s,
            if best { "  (best)" } else { "" }
        );
    }
}

pub(super) fn read_results(path: &Path) -> anyhow::Result<SuiteResults> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {shown}"))?;
    Ok(SuiteResults::parse(&shown, &text)?)
}

pub(super) fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    farm_dataset::atomic::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// The dataset of `job` in `dir`: reused when `dir` holds a finished dataset of the same
/// resolved job (recorded beside it), built otherwise. Returns its manifest and the build time.
pub(super) fn dataset(
    suite: &str,
    job: &JobSpec,
    dir: &Path,
    threads: usize,
) -> anyhow::Result<(Manifest, f64)> {
    let mut job = job.clone();
    job.out = Some(dir.display().to_string());
    let resolved = job.resolve(&format!("{suite} [data]"))?;
    let stored = resolved.to_stored()?;
    let record = dir.with_extension("job.toml");
    let finished = dir.join(farm_dataset::MANIFEST_NAME).exists();
    let seconds = dir.with_extension("seconds");
    if finished && std::fs::read_to_string(&record).ok().as_deref() == Some(stored.as_str()) {
        eprintln!("farm suite: reusing the dataset in {}", dir.display());
        // Its build time as measured when it was built.
        let built = std::fs::read_to_string(&seconds)
            .ok()
            .and_then(|t| t.trim().parse::<f64>().ok())
            .unwrap_or(0.0);
        return Ok((Manifest::read(dir)?, built));
    }
    if dir.exists() {
        return Err(InputError(format!(
            "{}: holds data of another job (or an unfinished build); remove it to regenerate, \
             or pass another --work",
            dir.display()
        ))
        .into());
    }
    eprintln!("farm suite: generating {}", dir.display());
    let t = Instant::now();
    let m = generate::build(&resolved.generation, &resolved.dataset_config(threads), dir)?;
    let took = t.elapsed().as_secs_f64();
    write_atomic(&seconds, format!("{took:.3}\n").as_bytes())?;
    write_atomic(&record, stored.as_bytes())?;
    Ok((m, took))
}

/// A run in `out`: reused when it holds a best model and its record (`<out>.done.json`) is
/// `settings` byte for byte, returning the training time `recorded` reads from it; else
/// trained afresh by `train` (an interrupted or outdated run of the suite's own work
/// directory is removed first), returning the wall time.
pub(super) fn reuse_or_train(
    out: &Path,
    settings: &str,
    recorded: impl FnOnce() -> anyhow::Result<f64>,
    train: impl FnOnce() -> anyhow::Result<()>,
) -> anyhow::Result<f64> {
    let record = out.with_extension("done.json");
    if out.join(farm_trainer::run_dir::BEST).exists()
        && std::fs::read_to_string(&record).ok().as_deref() == Some(settings)
    {
        eprintln!("farm suite: reusing the run in {}", out.display());
        return recorded();
    }
    if out.exists() {
        std::fs::remove_dir_all(out).with_context(|| format!("removing {}", out.display()))?;
    }
    let t = Instant::now();
    train()?;
    write_atomic(&record, settings.as_bytes())?;
    Ok(t.elapsed().as_secs_f64())
}

/// One training run of the MVCNN (see [`reuse_or_train`]); the recorded time is the trainer's
/// own (validation excluded).
pub(super) fn trained(
    cfg: &TrainConfig,
    seed: u64,
    dev: &candle_core::Device,
) -> anyhow::Result<f64> {
    reuse_or_train(
        &cfg.out,
        &serde_json::to_string_pretty(cfg)?,
        || Ok(farm_trainer::run_dir::read_info(&cfg.out)?.train_seconds),
        || {
            train(cfg, dev, &mut EpochLines { seed })?;
            Ok(())
        },
    )
}

fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// What every suite run has before its training: the suite, its data and the device.
pub(super) struct Setup {
    pub(super) started: Instant,
    pub(super) tree: git::Tree,
    pub(super) spec: SuiteSpec,
    pub(super) shown: String,
    pub(super) work: PathBuf,
    pub(super) threads: usize,
    pub(super) manifest: Manifest,
    pub(super) data_s: f64,
    pub(super) heldout: bool,
    pub(super) data: Location,
    pub(super) heldout_data: Location,
    pub(super) dev: candle_core::Device,
}

impl Setup {
    /// The results document's fields every task fills the same way.
    pub(super) fn results(
        &self,
        walls: (f64, f64),
        data: DataFacts,
        task: &str,
        metric: &str,
        outputs: Vec<String>,
    ) -> SuiteResults {
        let spec = &self.spec;
        SuiteResults {
            suite: spec.name.clone(),
            title: spec.title.clone(),
            thesis: spec.thesis.clone(),
            suite_file: self.shown.clone(),
            generator_version: self.manifest.generator_version.clone(),
            commit: self.tree.commit.clone(),
            diff_sha256: self.tree.diff_sha256.clone(),
            cpu: cpu_model(),
            cores: self.threads,
            wall_s: Walls {
                data_s: self.data_s,
                train_s: walls.0,
                eval_s: walls.1,
                total_s: self.started.elapsed().as_secs_f64(),
            },
            data,
            task: task.into(),
            metric: metric.into(),
            outputs,
            epochs: spec.train.epochs,
            seeds: spec.train.seeds.clone(),
            bootstrap_rounds: spec.eval.bootstrap_rounds,
            rows: Vec::new(),
            thesis_rows: spec.thesis_rows.clone(),
            by_param: Vec::new(),
            by_size: Vec::new(),
            classes: Vec::new(),
            calibration_ece: None,
            differences: Vec::new(),
        }
    }

    /// Scenarios per split: train, val, test.
    pub(super) fn split_scenarios(&self) -> [u64; 3] {
        let n = |name: &str| self.manifest.splits.get(name).map_or(0, |s| s.scenarios);
        [n("train"), n("val"), n("test")]
    }

    /// The data job's seed.
    pub(super) fn seed(&self) -> anyhow::Result<u64> {
        Ok(farm_plan::metadata::manifest_generation(&self.manifest)?.seed)
    }
}

/// Checks, writes and prints a suite's results. Data reused from an earlier invocation that
/// left no record of its build time keeps the time the previous results document measured
/// for the same data (same suite, generator version and seed).
pub(super) fn publish(mut results: SuiteResults, dir: &Path) -> anyhow::Result<()> {
    let out = dir.join(format!("{}.json", results.suite));
    if results.wall_s.data_s == 0.0 {
        if let Ok(old) = read_results(&out) {
            let same = old.generator_version == results.generator_version
                && old.data.seed == results.data.seed
                && old.data.heldout_seed == results.data.heldout_seed
                && old.data.scenarios == results.data.scenarios;
            if same {
                results.wall_s.data_s = old.wall_s.data_s;
            }
        }
    }
    results
        .check()
        .map_err(|m| anyhow::anyhow!("the suite's own results are inconsistent: {m}"))?;
    write_atomic(&out, serde_json::to_string_pretty(&results)?.as_bytes())?;
    print!("{}", results.markdown());
    println!("results: {}", out.display());
    Ok(())
}

fn setup(a: &RunArgs, suite: &Path, spec: SuiteSpec, tree: &git::Tree) -> anyhow::Result<Setup> {
    let started = Instant::now();
    let tree = tree.clone();
    let shown = suite.display().to_string();
    let work = a
        .work
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/suites").join(&spec.name));
    super::local_only("--work", &work, "a suite's work directory is local")?;
    let dev = device(a, &spec)?;
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let (manifest, mut data_s) = dataset(&shown, &spec.data, &work.join("data"), threads)?;
    let heldout = match spec.heldout_job() {
        Some(job) => {
            data_s += dataset(&shown, &job, &work.join("heldout"), threads)?.1;
            true
        }
        None => false,
    };
    let data = Location::parse(&work.join("data").display().to_string())?;
    let heldout_data = Location::parse(&work.join("heldout").display().to_string())?;
    super::tune_allocator();
    Ok(Setup {
        started,
        tree,
        spec,
        shown,
        work,
        threads,
        manifest,
        data_s,
        heldout,
        data,
        heldout_data,
        dev,
    })
}

/// The device a suite trains on (`--device`, else its `train.device`), opened.
pub(super) fn device(a: &RunArgs, spec: &SuiteSpec) -> anyhow::Result<candle_core::Device> {
    match a.device.as_deref().unwrap_or(&spec.train.device) {
        "cuda" => DeviceArg::Cuda,
        "cpu" => DeviceArg::Cpu,
        other => return Err(InputError(format!("--device {other}: expected cpu or cuda")).into()),
    }
    .open()
}

/// A suite's trainer task and network, checked (`None` for the effect-mask task).
pub(super) fn task_of(suite: &Path, spec: &SuiteSpec) -> anyhow::Result<Option<(Task, Variant)>> {
    let shown = suite.display().to_string();
    if spec.train.task == effect::TASK {
        return Ok(None);
    }
    let task = Task::from_name(&spec.train.task).map_err(|e| {
        InputError(format!(
            "{shown}: train.task: {e}; or `{}` (Table 5.6)",
            effect::TASK
        ))
    })?;
    let variant = Variant::from_name(&spec.train.model)
        .map_err(|e| InputError(format!("{shown}: train.model: {e}")))?;
    Ok(Some((task, variant)))
}

/// Runs one suite, its settings checked (`set::run`), in the checkout `tree`.
pub(super) fn run_suite(
    a: &RunArgs,
    suite: &Path,
    spec: SuiteSpec,
    tree: &git::Tree,
) -> anyhow::Result<()> {
    let Some((task, variant)) = task_of(suite, &spec)? else {
        return effect::run(setup(a, suite, spec, tree)?, &a.results);
    };
    let target = match spec.train.target.as_str() {
        "p_safe" => TargetKind::PSafe,
        _ => TargetKind::Nominal,
    };
    let st = setup(a, suite, spec, tree)?;
    let (spec, data, dev) = (&st.spec, &st.data, &st.dev);
    let (mut train_s, mut eval_s) = (0.0, 0.0);
    let (mut evals, mut held): (Vec<Evaluation>, Vec<Evaluation>) = (Vec::new(), Vec::new());
    // The largest fraction is the table's model; smaller ones are its data-size curve.
    let fractions = &spec.train.fractions;
    let full = fractions.last().copied().unwrap_or(1.0);
    let mut curve: Vec<(f64, Vec<Evaluation>)> = Vec::new();
    // One run's settings: the suite's, for `seed`, in `<work>/runs/<name>`.
    let config = |name: &str, seed: u64| {
        let mut cfg = TrainConfig::new(data.clone(), st.work.join("runs").join(name), task);
        cfg.variant = variant;
        cfg.views = ViewMode::Multi;
        cfg.epochs = spec.train.epochs;
        cfg.minutes = None;
        cfg.batch = spec.train.batch;
        cfg.lr = spec.train.lr;
        cfg.seed = seed;
        cfg.decay = spec.train.decay;
        cfg.target = target;
        cfg
    };
    for &fraction in fractions {
        let mut at_fraction = Vec::new();
        for &seed in &spec.train.seeds {
            let run_name = if fraction >= 1.0 {
                format!("{}-seed-{seed}", spec.name)
            } else {
                format!("{}-f{:.0}-seed-{seed}", spec.name, fraction * 100.0)
            };
            let mut cfg = config(&run_name, seed);
            cfg.scene_fraction = fraction;
            train_s += trained(&cfg, seed, dev)?;
            let t = Instant::now();
            let (model, info) = load(&cfg.out, dev)?;
            at_fraction.push(evaluate(&model, &info, data, &spec.eval.split, dev)?);
            if st.heldout && fraction == full {
                held.push(evaluate(&model, &info, &st.heldout_data, "test", dev)?);
            }
            eval_s += t.elapsed().as_secs_f64();
        }
        if fraction == full {
            evals = at_fraction;
        } else {
            curve.push((fraction, at_fraction));
        }
    }
    // The thesis' single-view network, a network of its own (`train.single_view_network`).
    let mut own_views = Vec::new();
    if spec.train.single_view_network {
        for &seed in &spec.train.seeds {
            let mut cfg = config(&format!("{}-single-view-seed-{seed}", spec.name), seed);
            cfg.views = ViewMode::Single;
            train_s += trained(&cfg, seed, dev)?;
            let t = Instant::now();
            let (model, info) = load(&cfg.out, dev)?;
            own_views.push(evaluate(&model, &info, data, &spec.eval.split, dev)?);
            eval_s += t.elapsed().as_secs_f64();
        }
    }
    // Table 5.7: trained on the other sizes, tested on each (`train.leave_one_size_out`).
    let by_size = sizes::runs(&st, &config, &evals)?;
    train_s += by_size.train_s;
    eval_s += by_size.eval_s;
    let t = Instant::now();
    let rounds = spec.eval.bootstrap_rounds;
    let mut rows = farm_trainer::suite::rows(&evals, &held, &spec.eval.split, rounds, 0);
    rows.extend(farm_trainer::suite::own_view_rows(
        &own_views,
        &spec.eval.split,
    ));
    for (fraction, at) in &curve {
        rows.extend(farm_trainer::suite::curve_row(
            at,
            &spec.eval.split,
            *fraction,
            rounds,
            0,
        ));
    }
    if spec.eval.simulation_sample > 0 {
        for r in super::baselines::simulation_rows(
            data,
            &spec.eval.split,
            task,
            &[farm_worker::perceived::PerceptionNoise::DEFAULT],
            Some(spec.eval.simulation_sample),
        )? {
            rows.push(farm_trainer::suite::sampled_row(
                &format!(
                    "{} [stratified sample of {}]",
                    r.named.name, r.named.report.samples
                ),
                &spec.eval.split,
                task,
                &r.scored,
                &r.pred,
                rounds,
                0,
            ));
        }
    }
    // The same predictions at the thesis' class balance, beside the rule (issue 48).
    let (balanced, balanced_diffs) = farm_trainer::suite::at_balance(
        &evals,
        &spec.eval.split,
        &spec.eval.thesis_balance,
        rounds,
        0,
    );
    rows.extend(balanced);
    eval_s += t.elapsed().as_secs_f64();
    let first = evals
        .first()
        .ok_or_else(|| InputError(format!("{}: train.seeds: no seed was trained", st.shown)))?;
    let (scored, scored_scenes) = farm_trainer::suite::scored_counts(first);
    let facts = DataFacts {
        seed: st.seed()?,
        scenarios: st.split_scenarios(),
        split: spec.eval.split.clone(),
        scored,
        scored_scenes,
        heldout_seed: spec.heldout.as_ref().map(|h| h.seed),
        heldout_scored: held
            .first()
            .map(|e| farm_trainer::suite::scored_counts(e).0),
    };
    let mut results = st.results(
        (train_s, eval_s),
        facts,
        task.name(),
        farm_trainer::suite::metric_name(task),
        farm_trainer::suite::outputs(task),
    );
    results.rows = rows;
    results.by_param = farm_trainer::suite::by_param(&evals);
    results.by_size = by_size.rows;
    results.classes = farm_trainer::suite::classes(&evals);
    results.calibration_ece = farm_trainer::suite::calibration_ece(&evals);
    results.differences =
        farm_trainer::suite::differences(&evals, &curve, &spec.eval.split, rounds, 0);
    results.differences.extend(balanced_diffs);
    publish(results, &a.results)
}
