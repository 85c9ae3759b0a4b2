//! `farm bench physics|render|encode|write|read`: the benchmarks whose numbers are recorded in
//! docs/benchmarks.md.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use super::choices::{BackendArg, DeviceArg, ModelArg};

/// Arguments of `farm bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Which stage to measure.
    #[arg(value_enum)]
    stage: Stage,
    /// Generated Jenga scenes to time deletion labelling over (physics); synthetic scenes to
    /// plan (split).
    #[arg(long, default_value_t = 40)]
    scenes: u32,
    /// Targets to time the 15 extractions on.
    #[arg(long, default_value_t = 6)]
    targets: u32,
    /// Frames per measurement (render).
    #[arg(long, default_value_t = 200)]
    frames: usize,
    /// Render backend (render).
    #[arg(long, value_enum, default_value_t = BackendArg::Osmesa)]
    backend: BackendArg,
    /// Shadow map size (render).
    #[arg(long, default_value_t = 512)]
    shadow_size: u32,
    /// MSAA samples of the RGB pass (render).
    #[arg(long, default_value_t = 0)]
    msaa: u32,
    /// Dataset directory to read (read).
    #[arg(long, value_name = "DIR")]
    data: Option<PathBuf>,
    /// Split to read (read).
    #[arg(long, default_value = "train")]
    split: String,
    /// Shuffle window in scenarios (read).
    #[arg(long, default_value_t = 64)]
    buffer: u64,
    /// List every shard this many times (read; for memory against shard count).
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Scenarios per pass (write).
    #[arg(long, default_value_t = 48)]
    samples: usize,
    /// One job of this many scenes through the coordinator in process, with synthetic label
    /// results: time per stage and resident memory against its admission estimate, instead of
    /// lease round trips (coordinator).
    #[arg(long, value_name = "SCENES")]
    job_scenes: Option<u64>,
    /// Scenes per label task of that job (coordinator --job-scenes; the job spec's default).
    #[arg(long, default_value_t = 4)]
    job_scenes_per_task: u32,
    /// Simulated workers (coordinator).
    #[arg(long, default_value_t = 1000)]
    sim_workers: usize,
    /// gRPC connections they share (coordinator).
    #[arg(long, default_value_t = 16)]
    connections: usize,
    /// Simulated task run time between lease and completion, ms (coordinator; 0 = saturate).
    #[arg(long, default_value_t = 0)]
    think_ms: u64,
    /// Operators polling ListJobs and Status in a loop meanwhile (coordinator).
    #[arg(long, default_value_t = 0)]
    status_pollers: usize,
    /// Stop the simulated workers after this long, s (coordinator; 0 = at the last task).
    #[arg(long, default_value_t = 0.0)]
    seconds: f64,
    /// Jobs submitted together (coordinator); `--tasks` is per job.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Tasks to lease and complete (coordinator).
    #[arg(long, default_value_t = 20000)]
    tasks: u32,
    /// Print the results as JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// train: network size.
    #[arg(long, value_enum, default_value_t = ModelArg::Small)]
    model: ModelArg,
    /// train: scenarios per batch.
    #[arg(long, default_value_t = 32)]
    batch: usize,
    /// train: views per scenario.
    #[arg(long, default_value_t = 3)]
    views: usize,
    /// train: view side (px).
    #[arg(long, default_value_t = 64)]
    side: usize,
    /// train: timed batches.
    #[arg(long, default_value_t = 10)]
    steps: usize,
    /// train: the kernels (default: the fast CPU kernels for the small model, candle's ops
    /// otherwise).
    #[arg(long, value_enum)]
    kernels: Option<KernelsArg>,
    /// train: where to run it (`cuda` needs a build with `--features cuda` and a GPU).
    #[arg(long, value_enum, default_value_t = DeviceArg::Cpu)]
    device: DeviceArg,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum KernelsArg {
    /// The farm's CPU kernels.
    Fast,
    /// candle's own ops (the reference).
    Candle,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Stage {
    /// Rapier stepping, settling, deletion and extraction labels.
    Physics,
    /// MuJoCo RGB and segmentation passes against the bare render loop.
    Render,
    /// RGB storage: raw + zstd (as in shards) against PNG, by size and speed.
    Encode,
    /// Shard writing on real renders (rendering not timed).
    Write,
    /// Dataset reading: decode and the trainer's loader, with peak memory.
    Read,
    /// The coordinator alone: lease round trips over loopback gRPC with simulated workers; with
    /// --job-scenes, one job's memory and stage times in process.
    Coordinator,
    /// The MVCNN on synthetic batches: forward passes and training steps per second.
    Train,
    /// The split planner on synthetic label classes of --scenes scenes: time and peak memory.
    Split,
}

/// Runs the benchmark on one thread.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.stage {
        Stage::Physics => {
            let r = farm_lab::bench::physics::physics(args.scenes, args.targets);
            if args.json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                print!("{}", r.table());
            }
        }
        Stage::Split => {
            let r = farm_lab::bench::split::split(u64::from(args.scenes), 1)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Stage::Encode => {
            let r = farm_lab::bench::encode::encode(Default::default(), 8)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Stage::Write => {
            let dir = tempfile::tempdir()?;
            let r = farm_lab::bench::write::write(dir.path(), args.samples, 5)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Stage::Read => {
            let data = args.data.ok_or_else(|| {
                super::InputError("farm bench read: --data DIR is required".into())
            })?;
            let tmp = tempfile::tempdir()?;
            let dir = if args.repeat > 1 {
                farm_lab::bench::read::replicate(&data, args.repeat, tmp.path())?;
                tmp.path().to_path_buf()
            } else {
                data
            };
            let r = farm_lab::bench::read::read(&dir, &args.split, args.buffer)?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Stage::Coordinator if args.job_scenes.is_some() => {
            let dir = tempfile::tempdir()?;
            let scenes = args.job_scenes.unwrap_or(0);
            let r = farm_lab::bench::job_memory::job_memory(
                dir.path(),
                scenes,
                args.job_scenes_per_task,
            )?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Stage::Coordinator => {
            let r = farm_lab::bench::coordinator::run_blocking(
                &farm_lab::bench::coordinator::CoordLoad {
                    workers: args.sim_workers,
                    connections: args.connections,
                    jobs: args.jobs,
                    tasks: args.tasks,
                    think_ms: args.think_ms,
                    status_pollers: args.status_pollers,
                    seconds: args.seconds,
                },
            )?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Stage::Train => {
            let variant = farm_trainer::model::Variant::from(args.model);
            let dev = args.device.open()?;
            super::tune_allocator();
            let r = farm_lab::bench::train::bench_model(
                &dev,
                variant,
                args.batch,
                args.views,
                args.side,
                args.steps,
                args.kernels.map(|k| match k {
                    KernelsArg::Fast => farm_trainer::model::Kernels::Fast,
                    KernelsArg::Candle => farm_trainer::model::Kernels::Candle,
                }),
            )?;
            println!("{}", serde_json::to_string_pretty(&r)?);
        }
        Stage::Render => {
            let cfg = farm_plan::render_config::RenderConfig {
                backend: farm_plan::render_config::Backend::from(args.backend),
                shadow_size: args.shadow_size,
                msaa_samples: args.msaa,
                ..Default::default()
            };
            let r = farm_lab::bench::render::render(cfg, args.frames.max(10))?;
            if args.json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                print!("{}", r.table());
            }
        }
    }
    Ok(())
}
