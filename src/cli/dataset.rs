//! `farm generate` (a whole dataset in this process) and `farm inspect` (what a dataset or
//! shard holds, with checksum verification).

use std::path::PathBuf;

use clap::Args;

use farm_dataset::{read_shard, Location, Manifest, ShardFile, Store};
use farm_worker::dataset::{self, DatasetConfig};
use farm_worker::render::{Backend, RenderConfig};
use farm_worker::split::{Balance, SplitConfig};

use super::label::{build_spec, SceneArgs};
use super::InputError;

/// Arguments of `farm generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Output directory (must not hold a finished dataset).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// `none` or `equal` (50/50 per split by downsampling the majority class).
    #[arg(long, default_value = "none")]
    balance: String,
    /// Most scenarios per shard.
    #[arg(long, default_value_t = 64)]
    scenarios_per_shard: usize,
    /// Target shard size in MiB (a shard closes at the first scenario past it).
    #[arg(long, default_value_t = 128)]
    shard_mib: u64,
    /// Render backend: osmesa or egl.
    #[arg(long, default_value = "osmesa")]
    backend: String,
    /// Labelling threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

/// Runs `farm generate`.
pub fn generate(args: GenerateArgs) -> anyhow::Result<()> {
    super::local_only(
        "--out",
        &args.out,
        "to write to object storage run `farm local --out s3://bucket/prefix` (or submit a job)",
    )?;
    let (spec, _) = build_spec(&args.scene)?;
    if args.scene_file_given() {
        return Err(InputError(
            "farm generate builds generated scenes; --scenes is for farm label / render".into(),
        )
        .into());
    }
    let balance = match args.balance.as_str() {
        "none" => Balance::None,
        "equal" => Balance::Equal,
        other => {
            return Err(InputError(format!(
                "--balance: unknown `{other}`; expected none or equal"
            ))
            .into())
        }
    };
    let cfg = DatasetConfig {
        render: RenderConfig {
            backend: Backend::from_name(&args.backend)?,
            ..RenderConfig::default()
        },
        split: SplitConfig {
            balance,
            ..SplitConfig::default()
        },
        scenarios_per_shard: args.scenarios_per_shard,
        shard_target_bytes: args.shard_mib.saturating_mul(1 << 20),
        threads: args
            .threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
    };
    let started = std::time::Instant::now();
    let m = dataset::build(&spec, &cfg, &args.out)?;
    print_manifest(&m);
    println!(
        "{} scenarios in {:.1} s: {}",
        m.total_scenarios,
        started.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}

impl GenerateArgs {
    fn scene_file_given(&self) -> bool {
        self.scene.has_scene_file()
    }
}

/// The per-split table of a manifest (shared with `farm local`'s summary).
pub(crate) fn print_manifest(m: &Manifest) {
    println!(
        "{:<6} {:>7} {:>10} {:>8} {:>7} {:>11}",
        "split", "scenes", "scenarios", "stable", "shards", "bytes/scen"
    );
    for (name, s) in &m.splits {
        let bytes: u64 = s.shards.iter().map(|x| x.bytes).sum();
        let frac = if s.scenarios > 0 {
            100.0 * s.positives as f64 / s.scenarios as f64
        } else {
            0.0
        };
        println!(
            "{:<6} {:>7} {:>10} {:>7.1}% {:>7} {:>11}",
            name,
            s.scenes,
            s.scenarios,
            frac,
            s.shards.len(),
            bytes.checked_div(s.scenarios).unwrap_or(0)
        );
    }
}

/// Arguments of `farm inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// A dataset directory, an s3:// or gs:// dataset prefix, or one shard (.mcap).
    path: String,
}

/// Runs `farm inspect`: every shard is read whole (CRCs checked) and its checksum compared.
pub fn inspect(args: InspectArgs) -> anyhow::Result<()> {
    let root = Location::parse(&args.path).map_err(|e| InputError(e.to_string()))?;
    if let Some(file) = root.as_local().filter(|p| p.is_file()) {
        let samples = read_shard(file)?;
        let stable = samples.iter().filter(|s| s.label.agnostic.stable).count();
        println!(
            "{}: {} scenarios, {} stable, readable",
            file.display(),
            samples.len(),
            stable
        );
        return Ok(());
    }
    let store = Store::open(&root)?;
    let m = Manifest::read_from(&store)?;
    print_manifest(&m);
    let mut bad = Vec::new();
    for s in m.splits.values() {
        for shard in &s.shards {
            let read = ShardFile::fetch(&store, &shard.path, Some(&shard.sha256))
                .and_then(|f| f.samples());
            match read {
                Ok(samples) if samples.len() as u64 == shard.scenarios => {}
                Ok(samples) => bad.push(format!(
                    "{}: {} scenarios, manifest says {}",
                    store.shown(&shard.path),
                    samples.len(),
                    shard.scenarios
                )),
                Err(e) => bad.push(e.to_string()),
            }
        }
    }
    if bad.is_empty() {
        println!(
            "all {} shards verified (sha256 and content)",
            m.splits.values().map(|s| s.shards.len()).sum::<usize>()
        );
        Ok(())
    } else {
        for b in &bad {
            eprintln!("damaged: {b}");
        }
        Err(anyhow::anyhow!("{} damaged shard(s)", bad.len()))
    }
}

/// Arguments of `farm export-png`.
#[derive(Debug, Args)]
pub struct ExportPngArgs {
    /// The shard to look into.
    shard: PathBuf,
    /// Directory for one contact sheet per scenario (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
}

/// Runs `farm export-png`: the same contact sheets as `farm render`, decoded from a shard.
pub fn export_png(args: ExportPngArgs) -> anyhow::Result<()> {
    use farm_worker::render::sheet;
    let samples = read_shard(&args.shard)?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.out.display()))?;
    for (k, s) in samples.iter().enumerate() {
        let views: Vec<sheet::SheetView<'_>> = s
            .views
            .iter()
            .map(|v| sheet::SheetView {
                rgb: &v.rgb,
                depth: &v.depth,
                segmentation: &v.segmentation,
            })
            .collect();
        let (w, h) = s
            .views
            .first()
            .map_or((0, 0), |v| (v.width as usize, v.height as usize));
        let (px, sw, shh) = sheet::compose(&views, s.label.target, &s.label.agnostic.effect, w, h);
        let path = args.out.join(format!(
            "{k:05}-scene{:05}-target{:02}.png",
            s.label.scene.0, s.label.target
        ));
        sheet::save_png(&path, &px, sw, shh)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    }
    println!("{} contact sheets: {}", samples.len(), args.out.display());
    Ok(())
}
