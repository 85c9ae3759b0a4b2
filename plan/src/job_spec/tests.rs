//! The job spec's grammar, resolution and stored form.

use super::*;
use crate::config::DEFAULT_LOAD_SHARE_MARGIN;
use farm_schemas::ExtractionModel;

fn resolve(text: &str) -> ResolvedSpec {
    JobSpec::parse_resolved("job.toml", text).unwrap_or_else(|e| panic!("{text}: {e}"))
}

fn err(text: &str) -> String {
    JobSpec::parse_resolved("job.toml", text)
        .unwrap_err()
        .to_string()
}

#[test]
fn every_example_job_file_resolves_and_the_degraded_copy_differs_only_in_its_images() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let shown = path.display().to_string();
            JobSpec::read(&path)
                .and_then(|s| s.resolve(&shown))
                .unwrap_or_else(|e| panic!("{shown}: {e}"));
            seen += 1;
        }
    }
    assert!(seen >= 3, "{seen} job files in {}", dir.display());
    let read = |name: &str| {
        JobSpec::read(&dir.join(name))
            .and_then(|s| s.resolve(name))
            .unwrap()
    };
    let clean = read("clutter-4000.toml");
    let mut degraded = read("clutter-4000-degraded.toml");
    assert!(degraded.render.camera_jitter_m > 0.0 && degraded.render.depth_noise_m > 0.0);
    assert_ne!(degraded.out, clean.out);
    degraded.render.camera_jitter_m = clean.render.camera_jitter_m;
    degraded.render.depth_noise_m = clean.render.depth_noise_m;
    degraded.out = clean.out.clone();
    assert_eq!(degraded, clean);
}

#[test]
fn presets_and_overrides_resolve_and_the_stored_form_round_trips() {
    let s = resolve(
        "out = \"/tmp/x\"\npreset = \"smoke\"\nseed = 9\n[generation]\njenga = { params = [6], scenes_per_param = 2 }\n[split]\nbalance = \"equal\"\n",
    );
    assert_eq!(s.generation.seed, 9);
    assert_eq!(s.generation.jenga.params, vec![6]);
    assert_eq!(s.generation.tower, Preset::Smoke.spec().tower);
    let stored = s.to_stored().unwrap();
    assert!(
        stored.starts_with(&format!(
            "generator_version = {:?}\n",
            crate::GENERATOR_VERSION
        )),
        "{stored}"
    );
    assert_eq!(ResolvedSpec::from_stored("again", &stored).unwrap(), s);
    // The written-back spec resolves to the same job.
    assert_eq!(s.to_job_spec().unwrap().resolve("again").unwrap(), s);
}

#[test]
fn a_flag_and_a_key_are_one_setting() {
    let from_toml = resolve(
        "out = \"/tmp/x\"\npreset = \"smoke\"\n[generation]\ntower = { scenes_per_param = 7 }\nnoise = { jenga_position_jitter_m = 0.001 }\n[labels]\nextraction = \"pull\"\n",
    );
    let mut flags = JobSpec::for_preset("smoke");
    flags.out = Some("/tmp/x".into());
    flags.set_generation(&["tower", "scenes_per_param"], 7);
    flags.set_generation(&["noise", "jenga_position_jitter_m"], 0.001);
    flags.labels.extraction = Some("pull".into());
    assert_eq!(flags.resolve("<command line>").unwrap(), from_toml);
    // A key of a table the preset has keeps the rest of that table.
    assert_eq!(
        from_toml.generation.tower.params,
        Preset::Smoke.spec().tower.params
    );
}

