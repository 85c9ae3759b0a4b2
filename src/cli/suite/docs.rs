//! `farm suite render` (the docs' tables from results documents) and `farm suite compare`
//! (a re-run against a committed run's intervals).

use std::path::Path;

use anyhow::Context;

use farm_plan::results::{begin_marker, end_marker, find_block, replace_block, replace_index};

use super::{read_results, write_atomic, CompareArgs, RenderArgs};
use crate::cli::InputError;

pub(super) fn render(a: RenderArgs) -> anyhow::Result<()> {
    let mut docs: Vec<(String, String, String)> = Vec::new();
    for d in &a.doc {
        let shown = d.display().to_string();
        let text = std::fs::read_to_string(d).with_context(|| format!("reading {shown}"))?;
        docs.push((shown, text.clone(), text));
    }
    // Each results document goes to every doc that holds its block; one that none holds is
    // an error naming the markers to add.
    let mut all = Vec::new();
    for p in &a.results {
        let r = read_results(p)?;
        let mut placed = false;
        for (_, _, doc) in docs.iter_mut() {
            if find_block(doc, &r.suite).is_some() {
                *doc = replace_block(doc, &r).map_err(InputError)?;
                placed = true;
            }
        }
        if !placed {
            let names: Vec<&str> = docs.iter().map(|(n, _, _)| n.as_str()).collect();
            return Err(InputError(format!(
                "{}: no block for suite `{}` in {}: add the two lines `{}` and `{}` where its table belongs",
                p.display(),
                r.suite,
                names.join(", "),
                begin_marker(&r.suite),
                end_marker(&r.suite)
            ))
            .into());
        }
        all.push(r);
    }
    // The index of every document given, in their order, where a doc has its markers.
    for (_, _, doc) in docs.iter_mut() {
        if let Some(new) = replace_index(doc, &all) {
            *doc = new;
        }
    }
    let mut stale = Vec::new();
    for (shown, before, doc) in &docs {
        if doc == before {
            println!("{shown}: up to date");
        } else if a.check {
            stale.push(shown.clone());
        } else {
            write_atomic(Path::new(shown), doc.as_bytes())?;
            println!("{shown}: tables regenerated");
        }
    }
    if !stale.is_empty() {
        anyhow::bail!(
            "{}: tables differ from their results documents; run `farm suite render` without --check",
            stale.join(", ")
        );
    }
    Ok(())
}

pub(super) fn compare(a: CompareArgs) -> anyhow::Result<()> {
    let old = read_results(&a.committed)?;
    let new = read_results(&a.rerun)?;
    if old.suite != new.suite {
        return Err(InputError(format!(
            "{} is suite `{}`, {} is `{}`",
            a.committed.display(),
            old.suite,
            a.rerun.display(),
            new.suite
        ))
        .into());
    }
    let mut outside = 0;
    for r in &new.rows {
        let Some(o) = old
            .rows
            .iter()
            .find(|o| o.method == r.method && o.set == r.set)
        else {
            println!("{} ({}): not in the committed run", r.method, r.set);
            continue;
        };
        let Some([lo, hi]) = o.figure.ci95 else {
            continue;
        };
        let inside = (lo..=hi).contains(&r.figure.mean);
        outside += usize::from(!inside);
        println!(
            "{:<8} {} ({}): {:.3} against [{lo:.3}, {hi:.3}]",
            if inside { "inside" } else { "OUTSIDE" },
            r.method,
            r.set,
            r.figure.mean
        );
    }
    if outside > 0 {
        anyhow::bail!("{outside} figure(s) outside the committed intervals");
    }
    Ok(())
}
