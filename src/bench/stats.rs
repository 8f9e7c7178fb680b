//! Paired statistics for comparing policies. Every policy of a bench runs
//! the same (scene, start, run) episodes with the same seed, so two policies
//! are compared on their per-episode differences, which removes the spread
//! between scenes and starts that dominates unpaired means.
//!
//! The interval is a percentile bootstrap of the mean paired difference
//! (resampling episodes with replacement; fixed seed, so a report is
//! reproducible). With few pairs the percentile bootstrap is far too
//! confident: when all n pairs favour A, every resample mean does too, so
//! the interval excludes 0 for any n, while a two-sided sign test gives
//! p = 2·0.5ⁿ (0.25 for 3 of 3). A difference is therefore called
//! significant only with at least [`MIN_PAIRS_FOR_SIGNIFICANCE`] pairs,
//! the fewest for which n of n wins pass a sign test at 5 %; smaller cells
//! show their interval unmarked. No maintained Rust crate offers a paired bootstrap (statrs
//! has distributions, not resampling), so it is these few lines.

use rand::{Rng, SeedableRng};

/// Resamples of the bootstrap.
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;

/// Fewest pairs for which a difference can be significant: 6 of 6 wins give
/// a two-sided sign-test p of 0.031, 5 of 5 only 0.0625 (see the module docs).
pub const MIN_PAIRS_FOR_SIGNIFICANCE: usize = 6;

/// Whether larger values of a metric are better.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Better {
    Higher,
    Lower,
}

/// The paired comparison of policy A against policy B on one metric.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PairedDiff {
    /// Paired episodes.
    pub n: usize,
    /// Mean of A − B.
    pub mean: f64,
    /// 95 % percentile-bootstrap interval of the mean of A − B.
    pub ci_low: f64,
    pub ci_high: f64,
    /// Episodes where A is better by more than the tie tolerance, within it, worse.
    pub wins: usize,
    pub ties: usize,
    pub losses: usize,
}

impl PairedDiff {
    /// The interval excludes 0, with at least [`MIN_PAIRS_FOR_SIGNIFICANCE`] pairs.
    pub fn significant(&self) -> bool {
        self.n >= MIN_PAIRS_FOR_SIGNIFICANCE && (self.ci_low > 0.0 || self.ci_high < 0.0)
    }

    /// A is significantly better than B.
    pub fn a_better(&self, better: Better) -> bool {
        self.significant()
            && match better {
                Better::Higher => self.ci_low > 0.0,
                Better::Lower => self.ci_high < 0.0,
            }
    }
}

