//! `farm label`: generate (or read) scenes, label them, write JSON Lines and a summary.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use farm_dataset::AtomicFile;
use indicatif::{ProgressBar, ProgressStyle};

use farm_plan::{SceneOutcome, Summary};
use farm_worker::run_scenes;

use super::job_args::SceneArgs;

/// Arguments of `farm label`.
#[derive(Debug, Args)]
pub struct LabelArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Write one JSON record per scenario here (written whole, then renamed into place).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Write the summary as JSON here.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// Labelling threads (default: all cores).
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// Runs `farm label`.
pub fn run(args: LabelArgs) -> anyhow::Result<()> {
    let (spec, sources) = args.scene.resolve()?;
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);

    // Records go to a temporary file beside the target and are renamed into place only when
    // the run succeeds: a failed or interrupted run never leaves a half file under the name.
    let mut writer = match &args.out {
        Some(path) => Some(
            AtomicFile::create(path).with_context(|| format!("cannot write {}", path.display()))?,
        ),
        None => None,
    };
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(sources.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} scenes {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let started = Instant::now();
    let mut summary = Summary::default();
    run_scenes(&spec, &sources, threads, |outcome| -> anyhow::Result<()> {
        summary.add_with(&outcome, &spec.label);
        if let Some(w) = writer.as_mut() {
            if let SceneOutcome::Labelled { scenarios, .. } = &outcome {
                for s in scenarios {
                    serde_json::to_writer(&mut *w, s)?;
                    w.write_all(b"\n")?;
                }
            }
        }
        if let SceneOutcome::Rejected { id, key, reason } = &outcome {
            tracing::info!(scene = id.0, kind = %key.kind, param = key.param, ordinal = key.ordinal, reason = ?reason, "scene rejected");
        }
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    summary.elapsed_s = started.elapsed().as_secs_f64();
    if let Some(w) = writer {
        let shown = w.dest().display().to_string();
        w.commit()
            .with_context(|| format!("cannot write {shown}"))?;
    }
    if let Some(path) = &args.summary {
        let text = serde_json::to_string_pretty(&summary)?;
        farm_dataset::atomic::write(path, text.as_bytes())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    print!("{}", summary.table());
    if let Some(path) = &args.out {
        println!("labels: {}", path.display());
    }
    Ok(())
}
