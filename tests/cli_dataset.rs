//! `farm generate` and `farm inspect` as a user runs them: a real dataset of the smoke preset.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::{farm, text};

use std::collections::BTreeMap;
use std::process::Output;

use farm_dataset::read_shard;
use farm_dataset::Manifest;

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

#[test]
fn a_generated_dataset_is_complete_disjoint_and_verifiable() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let o = farm(&[
        "generate",
        "--preset",
        "smoke",
        "--seed",
        "3",
        "--scenarios-per-shard",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let m = Manifest::read(&out).unwrap();

    let mut scene_split: BTreeMap<u64, String> = BTreeMap::new();
    let mut total = 0u64;
    for (name, split) in &m.splits {
        let mut n = 0;
        for shard in &split.shards {
            let samples = read_shard(&out.join(&shard.path)).unwrap();
            assert_eq!(samples.len() as u64, shard.scenarios);
            assert_eq!(
                samples.iter().filter(|s| s.label.agnostic.stable).count() as u64,
                shard.positives
            );
            for s in &samples {
                let prev = scene_split.insert(s.label.scene.0, name.clone());
                assert!(
                    prev.is_none() || prev.as_ref() == Some(name),
                    "scene {} in two splits",
                    s.label.scene.0
                );
                assert_eq!(s.views.len(), s.message.cameras.len());
            }
            n += samples.len() as u64;
        }
        assert_eq!(n, split.scenarios);
        total += n;
    }
    assert_eq!(total, m.total_scenarios);
    assert!(
        m.splits["train"].shards.len() >= 2,
        "shards should roll over at 8 scenarios"
    );

    let o = farm(&["inspect", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("verified"), "{}", text(&o));

    // Every scene the dataset holds, written back as a scene file, is labelled again the same
    // way: the settled poses pass the scene-file checks.
    let scenes = dir.path().join("scenes.json");
    let o = farm(&[
        "inspect",
        out.to_str().unwrap(),
        "--scenes",
        scenes.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let relabelled = dir.path().join("relabelled.jsonl");
    let o = farm(&[
        "label",
        "--scenes",
        scenes.to_str().unwrap(),
        "--quiet",
        "--out",
        relabelled.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let mut published: BTreeMap<(String, u32), bool> = BTreeMap::new();
    for split in m.splits.values() {
        for shard in &split.shards {
            for s in read_shard(&out.join(&shard.path)).unwrap() {
                let name = format!(
                    "scene-{}-{}{}-{}",
                    s.label.scene.0, s.label.key.kind, s.label.key.param, s.label.key.ordinal
                );
                published.insert((name, s.label.target), s.label.agnostic.stable);
            }
        }
    }
    let again: BTreeMap<(String, u32), bool> = std::fs::read_to_string(&relabelled)
        .unwrap()
        .lines()
        .map(|l| {
            let r: farm_schemas::ScenarioLabel = serde_json::from_str(l).unwrap();
            ((r.name.unwrap(), r.target), r.agnostic.stable)
        })
        .filter(|k| published.contains_key(&k.0))
        .collect();
    assert_eq!(
        again.len(),
        published.len(),
        "every published scenario relabelled"
    );
    assert_eq!(again, published);

    // The dataset report: index.html with its plots and a bounded gallery, every string
    // escaped (the dataset sits under a directory whose name holds markup).
    let odd_root = dir.path().join("x<script>alert(1)</script>");
    copy_dir(&out, &odd_root.join("ds"));
    let report = dir.path().join("report");
    let o = farm(&[
        "inspect",
        odd_root.join("ds").to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--gallery",
        "3",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(!html.contains("<script>"), "{html}");
    assert!(
        html.contains("x&lt;script&gt;alert(1)&lt;/script&gt;"),
        "{html}"
    );
    for png in [
        "balance.png",
        "blocks.png",
        "sample-00.png",
        "sample-02.png",
    ] {
        assert!(html.contains(png), "{png} not in the page");
        assert!(
            std::fs::read(report.join(png))
                .unwrap()
                .starts_with(b"\x89PNG"),
            "{png}"
        );
    }
    assert!(
        !report.join("sample-03.png").exists(),
        "the gallery holds what was asked"
    );
    let total: u64 = m.splits.values().map(|s| s.scenarios).sum();
    assert!(
        html.contains(&format!("3 samples drawn uniformly from the {total} read")),
        "{html}"
    );
    for (args, flag) in [
        (vec!["--gallery", "65"], "--gallery"),
        (vec!["--report", "s3://bucket/r"], "--report"),
    ] {
        let mut a = vec!["inspect", out.to_str().unwrap()];
        a.extend(args);
        let o = farm(&a);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(flag),
            "{}",
            text(&o)
        );
    }

    // Looking inside a shard: one contact sheet per scenario.
    let sheets = dir.path().join("sheets");
    let shard0 = out.join(&m.splits["train"].shards[0].path);
    let o = farm(&[
        "export-png",
        shard0.to_str().unwrap(),
        "--out",
        sheets.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let pngs: Vec<_> = std::fs::read_dir(&sheets)
        .unwrap()
        .map(|e| std::fs::read(e.unwrap().path()).unwrap())
        .collect();
    assert_eq!(pngs.len() as u64, m.splits["train"].shards[0].scenarios);
    assert!(pngs.iter().all(|p| p.starts_with(b"\x89PNG")));

    // `farm train` for one epoch, then `farm eval` prints every method of the table.
    let run = dir.path().join("run");
    let o = farm(&[
        "train",
        "--data",
        out.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
        "--epochs",
        "1",
        "--batch",
        "8",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let o = farm(&[
        "eval",
        "--data",
        out.to_str().unwrap(),
        "--run",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let table = String::from_utf8_lossy(&o.stdout).to_string();
    let f1 = |table: &str, method: &str| -> f64 {
        let line = table
            .lines()
            .find(|l| l.starts_with(method))
            .unwrap_or_else(|| panic!("no {method} row in:\n{table}"));
        line[56..]
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    for method in [
        "multi-view (MVCNN)",
        "multi-view (mean)",
        "single-view (best: cam",
        "simulation-based (σ 1.25 mm, 1.0°, 2.5 % missed)",
        "simulation-based (σ 2.50 mm, 2.0°, 5.0 % missed)",
        "simulation-based (σ 5.00 mm, 4.0°, 10.0 % missed)",
        "SEA, thesis §5.3.1 (unsafe when anything rests on it)",
        "geometry-based (farm balance rule)",
        "random assignment",
        "pick any",
    ] {
        assert!(
            (0.0..=1.0).contains(&f1(&table, method)),
            "{method}:\n{table}"
        );
    }
    // With the true poses the simulator is the labeller: every label right.
    assert_eq!(f1(&table, "simulation-based (true poses)"), 1.0, "{table}");
    // Under the table: the network's confusion matrix and the figures per parameter.
    assert!(
        table.contains("\nper class, multi-view (MVCNN)")
            && table.contains("\n  deletion safe ")
            && table.contains("\nby parameter (weighted F1):\n"),
        "{table}"
    );
    // The same as JSON: every scenario in one cell of the matrix and in one group.
    let o = farm(&[
        "eval",
        "--data",
        out.to_str().unwrap(),
        "--run",
        run.to_str().unwrap(),
        "--simulation",
        "none",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let samples = e["multi_view"]["samples"].as_u64().unwrap();
    let c = &e["classes"][0];
    let cells: u64 = ["tp", "fp", "tn", "fn"]
        .iter()
        .map(|k| c[k].as_u64().unwrap())
        .sum();
    assert_eq!(cells, samples, "{e}");
    assert_eq!(e["sea"]["samples"].as_u64(), Some(samples), "{e}");
    let groups = e["by_param"].as_array().unwrap();
    assert!(!groups.is_empty(), "{e}");
    let grouped: u64 = groups.iter().map(|g| g["samples"].as_u64().unwrap()).sum();
    assert_eq!(grouped, samples, "{e}");
    assert!(e.get("scored").is_none(), "{e}");
    // Without a run, `--task` scores the baselines alone, with the same figures.
    let o = farm(&[
        "eval",
        "--data",
        out.to_str().unwrap(),
        "--task",
        "agnostic",
        "--simulation",
        "none",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let alone = String::from_utf8_lossy(&o.stdout).to_string();
    // The table ends at the first blank line (the "by parameter" block follows).
    let rows: Vec<&str> = alone
        .lines()
        .skip(1)
        .take_while(|l| !l.is_empty())
        .map(|l| l[..56].trim_end())
        .collect();
    assert_eq!(
        rows,
        [
            "SEA, thesis §5.3.1 (unsafe when anything rests on it)",
            "geometry-based (farm balance rule)",
            "random assignment",
            "pick any"
        ],
        "{alone}"
    );
    assert!(alone.contains("\nby parameter (weighted F1):\n"), "{alone}");
    for method in [
        "SEA, thesis §5.3.1 (unsafe when anything rests on it)",
        "geometry-based (farm balance rule)",
        "pick any",
    ] {
        assert_eq!(f1(&alone, method), f1(&table, method), "{alone}\n{table}");
    }
    // The effect-mask head: one epoch, then its table beside the two baselines.
    let effect_run = dir.path().join("effect-run");
    let o = farm(&[
        "train",
        "--data",
        out.to_str().unwrap(),
        "--task",
        "effect-mask",
        "--out",
        effect_run.to_str().unwrap(),
        "--epochs",
        "1",
        "--batch",
        "4",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let csv = std::fs::read_to_string(effect_run.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "{csv}");
    assert!(std::fs::read(effect_run.join("curves.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
    let json = |o: &Output| -> serde_json::Value {
        assert!(o.status.success(), "{}", text(o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let with_model = json(&farm(&[
        "eval",
        "--data",
        out.to_str().unwrap(),
        "--run",
        effect_run.to_str().unwrap(),
        "--json",
    ]));
    for method in ["model", "empty", "above"] {
        for figure in ["precision", "recall", "iou"] {
            let v = with_model[method][figure].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&v), "{method} {figure}: {with_model}");
        }
    }
    // The head's masks are cut where validation liked them best, and eval keeps that cut.
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    let cut: f64 = row[2].parse().unwrap();
    assert!((0.5..=0.99 + 1e-6).contains(&cut), "{csv}");
    let eval_cut = with_model["model"]["threshold"].as_f64().unwrap();
    assert!((eval_cut - cut).abs() < 1e-6, "{csv}\n{with_model}");
    // The head at every cut: the row at the kept cut is the head's row, and a higher cut marks
    // no more pixels.
    let cuts = with_model["model_by_cut"].as_array().unwrap();
    assert_eq!(cuts.len(), 8, "{with_model}");
    let kept = cuts
        .iter()
        .find(|c| (c["threshold"].as_f64().unwrap() - cut).abs() < 1e-6)
        .unwrap();
    assert_eq!(
        kept["pixels"], with_model["model"]["pixels"],
        "{with_model}"
    );
    let marked = |c: &serde_json::Value| {
        c["pixels"]["tp"].as_u64().unwrap() + c["pixels"]["fp"].as_u64().unwrap()
    };
    assert!(
        cuts.windows(2).all(|w| marked(&w[1]) <= marked(&w[0])),
        "{with_model}"
    );
    // On the unstable scenarios alone the head loses no true pixel (stable ones have none)
    // and marks no more than on the whole split.
    let (all, unstable) = (
        &with_model["model"]["pixels"],
        &with_model["model_unstable"]["pixels"],
    );
    assert_eq!(unstable["tp"], all["tp"], "{with_model}");
    assert_eq!(unstable["fn_"], all["fn_"], "{with_model}");
    assert!(
        unstable["fp"].as_u64() <= all["fp"].as_u64(),
        "{with_model}"
    );
    assert!(
        with_model["unstable_scenarios"].as_u64().unwrap() > 0,
        "{with_model}"
    );
    let pixels = &with_model["empty"]["pixels"];
    assert_eq!(pixels["tp"], 0, "{with_model}");
    assert_eq!(pixels["fp"], 0, "{with_model}");
    // Every true effect pixel is missed by the empty mask, and there are some to miss.
    assert!(pixels["fn_"].as_u64().unwrap() > 0, "{with_model}");
    let alone = json(&farm(&[
        "eval",
        "--data",
        out.to_str().unwrap(),
        "--task",
        "effect-mask",
        "--json",
    ]));
    assert!(alone["model"].is_null(), "{alone}");
    assert_eq!(alone["above"], with_model["above"]);
    // Per data point (Table 5.6's way): the empty mask is right exactly on the stable
    // scenarios, so its mean IoU is their share.
    let stable_share = 1.0
        - with_model["unstable_scenarios"].as_f64().unwrap()
            / with_model["scenarios"].as_f64().unwrap();
    let empty_iou = with_model["empty_points"]["iou"].as_f64().unwrap();
    assert!((empty_iou - stable_share).abs() < 1e-9, "{with_model}");
    assert!(
        with_model["model_points"]["iou"].as_f64().is_some(),
        "{with_model}"
    );
    // The above-the-target rule gated by the deletion run: it marks a subset of what the rule
    // alone marks, against the same true pixels.
    let gated = json(&farm(&[
        "eval",
        "--data",
        out.to_str().unwrap(),
        "--run",
        effect_run.to_str().unwrap(),
        "--gate",
        run.to_str().unwrap(),
        "--json",
    ]));
    let (g, a) = (&gated["gated"]["pixels"], &gated["above"]["pixels"]);
    let n = |v: &serde_json::Value, k: &str| v[k].as_u64().unwrap();
    assert!(
        n(g, "tp") <= n(a, "tp") && n(g, "fp") <= n(a, "fp"),
        "{gated}"
    );
    assert_eq!(
        n(g, "tp") + n(g, "fn_"),
        n(a, "tp") + n(a, "fn_"),
        "{gated}"
    );
    let gp = gated["gated_points"]["iou"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&gp), "{gated}");
    assert!(with_model["gated"].is_null(), "no gate, no gated row");

    // A dataset whose job spec this farm cannot regenerate scenes from keeps every other row,
    // and says why the simulation rows are missing.
    let odd = dir.path().join("odd");
    copy_dir(&out, &odd);
    let mut spec_json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(odd.join("manifest.json")).unwrap()).unwrap();
    spec_json["job_spec"]["from_a_newer_farm"] = serde_json::json!(1);
    std::fs::write(odd.join("manifest.json"), spec_json.to_string()).unwrap();
    let o = farm(&[
        "eval",
        "--data",
        odd.to_str().unwrap(),
        "--task",
        "agnostic",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("simulation-based baseline is skipped")
            && text(&o).contains("from_a_newer_farm"),
        "{}",
        text(&o)
    );
    let odd_table = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(!odd_table.contains("simulation-based"), "{odd_table}");
    assert_eq!(
        f1(&odd_table, "geometry-based (farm balance rule)"),
        f1(&table, "geometry-based (farm balance rule)")
    );

    // A second run into the same directory is refused; nothing is overwritten.
    let before = std::fs::read(out.join("manifest.json")).unwrap();
    let o = farm(&[
        "generate",
        "--preset",
        "smoke",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), before);

    // A flipped byte is found and the file named.
    let shard = out.join(&m.splits["train"].shards[0].path);
    let mut bytes = std::fs::read(&shard).unwrap();
    let i = bytes.len() / 2;
    bytes[i] ^= 0x01;
    std::fs::write(&shard, bytes).unwrap();
    let o = farm(&["inspect", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains(&m.splits["train"].shards[0].path),
        "{}",
        text(&o)
    );
}

#[test]
fn a_directory_without_a_manifest_is_an_unfinished_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let o = farm(&["inspect", dir.path().to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(text(&o).contains("unfinished dataset"), "{}", text(&o));
}

#[test]
fn closed_choices_are_refused_naming_the_flag_and_every_choice() {
    // Checked by clap before anything is read or written: no dataset needed.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let run = run.to_str().unwrap();
    for (args, choices) in [
        (
            vec!["train", "--data", "x", "--out", run, "--task", "depth"],
            "agnostic, directions, directions-continuous",
        ),
        (
            vec!["train", "--data", "x", "--out", run, "--model", "vgg"],
            "small, alexnet",
        ),
        (
            vec!["train", "--data", "x", "--out", run, "--views", "all"],
            "multi, single",
        ),
        (
            vec!["train", "--data", "x", "--out", run, "--target", "soft"],
            "nominal, p_safe",
        ),
        (
            vec!["eval", "--data", "x", "--run", run, "--device", "tpu"],
            "cpu, cuda",
        ),
        (
            vec!["bench", "render", "--backend", "vulkan"],
            "osmesa, egl",
        ),
        (
            vec!["label", "--extraction", "vrep"],
            "kinematic, gripper, pull",
        ),
    ] {
        let o = farm(&args);
        let err = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        let flag = args.iter().rev().nth(1).unwrap();
        assert!(
            err.contains(flag) && err.contains(choices),
            "{args:?}: {err}"
        );
    }
    assert!(!dir.path().join("run").exists());
    // A p_safe target for the continuous task, or for the effect-mask head, is refused the
    // same way, before any data is read.
    for task in ["directions-continuous", "effect-mask"] {
        let o = farm(&[
            "train", "--data", "x", "--out", run, "--task", task, "--target", "p_safe",
        ]);
        let err = text(&o);
        assert_eq!(o.status.code(), Some(2), "{task}: {err}");
        assert!(
            err.contains("p_safe") && err.contains("agnostic") && err.contains("directions"),
            "{task}: {err}"
        );
    }
    // The effect-mask head takes the same config as the MVCNN and refuses, by flag, the
    // MVCNN's choices it would otherwise ignore.
    for (flag, value) in [("--model", "alexnet"), ("--views", "single")] {
        let o = farm(&[
            "train",
            "--data",
            "x",
            "--out",
            run,
            "--task",
            "effect-mask",
            flag,
            value,
        ]);
        let err = text(&o);
        assert_eq!(o.status.code(), Some(2), "{flag}: {err}");
        assert!(
            err.contains(flag) && err.contains("effect-mask"),
            "{flag}: {err}"
        );
    }
    assert!(!dir.path().join("run").exists());
}

/// A job with an ensemble: every label in the shards carries `p_safe`, the manifest records
/// the ensemble, and the Rust reader hands it to trainers; `farm train --target p_safe` learns
/// it and `farm eval` reports the model's calibration against it.
#[test]
fn an_ensemble_job_writes_p_safe_into_every_shard_label_and_trains_on_it() {
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("job.toml");
    let out = dir.path().join("ds");
    std::fs::write(
        &job,
        format!(
            "out = {:?}\npreset = \"smoke\"\nseed = 5\n[labels.ensemble]\nrollouts = 2\n[shards]\nscenarios_per_shard = 64\n",
            out.display().to_string()
        ),
    )
    .unwrap();
    let o = farm(&["generate", "--job", job.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let m = farm_dataset::Manifest::read(&out).unwrap();
    assert_eq!(m.generator_version, farm_plan::GENERATOR_VERSION);
    let g = farm_plan::metadata::manifest_generation(&m).unwrap();
    assert_eq!(g.label.ensemble.rollouts, 2);
    let mut n = 0;
    for split in m.splits.values() {
        for s in &split.shards {
            for sample in farm_dataset::read_shard(&out.join(&s.path)).unwrap() {
                let p = sample.label.agnostic.p_safe.expect("p_safe in the shard");
                assert!((0.0..=1.0).contains(&p));
                n += 1;
            }
        }
    }
    assert!(n > 0);

    // One tiny epoch towards the soft targets; the run records what it learned.
    let run = dir.path().join("run");
    let o = farm(&[
        "train",
        "--data",
        out.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
        "--target",
        "p_safe",
        "--epochs",
        "1",
        "--batch",
        "8",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("trained towards p_safe targets"),
        "{}",
        text(&o)
    );
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("config.json")).unwrap()).unwrap();
    assert_eq!(info["train"]["target"], "p_safe", "{info}");
    let unit = |v: &serde_json::Value| v.as_f64().is_some_and(|x| (0.0..=1.0).contains(&x));
    let o = farm(&[
        "eval",
        "--data",
        out.to_str().unwrap(),
        "--run",
        run.to_str().unwrap(),
        "--simulation",
        "none",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(e["trained_target"], "p_safe", "{e}");
    let c = &e["calibration"];
    assert_eq!(c["bins"], 10, "{e}");
    assert_eq!(c["entries"], e["multi_view"]["samples"], "{e}");
    for figure in ["ece", "ece_p_safe", "brier_p_safe"] {
        assert!(unit(&c[figure]), "{figure}: {e}");
    }
    // F1 against the nominal label is still the table's.
    assert!(unit(&e["multi_view"]["mean_f1"]), "{e}");
    let o = farm(&[
        "eval",
        "--data",
        out.to_str().unwrap(),
        "--run",
        run.to_str().unwrap(),
        "--simulation",
        "none",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let table = String::from_utf8_lossy(&o.stdout).to_string();
    for (line, key) in [
        ("ECE against the nominal label", "ece"),
        ("ECE against p_safe", "ece_p_safe"),
        ("Brier against p_safe", "brier_p_safe"),
    ] {
        let shown: f64 = table
            .lines()
            .find_map(|l| l.trim_start().strip_prefix(line))
            .unwrap_or_else(|| panic!("no `{line}` in:\n{table}"))
            .trim()
            .parse()
            .unwrap();
        assert!(
            (shown - c[key].as_f64().unwrap()).abs() < 1e-4,
            "{line}: {table}\n{e}"
        );
    }
    assert!(table.contains("trained towards p_safe targets"), "{table}");
}

/// `--device cuda` on a build without CUDA (CI's, and every default build) fails at once with
/// exit 2, naming the flag and the build that has it, before any data is read or any run
/// directory made — for both heads of `farm train` and for `farm bench train`.
#[test]
fn a_cuda_device_on_a_build_without_cuda_says_how_to_get_one() {
    if cfg!(feature = "cuda") {
        return; // a CUDA build has the device; scripts/gpu_check.sh is its check
    }
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let run = run.to_str().unwrap();
    for args in [
        vec!["train", "--data", "x", "--out", run, "--device", "cuda"],
        vec![
            "train",
            "--data",
            "x",
            "--out",
            run,
            "--task",
            "effect-mask",
            "--device",
            "cuda",
        ],
        vec!["bench", "train", "--steps", "1", "--device", "cuda"],
    ] {
        let o = farm(&args);
        let err = text(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("--device cuda") && err.contains("--features cuda"),
            "{args:?}: {err}"
        );
    }
    assert!(!dir.path().join("run").exists());
}
