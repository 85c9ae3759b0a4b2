//! Table 5.7 as the thesis does it (`train.leave_one_size_out`): for each size listed, one
//! run per seed trained and validated on the other listed sizes only, scored on the split's
//! scenes of that size, beside the suite's own model trained on every size.

use std::time::Instant;

use farm_plan::results::SizeRow;
use farm_trainer::eval::{evaluate, load, Evaluation};
use farm_trainer::train::TrainConfig;

use super::{trained, Setup};

/// What the extra runs made.
pub(super) struct BySize {
    pub(super) rows: Vec<SizeRow>,
    pub(super) train_s: f64,
    pub(super) eval_s: f64,
}

/// The runs and rows of `st`'s `train.leave_one_size_out` (none when it is empty); `config`
/// gives a run's settings from its name and seed, `all` the suite's own evaluations.
pub(super) fn runs(
    st: &Setup,
    config: &dyn Fn(&str, u64) -> TrainConfig,
    all: &[Evaluation],
) -> anyhow::Result<BySize> {
    let spec = &st.spec;
    let sizes = &spec.train.leave_one_size_out;
    let mut out = BySize {
        rows: Vec::new(),
        train_s: 0.0,
        eval_s: 0.0,
    };
    let everywhere = farm_trainer::suite::by_param(all);
    for &tested in sizes {
        let others: Vec<u32> = sizes.iter().copied().filter(|&p| p != tested).collect();
        let mut evals = Vec::new();
        for &seed in &spec.train.seeds {
            let mut cfg = config(&format!("{}-without-{tested}-seed-{seed}", spec.name), seed);
            cfg.only_sizes = others.clone();
            out.train_s += trained(&cfg, seed, &st.dev)?;
            let t = Instant::now();
            let (model, info) = load(&cfg.out, &st.dev)?;
            evals.push(evaluate(
                &model,
                &info,
                &st.data,
                &spec.eval.split,
                &st.dev,
            )?);
            out.eval_s += t.elapsed().as_secs_f64();
        }
        for g in farm_trainer::suite::by_param(&evals)
            .into_iter()
            .filter(|g| g.param == tested)
        {
            let same = everywhere
                .iter()
                .find(|e| e.kind == g.kind && e.param == tested);
            out.rows.push(SizeRow {
                kind: g.kind,
                trained_on: others.clone(),
                tested_on: tested,
                samples: g.samples,
                mvcnn: g.mvcnn,
                every_size: same.map(|e| e.mvcnn),
            });
        }
    }
    Ok(out)
}
