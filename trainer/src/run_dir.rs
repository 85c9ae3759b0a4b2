//! A training run's directory: its file names, atomic writes (a reader or a crash never sees a
//! half-written checkpoint or table), `metrics.csv` and the learning-curve plot.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::error::{Result, TrainerError};
use crate::model::Task;
use crate::run::{EpochRow, RunInfo};
use farm_report::plot::{plot_curves, Series};

/// Best checkpoint's name.
pub const BEST: &str = "model.safetensors";
/// Run description's name.
pub const INFO: &str = "config.json";

/// The files of one run.
pub struct RunFiles {
    /// Best model (by the validation figure).
    pub best: PathBuf,
    /// Model after the last epoch.
    pub last: PathBuf,
    /// One row per epoch.
    pub csv: PathBuf,
    /// `RunInfo` as JSON.
    pub info: PathBuf,
    /// Learning curves.
    pub plot: PathBuf,
}

impl RunFiles {
    /// Names the files of a run in `dir`.
    pub fn at(dir: &Path) -> Self {
        RunFiles {
            best: dir.join(BEST),
            last: dir.join("last.safetensors"),
            csv: dir.join("metrics.csv"),
            info: dir.join(INFO),
            plot: dir.join("curves.png"),
        }
    }

    /// An epoch's checkpoints, the same for every head: `last.safetensors` always,
    /// `model.safetensors` when the epoch is the best so far (each written atomically).
    pub fn keep(&self, vars: &candle_nn::VarMap, best: bool) -> Result<()> {
        crate::run::save_vars(vars, &self.last)?;
        if best {
            crate::run::save_vars(vars, &self.best)?;
        }
        Ok(())
    }

    /// Creates a run directory; one that already holds a run is refused rather than mixed.
    pub fn create(dir: &Path) -> Result<Self> {
        let files = RunFiles::at(dir);
        if files.info.exists() {
            return Err(TrainerError::config(
                "out",
                format!(
                    "{} already holds a training run; choose another directory",
                    dir.display()
                ),
            ));
        }
        std::fs::create_dir_all(dir).map_err(|e| TrainerError::io(dir, e))?;
        Ok(files)
    }

    /// Rewrites `metrics.csv` and `curves.png` from every epoch so far.
    pub fn write_metrics(&self, rows: &[EpochRow], task: Task) -> Result<()> {
        let k = task.outputs();
        let mut csv = String::from("epoch,scenarios,train_loss,val_loss,val_weighted_f1");
        if k > 1 {
            for d in ["up", "fw", "bk", "lf", "rt"] {
                let _ = write!(csv, ",val_f1_{d}");
            }
        }
        csv.push_str(",val_hamming,val_mse,elapsed_s\n");
        for r in rows {
            let _ = write!(
                csv,
                "{},{},{:.6},{:.6},{:.6}",
                r.epoch, r.scenarios, r.train_loss, r.val_loss, r.val.mean_f1
            );
            if k > 1 {
                for f in &r.val.f1 {
                    let _ = write!(csv, ",{f:.6}");
                }
            }
            let _ = writeln!(
                csv,
                ",{:.6},{:.6},{:.1}",
                r.val.hamming, r.val.mse, r.elapsed_s
            );
        }
        farm_dataset::atomic::write(&self.csv, csv.as_bytes())
            .map_err(|e| TrainerError::io(&self.csv, e))?;
        let epochs: Vec<f64> = rows.iter().map(|r| f64::from(r.epoch)).collect();
        let pick = |f: &dyn Fn(&EpochRow) -> f64| -> Vec<(f64, f64)> {
            epochs.iter().copied().zip(rows.iter().map(f)).collect()
        };
        let losses = [
            Series::new("train loss", [31, 119, 180], pick(&|r| r.train_loss)),
            Series::new("val loss", [255, 127, 14], pick(&|r| r.val_loss)),
        ];
        let scores = [Series::new(
            "val F1",
            [44, 160, 44],
            pick(&|r| r.val.mean_f1),
        )];
        let png = plot_curves(&[("loss", &losses[..]), ("weighted F1", &scores[..])])
            .map_err(|e| TrainerError::io(&self.plot, e))?;
        farm_dataset::atomic::write(&self.plot, &png).map_err(|e| TrainerError::io(&self.plot, e))
    }

    /// Rewrites `config.json`.
    pub fn write_info(&self, info: &RunInfo) -> Result<()> {
        let json = serde_json::to_vec_pretty(info)
            .map_err(|e| TrainerError::config("config.json", e.to_string()))?;
        farm_dataset::atomic::write(&self.info, &json).map_err(|e| TrainerError::io(&self.info, e))
    }
}

/// Reads a run's `config.json`.
pub fn read_info(dir: &Path) -> Result<RunInfo> {
    let path = dir.join(INFO);
    let bytes = std::fs::read(&path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => TrainerError::config(
            &path.display().to_string(),
            "not found: the directory is not a run made by farm train",
        ),
        _ => TrainerError::io(&path, e),
    })?;
    serde_json::from_slice(&bytes).map_err(|e| {
        TrainerError::config(
            &path.display().to_string(),
            format!("not a training run: {e}"),
        )
    })
}
