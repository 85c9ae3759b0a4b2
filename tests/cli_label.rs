//! `farm label` as a user runs it: real processes, real files.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
use common::{farm, stderr};

use std::path::{Path, PathBuf};
use std::process::Output;

/// Runs `farm label` on a scene file with `text` and expects exit 2 with `needle` in stderr.
fn bad_scene_file(text: &str, needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scenes.json");
    std::fs::write(&path, text).unwrap();
    let out = dir.path().join("labels.jsonl");
    let o = farm(&[
        "label",
        "--quiet",
        "--scenes",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(needle), "expected `{needle}` in: {err}");
    assert!(
        err.contains("scenes.json"),
        "error must name the file: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "nothing may be written on bad input");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "no stray files"
    );
}

const BLOCK: &str =
    r#"{"size":[0.075,0.025,0.015],"position":[0,0,0.0075],"quaternion":[1,0,0,0]}"#;

fn file_with(block: &str) -> String {
    format!(r#"{{"scenes":[{{"name":"s","blocks":[{BLOCK},{block}]}}]}}"#)
}

#[test]
fn malformed_json_is_refused() {
    bad_scene_file(r#"{"scenes":[{"blocks":[{"size":[0.075,"#, "EOF");
}

#[test]
fn zero_and_negative_sizes_are_refused() {
    let zero = r#"{"size":[0.075,0.0,0.015],"position":[0,0,0.0225],"quaternion":[1,0,0,0]}"#;
    bad_scene_file(&file_with(zero), "scenes[0].blocks[1].size[1]");
    let neg = r#"{"size":[-0.075,0.025,0.015],"position":[0,0,0.0225],"quaternion":[1,0,0,0]}"#;
    bad_scene_file(&file_with(neg), "scenes[0].blocks[1].size[0]");
}

#[test]
fn nan_poses_are_refused() {
    // JSON has no NaN; writers that emit one produce `NaN` or a string.
    let literal =
        r#"{"size":[0.075,0.025,0.015],"position":[0,NaN,0.0225],"quaternion":[1,0,0,0]}"#;
    bad_scene_file(&file_with(literal), "scenes[0].blocks[1].position");
    let string =
        r#"{"size":[0.075,0.025,0.015],"position":[0,"NaN",0.0225],"quaternion":[1,0,0,0]}"#;
    bad_scene_file(&file_with(string), "scenes[0].blocks[1].position[1]");
    let overflow =
        r#"{"size":[0.075,0.025,0.015],"position":[0,0,0.0225],"quaternion":[1e999,0,0,0]}"#;
    bad_scene_file(&file_with(overflow), "scenes[0].blocks[1].quaternion");
}

#[test]
fn interpenetrating_blocks_are_refused() {
    let inside = r#"{"size":[0.075,0.025,0.015],"position":[0.01,0,0.012],"quaternion":[1,0,0,0]}"#;
    bad_scene_file(&file_with(inside), "interpenetrate");
    let below = r#"{"size":[0.075,0.025,0.015],"position":[0.2,0,0.0],"quaternion":[1,0,0,0]}"#;
    bad_scene_file(&file_with(below), "below the table");
}

#[test]
fn unknown_scene_type_and_preset_are_refused() {
    let text = format!(r#"{{"scenes":[{{"type":"pyramid","blocks":[{BLOCK}]}}]}}"#);
    bad_scene_file(&text, "scenes[0].type");
    let o = farm(&["label", "--preset", "huge", "--quiet"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("unknown preset `huge`") && err.contains("smoke, demo, thesis"),
        "{err}"
    );
}

#[test]
fn a_missing_scene_file_is_an_error_naming_it() {
    let o = farm(&["label", "--quiet", "--scenes", "/nonexistent/scenes.json"]);
    let err = stderr(&o);
    assert_ne!(o.status.code(), Some(0));
    assert!(err.contains("/nonexistent/scenes.json"), "{err}");
}

/// The FW direction label of `target`'s record in a labels file.
fn fw_of(labels: &Path, target: u32) -> serde_json::Value {
    let text = std::fs::read_to_string(labels).unwrap();
    let r: serde_json::Value = text
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|r| r["target"] == target)
        .unwrap_or_else(|| panic!("a record for target {target}"));
    r["skill"]["directions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|d| d["direction"] == "FW")
        .expect("FW")
        .clone()
}

fn label_to(dir: &Path, name: &str, extra: &[&str]) -> Vec<u8> {
    let out = dir.join(name);
    let mut args = vec![
        "label",
        "--preset",
        "smoke",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = farm(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::read(out).unwrap()
}

#[test]
fn same_spec_and_seed_give_byte_identical_output() {
    let dir = tempfile::tempdir().unwrap();
    let a = label_to(dir.path(), "a.jsonl", &["--seed", "7", "--threads", "1"]);
    let b = label_to(dir.path(), "b.jsonl", &["--seed", "7", "--threads", "2"]);
    let c = label_to(dir.path(), "c.jsonl", &["--seed", "8", "--threads", "2"]);
    assert!(!a.is_empty());
    assert_eq!(a, b, "output depends on the thread count");
    assert_ne!(a, c, "the seed has no effect");
    // One record per scenario, each a complete label.
    let text = String::from_utf8(a).unwrap();
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert!(v["agnostic"]["stable"].is_boolean(), "{line}");
        assert!(
            v["agnostic"]["max_corner_displacement_m"].is_number(),
            "{line}"
        );
        assert!(v["agnostic"]["peak_dv_mps"].is_number(), "{line}");
    }
}

#[test]
fn every_preset_labels_with_the_ensemble_and_rollouts_0_turns_it_off() {
    let dir = tempfile::tempdir().unwrap();
    let records = |bytes: Vec<u8>| -> Vec<serde_json::Value> {
        let text = String::from_utf8(bytes).unwrap();
        text.lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let on = records(label_to(dir.path(), "on.jsonl", &["--seed", "7"]));
    let off = records(label_to(
        dir.path(),
        "off.jsonl",
        &["--seed", "7", "--rollouts", "0"],
    ));
    assert_eq!(on.len(), off.len());
    for (a, b) in on.iter().zip(&off) {
        let p = a["agnostic"]["p_safe"].as_f64();
        assert!(p.is_some_and(|p| (0.0..=1.0).contains(&p)), "{a}");
        assert!(b["agnostic"].get("p_safe").is_none(), "{b}");
        // The nominal verdicts are the same with the ensemble on or off.
        assert_eq!(a["agnostic"]["stable"], b["agnostic"]["stable"]);
        assert_eq!(
            a["agnostic"]["max_corner_displacement_m"],
            b["agnostic"]["max_corner_displacement_m"]
        );
    }
}

#[test]
fn explicit_scene_file_is_labelled_and_summarised() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scenes.json");
    // A two-block tower reconstructed "by hand": the top is removable, the bottom is not.
    let text = r#"{"scenes":[{"name":"two","type":"tower","blocks":[
        {"size":[0.075,0.025,0.015],"position":[0,0,0.0075],"quaternion":[1,0,0,0]},
        {"size":[0.075,0.025,0.015],"position":[0,0,0.0225],"quaternion":[1,0,0,0],"mass":0.02,"friction":0.6}]}]}"#;
    std::fs::write(&path, text).unwrap();
    let out = dir.path().join("labels.jsonl");
    let summary = dir.path().join("summary.json");
    let o = farm(&[
        "label",
        "--quiet",
        "--scenes",
        path.to_str().unwrap(),
        "--skill-specific",
        "--out",
        out.to_str().unwrap(),
        "--summary",
        summary.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("tower") && stdout.contains("scenarios/s"),
        "{stdout}"
    );
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["name"], "two");
    assert_eq!(lines[0]["agnostic"]["stable"], false);
    assert_eq!(lines[0]["agnostic"]["effect"], serde_json::json!([1]));
    assert_eq!(lines[1]["agnostic"]["stable"], true);
    assert_eq!(lines[1]["skill"]["directions"][0]["direction"], "UP");
    assert_eq!(lines[1]["skill"]["directions"][0]["continuous"], 1.0);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(summary).unwrap()).unwrap();
    assert_eq!(s["kinds"]["tower"]["scenarios"], 2);
    assert_eq!(s["kinds"]["tower"]["stable"], 1);
}

#[test]
fn out_directories_are_created() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("new/sub/labels.jsonl");
    let summary = dir.path().join("other/summary.json");
    let o = farm(&[
        "label",
        "--preset",
        "smoke",
        "--quiet",
        "--towers",
        "1",
        "--clutter",
        "0",
        "--jenga",
        "0",
        "--out",
        out.to_str().unwrap(),
        "--summary",
        summary.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.is_file() && summary.is_file());
}

/// Writes a 3-block stack and a block standing beside a 2-stack to `dir/scenes.json`: small
/// scenes, so the MuJoCo referee runs every deletion and all 15 extractions of each scenario in
/// seconds.
fn stack_and_pair(dir: &Path) -> PathBuf {
    let scenes = dir.join("scenes.json");
    let b = |x: f64, z: f64| {
        format!(r#"{{"size":[0.075,0.025,0.015],"position":[{x},0,{z}],"quaternion":[1,0,0,0]}}"#)
    };
    std::fs::write(
        &scenes,
        format!(
            r#"{{"scenes":[{{"name":"stack","blocks":[{},{},{}]}},{{"name":"pair","blocks":[{},{},{}]}}]}}"#,
            b(0.0, 0.0075),
            b(0.0, 0.0225),
            b(0.0, 0.0375),
            b(0.0, 0.0075),
            b(0.0, 0.0225),
            b(0.2, 0.0075)
        ),
    )
    .unwrap();
    scenes
}

/// Labels [`stack_and_pair`] with directional labels, every scenario cross-checked, and
/// `extra` flags; returns the output, the label file and the summary file.
fn label_stack_and_pair(dir: &Path, extra: &[&str]) -> (Output, PathBuf, PathBuf) {
    let scenes = stack_and_pair(dir);
    let out = dir.join("labels.jsonl");
    let summary = dir.join("summary.json");
    let mut args = vec![
        "label",
        "--quiet",
        "--scenes",
        scenes.to_str().unwrap(),
        "--skill-specific",
        "--cross-check",
        "2",
        "--out",
        out.to_str().unwrap(),
        "--summary",
        summary.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    (farm(&args), out, summary)
}

#[test]
fn cross_checked_labels_carry_the_referee_verdict_and_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let (o, out, summary) = label_stack_and_pair(dir.path(), &["--extraction", "pull"]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{text}\n{}", stderr(&o));
    assert!(text.contains("referee agrees: deletion"), "{text}");
    assert!(text.contains("referee agrees: directions"), "{text}");
    let records: Vec<serde_json::Value> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(records.len(), 6);
    for r in &records {
        assert_eq!(r["extraction"], "pull", "{r}");
        let c = &r["cross_check"];
        assert!(c["engine"].as_str().unwrap().starts_with("mujoco "), "{r}");
        assert_eq!(c["directions"].as_array().unwrap().len(), 15, "{r}");
        // A disagreement is a borderline label, in the record itself.
        if c["agnostic_agrees"] == false {
            assert_eq!(r["agnostic"]["borderline"], true, "{r}");
        }
    }
    // The clear cases: lifting the top of the stack is safe in both engines; pulling the bottom
    // of the stack sideways is unsafe in both.
    let top = &records[2]["cross_check"]["directions"][0];
    assert_eq!(
        (top["direction"].as_str(), top["safe"].as_bool()),
        (Some("UP"), Some(true))
    );
    assert_eq!(top["agrees"], true);
    let bottom_rt = records[0]["cross_check"]["directions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["direction"] == "RT")
        .unwrap()
        .clone();
    assert_eq!(
        (bottom_rt["safe"].as_bool(), bottom_rt["agrees"].as_bool()),
        (Some(false), Some(true))
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let agreement = &s["kinds"]["explicit"]["cross_check_directions"];
    assert_eq!(agreement["compared"], 6 * 15, "{s}");
    // Every triple of the cross-checked scenes was meant for the referee, and it judged them
    // all: the untouched scenes stay at rest at every friction.
    let kind = &s["kinds"]["explicit"];
    assert_eq!(
        kind["cross_check_meant"],
        serde_json::json!([30, 30, 30]),
        "{s}"
    );
    assert!(kind.get("cross_check_unjudged").is_none(), "{s}");
    assert!(
        text.contains("referee gave no verdict: 0.0 % / 0.0 % / 0.0 %"),
        "{text}"
    );
    assert!(text.contains("95 % CI"), "{text}");
}

#[test]
fn the_friction_skew_check_runs_in_both_engines_and_narrows_the_clear_labels() {
    // A large skew, so that some verdicts flip on these small scenes (measured: 21 of 90 in
    // Rapier at 0.45, none at 0.05) and the flip path is exercised.
    let dir = tempfile::tempdir().unwrap();
    // The default's load-share rule judges the same split, so it is turned off for the check.
    let (o, out, summary) = label_stack_and_pair(
        dir.path(),
        &["--friction-skew", "0.45", "--load-share-margin", "0"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (t, band) = (0.005, |v: f64| (0.0025..=0.01).contains(&v));
    let flips = |safe: bool, skewed: &serde_json::Value| {
        let k = skewed.as_array().expect("two skewed magnitudes");
        assert_eq!(k.len(), 2);
        k.iter().any(|m| (m.as_f64().unwrap() <= t) != safe)
    };
    let (mut clear, mut flipped) = (0, 0);
    for line in std::fs::read_to_string(&out).unwrap().lines() {
        let r: serde_json::Value = serde_json::from_str(line).unwrap();
        for c in r["cross_check"]["directions"].as_array().unwrap() {
            let d = r["skill"]["directions"]
                .as_array()
                .unwrap()
                .iter()
                .find(|d| d["direction"] == c["direction"])
                .unwrap();
            let o = d["outcomes"]
                .as_array()
                .unwrap()
                .iter()
                .find(|o| o["friction"] == c["friction"])
                .unwrap();
            let ours_flips = flips(o["safe"].as_bool().unwrap(), &o["skewed_displacement_m"]);
            let theirs_flips = flips(c["safe"].as_bool().unwrap(), &c["skewed_displacement_m"]);
            let (mine, theirs) = (
                o["max_displacement_m"].as_f64().unwrap(),
                c["max_displacement_m"].as_f64().unwrap(),
            );
            if ours_flips || theirs_flips {
                assert_eq!(o["borderline"], true, "{r}");
                flipped += 1;
            }
            clear += u64::from(!band(mine) && !band(theirs) && !ours_flips && !theirs_flips);
        }
    }
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let agreement = &s["kinds"]["explicit"]["cross_check_directions"];
    assert_eq!(agreement["compared"], 6 * 15, "{s}");
    assert_eq!(agreement["clear"], clear, "{s}");
    assert!(flipped > 0, "no verdict flipped: the check went untested");
    // A skew outside [0, 0.5) is refused, naming the field.
    let bad = farm(&["label", "--quiet", "--friction-skew", "0.7"]);
    assert!(!bad.status.success());
    assert!(stderr(&bad).contains("friction_skew"), "{}", stderr(&bad));
}

#[test]
fn an_unknown_extraction_model_is_refused_naming_the_choices() {
    let o = farm(&["label", "--quiet", "--extraction", "vrep"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--extraction") && err.contains("gripper"),
        "{err}"
    );
}

#[test]
fn contact_recycling_can_be_turned_back_on_to_reproduce_old_labels() {
    // The issue's tipping case: a full layer on one centred block, a 2-block layer on top; the
    // edge block pulled along its axis under `pull`. With contact points recomputed every step
    // it tips off its support and the blocks above move 2.6 mm; with Rapier's recycling (as
    // generator versions ≤ 2 labelled) its contacts stayed 50 mm stale and it slid out level
    // (0.16 mm measured).
    let dir = tempfile::tempdir().unwrap();
    let scenes = dir.path().join("tipping.json");
    let b = |x: f64, y: f64, z: f64, across: bool| {
        let q = if across {
            "[0.7071067811865476,0,0,0.7071067811865476]"
        } else {
            "[1,0,0,0]"
        };
        format!(r#"{{"size":[0.075,0.025,0.015],"position":[{x},{y},{z}],"quaternion":{q}}}"#)
    };
    let blocks = [
        b(0.0, 0.0, 0.0075, false),
        b(0.0255, 0.0, 0.0225, true),
        b(0.0, 0.0, 0.0225, true),
        b(-0.0255, 0.0, 0.0225, true),
        b(0.0, -0.0255, 0.0375, false),
        b(0.0, 0.0255, 0.0375, false),
    ];
    std::fs::write(
        &scenes,
        format!(
            r#"{{"scenes":[{{"name":"tipping","blocks":[{}]}}]}}"#,
            blocks.join(",")
        ),
    )
    .unwrap();
    let fw_low = |extra: &[&str]| -> f64 {
        let out = dir.path().join("labels.jsonl");
        let mut args = vec![
            "label",
            "--quiet",
            "--scenes",
            scenes.to_str().unwrap(),
            "--skill-specific",
            "--extraction",
            "pull",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = farm(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        fw_of(&out, 1)["outcomes"][0]["max_displacement_m"]
            .as_f64()
            .unwrap()
    };
    let now = fw_low(&[]);
    let recycled = fw_low(&["--contact-recycling"]);
    assert!(now > 0.001, "recomputed contacts: {now} m");
    assert!(recycled < 0.0005, "recycled contacts: {recycled} m");
}

#[test]
fn the_load_share_rule_is_recorded_and_refused_where_it_does_not_apply() {
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/cases/class2-five-blocks.json");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("labels.jsonl");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "label",
            "--scenes",
            case.to_str().unwrap(),
            "--skill-specific",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        farm(&args)
    };
    let o = run(&["--load-share-margin", "0.2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let fw = fw_of(&out, 3);
    for o in fw["outcomes"].as_array().unwrap() {
        let share = o["load_share"].as_f64().expect("a recorded share");
        assert!(share > 0.3, "{o}");
        assert_eq!(o["safe"], false, "{o}");
        assert_eq!(o["effect"], serde_json::json!([4]), "{o}");
    }
    // At 0.15 (the default before generator 7) the held see-saw's 0.36–0.37 passes the cut
    // (0.35) within the band: unsafe, borderline. The default model labels with the rule at
    // 0.3 unless told otherwise: the share is far past the cut (0.2), unsafe, clear of the
    // band, so it is borderline only where the default ensemble splits on it (rollouts whose
    // drawn cut is low and whose share the drag gate leaves under 2 mm of work call it safe).
    for (extra, by_share) in [
        (&["--load-share-margin", "0.15"][..], true),
        (&[][..], false),
    ] {
        let o = run(extra);
        assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
        for o in fw_of(&out, 3)["outcomes"].as_array().unwrap() {
            assert!(o["load_share"].as_f64().is_some(), "{extra:?}: {o}");
            let p = o["p_safe"].as_f64().expect("the default ensemble");
            let split = p > 0.1 && p < 0.9;
            assert_eq!(
                (&o["safe"], &o["borderline"]),
                (&false.into(), &(by_share || split).into()),
                "{extra:?}: {o}"
            );
            assert!(p < 0.5, "{extra:?}: most rollouts drag it too: {o}");
        }
    }
    // Another model, or the margin set to 0, labels without it and records no share.
    for extra in [
        &["--extraction", "gripper"][..],
        &["--load-share-margin", "0"][..],
    ] {
        let o = run(extra);
        assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
        for o in fw_of(&out, 3)["outcomes"].as_array().unwrap() {
            assert!(o.get("load_share").is_none(), "{extra:?}: {o}");
        }
    }
    // Bad values and the other models are refused with the field named, and nothing is written.
    for (extra, needle) in [
        (
            &["--load-share-margin", "0.5"][..],
            "expected a share margin in [0, 0.5)",
        ),
        (
            &["--load-share-margin", "0.2", "--extraction", "gripper"][..],
            "got extraction.model = gripper",
        ),
        (
            &["--load-share-margin", "0.2", "--friction-skew", "0.05"][..],
            "cannot be combined with label.extraction.friction_skew",
        ),
        // The rule is the default's, so the skew check alone is refused too, with the way out.
        (
            &["--friction-skew", "0.05"][..],
            "set load_share_margin = 0",
        ),
    ] {
        std::fs::remove_file(&out).unwrap_or(());
        let o = run(extra);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains("label.load_share.margin") && e.contains(needle),
            "{e}"
        );
        assert!(!out.exists(), "{extra:?} wrote {}", out.display());
    }
}
