//! `farm suite` as a user runs it: the smoke suite end to end (real data, real training, real
//! evaluation), its results document checked, the docs' tables regenerated and checked, a
//! re-run compared against the first; and the committed suites and results agree with the docs.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::{farm_cmd, text};

use std::path::{Path, PathBuf};

use farm_plan::results::{find_block, SuiteResults};
use farm_plan::suite::SuiteSpec;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn farm_in(dir: &Path, args: &[&str]) -> std::process::Output {
    farm_cmd().current_dir(dir).args(args).output().unwrap()
}

fn read(path: &Path) -> SuiteResults {
    let text = std::fs::read_to_string(path).unwrap();
    SuiteResults::parse(&path.display().to_string(), &text).unwrap()
}

/// A committed suite shrunk to smoke size (the smoke preset, one seed, one epoch), run in
/// `dir` with `extra` flags; its results document.
fn run_small(
    dir: &Path,
    mut s: SuiteSpec,
    shrink: impl FnOnce(&mut SuiteSpec),
    extra: &[&str],
) -> SuiteResults {
    s.data.preset = Some("smoke".into());
    s.data.generation = Default::default();
    s.train.epochs = 1;
    s.train.seeds = vec![0];
    s.train.batch = 4;
    shrink(&mut s);
    let suite = dir.join(format!("{}.toml", s.name));
    std::fs::write(&suite, s.to_toml().unwrap()).unwrap();
    let results = dir.join("results");
    let (work, out) = (dir.join("work"), results.to_str().unwrap().to_string());
    let mut args = vec!["suite", "run", suite.to_str().unwrap()];
    args.extend_from_slice(extra);
    args.extend(["--work", work.to_str().unwrap(), "--results", &out]);
    let o = farm_in(dir, &args);
    assert!(o.status.success(), "{}", text(&o));
    read(&results.join(format!("{}.json", s.name)))
}

