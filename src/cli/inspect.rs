//! `farm inspect` (what a dataset or shard holds, with checksum verification) and
//! `farm export-png` (a shard's scenarios as contact sheets).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clap::Args;

use farm_dataset::{read_shard, Location, Manifest, ShardFile, ShardSample, Store};
use farm_schemas::{FileScene, SceneFile};

use super::InputError;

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
    /// Also write every scene it holds, at its settled pose, as a scene file (in scene order):
    /// `farm label --scenes FILE` labels them again.
    #[arg(long, value_name = "OUT.json")]
    scenes: Option<PathBuf>,
    /// Also write a static report into this directory (index.html and PNG plots: label
    /// balance, directions beside the thesis' Table 4.2, block counts, images, a gallery).
    #[arg(long, value_name = "DIR")]
    report: Option<PathBuf>,
    /// Gallery samples in the report, drawn uniformly from the dataset (at most 64).
    #[arg(long, default_value_t = 12)]
    gallery: usize,
}

/// Every scene of the samples, once each, in scene order, as a scene file's entries.
fn scene_entries(samples: &[ShardSample], into: &mut BTreeMap<u64, FileScene>) {
    for s in samples {
        let l = &s.label;
        into.entry(l.scene.0).or_insert_with(|| FileScene {
            name: Some(l.name.clone().unwrap_or_else(|| {
                format!(
                    "scene-{}-{}{}-{}",
                    l.scene.0, l.key.kind, l.key.param, l.key.ordinal
                )
            })),
            kind: Some(l.key.kind),
            blocks: s.blocks.clone(),
        });
    }
}

fn write_scenes(path: &Path, scenes: BTreeMap<u64, FileScene>) -> anyhow::Result<()> {
    let n = scenes.len();
    let file = SceneFile {
        scenes: scenes.into_values().collect(),
    };
    let text = serde_json::to_vec_pretty(&file)?;
    farm_dataset::atomic::write(path, &text)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    println!("{n} scenes: {}", path.display());
    Ok(())
}

/// Runs `farm inspect`: every shard is read whole (CRCs checked) and its checksum compared.
pub fn inspect(args: InspectArgs) -> anyhow::Result<()> {
    let root = Location::parse(&args.path).map_err(|e| InputError(e.to_string()))?;
    let mut scenes = BTreeMap::new();
    if args.gallery > farm_report::MAX_GALLERY {
        return Err(InputError(format!(
            "--gallery {}: expected at most {}",
            args.gallery,
            farm_report::MAX_GALLERY
        ))
        .into());
    }
    if let Some(out) = &args.report {
        super::local_only("--report", out, "the report is a local directory")?;
    }
    if let Some(file) = root.as_local().filter(|p| p.is_file()) {
        if args.report.is_some() {
            return Err(InputError(format!(
                "--report: {} is one shard; the report is of a dataset (a directory or prefix with manifest.json)",
                file.display()
            ))
            .into());
        }
        let samples = read_shard(file)?;
        scene_entries(&samples, &mut scenes);
        let stable = samples.iter().filter(|s| s.label.agnostic.stable).count();
        println!(
            "{}: {} scenarios, {} stable, readable",
            file.display(),
            samples.len(),
            stable
        );
        if let Some(out) = &args.scenes {
            write_scenes(out, scenes)?;
        }
        return Ok(());
    }
    let store = Store::open(&root)?;
    let m = Manifest::read_from(&store)?;
    print_manifest(&m);
    let mut bad = Vec::new();
    let mut report = args
        .report
        .as_ref()
        .map(|_| farm_report::ReportStats::new(args.gallery, 0));
    for (split, s) in &m.splits {
        for shard in &s.shards {
            let read = ShardFile::fetch(&store, &shard.path, Some(&shard.sha256))
                .and_then(|f| f.samples());
            match read {
                Ok(samples) if samples.len() as u64 == shard.scenarios => {
                    scene_entries(&samples, &mut scenes);
                    if let Some(r) = report.as_mut() {
                        for sample in &samples {
                            r.add(split, sample, &farm_report::sheet::sample_png)?;
                        }
                    }
                }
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
        if let Some(out) = &args.scenes {
            write_scenes(out, scenes)?;
        }
        if let (Some(r), Some(out)) = (&report, &args.report) {
            r.write(&m, &args.path, out)?;
            println!("report: {}", out.join("index.html").display());
        }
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
    let samples = read_shard(&args.shard)?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.out.display()))?;
    for (k, s) in samples.iter().enumerate() {
        let path = args.out.join(format!(
            "{k:05}-scene{:05}-target{:02}.png",
            s.label.scene.0, s.label.target
        ));
        farm_report::sheet::sample_png(s)
            .and_then(|png| farm_dataset::atomic::write(&path, &png))
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    }
    println!("{} contact sheets: {}", samples.len(), args.out.display());
    Ok(())
}
