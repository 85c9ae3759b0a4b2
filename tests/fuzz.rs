//! Hostile input, mutation-fuzzed with a fixed seed: job specs, scene files, and shard content
//! (whole files, and the messages inside a verified file). 100 000 cases each; no case may
//! panic, hang or allocate without bound — each must parse or give an error.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};

use farm_dataset::ShardFile;
use farm_plan::JobSpec;

const CASES: usize = 100_000;

/// xorshift64*: reproducible mutations.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One to four random edits: flip, delete a span, duplicate a span, insert a token or a byte.
fn mutate(rng: &mut Rng, input: &[u8], tokens: &[&[u8]]) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(v.len() + 1);
        match rng.below(5) {
            0 if !v.is_empty() => {
                let i = at.min(v.len() - 1);
                v[i] ^= 1 << rng.below(8);
            }
            1 if !v.is_empty() => {
                let end = (at + 1 + rng.below(16)).min(v.len());
                v.drain(at.min(end)..end);
            }
            2 if !v.is_empty() => {
                let end = (at + 1 + rng.below(32)).min(v.len());
                let span = v[at.min(end)..end].to_vec();
                v.splice(at..at, span);
            }
            3 => {
                let t = tokens[rng.below(tokens.len())];
                v.splice(at..at, t.iter().copied());
            }
            _ => v.insert(at, rng.next() as u8),
        }
    }
    v
}

fn run(name: &str, corpus: &[Vec<u8>], tokens: &[&[u8]], seed: u64, check: impl Fn(&[u8])) {
    let mut rng = Rng(seed);
    let mut ok = 0;
    for case in 0..CASES {
        let base = &corpus[case % corpus.len()];
        let input = mutate(&mut rng, base, tokens);
        let r = catch_unwind(AssertUnwindSafe(|| check(&input)));
        if r.is_err() {
            panic!(
                "{name}: case {case} panicked on input {:?}",
                String::from_utf8_lossy(&input)
            );
        }
        ok += 1;
    }
    assert_eq!(ok, CASES);
}