#[test]
fn the_smoke_suite_runs_end_to_end_and_renders_its_table() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let results = dir.path().join("results");
    let args = [
        "suite",
        "run",
        "suites/smoke.toml",
        "--work",
        work.to_str().unwrap(),
        "--results",
        results.to_str().unwrap(),
        // The smoke suite is the checkout's own file: a dirty working copy is recorded.
        "--allow-dirty",
    ];
    let o = farm_in(&root(), &args);
    assert!(o.status.success(), "{}", text(&o));
    let path = results.join("smoke.json");
    let r = read(&path);
    assert_eq!(r.generator_version, farm_plan::GENERATOR_VERSION);
    assert_eq!(r.seeds, vec![0, 1]);
    assert_eq!(r.epochs, 1);
    let mvcnn = r
        .rows
        .iter()
        .find(|x| x.method == "multi-view (MVCNN)" && x.set == "test")
        .expect("the network's row");
    assert_eq!(mvcnn.per_seed.len(), 2);
    let [lo, hi] = mvcnn.figure.ci95.expect("an interval");
    assert!(
        (0.0..=1.0).contains(&lo) && lo <= hi && hi <= 1.0,
        "{lo} {hi}"
    );
    for method in [
        "SEA, thesis §5.3.1 (unsafe when anything rests on it)",
        "geometry-based (farm balance rule: each block above keeps its balance)",
        "random assignment",
        "pick any",
        "single-view network (trained on one view at a time; the best camera of each run)",
        "mean-view network (the single-view network's outputs averaged over the views)",
    ] {
        assert!(
            r.rows.iter().any(|x| x.method == method && x.set == "test"),
            "no {method} row: {:?}",
            r.rows.iter().map(|x| &x.method).collect::<Vec<_>>()
        );
    }
    assert!(
        r.rows
            .iter()
            .any(|x| x.method == "multi-view (MVCNN)" && x.set == "held-out"),
        "the held-out seed's row"
    );
    // The single-view network is a network of its own, one run per seed.
    let own = r
        .rows
        .iter()
        .find(|x| x.method.starts_with("single-view network") && x.set == "test")
        .unwrap();
    assert_eq!(own.per_seed.len(), 2, "{own:?}");
    // The same predictions at the thesis' balance, beside the rule, with the verdict in words.
    let at = "test, at the thesis' balance";
    for method in [
        "multi-view (MVCNN)",
        "geometry-based (farm balance rule: each block above keeps its balance)",
    ] {
        let row = r.rows.iter().find(|x| x.method == method && x.set == at);
        let row = row.unwrap_or_else(|| panic!("no {method} row at the thesis' balance"));
        assert!((0.0..=1.0).contains(&row.figure.mean), "{row:?}");
    }
    assert!(
        r.differences
            .iter()
            .any(|d| d.b == "geometry-based" && d.set == at),
        "{:?}",
        r.differences
    );
    assert!(
        r.markdown().contains(&format!("On {at}, the network ")),
        "the verdict in words"
    );
    assert_eq!(r.data.heldout_seed, Some(3302));
    assert!(r.data.heldout_scored.unwrap() > 0);
    assert!(r.data.scored > 0 && r.data.scored_scenes > 0);
    assert!(r.data.scored_scenes <= r.data.scored);
    // Every scene type of the smoke preset has its Table 5.7 row.
    let kinds: std::collections::BTreeSet<&str> =
        r.by_param.iter().map(|p| p.kind.as_str()).collect();
    assert!(!kinds.is_empty(), "{:?}", r.by_param);
    assert_eq!(r.classes.len(), 1);
    let [tp, fp, tn, fneg] = r.classes[0].confusion;
    assert_eq!(
        (tp + fp + tn + fneg) as usize,
        2 * r.data.scored,
        "summed over two seeds"
    );
    assert!(!r.cpu.is_empty() && r.wall_s.total_s > 0.0);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains(&r.markdown()), "{stdout}");
    assert_eq!(r.commit.ends_with("-dirty"), r.diff_sha256.is_some());

    // Again: the data and every run (two MVCNNs, two single-view networks) are reused, so
    // the figures repeat exactly.
    let o = farm_in(&root(), &args);
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("reusing the dataset"), "{err}");
    assert_eq!(err.matches("reusing the run").count(), 4, "{err}");
    let again = read(&path);
    assert_eq!(again.rows, r.rows);
    let o = farm_in(
        &root(),
        &[
            "suite",
            "compare",
            path.to_str().unwrap(),
            path.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("inside"));

    // The docs' block: regenerated in place, then checked; a hand edit fails the check.
    let doc = dir.path().join("doc.md");
    std::fs::write(
        &doc,
        "# Results\n\n<!-- suite smoke -->\nstale\n<!-- /suite smoke -->\n\nafter\n",
    )
    .unwrap();
    let render = |extra: &[&str]| {
        let mut a = vec![
            "suite",
            "render",
            path.to_str().unwrap(),
            "--doc",
            doc.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        farm_in(dir.path(), &a)
    };
    let o = render(&[]);
    assert!(o.status.success(), "{}", text(&o));
    let written = std::fs::read_to_string(&doc).unwrap();
    assert_eq!(
        find_block(&written, "smoke"),
        Some(again.markdown().as_str())
    );
    assert!(written.starts_with("# Results\n\n") && written.ends_with("\nafter\n"));
    assert!(render(&["--check"]).status.success());
    std::fs::write(
        &doc,
        written.replace("multi-view (MVCNN)", "multi-view (MVCNN, edited)"),
    )
    .unwrap();
    let o = render(&["--check"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("differ"),
        "{}",
        text(&o)
    );
}

#[test]
fn a_bad_suite_is_refused_naming_the_field_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let smoke = std::fs::read_to_string(root().join("suites/smoke.toml")).unwrap();
    for (text_of, field) in [
        (
            smoke.replace("task = \"agnostic\"", "task = \"depth\""),
            "train.task",
        ),
        (smoke.replace("epochs = 1", "epochs = 0"), "train.epochs"),
        (
            smoke.replace("thesis_balance = [0.419]", "thesis_balance = [0.4, 0.5]"),
            "eval.thesis_balance",
        ),
        (
            smoke.replace("thesis_balance = [0.419]", "thesis_balance = [1.0]"),
            "eval.thesis_balance",
        ),
        (smoke.replace("seed = 3302", "seed = 3301"), "heldout.seed"),
        (
            smoke.replace("preset = \"smoke\"", "preset = \"huge\""),
            "preset",
        ),
    ] {
        let suite = dir.path().join("bad.toml");
        std::fs::write(&suite, text_of).unwrap();
        let results = dir.path().join("results");
        let work = dir.path().join("work");
        let o = farm_in(
            dir.path(),
            &[
                "suite",
                "run",
                suite.to_str().unwrap(),
                "--work",
                work.to_str().unwrap(),
                "--results",
                results.to_str().unwrap(),
            ],
        );
        assert_eq!(o.status.code(), Some(2), "{field}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("bad.toml") && err.contains(field),
            "{field}: {err}"
        );
        assert!(!results.exists(), "{field}: nothing written");
        let _ = std::fs::remove_dir_all(&work);
    }
}

/// Every committed suite parses and resolves; every committed results document checks, and
/// the docs hold exactly the table generated from it.
#[test]
fn committed_suites_and_results_agree_with_the_docs() {
    let mut suites = 0;
    for e in std::fs::read_dir(root().join("suites")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let s = SuiteSpec::read(&p).unwrap();
            let shown = p.display().to_string();
            for mut job in std::iter::once(s.data.clone()).chain(s.heldout_job()) {
                job.out = Some("out/suite-check".into());
                if let Err(e) = job.resolve(&shown) {
                    panic!("{shown}: {e}");
                }
            }
            assert_eq!(
                p.file_stem().unwrap().to_str().unwrap(),
                s.name,
                "a suite file is named after its suite"
            );
            suites += 1;
        }
    }
    assert!(suites >= 4, "the smoke suite and the thesis tables");
    let docs: Vec<(PathBuf, String)> = std::fs::read_dir(root().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .map(|p| {
            let t = std::fs::read_to_string(&p).unwrap();
            (p, t)
        })
        .collect();
    let mut checked = 0;
    for e in std::fs::read_dir(root().join("results")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_none_or(|x| x != "json") {
            continue;
        }
        let r = read(&p);
        assert_eq!(p.file_stem().unwrap().to_str().unwrap(), r.suite);
        assert!(
            root().join(&r.suite_file).exists(),
            "{}: its suite file {}",
            p.display(),
            r.suite_file
        );
        let blocks: Vec<&(PathBuf, String)> = docs
            .iter()
            .filter(|(_, t)| find_block(t, &r.suite).is_some())
            .collect();
        assert_eq!(blocks.len(), 1, "{}: one doc holds its table", p.display());
        let (doc, t) = blocks[0];
        // A document from another generator or a dirty tree is only allowed with its table
        // marked stale, in the words generated from it; one that claims to be current must
        // name a commit in this checkout's history (where the clone can tell).
        let stale = r.stale_reasons();
        if stale.is_empty() {
            assert_ne!(
                in_history(&r.commit),
                Some(false),
                "{}: commit `{}` is not an ancestor of HEAD: re-run it from a commit on main",
                p.display(),
                r.commit
            );
        }
        let block = find_block(t, &r.suite).unwrap();
        assert_eq!(
            block.contains("**Stale**"),
            !stale.is_empty(),
            "{}: {stale:?}",
            p.display()
        );
        assert_eq!(
            block,
            r.markdown(),
            "{}'s table differs from {}: run `farm suite render {} --doc {}`",
            doc.display(),
            p.display(),
            p.display(),
            doc.display()
        );
        checked += 1;
    }
    assert!(
        checked >= 1,
        "at least the smoke suite's results are committed"
    );
    // The docs' index of every suite's state, as `farm suite render` writes it.
    let mut all: Vec<String> = std::fs::read_dir(root().join("results"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .map(|p| p.strip_prefix(root()).unwrap().display().to_string())
        .collect();
    all.sort();
    let mut args = vec!["suite", "render"];
    args.extend(all.iter().map(String::as_str));
    args.extend([
        "--doc",
        "docs/results.md",
        "--doc",
        "docs/evaluation.md",
        "--check",
    ]);
    let o = farm_in(&root(), &args);
    assert!(
        o.status.success(),
        "run `farm suite render {} --doc docs/results.md --doc docs/evaluation.md`: {}",
        all.join(" "),
        text(&o)
    );
    let results_md = std::fs::read_to_string(root().join("docs/results.md")).unwrap();
    assert!(
        results_md.contains(farm_plan::results::INDEX_BEGIN),
        "docs/results.md holds the generated index"
    );
}

/// Whether `commit` is an ancestor of this checkout's HEAD; `None` where the checkout cannot
/// tell (a shallow clone, no git, no checkout).
fn in_history(commit: &str) -> Option<bool> {
    let obj = farm_plan::results::commit_object(commit)?;
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .current_dir(root())
            .args(args)
            .output()
            .ok()
    };
    let shallow = git(&["rev-parse", "--is-shallow-repository"])?;
    if !shallow.status.success() || String::from_utf8_lossy(&shallow.stdout).starts_with("true") {
        return None;
    }
    let o = git(&["merge-base", "--is-ancestor", obj, "HEAD"])?;
    // 0: an ancestor; 1: not; anything else (an unknown object): not in this history either.
    Some(o.status.success())
}

/// A suite run from a checkout with uncommitted changes is refused before it makes anything,
/// naming a changed path; with `--allow-dirty` its results record the changes' digest.
#[test]
fn a_suite_in_a_dirty_checkout_is_refused_unless_allowed_and_then_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let repo = dir.path().join("repo");
    std::fs::create_dir_all(repo.join("suites")).unwrap();
    let mut s = SuiteSpec::read(&root().join("suites/smoke.toml")).unwrap();
    s.train.epochs = 1;
    s.train.seeds = vec![0];
    s.train.batch = 4;
    s.heldout = None;
    s.eval.bootstrap_rounds = 100;
    s.eval.simulation_sample = 0;
    std::fs::write(repo.join("suites/smoke.toml"), s.to_toml().unwrap()).unwrap();
    s.name = "smoke-b".into();
    std::fs::write(repo.join("suites/smoke-b.toml"), s.to_toml().unwrap()).unwrap();
    std::fs::write(repo.join("code.rs"), "fn main() {}\n").unwrap();
    let git = |args: &[&str]| {
        let o = std::process::Command::new("git")
            .current_dir(&repo)
            .args(["-c", "user.name=t", "-c", "user.email=t@t"])
            .args(args)
            .output()
            .unwrap();
        assert!(o.status.success(), "git {args:?}: {}", text(&o));
    };
    git(&["init", "-q"]);
    git(&["add", "."]);
    git(&["commit", "-q", "-m", "one"]);
    // Prose and results documents are outputs, not inputs: they do not make a tree dirty.
    std::fs::write(repo.join("notes.md"), "prose\n").unwrap();
    std::fs::create_dir_all(repo.join("results")).unwrap();
    std::fs::write(repo.join("results/other.json"), "{}").unwrap();
    std::fs::write(repo.join("code.rs"), "fn main() { changed() }\n").unwrap();
    let (work, results) = (dir.path().join("work"), dir.path().join("out"));
    let run = |extra: &[&str]| {
        let mut a = vec![
            "suite",
            "run",
            "--work",
            work.to_str().unwrap(),
            "--results",
            results.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        farm_in(&repo, &a)
    };
    let o = run(&["suites/smoke.toml"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("uncommitted changes (1 path: code.rs)") && err.contains("--allow-dirty"),
        "{err}"
    );
    assert!(!work.exists() && !results.exists(), "nothing made");

    // Two files naming one suite would write one results document twice: refused, nothing run.
    let o = run(&["suites/smoke.toml", "suites/smoke.toml", "--allow-dirty"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("are both suite `smoke`"), "{}", text(&o));
    assert!(!work.exists(), "nothing made");

    // The whole set in one command, with the times; two suites of the same data jobs share
    // the first one's work directory, so the data is made once.
    let o = run(&["suites/smoke.toml", "suites/smoke-b.toml", "--allow-dirty"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("farm suite: 2 suites in "), "{out}");
    assert!(work.join("smoke/runs/smoke-b-seed-0").is_dir());
    assert!(!work.join("smoke-b").exists());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.matches("reusing the dataset").count(), 1, "{err}");
    assert_eq!(read(&results.join("smoke-b.json")).suite, "smoke-b");
    let r = read(&results.join("smoke.json"));
    assert!(r.commit.ends_with("-dirty"), "{}", r.commit);
    let digest = r.diff_sha256.clone().expect("the changes' digest");
    assert_eq!(digest.len(), 64);
    let md = r.markdown();
    assert!(
        md.contains("**Stale**: it was run from a dirty tree") && md.contains(&digest[..16]),
        "{md}"
    );
}

/// The GPU suite (224 px, AlexNet, `device = "cuda"`) at smoke size on the CPU: its file and
/// command work before a device is lent; with a data-size curve, whose smaller model is scored
/// on the same test split.
#[test]
fn the_gpu_suite_runs_at_smoke_size_on_the_cpu_with_a_data_size_curve() {
    let dir = tempfile::tempdir().unwrap();
    let s = SuiteSpec::read(&root().join("suites/table-5-1-jenga-224.toml")).unwrap();
    assert_eq!(
        (s.train.model.as_str(), s.train.device.as_str()),
        ("alexnet", "cuda")
    );
    assert_eq!(s.data.render.width, 224);
    let r = run_small(
        dir.path(),
        s,
        |s| {
            s.train.fractions = vec![0.5, 1.0];
            s.eval.bootstrap_rounds = 100;
            s.eval.simulation_sample = 0;
        },
        &["--device", "cpu"],
    );
    let methods: Vec<&str> = r.rows.iter().map(|x| x.method.as_str()).collect();
    assert!(
        methods.contains(&"multi-view (MVCNN), 50 % of the training scenes"),
        "{methods:?}"
    );
    let runs = dir.path().join("work/runs");
    let info: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(runs.join("table-5-1-jenga-224-seed-0/config.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(info["model"]["variant"], "alexnet", "{info}");
    assert_eq!(info["model"]["height"], 224, "{info}");
    assert!(runs.join("table-5-1-jenga-224-f50-seed-0").exists());
}

/// Table 5.6's suite (effect masks, gated by a deletion MVCNN) at smoke size: per data point
/// and pooled figures for the head and every baseline, the gated rule marking no more than
/// the rule alone.
#[test]
fn the_effect_mask_suite_scores_per_data_point_and_gates_the_above_rule() {
    let dir = tempfile::tempdir().unwrap();
    let s = SuiteSpec::read(&root().join("suites/table-5-6-jenga.toml")).unwrap();
    assert_eq!(s.train.task, "effect-mask");
    assert_eq!(
        s.eval.split, "val",
        "the thesis scores Table 5.6 on validation"
    );
    let r = run_small(dir.path(), s, |s| s.data.split = Default::default(), &[]);
    assert_eq!(r.metric, "IoU per data point");
    assert_eq!(r.outputs.len(), 4);
    let get = |m: &str| {
        r.rows
            .iter()
            .find(|x| x.method.starts_with(m) && x.set == "val")
            .unwrap_or_else(|| panic!("no {m} row: {:?}", r.rows))
    };
    let head = get("effect-mask head");
    assert_eq!(head.per_seed.len(), 1);
    let above = get("every block above");
    let gated = get("above the target where the deletion MVCNN");
    for x in [head, above, gated, get("empty mask")] {
        assert!((0.0..=1.0).contains(&x.figure.mean), "{x:?}");
        // Every row's per-point IoU carries its scene-resampled interval, around its figure.
        let [lo, hi] = x
            .figure
            .ci95
            .unwrap_or_else(|| panic!("no interval: {x:?}"));
        // Per-point IoU reaches the bootstrap as f32 (its predictions' type): with one
        // scene in the split every resample is the mean itself, to f32's precision.
        let tol = 1e-6;
        assert!(
            lo <= x.figure.mean + tol && x.figure.mean <= hi + tol,
            "{x:?}"
        );
    }
    // Gating only removes marked pixels: its pooled recall cannot beat the rule alone.
    assert!(
        gated.per_output[3].mean <= above.per_output[3].mean + 1e-12,
        "{r:?}"
    );
    assert!(r.rows.iter().any(|x| x.set == "held-out"));
    // Both of the thesis' splits, each under both conventions, the unstable-only one leading:
    // there an empty mask scores no more than over every scenario (a stable one scores 1).
    let sets: std::collections::BTreeSet<&str> = r.rows.iter().map(|x| x.set.as_str()).collect();
    for set in [
        "val",
        "val, unstable scenarios only",
        "test",
        "test, unstable scenarios only",
        "held-out, unstable scenarios only",
    ] {
        assert!(sets.contains(set), "no {set} rows: {sets:?}");
    }
    assert_eq!(r.rows[0].set, "val, unstable scenarios only");
    // The head's epoch and cut were chosen on that figure, on validation.
    let info: serde_json::Value = serde_json::from_slice(
        &std::fs::read(
            dir.path()
                .join("work/runs/table-5-6-jenga-seed-0/config.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let chosen = &info["best_val"]["unstable_point_iou"];
    assert!(
        chosen.as_f64().is_some_and(|x| (0.0..=1.0).contains(&x)),
        "{info}"
    );
    let empty_unstable = r
        .rows
        .iter()
        .find(|x| x.method == "empty mask" && x.set == "val, unstable scenarios only")
        .unwrap();
    assert!(
        empty_unstable.figure.mean <= get("empty mask").figure.mean + 1e-9,
        "{empty_unstable:?}"
    );
}

/// Table 5.7 as the thesis does it: runs trained and validated on some sizes only, scored on
/// the test split's scenes of the size left out, beside the network trained on every size.
#[test]
fn the_size_generalisation_suite_trains_on_some_sizes_and_tests_on_the_one_left_out() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("suites/table-5-7-jenga.toml")).unwrap();
    let small = text.replace(
        "jenga = { params = [5, 6, 7], scenes_per_param = 250 }",
        "jenga = { params = [5, 6], scenes_per_param = 5 }",
    );
    let s = SuiteSpec::parse("table-5-7-jenga.toml", &small).unwrap();
    let generation = s.data.generation.clone();
    let r = run_small(
        dir.path(),
        s,
        |s| {
            s.data.preset = Some("thesis".into());
            s.data.generation = generation;
            s.data.split.fractions = [0.34, 0.33, 0.33];
            s.train.leave_one_size_out = vec![5, 6];
            s.eval.bootstrap_rounds = 100;
        },
        &[],
    );
    let tested: Vec<(u32, Vec<u32>)> = r
        .by_size
        .iter()
        .map(|x| (x.tested_on, x.trained_on.clone()))
        .collect();
    assert_eq!(tested, vec![(5, vec![6]), (6, vec![5])], "{:?}", r.by_size);
    for x in &r.by_size {
        assert_eq!(x.kind, "jenga");
        let in_dist = r
            .by_param
            .iter()
            .find(|p| p.param == x.tested_on)
            .expect("the size's row of the every-size network");
        // The same scenes as the every-size network's row for that size.
        assert_eq!(x.samples, in_dist.samples);
        assert_eq!(x.every_size, Some(in_dist.mvcnn));
        assert!((0.0..=1.0).contains(&x.mvcnn.mean), "{x:?}");
    }
    let work = dir.path().join("work/runs");
    let cfg: serde_json::Value = serde_json::from_slice(
        &std::fs::read(work.join("table-5-7-jenga-without-5-seed-0/config.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(cfg["train"]["only_sizes"], serde_json::json!([6]), "{cfg}");
    assert!(r.markdown().contains("| jenga | 6 | 5 |"));
}
