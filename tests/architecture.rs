//! ARCHITECTURE.md stays true: every path it names exists, every module under every workspace
//! crate's `src/` is named in it (a new module is documented in the same change that adds it),
//! and no two modules of a crate import each other.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Backticked words of the page that look like repository paths.
fn named_paths(text: &str) -> BTreeSet<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .filter(|w| {
            !w.contains(' ') && !w.contains("://") && !w.starts_with('/') && w.contains('/')
        })
        .filter(|w| {
            let first = w.split('/').next().unwrap_or("");
            root().join(first).is_dir() || w.ends_with(".rs")
        })
        .map(str::to_string)
        .collect()
}

/// The `src/` of every member of the workspace (`Cargo.toml`'s `members`).
fn crate_sources() -> Vec<PathBuf> {
    let manifest = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let line = manifest
        .lines()
        .find(|l| l.trim_start().starts_with("members"))
        .expect("a members list");
    let members: Vec<&str> = line.split('"').skip(1).step_by(2).collect();
    assert!(members.len() >= 12, "members: {members:?}");
    members
        .iter()
        .map(|m| root().join(m).join("src"))
        .filter(|p| p.is_dir())
        .collect()
}

fn modules(dir: &Path, out: &mut Vec<String>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            modules(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let rel = path.strip_prefix(root()).unwrap().display().to_string();
            out.push(rel);
        }
    }
}

#[test]
fn every_path_architecture_names_exists() {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let named = named_paths(&text);
    assert!(named.len() > 50, "only {} paths found", named.len());
    let missing: Vec<&String> = named
        .iter()
        .filter(|p| !root().join(p.trim_end_matches('/')).exists())
        .collect();
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md names missing paths: {missing:?}"
    );
}

#[test]
fn every_module_is_named_in_architecture() {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let named = named_paths(&text);
    let mut all = Vec::new();
    for src in crate_sources() {
        modules(&src, &mut all);
    }
    assert!(all.len() > 80, "only {} modules found", all.len());
    let unnamed: Vec<&String> = all
        .iter()
        .filter(|m| !m.ends_with("/lib.rs") && !named.contains(*m))
        .collect();
    assert!(
        unnamed.is_empty(),
        "modules ARCHITECTURE.md does not name: {unnamed:?}"
    );
}

/// A module file's path as module segments from its crate root (`a/b.rs` and `a/b/mod.rs`:
/// `["a", "b"]`; `lib.rs` and `main.rs`: `[]`).
fn module_path(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut segs: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(
        segs.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        segs.pop();
    }
    segs
}

/// The modules of the crate a file's `crate::…` and `super::…` paths reach (the longest prefix
/// that is a module of the crate).
fn uses(text: &str, here: &[String], known: &BTreeSet<Vec<String>>) -> BTreeSet<Vec<String>> {
    let mut out = BTreeSet::new();
    let code: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n");
    for (prefix, base) in [
        ("crate::", Vec::new()),
        ("super::", here[..here.len().saturating_sub(1)].to_vec()),
    ] {
        for (at, _) in code.match_indices(prefix) {
            if at > 0 {
                let before = code.as_bytes()[at - 1];
                if before.is_ascii_alphanumeric()
                    || before == b'_'
                    || (prefix == "super::" && before == b':')
                {
                    continue;
                }
            }
            let rest = &code[at + prefix.len()..];
            let path: Vec<String> = rest
                .split("::")
                .map(|seg| {
                    seg.chars()
                        .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                        .collect::<String>()
                })
                .take_while(|seg| !seg.is_empty())
                .collect();
            let mut full = base.clone();
            full.extend(path);
            while !full.is_empty() && !known.contains(&full) {
                full.pop();
            }
            if !full.is_empty() {
                out.insert(full);
            }
        }
    }
    out
}

type Edges = Vec<(Vec<String>, BTreeSet<Vec<String>>)>;

/// Two sibling modules (with everything inside each) that reach into each other, from what
/// each file reaches; a module's use of its own children or parent is not a dependency
/// between siblings.
fn circles(edges: &Edges, known: &BTreeSet<Vec<String>>) -> Vec<(String, String)> {
    let reaches = |a: &[String], b: &[String]| {
        edges
            .iter()
            .any(|(f, ts)| within(f, a) && ts.iter().any(|t| within(t, b)))
    };
    let mut out = Vec::new();
    for a in known {
        for b in known {
            let siblings = !a.is_empty()
                && a.len() == b.len()
                && a[..a.len() - 1] == b[..b.len() - 1]
                && a < b;
            if siblings && reaches(a, b) && reaches(b, a) {
                out.push((a.join("::"), b.join("::")));
            }
        }
    }
    out
}

