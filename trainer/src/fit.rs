//! The one training epoch every head goes through (classification, continuous, effect mask):
//! the split read, kept and stacked on a thread of its own two batches ahead of the step, the
//! learning-rate schedule ([`Schedule`]), the time budget and model selection ([`Best`]). What
//! a head keeps and how it stacks is its [`Batcher`]; its step is a closure on the training
//! thread; its checkpoints are [`crate::run_dir::RunFiles::keep`].

use std::sync::mpsc;
use std::time::Instant;

use candle_nn::{AdamW, Optimizer};

use crate::error::Result;
use crate::loader::{EpochIter, Loader};
use crate::tensor::Sample;

/// When a run stops and how its learning rate moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// Epochs.
    pub epochs: u32,
    /// A wall-clock budget of training (validation excluded), minutes; the schedule's clock
    /// then, instead of the epochs.
    pub minutes: Option<f64>,
    /// The learning rate.
    pub lr: f64,
    /// The fraction of the run at its end over which the rate falls linearly (0: constant).
    pub decay: f64,
}

impl Schedule {
    /// The learning rate at progress `p` ∈ [0, 1] of the run: constant, then (with `decay`) a
    /// linear fall over the last `decay` of it, to 2 % of the rate. Why: at a rate high enough
    /// to learn fast in a short budget the validation figure is noisy from step to step;
    /// annealing at the end settles it (the warmup-stable-decay recipe, without the warm-up
    /// Adam does not need here).
    pub fn lr_at(&self, p: f64) -> f64 {
        if self.decay <= 0.0 || p < 1.0 - self.decay {
            return self.lr;
        }
        let left = ((1.0 - p) / self.decay).clamp(0.0, 1.0);
        self.lr * (0.02 + 0.98 * left)
    }
}

/// Model selection, the same for every head: an epoch is the best so far when its validation
/// score (higher is better: weighted F1, −Hamming, −MSE, IoU) beats every earlier one; the
/// first epoch always is.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Best {
    score: Option<f64>,
}

impl Best {
    /// Offers an epoch's score; true when it is the new best.
    pub(crate) fn offer(&mut self, score: f64) -> bool {
        let better = self.score.is_none_or(|b| score > b);
        if better {
            self.score = Some(score);
        }
        better
    }
}

/// What a head trains on: which samples it keeps (and with what targets), and how a batch of
/// them is stacked. Runs on the reading thread, so it holds settings, not the model.
pub(crate) trait Batcher: Sync {
    /// A kept sample.
    type Kept: Send;
    /// A stacked batch.
    type Batch: Send;
    /// `None` skips the sample.
    fn keep(&self, s: Sample) -> Result<Option<Self::Kept>>;
    /// Stacks kept samples for one step.
    fn stack(&self, kept: &[Self::Kept]) -> Result<Self::Batch>;
}

/// What an epoch reports as it goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Event {
    /// Before the first batch: the scenarios the epoch reads (before a head keeps any).
    Start { scenarios: u64 },
    /// After each full batch: scenarios read so far and the batch's loss.
    Step { seen: u64, loss: f64 },
}

/// One epoch's totals.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct EpochTotals {
    pub loss_sum: f64,
    pub steps: u64,
    pub scenarios: u64,
    /// Seconds of training this epoch.
    pub seconds: f64,
    /// The time budget ran out during it.
    pub out_of_time: bool,
}

/// A batch stacked ahead of its step.
struct Ready<B> {
    batch: B,
    len: usize,
    /// Samples of the epoch read so far (the schedule's clock).
    seen: u64,
    /// The epoch's last, partial batch: stepped at the rate of the batch before it, with no
    /// progress report and no budget check after it.
    last: bool,
}

/// Trains epoch `epoch` (1-based) of the split `ahead` reads, in batches of `batch`: `step`
/// runs each stacked batch on the training thread and returns its loss; `on` hears the
/// epoch's [`Event`]s.
/// `trained` is the run's training seconds before this epoch.
#[allow(clippy::too_many_arguments)]
pub(crate) fn epoch<B: Batcher>(
    batcher: &B,
    ahead: &mut Ahead<'_>,
    epoch: u32,
    batch: usize,
    schedule: &Schedule,
    trained: f64,
    opt: &mut AdamW,
    step: &mut dyn FnMut(&B::Batch, &mut AdamW) -> Result<f64>,
    on: &mut dyn FnMut(Event),
) -> Result<EpochTotals> {
    debug_assert!(epoch >= 1 && batch >= 1);
    let it = ahead.take(epoch)?;
    on(Event::Start {
        scenarios: it.remaining(),
    });
    let epoch_total = it.remaining().max(1) as f64;
    let start = Instant::now();
    let mut t = EpochTotals::default();
    // Batches are read, decoded and stacked on a thread of their own, two ahead, so the step
    // does not wait for the reader (docs/benchmarks.md "Training the MVCNN").
    std::thread::scope(|scope| -> Result<()> {
        let (tx, rx) = mpsc::sync_channel(2);
        scope.spawn(move || produce(batcher, it, batch, &tx));
        for ready in rx {
            let ready = ready?;
            if !ready.last {
                let p = match schedule.minutes {
                    Some(m) => (trained + start.elapsed().as_secs_f64()) / (m * 60.0),
                    None => {
                        (f64::from(epoch - 1) + ready.seen as f64 / epoch_total)
                            / f64::from(schedule.epochs)
                    }
                };
                opt.set_learning_rate(schedule.lr_at(p));
            }
            let l = step(&ready.batch, opt)?;
            t.scenarios += ready.len as u64;
            t.loss_sum += l;
            t.steps += 1;
            if ready.last {
                break;
            }
            on(Event::Step {
                seen: ready.seen,
                loss: l,
            });
            let so_far = trained + start.elapsed().as_secs_f64();
            if schedule.minutes.is_some_and(|m| so_far >= m * 60.0) {
                t.out_of_time = true;
                break;
            }
        }
        Ok(())
    })?;
    t.seconds = start.elapsed().as_secs_f64();
    if !t.out_of_time && epoch < schedule.epochs {
        ahead.open(epoch + 1)?;
    }
    Ok(t)
}

