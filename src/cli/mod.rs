//! Subcommands and the mapping from errors to exit codes (2 = bad input, 1 = anything else).

mod baselines;
mod bench;
mod choices;
mod cluster;
mod effect;
mod generate;
mod inspect;
mod job_args;
mod label;
mod render;
mod suite;
mod train;

use clap::{Parser, Subcommand};

/// Training-data farm for robot physics-intuition models.
#[derive(Debug, Parser)]
#[command(name = "farm", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Generate scenes and label every scenario in Rapier (physics only).
    Label(label::LabelArgs),
    /// Label scenes, render every scenario in MuJoCo and write PNG contact sheets.
    Render(render::RenderArgs),
    /// Generate a whole dataset in this process: labels, splits, rendered MCAP shards, manifest.
    Generate(generate::GenerateArgs),
    /// Show what a dataset or shard holds and verify its checksums and content.
    Inspect(inspect::InspectArgs),
    /// Write a shard's scenarios as PNG contact sheets.
    ExportPng(inspect::ExportPngArgs),
    /// Measure the speed of the pipeline's stages.
    Bench(bench::BenchArgs),
    /// Run a whole job on this machine: a coordinator and N worker processes.
    Local(cluster::LocalArgs),
    /// Serve jobs to workers over gRPC.
    Coordinator(cluster::CoordinatorArgs),
    /// Pull tasks from a coordinator and run them.
    Worker(cluster::WorkerArgs),
    /// Submit a job spec (TOML) to a coordinator.
    Submit(cluster::SubmitArgs),
    /// Show a job's progress.
    Status(cluster::StatusArgs),
    /// Cancel a job.
    Cancel(cluster::CancelArgs),
    /// Train the thesis' multi-view CNN on a dataset.
    Train(train::TrainArgs),
    /// Evaluate a trained model on a split, beside the thesis' baselines.
    Eval(train::EvalArgs),
    /// Evaluation suites: one command per thesis table, results as data (docs/evaluation.md).
    Suite(suite::SuiteArgs),
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Label(args) => label::run(args),
        Command::Render(args) => render::run(args),
        Command::Generate(args) => generate::generate(args),
        Command::Inspect(args) => inspect::inspect(args),
        Command::ExportPng(args) => inspect::export_png(args),
        Command::Bench(args) => bench::run(args),
        Command::Local(args) => cluster::local(args),
        Command::Coordinator(args) => cluster::coordinator(args),
        Command::Worker(args) => cluster::worker(args),
        Command::Submit(args) => cluster::submit(args),
        Command::Status(args) => cluster::status(args),
        Command::Cancel(args) => cluster::cancel(args),
        Command::Train(args) => train::train_cmd(args),
        Command::Eval(args) => train::eval_cmd(args),
        Command::Suite(args) => suite::run(args),
    }
}

/// Exit status for an error: 2 when the user's input was at fault.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    if e.downcast_ref::<farm_plan::PlanError>().is_some() {
        return 2;
    }
    if let Some(d) = e.downcast_ref::<farm_dataset::DatasetError>() {
        return if matches!(d, farm_dataset::DatasetError::Io { .. }) {
            1
        } else {
            2
        };
    }
    if let Some(t) = e.downcast_ref::<farm_trainer::TrainerError>() {
        return match t {
            farm_trainer::TrainerError::Prefetch(_)
            | farm_trainer::TrainerError::Model(_)
            | farm_trainer::TrainerError::Io { .. } => 1,
            farm_trainer::TrainerError::Dataset(farm_dataset::DatasetError::Io { .. }) => 1,
            _ => 2,
        };
    }
    match e.downcast_ref::<farm_worker::WorkerError>() {
        Some(w) if w.is_input_error() => 2,
        Some(_) => 1,
        None if e.downcast_ref::<InputError>().is_some() => 2,
        None => 1,
    }
}

/// A usage error found by the CLI itself (conflicting or missing options).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);

/// Refuses a URL where only a local directory works (it would otherwise become a folder
/// called `s3:`), pointing at the commands that take one.
pub fn local_only(flag: &str, path: &std::path::Path, instead: &str) -> Result<(), InputError> {
    let s = path.to_string_lossy();
    if s.contains("://") {
        return Err(InputError(format!(
            "{flag} {s}: expected a local directory; {instead}"
        )));
    }
    Ok(())
}

/// Keeps freed tensor buffers in the process instead of handing them back to the kernel after
/// every operation. Why: glibc returns blocks over its (adaptive) mmap threshold with `munmap`,
/// and a training step frees and re-allocates tens of MB per layer; `perf` showed page faults
/// and TLB shootdowns as the largest cost, which these settings remove (32 MiB is glibc's
/// largest mmap threshold; `farm bench train`, docs/benchmarks.md "Training the MVCNN").
pub(crate) fn tune_allocator() {
    #[cfg(target_env = "gnu")]
    // SAFETY: `mallopt` takes two integers (no pointers), is thread-safe in glibc (it takes
    // the main arena's lock), and rejects an out-of-range value by returning 0 with the setting
    // unchanged; it changes only when freed memory goes back to the kernel, never a live
    // allocation. No candle op replaces it: the cost it removes is glibc's, under every op.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}