#[test]
fn the_circle_check_sees_crate_super_and_nested_paths() {
    let m = |p: &str| -> Vec<String> { p.split("::").map(str::to_string).collect() };
    let known: BTreeSet<Vec<String>> = [
        "server",
        "console",
        "console::auth",
        "cli",
        "cli::train",
        "cli::effect",
    ]
    .iter()
    .map(|p| m(p))
    .collect();
    // `server` uses the console; the console's auth submodule uses `server`: a circle between
    // the two top-level modules, as it was before tokens got a module of their own.
    let server = uses("use crate::console::router;\n", &m("server"), &known);
    let auth = uses(
        "use crate::server::{same, Tokens};\n",
        &m("console::auth"),
        &known,
    );
    assert_eq!(server, BTreeSet::from([m("console")]));
    assert_eq!(auth, BTreeSet::from([m("server")]));
    // Siblings under a parent through `super::`, and a comment that is not code.
    let train = uses(
        "return super::effect::train_effect_cmd(args);\n// super::nothing\n",
        &m("cli::train"),
        &known,
    );
    let effect = uses(
        "use super::train::{device, TrainArgs};\nuse super::InputError;\n",
        &m("cli::effect"),
        &known,
    );
    assert_eq!(train, BTreeSet::from([m("cli::effect")]));
    assert_eq!(effect, BTreeSet::from([m("cli::train"), m("cli")]));
    let edges: Edges = vec![
        (m("server"), server),
        (m("console::auth"), auth),
        (m("cli::train"), train),
        (m("cli::effect"), effect.clone()),
    ];
    assert_eq!(
        circles(&edges, &known),
        vec![
            ("cli::effect".to_string(), "cli::train".to_string()),
            ("console".to_string(), "server".to_string())
        ]
    );
    // One direction alone, or a child's use of its parent, is no circle.
    let edges: Edges = vec![(m("cli::effect"), effect)];
    assert!(circles(&edges, &known).is_empty());
}

/// Whether `inner` is `outer` or a module inside it.
fn within(inner: &[String], outer: &[String]) -> bool {
    inner.starts_with(outer)
}

#[test]
fn no_two_modules_of_a_crate_import_each_other() {
    let mut circles_found = Vec::new();
    for src in crate_sources() {
        let mut files = Vec::new();
        modules(&src, &mut files);
        let files: Vec<PathBuf> = files.iter().map(|f| root().join(f)).collect();
        let known: BTreeSet<Vec<String>> = files.iter().map(|f| module_path(&src, f)).collect();
        // What each file reaches, tests left out.
        let mut edges: Vec<(Vec<String>, BTreeSet<Vec<String>>)> = Vec::new();
        for f in &files {
            let here = module_path(&src, f);
            let text = std::fs::read_to_string(f).unwrap();
            let text = text.split("#[cfg(test)]").next().unwrap_or("");
            edges.push((here.clone(), uses(text, &here, &known)));
        }
        for (a, b) in circles(&edges, &known) {
            circles_found.push(format!("{}: {a} <-> {b}", src.display()));
        }
    }
    assert!(
        circles_found.is_empty(),
        "modules that import each other: {circles_found:#?}"
    );
}

/// The markdown pages a user reads: README.md, ARCHITECTURE.md and docs/ (not its log).
fn pages() -> Vec<PathBuf> {
    let mut out = vec![root().join("README.md"), root().join("ARCHITECTURE.md")];
    for entry in std::fs::read_dir(root().join("docs")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "md") {
            out.push(p);
        }
    }
    out
}

/// `farm` commands quoted in a page's code (inline spans and fenced blocks): the subcommand,
/// and for `farm suite` its own subcommand.
fn quoted_commands(text: &str) -> BTreeSet<Vec<String>> {
    let mut code = String::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            code.push_str(line);
            code.push('\n');
        } else {
            for span in line.split('`').skip(1).step_by(2) {
                code.push_str(span);
                code.push('\n');
            }
        }
    }
    let mut out = BTreeSet::new();
    for line in code.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        for (i, w) in words.iter().enumerate() {
            let at_start = i == 0 || ["&&", "|", "$", ";", "#"].contains(&words[i - 1]);
            let is_farm = *w == "farm" || w.ends_with("/farm");
            let Some(sub) = words.get(i + 1) else {
                continue;
            };
            let word = !sub.is_empty() && sub.chars().all(|c| c.is_ascii_lowercase() || c == '-');
            if !is_farm || !at_start || !word {
                continue;
            }
            let mut cmd = vec![sub.to_string()];
            if *sub == "suite" {
                if let Some(s2) = words
                    .get(i + 2)
                    .filter(|s| s.chars().all(|c| c.is_ascii_lowercase()))
                {
                    cmd.push(s2.to_string());
                }
            }
            out.insert(cmd);
        }
    }
    out
}

#[test]
fn every_farm_command_the_docs_quote_exists() {
    let mut all = BTreeSet::new();
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        all.extend(quoted_commands(&text));
    }
    assert!(all.len() >= 10, "only {all:?} found");
    let mut missing = Vec::new();
    for cmd in &all {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_farm"))
            .args(cmd)
            .arg("--help")
            .output()
            .unwrap();
        if !o.status.success() {
            missing.push(cmd.join(" "));
        }
    }
    assert!(
        missing.is_empty(),
        "commands the docs quote that `farm` does not have: {missing:?}"
    );
}