/// A training split read an epoch ahead: when an epoch's last batch is stepped, the next
/// epoch's first shuffle window starts loading, so it is ready when validation ends instead of
/// stalling the first step (the window is the whole `buffer`, decoded before its first sample;
/// docs/benchmarks.md "Training the MVCNN"). The price is memory: while validation runs, that
/// one window is held beside the validation reader's two (at most three windows, not two).
/// The first epoch starts reading when the `Ahead` is made.
pub(crate) struct Ahead<'a> {
    split: &'a Loader,
    next: Option<(u32, EpochIter)>,
}

impl<'a> Ahead<'a> {
    /// Starts reading the first epoch at once, so its first window loads while the run
    /// builds its model (what is left of that wait is the one stall a run has).
    pub(crate) fn new(split: &'a Loader) -> Result<Self> {
        let mut ahead = Ahead { split, next: None };
        ahead.open(1)?;
        Ok(ahead)
    }

    /// Starts reading epoch `epoch` (1-based).
    fn open(&mut self, epoch: u32) -> Result<()> {
        self.next = Some((epoch, self.split.epoch(u64::from(epoch - 1))?));
        Ok(())
    }

    /// Epoch `epoch`: the one opened ahead, or opened now.
    fn take(&mut self, epoch: u32) -> Result<EpochIter> {
        match self.next.take() {
            Some((e, it)) if e == epoch => Ok(it),
            _ => self.split.epoch(u64::from(epoch - 1)),
        }
    }
}

/// Reads an epoch, keeps what the head trains on, and sends stacked batches (and a last
/// partial one) until the epoch ends, an error (sent on), or the receiver leaves.
fn produce<B: Batcher>(
    batcher: &B,
    it: EpochIter,
    batch: usize,
    tx: &mpsc::SyncSender<Result<Ready<B::Batch>>>,
) {
    let mut pending: Vec<B::Kept> = Vec::with_capacity(batch);
    let mut seen = 0u64;
    let send = |pending: &mut Vec<B::Kept>, seen: u64, last: bool| -> bool {
        let ready = batcher.stack(pending).map(|b| Ready {
            batch: b,
            len: pending.len(),
            seen,
            last,
        });
        pending.clear();
        let failed = ready.is_err();
        tx.send(ready).is_ok() && !failed
    };
    for s in it {
        seen += 1;
        match s.and_then(|s| batcher.keep(s)) {
            Ok(Some(k)) => pending.push(k),
            Ok(None) => {}
            Err(e) => {
                let _ = tx.send(Err(e));
                return;
            }
        }
        if pending.len() == batch && !send(&mut pending, seen, false) {
            return;
        }
    }
    if !pending.is_empty() {
        send(&mut pending, seen, true);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_epoch_is_best_then_only_a_strictly_higher_score() {
        let mut b = Best::default();
        assert!(b.offer(0.5));
        assert!(!b.offer(0.5), "a tie keeps the earlier epoch");
        assert!(!b.offer(0.4));
        assert!(b.offer(0.6));
        assert!(!b.offer(f64::NAN));
    }

    #[test]
    fn the_rate_is_constant_then_falls_to_two_percent() {
        let s = Schedule {
            epochs: 4,
            minutes: None,
            lr: 1e-3,
            decay: 0.3,
        };
        assert_eq!(s.lr_at(0.0), 1e-3);
        assert_eq!(s.lr_at(0.69), 1e-3);
        assert!((s.lr_at(0.85) - 1e-3 * (0.02 + 0.98 * 0.5)).abs() < 1e-12);
        assert!((s.lr_at(1.0) - 2e-5).abs() < 1e-12);
        let flat = Schedule { decay: 0.0, ..s };
        assert_eq!(flat.lr_at(1.0), 1e-3);
    }
}
