//! `farm generate`: a whole dataset in this process, from the same job spec `farm local` and
//! `farm submit` take (a job file and/or flags).

use std::path::PathBuf;

use clap::Args;

use farm_plan::split::Balance;
use farm_worker::generate;

use super::choices::BackendArg;
use super::inspect::print_manifest;
use super::job_args::SceneArgs;
use super::InputError;

/// Arguments of `farm generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Output directory, must not hold a finished dataset (`out`).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// `none` or `equal`: 50/50 per split by downsampling the majority class (`split.balance`).
    #[arg(long)]
    balance: Option<String>,
    /// Most scenarios per shard (`shards.scenarios_per_shard`).
    #[arg(long)]
    scenarios_per_shard: Option<u32>,
    /// Target shard size in MiB; a shard closes at the first scenario past it
    /// (`shards.target_mib`).
    #[arg(long)]
    shard_mib: Option<u64>,
    /// Render backend (`render.backend`).
    #[arg(long, value_enum)]
    backend: Option<BackendArg>,
    /// Labelling threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

/// Runs `farm generate`.
pub fn generate(args: GenerateArgs) -> anyhow::Result<()> {
    let mut spec = args.scene.generated_job_spec("generate")?;
    if let Some(out) = &args.out {
        super::local_only(
            "--out",
            out,
            "to write to object storage run `farm local --out s3://bucket/prefix` (or submit a job)",
        )?;
        spec.out = Some(out.display().to_string());
    }
    if let Some(b) = &args.balance {
        spec.split.balance = match b.as_str() {
            "none" => Balance::None,
            "equal" => Balance::Equal,
            other => {
                return Err(InputError(format!(
                    "--balance: unknown `{other}`; expected none or equal"
                ))
                .into())
            }
        };
    }
    if let Some(n) = args.scenarios_per_shard {
        spec.shards.scenarios_per_shard = n;
    }
    if let Some(m) = args.shard_mib {
        spec.shards.target_mib = m;
    }
    if let Some(b) = args.backend {
        spec.render.backend = b.into();
    }
    let resolved = spec.resolve(&args.scene.shown())?;
    let Some(out) = resolved.out.as_local().map(|p| p.to_path_buf()) else {
        return Err(InputError(format!(
            "out: {}: farm generate writes a directory; to write to object storage run \
             `farm local --out s3://bucket/prefix` (or submit a job)",
            resolved.out
        ))
        .into());
    };
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let started = std::time::Instant::now();
    let m = generate::build(
        &resolved.generation,
        &resolved.dataset_config(threads),
        &out,
    )?;
    print_manifest(&m);
    println!(
        "{} scenarios in {:.1} s: {}",
        m.total_scenarios,
        started.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}