#[test]
fn the_margin_follows_the_model_unless_named_wherever_it_is_named() {
    let margin = |text: &str| resolve(text).generation.label.load_share.margin;
    let base = "out = \"/tmp/x\"\npreset = \"smoke\"\n";
    assert_eq!(margin(base), DEFAULT_LOAD_SHARE_MARGIN);
    assert_eq!(
        margin(&format!("{base}[labels]\nextraction = \"gripper\"\n")),
        0.0
    );
    assert_eq!(
        margin(&format!(
            "{base}[generation.label]\nextraction = \"pull\"\n"
        )),
        0.0
    );
    assert_eq!(
        margin(&format!("{base}[labels]\nload_share_margin = 0.2\n")),
        0.2
    );
    assert_eq!(
        margin(&format!(
            "{base}[generation.label.extraction]\nmodel = \"pull\"\n"
        )),
        0.0
    );
    // Named in [generation.label] (grouped, or in the flat grammar of generator versions
    // <= 8) and a model named in [labels]: the named margin holds, whichever section comes
    // first in the file.
    for text in [
        format!("{base}[labels]\nextraction = \"kinematic\"\n[generation.label.load_share]\nmargin = 0.1\n"),
        format!("{base}[generation.label.load_share]\nmargin = 0.1\n[labels]\nextraction = \"kinematic\"\n"),
        format!("{base}[labels]\nextraction = \"kinematic\"\n[generation.label]\nload_share_margin = 0.1\n"),
        format!("{base}[generation.label]\nload_share_margin = 0.1\n[labels]\nextraction = \"kinematic\"\n"),
    ] {
        assert_eq!(margin(&text), 0.1, "{text}");
    }
    let l = resolve(&format!(
        "{base}[labels]\nextraction = \"pull\"\ncross_check = 3\nfriction_skew = 0.05\n"
    ))
    .generation
    .label;
    assert_eq!(l.extraction.model, ExtractionModel::Pull);
    assert_eq!(l.referee.scenes_per_param, 3);
    assert_eq!(l.extraction.friction_skew, 0.05);
    // The two grammars are one spec.
    let flat = resolve(&format!(
        "{base}[generation.label]\nagnostic_duration_s = 0.3\nskill_mode = \"all\"\ncross_check_meshes = false\n"
    ));
    let grouped = resolve(&format!(
        "{base}[generation.label.deletion]\nduration_s = 0.3\n[generation.label.extraction]\nskill_mode = \"all\"\n[generation.label.referee]\nmeshes = false\n"
    ));
    assert_eq!(flat, grouped);
    assert_eq!(flat.generation.label.deletion.duration_s, 0.3);
    // A setting named both ways is refused, naming both.
    let e = JobSpec::parse_resolved(
        "job.toml",
        &format!("{base}[generation.label]\ndeletion_step_s = 0.004\n[generation.label.deletion]\nstep_s = 0.003\n"),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("generation.label.deletion_step_s") && e.contains("label.deletion.step_s"),
        "{e}"
    );
}

#[test]
fn stored_specs_of_earlier_versions_resume_with_what_they_labelled_with() {
    let fresh = resolve("out = \"/tmp/x\"\npreset = \"smoke\"\n");
    let without_version = |text: &str| -> String {
        text.lines()
            .filter(|l| !l.starts_with("generator_version"))
            .map(|l| format!("{l}\n"))
            .collect()
    };
    // A current spec without its version line is recognised by its grouped label keys.
    let current = without_version(&fresh.to_stored().unwrap());
    assert_eq!(ResolvedSpec::from_stored("row", &current).unwrap(), fresh);
    // Unversioned rows (written before stored specs named their version, so in the flat
    // label grammar) are read by the fields they have.
    let v8 = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/stored-spec-v8.toml"
    ))
    .unwrap();
    let unversioned = without_version(&v8);
    assert_eq!(
        ResolvedSpec::from_stored("row", &unversioned).unwrap(),
        ResolvedSpec::from_stored("v8", &v8).unwrap()
    );
    let drop = |text: &str, key: &str| -> String {
        let out: String = text
            .lines()
            .filter(|l| !l.starts_with(&format!("{key} =")))
            .map(|l| format!("{l}\n"))
            .collect();
        assert_ne!(out, text, "no {key} line");
        out
    };
    let v7 = drop(
        &drop(&unversioned, "deletion_step_s"),
        "deletion_rest_scale",
    );
    let l = ResolvedSpec::from_stored("v7", &v7)
        .unwrap()
        .generation
        .label;
    assert_eq!(l.deletion.rest_scale, 1.0);
    let v3 = drop(
        &drop(&drop(&v7, "load_share_margin"), "cross_check_rule"),
        "cross_check_meshes",
    );
    let l = ResolvedSpec::from_stored("v3", &v3)
        .unwrap()
        .generation
        .label;
    assert_eq!((l.load_share.margin, l.load_share_cut()), (0.0, None));
    let v2 = drop(&v3, "contact_recycling");
    assert!(
        ResolvedSpec::from_stored("v2", &v2)
            .unwrap()
            .generation
            .physics
            .contact_recycling
    );
    let v01 = drop(&v2, "extraction");
    assert_eq!(
        ResolvedSpec::from_stored("v0.1", &v01)
            .unwrap()
            .generation
            .label
            .extraction
            .model,
        ExtractionModel::Gripper
    );
    let e = ResolvedSpec::from_stored("row", &format!("generator_version = \"99\"\n{unversioned}"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("row: generator_version") && e.contains("\"99\""),
        "{e}"
    );
}

