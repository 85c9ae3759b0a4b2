//! The fair-share scheduler as pure functions: which running job the next lease comes from
//! (stride scheduling over the jobs' priorities, ties to the oldest) and what a grant charges.
//! No lock, no clock, no tonic: tested offline.

use crate::ids::JobId;

/// Stride of the scheduler: a grant advances a job's pass by `STRIDE / priority`.
pub const STRIDE: u64 = 1 << 20;

/// A running job with work to lease, as the scheduler sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Candidate {
    /// The job.
    pub job: JobId,
    /// Its pass: how much of its fair share it has used.
    pub pass: u64,
}

/// The job the next lease comes from: the least pass, where no pass counts as lower than the
/// virtual time `vtime` (so a job that arrives, or comes back, late does not get a burst of
/// everything it "missed"); ties go to the oldest job (the lowest id).
pub fn pick(candidates: impl IntoIterator<Item = Candidate>, vtime: u64) -> Option<JobId> {
    candidates
        .into_iter()
        .min_by_key(|c| (c.pass.max(vtime), c.job))
        .map(|c| c.job)
}

/// After a grant to a job at `pass` with `priority`: its new pass and the new virtual time.
pub fn charge(pass: u64, priority: u32, vtime: u64) -> (u64, u64) {
    let base = pass.max(vtime);
    (base + STRIDE / u64::from(priority.max(1)), base)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Grants `n` leases among always-busy jobs of the given priorities; how many each got.
    fn run(priorities: &[u32], n: usize, arrive_late: Option<(usize, usize)>) -> Vec<usize> {
        let mut pass = vec![0u64; priorities.len()];
        let mut got = vec![0usize; priorities.len()];
        let mut vtime = 0;
        for step in 0..n {
            let live = (0..priorities.len())
                .filter(|&j| arrive_late.is_none_or(|(late, at)| j != late || step >= at));
            let cands: Vec<Candidate> = live
                .map(|j| Candidate {
                    job: JobId(j as u64 + 1),
                    pass: pass[j],
                })
                .collect();
            let id = pick(cands, vtime).expect("a busy job");
            let j = (id.0 - 1) as usize;
            (pass[j], vtime) = charge(pass[j], priorities[j], vtime);
            got[j] += 1;
        }
        got
    }

    #[test]
    fn leases_follow_the_priorities_and_ties_go_to_the_oldest_job() {
        assert_eq!(run(&[1, 1], 100, None), vec![50, 50]);
        let got = run(&[1, 3], 400, None);
        assert!(
            (99..=101).contains(&got[0]) && (299..=301).contains(&got[1]),
            "{got:?}"
        );
        assert_eq!(
            pick(
                [
                    Candidate {
                        job: JobId(7),
                        pass: 5
                    },
                    Candidate {
                        job: JobId(3),
                        pass: 5
                    }
                ],
                0
            ),
            Some(JobId(3))
        );
        assert_eq!(pick([], 0), None);
    }

    #[test]
    fn a_job_that_arrives_late_gets_its_share_from_then_on_not_a_burst() {
        // Job 2 arrives after job 1 has had 100 leases alone: of the 200 after that each gets
        // half, where a pass starting at 0 would have given job 2 the next 100 in a row.
        let got = run(&[1, 1], 300, Some((1, 100)));
        assert!(
            (199..=201).contains(&got[0]) && (99..=101).contains(&got[1]),
            "{got:?}"
        );
        let soon = run(&[1, 1], 150, Some((1, 100)));
        assert!(
            (124..=126).contains(&soon[0]),
            "no burst for the late job: {soon:?}"
        );
        assert_eq!(charge(0, 1, 10 * STRIDE), (11 * STRIDE, 10 * STRIDE));
        assert_eq!(charge(0, 0, 0).0, STRIDE, "a priority of 0 counts as 1");
    }
}
