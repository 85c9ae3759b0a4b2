//! `farm local`: a coordinator and one worker per core on this machine, one job.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;

use farm_coordinator::local::{run_local, LocalConfig, LocalOutcome};
use farm_dataset::Location;

use super::super::job_args::SceneArgs;
use super::super::InputError;
use super::{runtime, Bars};

/// Arguments of `farm local`.
#[derive(Debug, Args)]
pub struct LocalArgs {
    /// The job: a spec or a preset, with the same field flags as `farm label`, `render` and
    /// `generate`.
    #[command(flatten)]
    scene: SceneArgs,
    /// Output directory, or s3://bucket/prefix, gs://bucket/prefix (overrides the spec's `out`).
    #[arg(long, value_name = "DIR|URL")]
    out: Option<String>,
    /// Where the coordinator keeps its state and the worker logs [default: <out>/.farm; for an
    /// object-store output .farm-state/... in the current directory].
    #[arg(long, value_name = "DIR")]
    state: Option<PathBuf>,
    /// Worker processes (default: one per core).
    #[arg(long)]
    workers: Option<usize>,
    /// Threads per worker for label tasks.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Continue the unfinished job recorded in the output directory.
    #[arg(long)]
    resume: bool,
    /// Print the final summary as JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `farm local`.
pub fn local(args: LocalArgs) -> anyhow::Result<()> {
    let mut job = args.scene.generated_job_spec("local")?;
    if args.out.is_some() {
        job.out = args.out.clone();
    }
    if job.out.is_none() {
        return Err(
            InputError("farm local needs --out DIR (or a job file with `out`)".into()).into(),
        );
    }
    let shown = args.scene.shown();
    let spec = job.resolve(&shown).map_err(|e| InputError(e.to_string()))?;
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if workers == 0 || workers > 256 {
        return Err(InputError("--workers: expected 1 to 256".into()).into());
    }
    let out = spec.out.clone();
    let cfg = LocalConfig {
        spec,
        workers,
        threads: args.threads,
        resume: args.resume,
        state_dir: args.state.clone(),
        exe: std::env::current_exe()?,
    };
    let bars = Bars::new();
    let outcome = runtime()?
        .block_on(run_local(cfg, |s| bars.update(s), async {
            let _ = tokio::signal::ctrl_c().await;
        }))
        .map_err(|e| match e {
            farm_coordinator::CoordError::Spec { .. } => InputError(e.to_string()).into(),
            e => anyhow::Error::from(e),
        })?;
    drop(bars);
    match outcome {
        LocalOutcome::Finished {
            manifest,
            elapsed,
            phases,
        }
        | LocalOutcome::Incomplete {
            manifest,
            elapsed,
            phases,
        } => {
            if args.json {
                println!("{}", serde_json::to_string_pretty(&*manifest)?);
            } else {
                print_summary(&manifest, elapsed, &phases, &out);
            }
            if manifest.quarantined.is_empty() {
                return Ok(());
            }
            Err(anyhow::anyhow!(
                "job incomplete: {} tasks quarantined; the dataset at {out} lacks their data",
                manifest.quarantined.len()
            ))
        }
        LocalOutcome::Cancelled => Err(anyhow::anyhow!("job cancelled")),
        LocalOutcome::Interrupted => {
            eprintln!(
                "stopped: leases handed back, nothing half-published; finish with the same command and --resume"
            );
            Err(anyhow::anyhow!("interrupted"))
        }
        LocalOutcome::Failed(e) => Err(anyhow::anyhow!("job failed: {e}")),
    }
}

fn print_summary(
    m: &farm_dataset::Manifest,
    elapsed: Duration,
    phases: &[(String, f64)],
    out: &Location,
) {
    let scenes: u64 = m
        .labelling
        .get("kinds")
        .and_then(|k| k.as_object())
        .map_or(0, |k| {
            k.values().filter_map(|v| v.get("scenes")?.as_u64()).sum()
        });
    super::super::inspect::print_manifest(m);
    let secs = elapsed.as_secs_f64();
    let phase_text: Vec<String> = phases
        .iter()
        .map(|(n, s)| format!("{n} {s:.1} s"))
        .collect();
    println!(
        "{scenes} scenes, {} scenarios in {secs:.1} s ({:.1} scenarios/s; {})",
        m.total_scenarios,
        m.total_scenarios as f64 / secs.max(1e-9),
        phase_text.join(", ")
    );
    if !m.quarantined.is_empty() {
        println!("quarantined ({}):", m.quarantined.len());
        for q in &m.quarantined {
            println!("  {q}");
        }
    }
    let has_labels = farm_dataset::Store::open(out)
        .and_then(|s| s.size("labels.jsonl"))
        .is_ok_and(|n| n.is_some());
    if has_labels {
        let labelled: u64 = m
            .labelling
            .get("kinds")
            .and_then(|k| k.as_object())
            .map_or(0, |k| {
                k.values()
                    .filter_map(|v| v.get("scenarios")?.as_u64())
                    .sum()
            });
        println!(
            "labels only: {labelled} scenarios in {}",
            out.join("labels.jsonl")
        );
    }
    println!("dataset: {out}");
}