#[test]
fn bad_specs_name_the_field() {
    let cases = [
        ("out = \"x\"\nbogus = 1\n", "bogus"),
        (
            "out = \"x\"\n[generation]\npyramid = { params = [1], scenes_per_param = 1 }\n",
            "pyramid",
        ),
        (
            "out = \"x\"\n[generation.tower]\nscenes_per_param = -3\nparams = [1]\n",
            "generation.tower.scenes_per_param",
        ),
        ("out = \"x\"\n[split]\nfractions = [0.9, 0.2, 0.1]\n", "split"),
        (
            "out = \"x\"\n[shards]\nscenarios_per_shard = 0\n",
            "shards.scenarios_per_shard",
        ),
        ("out = \"x\"\npreset = \"huge\"\n", "preset"),
        ("preset = \"demo\"\n", "out"),
        ("out = \"x\"\n[tasks]\nlease_s = -1.0\n", "tasks.lease_s"),
        ("out = \"x\"\n[tasks]\nlease_s = 1e30\n", "tasks.lease_s"),
        (
            "out = \"x\"\n[tasks]\nscenes_per_task = 4000000000\n",
            "tasks.scenes_per_task",
        ),
        ("out = \"x\"\n[tasks]\nmax_failures = 1000\n", "tasks.max_failures"),
        ("out = \"x\"\n[shards]\ntarget_mib = 99999999\n", "shards.target_mib"),
        (
            "out = \"x\"\n[generation]\ntower = { params = [1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1], scenes_per_param = 1 }\n",
            "generation.tower.params",
        ),
        ("out = [", "<toml>"),
        ("out = \"x\"\n[labels]\nextraction = \"vrep\"\n", "labels.extraction"),
        ("out = \"x\"\n[labels]\nreferee = 1\n", "labels.referee"),
        (
            "out = \"x\"\n[labels]\ncross_check = 999999999\n",
            "label.referee.scenes_per_param",
        ),
        ("out = \"x\"\n[labels]\nfriction_skew = 0.7\n", "label.extraction.friction_skew"),
        (
            "out = \"x\"\n[labels]\nload_share_margin = 0.5\n",
            "label.load_share.margin",
        ),
        (
            "out = \"x\"\n[labels]\nextraction = \"gripper\"\nload_share_margin = 0.2\n",
            "label.load_share.margin",
        ),
        (
            "out = \"x\"\n[labels]\nfriction_skew = 0.05\nload_share_margin = 0.2\n",
            "label.load_share.margin",
        ),
    ];
    for (text, field) in cases {
        let e = err(text);
        assert!(
            e.starts_with("job.toml: ") && e.contains(field),
            "{text:?}: {e}"
        );
    }
    let big = format!("out = \"x\"\n#{}\n", "x".repeat(MAX_SPEC_BYTES));
    assert!(err(&big).contains("expected at most"));
}

#[test]
fn a_stored_spec_reads_back_as_written_with_no_preset_underneath() {
    // The thesis preset, stored: read back, it is the thesis job, not demo's defaults.
    let thesis = resolve("out = \"/tmp/x\"\npreset = \"thesis\"\n");
    let stored = thesis.to_stored().unwrap();
    assert_eq!(ResolvedSpec::from_stored("row", &stored).unwrap(), thesis);
    // A key the stored spec lacks is an error naming it, not today's demo value.
    let mut table: toml::Table = stored.parse().unwrap();
    table["generation"]
        .as_table_mut()
        .unwrap()
        .remove("jenga")
        .unwrap();
    let e = ResolvedSpec::from_stored("row", &toml::to_string(&table).unwrap())
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("row: ") && e.contains("jenga"), "{e}");
    // A 0 deletion step in a file is the physics step, resolved once; the stored spec shows it.
    let zero =
        resolve("out = \"/tmp/x\"\npreset = \"smoke\"\n[generation.label]\ndeletion_step_s = 0\n");
    assert_eq!(
        zero.generation.label.deletion.step_s,
        zero.generation.physics.dt_s
    );
    let back = ResolvedSpec::from_stored("row", &zero.to_stored().unwrap()).unwrap();
    assert_eq!(back, zero);
}

#[test]
fn the_pre_registered_job_files_read_as_they_were_written() {
    // docs/checks/*/job.toml may not change once their check has run, so the grammar each was
    // written in (issue 32's flat, issue 47's grouped) has to keep meaning what it meant.
    for (name, cross_check) in [("issue-32", 3), ("issue-47", 4)] {
        let path = format!(
            "{}/../docs/checks/{name}/job.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let text = std::fs::read_to_string(&path).unwrap();
        let l = JobSpec::parse_resolved(&path, &text)
            .unwrap()
            .generation
            .label;
        assert_eq!(
            l.extraction.skill_mode,
            crate::SkillMode::AgnosticStable,
            "{name}"
        );
        assert_eq!(l.extraction.model, ExtractionModel::Kinematic, "{name}");
        assert_eq!(l.load_share.margin, 0.3, "{name}");
        assert_eq!(l.referee.scenes_per_param, cross_check, "{name}");
        assert_eq!(
            l.ensemble.rollouts,
            crate::config::DEFAULT_ROLLOUTS,
            "{name}"
        );
    }
}