/// Compares paired values `a[i]` and `b[i]` (same episode, two policies).
/// Pairs with a non-finite value are dropped. `tie` is the difference below
/// which an episode counts as a tie, in the metric's unit. `None` when no
/// pair is left.
pub fn paired_bootstrap(
    a: &[f64],
    b: &[f64],
    better: Better,
    tie: f64,
    seed: u64,
) -> Option<PairedDiff> {
    assert_eq!(a.len(), b.len(), "paired values");
    let d: Vec<f64> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| x - y)
        .collect();
    if d.is_empty() {
        return None;
    }
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n as f64;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..BOOTSTRAP_RESAMPLES)
        .map(|_| (0..n).map(|_| d[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let q = |p: f64| means[((p * (means.len() - 1) as f64).round() as usize).min(means.len() - 1)];
    let sign = match better {
        Better::Higher => 1.0,
        Better::Lower => -1.0,
    };
    let wins = d.iter().filter(|x| sign * **x > tie).count();
    let losses = d.iter().filter(|x| sign * **x < -tie).count();
    Some(PairedDiff {
        n,
        mean,
        ci_low: q(0.025),
        ci_high: q(0.975),
        wins,
        ties: n - wins - losses,
        losses,
    })
}

/// Area under the coverage-vs-step curve, normalised: the mean coverage
/// over steps 1..=`budget` (an episode that stopped early keeps its last
/// coverage for the steps it did not take), so 1 is full coverage from the
/// first frame. NaN for an empty curve.
pub fn coverage_auc(curve: &[f32], budget: u32) -> f64 {
    let Some(&last) = curve.last() else {
        return f64::NAN;
    };
    let budget = (budget as usize).max(curve.len()).max(1);
    let sum: f64 =
        curve.iter().map(|&c| c as f64).sum::<f64>() + (budget - curve.len()) as f64 * last as f64;
    sum / budget as f64
}

/// The first step (1-based) at which coverage reaches `level`, if it does.
pub fn steps_to_reach(curve: &[f32], level: f64) -> Option<u32> {
    curve
        .iter()
        .position(|&c| c as f64 >= level)
        .map(|i| i as u32 + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clear_improvement_is_significant_and_counted() {
        let a = [0.9, 0.8, 0.85, 0.95, 0.7, 0.88];
        let b: Vec<f64> = a.iter().map(|x| x - 0.1).collect();
        let d = paired_bootstrap(&a, &b, Better::Higher, 0.01, 1).unwrap();
        assert!((d.mean - 0.1).abs() < 1e-12);
        assert!(d.significant() && d.a_better(Better::Higher));
        assert!(!d.a_better(Better::Lower));
        assert_eq!((d.wins, d.ties, d.losses), (6, 0, 0));
        // For a lower-is-better metric the same differences are losses.
        let l = paired_bootstrap(&a, &b, Better::Lower, 0.01, 1).unwrap();
        assert_eq!((l.wins, l.ties, l.losses), (0, 0, 6));
    }

    #[test]
    fn noise_around_zero_is_not_significant() {
        let a = [0.1, -0.2, 0.15, -0.1, 0.05, -0.05, 0.2, -0.15];
        let b = [0.0; 8];
        let d = paired_bootstrap(&a, &b, Better::Higher, 0.0, 7).unwrap();
        assert!(d.ci_low < 0.0 && d.ci_high > 0.0, "{d:?}");
        assert!(!d.significant());
        // Same seed, same interval.
        assert_eq!(d, paired_bootstrap(&a, &b, Better::Higher, 0.0, 7).unwrap());
    }

    #[test]
    fn ties_non_finite_and_single_pairs() {
        let d = paired_bootstrap(
            &[1.0, 2.0, f64::NAN],
            &[1.0005, 2.5, 1.0],
            Better::Higher,
            0.001,
            0,
        )
        .unwrap();
        assert_eq!((d.n, d.wins, d.ties, d.losses), (2, 0, 1, 1));
        let one = paired_bootstrap(&[2.0], &[1.0], Better::Higher, 0.0, 0).unwrap();
        assert!(!one.significant(), "one pair is never significant");
        // Five of five wins: the interval excludes 0, but too few pairs to say so.
        let a = [0.9, 0.8, 0.85, 0.95, 0.7];
        let b: Vec<f64> = a.iter().map(|x| x - 0.1).collect();
        let five = paired_bootstrap(&a, &b, Better::Higher, 0.0, 0).unwrap();
        assert!(five.ci_low > 0.0 && !five.significant(), "{five:?}");
        assert!(paired_bootstrap(&[f64::NAN], &[1.0], Better::Higher, 0.0, 0).is_none());
    }

    #[test]
    fn auc_holds_the_last_value_and_milestones_find_the_first_step() {
        let curve = [0.2f32, 0.5, 0.8];
        assert!((coverage_auc(&curve, 3) - 0.5).abs() < 1e-6);
        // Stopped after 3 of 5 steps: 0.8 twice more.
        assert!((coverage_auc(&curve, 5) - (0.2 + 0.5 + 0.8 * 3.0) / 5.0).abs() < 1e-6);
        assert!(coverage_auc(&[], 5).is_nan());
        assert_eq!(steps_to_reach(&curve, 0.5), Some(2));
        assert_eq!(steps_to_reach(&curve, 0.75), Some(3));
        assert_eq!(steps_to_reach(&curve, 0.9), None);
    }
}
