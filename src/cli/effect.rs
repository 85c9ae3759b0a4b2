//! `farm train --task effect-mask` and `farm eval` on such a run (or `--task effect-mask`
//! alone for the baselines): the effect-mask head of `farm_trainer::effect_run`.

use std::path::Path;

use farm_dataset::Location;
use farm_trainer::effect_run::{
    evaluate_effect, load_effect, run_threshold, train_effect, EffectEvaluation, EffectScores,
};
use farm_trainer::run::TrainConfig;

use farm_trainer::effect::PointScores;
use farm_trainer::eval::{load, predicts_unstable};
use farm_trainer::model::Task;
use farm_trainer::tensor::Sample;

use super::InputError;

/// Runs `farm train --task effect-mask` on its settings.
pub fn train_effect_cmd(cfg: &TrainConfig, dev: candle_core::Device) -> anyhow::Result<()> {
    super::tune_allocator();
    let info = train_effect(cfg, &dev, &mut |r, best| {
        eprintln!(
            "epoch {:>3}  loss {:.4}  val (cut at {}) precision {:.3} recall {:.3} IoU {:.3}  {:.0} s{}",
            r.epoch,
            r.train_loss,
            r.val.threshold,
            r.val.precision,
            r.val.recall,
            r.val.iou,
            r.elapsed_s,
            if best { "  (best)" } else { "" }
        );
    })?;
    println!(
        "trained {:.1} min; best epoch {} (val IoU {:.3}); run in {}",
        info.train_seconds / 60.0,
        info.best_epoch,
        info.best_val.map_or(0.0, |v| v.iou),
        cfg.out.display()
    );
    Ok(())
}

fn row(name: &str, s: &EffectScores) -> String {
    format!(
        "{name:<44} {:>9.3} {:>9.3} {:>9.3}",
        s.precision, s.recall, s.iou
    )
}

fn print_table(e: &EffectEvaluation) {
    println!(
        "effect masks, `{}` split, {} scenarios (pixel figures over every view)",
        e.split, e.scenarios
    );
    println!(
        "{:<44} {:>9} {:>9} {:>9}",
        "method", "precision", "recall", "IoU"
    );
    if let Some(m) = &e.model {
        let name = format!("effect-mask head (per view, cut at {})", m.threshold);
        println!("{}", row(&name, m));
    }
    println!("{}", row("empty mask", &e.empty));
    println!(
        "{}",
        row("every block above the target's top face", &e.above)
    );
    println!(
        "\non the {} unstable scenarios alone (stable ones have no effect pixels)",
        e.unstable_scenarios
    );
    if let Some(m) = &e.model_unstable {
        let name = format!("effect-mask head (per view, cut at {})", m.threshold);
        println!("{}", row(&name, m));
    }
    println!(
        "{}",
        row("every block above the target's top face", &e.above_unstable)
    );
    if let Some(g) = &e.gated {
        println!(
            "{}",
            row(
                "above the target, where the deletion model says unstable",
                g
            )
        );
    }
    println!(
        "\nper data point (each scenario's views scored on their own, then the mean; Table 5.6's way)"
    );
    println!("{:<44} {:>9} {:>9}", "method", "precision", "IoU");
    let point = |name: &str, p: &PointScores| {
        println!("{name:<44} {:>9.3} {:>9.3}", p.precision, p.iou);
    };
    if let (Some(m), Some(p)) = (&e.model, &e.model_points) {
        point(&format!("effect-mask head (cut at {})", m.threshold), p);
    }
    point("empty mask", &e.empty_points);
    point("every block above the target's top face", &e.above_points);
    if let Some(p) = &e.gated_points {
        point("above the target, gated by the deletion model", p);
    }
    if !e.model_by_cut.is_empty() {
        println!("\nthe head at every cut (its precision / recall trade-off)");
        for m in &e.model_by_cut {
            println!("{}", row(&format!("  cut at {}", m.threshold), m));
        }
    }
}

/// Runs `farm eval` for the effect-mask task: the run's head (if `run`) and both baselines.
pub fn eval_effect_cmd(
    data: &Location,
    run: Option<&Path>,
    gate: Option<&Path>,
    split: &str,
    json: bool,
    dev: candle_core::Device,
) -> anyhow::Result<()> {
    let gate_model = match gate {
        Some(g) => {
            let (model, info) = load(g, &dev)?;
            if info.train.task != Task::Agnostic {
                return Err(InputError(format!(
                    "--gate {}: expected a deletion run (`--task agnostic`), got a `{}` run",
                    g.display(),
                    info.train.task.name()
                ))
                .into());
            }
            Some(model)
        }
        None => None,
    };
    let call = |s: &Sample| -> farm_trainer::Result<bool> {
        let Some(model) = &gate_model else {
            return Ok(false);
        };
        predicts_unstable(model, s, &dev)
    };
    let net = match run {
        Some(r) => {
            let (net, info) = load_effect(r, &dev)?;
            let threshold = run_threshold(&net, &info, data, &dev)?;
            Some((net, threshold))
        }
        None => None,
    };
    let gate_fn: Option<farm_trainer::effect_run::Gate<'_>> =
        gate_model.as_ref().map(|_| &call as _);
    let e = evaluate_effect(
        net.as_ref().map(|(n, t)| (n, *t)),
        gate_fn,
        data,
        split,
        farm_trainer::effect_run::Scope::All,
        &dev,
    )?;
    if json {
        println!("{}", serde_json::to_string_pretty(&e)?);
    } else {
        print_table(&e);
    }
    Ok(())
}