#[test]
fn job_spec_parser_survives_mutation() {
    let corpus: Vec<Vec<u8>> = [
        "out = \"/tmp/x\"\npreset = \"smoke\"\nseed = 9\n",
        "out = \"o\"\npreset = \"demo\"\nlabels_only = true\n[generation]\njenga = { params = [5, 6], scenes_per_param = 2 }\n[split]\nfractions = [0.7, 0.15, 0.15]\nbalance = \"equal\"\n",
        "out = \"o\"\n[render]\nbackend = \"egl\"\nviews = 3\nshadow_size = 1024\n[shards]\nscenarios_per_shard = 8\ntarget_mib = 64\n[tasks]\nscenes_per_task = 2\nlease_s = 2.5\nmax_failures = 4\n",
        "out = \"o\"\n[generation.physics]\n[generation.label]\n[generation.noise]\njenga_position_jitter_m = 0.001\n",
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect();
    let tokens: &[&[u8]] = &[
        b"[",
        b"]",
        b"{",
        b"}",
        b"=",
        b"\"",
        b",",
        b"\n",
        b"-1",
        b"1e309",
        b"nan",
        b"inf",
        b"-0.0",
        b"18446744073709551616",
        b"[generation]",
        b"[[x]]",
        b"tower",
        b"params",
        b"preset",
        b"scenes_per_param = ",
        b"\\u0000",
        b"'''",
        b"#",
    ];
    run("job spec", &corpus, tokens, 0x1234_5678, |input| {
        let text = String::from_utf8_lossy(input);
        if let Err(e) = JobSpec::parse_resolved("job.toml", &text) {
            assert!(e.to_string().starts_with("job.toml: "), "{e}");
        }
    });
}

#[test]
fn scene_file_parser_survives_mutation() {
    let block = r#"{"size":[0.075,0.025,0.015],"position":[0,0,0.0075],"quaternion":[1,0,0,0]}"#;
    let corpus: Vec<Vec<u8>> = [
        format!(r#"{{"scenes":[{{"name":"s","type":"clutter","blocks":[{block}]}}]}}"#),
        format!(
            r#"{{"scenes":[{{"blocks":[{block},{{"size":[0.075,0.025,0.015],"position":[0,0,0.0225],"quaternion":[0.7071068,0,0,0.7071068],"mass":0.014,"friction":0.5}}]}}]}}"#
        ),
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect();
    let tokens: &[&[u8]] = &[
        b"[",
        b"]",
        b"{",
        b"}",
        b":",
        b"\"",
        b",",
        b"-1",
        b"1e309",
        b"NaN",
        b"null",
        b"0",
        b"\"type\":\"jenga\"",
        b"\"blocks\":[]",
        b"\"size\":",
        b"1e-300",
        b"\\ud800",
    ];
    run("scene file", &corpus, tokens, 0x9abc_def0, |input| {
        let text = String::from_utf8_lossy(input);
        // Parsing and the geometry checks (interpenetration) behind it.
        if let Err(e) = farm_worker::scenes::explicit::parse_scenes("s.json", &text, 0) {
            assert!(e.to_string().starts_with("s.json"), "{e}");
        }
    });
}

/// A real two-scenario shard.
fn shard_bytes() -> Vec<u8> {
    use farm_plan::render_config::RenderConfig;
    use farm_worker::render::Renderer;
    use farm_worker::shard::ShardWriter;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    let mut spec = farm_plan::Preset::Smoke.spec();
    spec.seed = 1;
    let renderer = Renderer::new(RenderConfig {
        width: 32,
        height: 32,
        ..RenderConfig::default()
    })
    .unwrap();
    let mut w = ShardWriter::create(&path, BTreeMap::new()).unwrap();
    let src = &spec.scenes()[0];
    let farm_plan::SceneOutcome::Labelled {
        scene, scenarios, ..
    } = farm_worker::label_source(&spec, src)
    else {
        panic!("first smoke scene rejected");
    };
    let mut sr = renderer.scene(spec.seed, &scene).unwrap();
    for l in scenarios.iter().take(2) {
        let images = sr.scenario(l.target);
        w.write(
            l,
            &scene,
            farm_schemas::pb::farm::Split::Train,
            spec.seed,
            &sr.views,
            &images,
        )
        .unwrap();
    }
    w.finish().unwrap();
    std::fs::read(&path).unwrap()
}

#[test]
fn shard_reader_survives_mutation_of_files_and_of_messages() {
    let good = shard_bytes();
    // Whole files: the integrity checks refuse almost all; none may panic.
    run(
        "shard file",
        std::slice::from_ref(&good),
        &[b"\x89MCAP0\r\n", &[0; 8], &[0xff; 8]],
        0x5eed,
        |input| {
            if let Ok(f) = ShardFile::from_bytes("s.mcap".into(), input.to_vec()) {
                let _ = f.samples();
            }
        },
    );
    // Messages inside a verified file: past the CRCs, straight into protobuf decoding and
    // validation.
    let f = ShardFile::from_bytes("s.mcap".into(), good).unwrap();
    let steps: Vec<_> = f.steps().unwrap().map(|s| s.unwrap()).collect();
    let mut rng = Rng(0xfeed);
    for case in 0..CASES {
        let mut step = steps[case % steps.len()].clone();
        let keys: Vec<_> = step.images.keys().copied().collect();
        let k = rng.below(keys.len() + 1);
        let target: &mut Vec<u8> = if k == keys.len() {
            step.scenario.get_or_insert_with(Vec::new)
        } else {
            step.images.get_mut(&keys[k]).unwrap()
        };
        *target = mutate(
            &mut rng,
            target,
            &[&[0x0a], &[0x12, 0xff, 0xff, 0xff, 0x0f], &[0x08, 0x80]],
        );
        if rng.below(10) == 0 {
            step.images.remove(&keys[rng.below(keys.len())]);
        }
        let r = catch_unwind(AssertUnwindSafe(|| {
            let _ = step.decode("s.mcap");
        }));
        assert!(r.is_ok(), "message case {case} panicked");
    }
}