/// The figures docs/labels.md opens with are the code's: the generator version and every
/// default of a label's definition, so a change to one fails here until the page says it.
#[test]
fn the_label_definitions_docs_quote_are_the_codes_defaults() {
    use farm_plan::config::{LabelConfig, LOAD_SHARE_BAND};
    let page = std::fs::read_to_string(root().join("docs/labels.md")).unwrap();
    // The definitions: everything before the first section.
    let head = &page[..page.find("\n## ").unwrap()];
    let c = LabelConfig::default();
    let (d, x, margin) = (&c.deletion, &c.extraction, c.load_share.margin);
    // Rounded as the page writes them, so 0.5 − 0.3 reads 0.2.
    let r = |v: f64| (v * 1e6).round() / 1e6;
    let mm = |m: f64| format!("**{} mm**", r(m * 1000.0));
    let f = x.frictions;
    for quoted in [
        format!("(generator version {}:", farm_plan::GENERATOR_VERSION),
        format!("corner more than {}", mm(d.displacement_threshold_m)),
        format!("by more than **{} m/s**", d.velocity_threshold_mps),
        format!("of the **{} s** after the deletion", d.duration_s),
        format!("**{} m** along one of **five directions**", x.distance_m),
        format!("at **{} m/s²** from rest", x.accel_mps2),
        format!("(µ **{} / {} / {}**)", f[0], f[1], f[2]),
        format!("within {} of where it was", mm(x.threshold_m)),
        format!("at least **{}** of the support", r(0.5 - margin)),
        format!("(the load-share rule, margin {margin};"),
        format!(
            "reaches {} (the drag gate",
            mm(c.load_share.min_drag_work_m)
        ),
        format!(
            "within a factor **{}** of its threshold",
            c.borderline_ratio
        ),
        format!(
            "within **{LOAD_SHARE_BAND}** of the cut, {}",
            r(0.5 - margin)
        ),
    ] {
        assert!(
            head.contains(&quoted),
            "docs/labels.md's definitions should say `{quoted}` (the code's default)"
        );
    }
}

/// Every settings table of docs/labels.md (`| \`key\` | unit | default | …`) gives the code's
/// default for a key of `LabelConfig` (the ensemble as the presets turn it on).
#[test]
fn the_settings_tables_of_the_label_docs_give_the_codes_defaults() {
    use farm_plan::config::{LabelConfig, DEFAULT_ROLLOUTS};
    let mut c = LabelConfig::default();
    c.ensemble.rollouts = DEFAULT_ROLLOUTS;
    fn leaves(v: &serde_json::Value, out: &mut Vec<(String, serde_json::Value)>) {
        if let serde_json::Value::Object(m) = v {
            for (k, x) in m {
                if x.is_object() {
                    leaves(x, out);
                } else {
                    out.push((k.clone(), x.clone()));
                }
            }
        }
    }
    let mut all = Vec::new();
    leaves(&serde_json::to_value(&c).unwrap(), &mut all);
    let page = std::fs::read_to_string(root().join("docs/labels.md")).unwrap();
    let mut checked = 0;
    // The column headed `default` of the table the line is in.
    let mut column: Option<usize> = None;
    for line in page.lines() {
        if !line.starts_with('|') {
            column = None;
            continue;
        }
        let cells: Vec<&str> = line.split(" | ").collect();
        if line.starts_with("| key") || line.starts_with("| setting") {
            column = cells.iter().position(|c| c.trim() == "default");
            continue;
        }
        let Some(key) = cells
            .first()
            .and_then(|k| k.strip_prefix("| `"))
            .and_then(|k| k.strip_suffix('`'))
        else {
            continue;
        };
        let same: Vec<&serde_json::Value> = all
            .iter()
            .filter(|(k, _)| k == key)
            .map(|(_, v)| v)
            .collect();
        let (Some(cell), [value]) = (column.and_then(|c| cells.get(c)), same.as_slice()) else {
            continue;
        };
        let cell = cell.replace('`', "");
        let ok = match value {
            serde_json::Value::Number(n) => cell
                .split([' ', ';', ','])
                .next()
                .and_then(|t| t.parse::<f64>().ok())
                .is_some_and(|d| (d - n.as_f64().unwrap()).abs() < 1e-12),
            serde_json::Value::String(s) => cell.starts_with(s.as_str()),
            serde_json::Value::Array(_) => cell.starts_with(&value.to_string().replace(',', ", ")),
            _ => continue,
        };
        assert!(
            ok,
            "docs/labels.md: `{key}`'s default reads `{cell}`; the code's is {value}"
        );
        checked += 1;
    }
    assert!(checked >= 12, "{checked} settings checked");
}
