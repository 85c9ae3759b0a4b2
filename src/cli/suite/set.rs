//! `farm suite run FILE…`: every suite file read and checked (task, network, device, work
//! directory, the sizes Table 5.7 leaves out, the checkout's state) before the first one runs,
//! then each in turn; suites with the same data jobs share one work directory, so the data is
//! made once; with several, each one's time and the total.

use std::path::{Path, PathBuf};
use std::time::Instant;

use farm_plan::suite::SuiteSpec;

use super::{device, git, run_suite, task_of, RunArgs};
use crate::cli::InputError;

/// The checkout a suite runs in: the suite file's, else the working directory's.
fn checkout(suite: &Path) -> git::Tree {
    let dir = suite
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let t = git::tree(dir);
    if t.commit == "unknown" {
        git::tree(Path::new("."))
    } else {
        t
    }
}

/// Refuses a checkout with uncommitted changes unless `--allow-dirty`.
fn clean_or_allowed(a: &RunArgs, tree: &git::Tree) -> anyhow::Result<()> {
    if tree.diff_sha256.is_none() || a.allow_dirty {
        return Ok(());
    }
    let n = tree.changed.len();
    let some: Vec<&str> = tree.changed.iter().take(3).map(String::as_str).collect();
    Err(InputError(format!(
        "{}: the checkout has uncommitted changes ({n} path{}: {}{}); a results document \
         must name a commit that reproduces it: commit them, or pass --allow-dirty to record \
         their sha256 (its table then says it is stale)",
        a.suites[0].display(),
        if n == 1 { "" } else { "s" },
        some.join(", "),
        if n > 3 { ", …" } else { "" }
    ))
    .into())
}

/// What can be checked of one suite before any runs.
fn precheck(a: &RunArgs, path: &Path, spec: &SuiteSpec, work: &Path) -> anyhow::Result<()> {
    let shown = path.display().to_string();
    task_of(path, spec)?;
    device(a, spec)?;
    crate::cli::local_only("--work", work, "a suite's work directory is local")?;
    let sizes = &spec.train.leave_one_size_out;
    if !sizes.is_empty() {
        let mut job = spec.data.clone();
        job.out = Some(work.join("data").display().to_string());
        let g = job.resolve(&format!("{shown} [data]"))?.generation;
        let made: Vec<u32> = [&g.tower, &g.clutter, &g.jenga]
            .iter()
            .filter(|k| k.scenes_per_param > 0)
            .flat_map(|k| k.params.iter().copied())
            .collect();
        if let Some(s) = sizes.iter().find(|s| !made.contains(s)) {
            return Err(InputError(format!(
                "{shown}: train.leave_one_size_out: size {s}: the data job makes no scenes of it (it makes {made:?})"
            ))
            .into());
        }
    }
    Ok(())
}

/// Runs every suite of `a`, in order.
pub(super) fn run(a: RunArgs) -> anyhow::Result<()> {
    let specs = a
        .suites
        .iter()
        .map(|p| SuiteSpec::read(p))
        .collect::<Result<Vec<_>, _>>()?;
    for (i, s) in specs.iter().enumerate() {
        if let Some(j) = specs[..i].iter().position(|o| o.name == s.name) {
            return Err(InputError(format!(
                "{} and {} are both suite `{}`: each writes results/{}.json",
                a.suites[j].display(),
                a.suites[i].display(),
                s.name,
                s.name
            ))
            .into());
        }
    }
    // The code that runs is the checkout's now, read once for every suite of the set.
    let tree = checkout(&a.suites[0]);
    clean_or_allowed(&a, &tree)?;
    let many = specs.len() > 1;
    // Suites whose data and held-out jobs are the same share the first one's work directory
    // (runs are named by suite, so they do not collide there).
    let mut dirs: Vec<(String, PathBuf)> = Vec::new();
    let mut works = Vec::new();
    for (path, spec) in a.suites.iter().zip(&specs) {
        let own = match &a.work {
            Some(w) if many => w.join(&spec.name),
            Some(w) => w.clone(),
            None => PathBuf::from("out/suites").join(&spec.name),
        };
        let key = serde_json::to_string(&(&spec.data, &spec.heldout))?;
        let work = match dirs.iter().find(|(k, _)| *k == key) {
            Some((_, d)) => d.clone(),
            None => {
                dirs.push((key, own.clone()));
                own
            }
        };
        precheck(&a, path, spec, &work)?;
        works.push(work);
    }
    let started = Instant::now();
    let mut took = Vec::new();
    for ((path, spec), work) in a.suites.iter().zip(specs).zip(works) {
        let t = Instant::now();
        let mut one = a.clone();
        one.work = Some(work);
        let name = spec.name.clone();
        run_suite(&one, path, spec, &tree)?;
        took.push(format!(
            "{name} {:.1} min",
            t.elapsed().as_secs_f64() / 60.0
        ));
    }
    if many {
        println!(
            "farm suite: {} suites in {:.1} min ({})",
            took.len(),
            started.elapsed().as_secs_f64() / 60.0,
            took.join(", ")
        );
    }
    Ok(())
}
