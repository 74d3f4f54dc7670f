//! The statistics of a paired comparison: the Wilcoxon signed-rank test, a bootstrap
//! confidence interval of the median difference, and Holm's correction for many KPIs.
//!
//! The signed-rank test follows SciPy's `scipy.stats.wilcoxon` with its defaults
//! (`zero_method="wilcox"`, `correction=False`, two-sided, `method="auto"`), except that the
//! exact distribution is used up to 25 differences where SciPy goes to 50:
//! - zero differences are dropped, and the ranks are those of the remaining absolute
//!   differences, ties getting their average rank;
//! - without zeros and ties, and with at most [`EXACT_MAX_N`] differences, the p-value is
//!   exact: the distribution of the positive rank sum over the 2^n sign patterns;
//! - with zeros or ties and at most [`PERMUTATION_MAX_N`] differences (zeros counted), it is
//!   the exact permutation distribution of the same statistic over the sign patterns of the
//!   tied ranks, which is what SciPy's permutation test computes there;
//! - otherwise it is the normal approximation with the tie correction of the variance and no
//!   continuity correction.

use rand_xoshiro::rand_core::{Rng, SeedableRng};

/// Up to this many differences without zeros or ties, the p-value is exact.
pub const EXACT_MAX_N: usize = 25;

/// Up to this many differences (zeros included) with zeros or ties, the p-value is the exact
/// permutation one.
pub const PERMUTATION_MAX_N: usize = 13;

/// How a signed-rank p-value was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The exact distribution of the positive rank sum (for tied ranks too).
    Exact,
    /// The normal approximation.
    Normal,
}

/// The Wilcoxon signed-rank test of paired differences.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignedRank {
    /// Non-zero differences (the test's n).
    pub n: usize,
    /// Sum of the ranks of the positive differences.
    pub r_plus: f64,
    /// Sum of the ranks of the negative differences.
    pub r_minus: f64,
    /// Two-sided p-value.
    pub p: f64,
    /// How `p` was computed.
    pub method: Method,
}

/// The signed-rank test of the differences `d` (NaNs must have been removed); `None` when
/// no difference is non-zero (no test possible).
///
/// ```
/// use rt_offline::stats::signed_rank;
/// // Six differences of one sign: the smallest n whose two-sided p is below 0.05.
/// let t = signed_rank(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
/// assert_eq!(t.p, 2.0 / 64.0);
/// ```
pub fn signed_rank(d: &[f64]) -> Option<SignedRank> {
    let zeros = d.iter().filter(|x| **x == 0.0).count();
    let mut nz: Vec<f64> = d.iter().copied().filter(|x| *x != 0.0).collect();
    if nz.is_empty() {
        return None;
    }
    nz.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let n = nz.len();
    // Doubled average ranks (integers): a tie group at 1-based positions i..=j has rank
    // (i + j) / 2.
    let mut rank2 = vec![0u64; n];
    let mut tie_term = 0.0;
    let mut ties = false;
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && nz[j + 1].abs() == nz[i].abs() {
            j += 1;
        }
        let t = (j - i + 1) as f64;
        if j > i {
            ties = true;
            tie_term += t * t * t - t;
        }
        for r in &mut rank2[i..=j] {
            *r = (i + 1 + j + 1) as u64;
        }
        i = j + 1;
    }
    let plus2: u64 = nz
        .iter()
        .zip(&rank2)
        .filter(|(v, _)| **v > 0.0)
        .map(|(_, r)| r)
        .sum();
    let total2: u64 = rank2.iter().sum();
    let r_plus = plus2 as f64 / 2.0;
    let r_minus = (total2 - plus2) as f64 / 2.0;
    let exact = if zeros > 0 || ties {
        d.len() <= PERMUTATION_MAX_N
    } else {
        n <= EXACT_MAX_N
    };
    let p = if exact {
        exact_p(&rank2, plus2)
    } else {
        let nf = n as f64;
        let mean = nf * (nf + 1.0) / 4.0;
        let var = (nf * (nf + 1.0) * (2.0 * nf + 1.0) - tie_term / 2.0) / 24.0;
        let z = (r_plus - mean) / var.sqrt();
        libm::erfc(z.abs() / std::f64::consts::SQRT_2).min(1.0)
    };
    Some(SignedRank {
        n,
        r_plus,
        r_minus,
        p,
        method: if exact { Method::Exact } else { Method::Normal },
    })
}

/// Two-sided exact p of the doubled positive rank sum `observed2` over the 2^n sign patterns
/// of the doubled ranks `rank2`: `2 min(P(S <= s), P(S >= s))`, at most 1.
fn exact_p(rank2: &[u64], observed2: u64) -> f64 {
    let total: usize = rank2.iter().sum::<u64>() as usize;
    // counts[s]: sign patterns whose positive doubled ranks sum to s (at most 2^25: exact
    // in an f64).
    let mut counts = vec![0f64; total + 1];
    counts[0] = 1.0;
    let mut reach = 0;
    for &r in rank2 {
        let r = r as usize;
        for s in (0..=reach).rev() {
            if counts[s] != 0.0 {
                counts[s + r] += counts[s];
            }
        }
        reach += r;
    }
    let all = 2f64.powi(rank2.len() as i32);
    let o = observed2 as usize;
    let le: f64 = counts[..=o].iter().sum();
    let ge: f64 = counts[o..].iter().sum();
    (2.0 * le.min(ge) / all).min(1.0)
}

/// The median of `v` (sorted in place; `v` must not be empty nor hold NaNs): the middle
/// value, or the mean of the two middle ones.
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_unstable_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// The `q` quantile (0..=1) of sorted values, interpolated linearly between the two nearest
/// (NumPy's default `linear` method).
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// The seed of the bootstrap when none is given.
pub const BOOTSTRAP_SEED: u64 = 0x5eed_b007;

/// A percentile bootstrap confidence interval (`level`, say 0.95) of the median of `d`:
/// `resamples` resamples of `d` with replacement, drawn by xoshiro256++ seeded with `seed`,
/// and the `(1 - level) / 2` and `(1 + level) / 2` quantiles of their medians. The same
/// inputs give the same interval, bit for bit. `d` must not be empty.
///
/// ```
/// use rt_offline::stats::bootstrap_median_ci;
/// let d = [0.1, -0.2, 0.3, 0.5, 0.4, 0.2];
/// let (lo, hi) = bootstrap_median_ci(&d, 2000, 7, 0.95);
/// assert!(lo <= 0.25 && 0.25 <= hi);
/// assert_eq!((lo, hi), bootstrap_median_ci(&d, 2000, 7, 0.95));
/// ```
pub fn bootstrap_median_ci(d: &[f64], resamples: usize, seed: u64, level: f64) -> (f64, f64) {
    let n = d.len();
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut sample = vec![0.0; n];
    let mut medians = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        for x in &mut sample {
            *x = d[below(&mut rng, n as u64) as usize];
        }
        medians.push(median(&mut sample));
    }
    medians.sort_unstable_by(f64::total_cmp);
    let a = (1.0 - level) / 2.0;
    (
        quantile_sorted(&medians, a),
        quantile_sorted(&medians, 1.0 - a),
    )
}

/// A uniform integer in `0..n` (`n > 0`), without modulo bias (Lemire's method).
fn below(rng: &mut impl Rng, n: u64) -> u64 {
    let threshold = n.wrapping_neg() % n;
    loop {
        let m = u128::from(rng.next_u64()) * u128::from(n);
        if (m as u64) >= threshold {
            return (m >> 64) as u64;
        }
    }
}

/// Holm's step-down correction of the p-values `p` (one family; `None`s are left out of it
/// and stay `None`): the k-th smallest of m becomes `max over j <= k of min(1, (m - j + 1)
/// p_(j))`.
///
/// ```
/// use rt_offline::stats::holm;
/// assert_eq!(
///     holm(&[Some(0.01), None, Some(0.04), Some(0.03)]),
///     vec![Some(0.03), None, Some(0.06), Some(0.06)]
/// );
/// ```
pub fn holm(p: &[Option<f64>]) -> Vec<Option<f64>> {
    let mut idx: Vec<usize> = (0..p.len()).filter(|&i| p[i].is_some()).collect();
    idx.sort_by(|&a, &b| p[a].unwrap_or(1.0).total_cmp(&p[b].unwrap_or(1.0)));
    let m = idx.len();
    let mut out = vec![None; p.len()];
    let mut running: f64 = 0.0;
    for (k, &i) in idx.iter().enumerate() {
        let adj = ((m - k) as f64 * p[i].unwrap_or(1.0)).min(1.0);
        running = running.max(adj);
        out[i] = Some(running);
    }
    out
}

/// The smallest number of paired seeds whose exact two-sided signed-rank p can be below
/// `alpha` (all differences of one sign: p = 2 / 2^n): 6 at 0.05.
pub fn min_seeds(alpha: f64) -> usize {
    (1..64)
        .find(|&n| 2.0 / 2f64.powi(n as i32) < alpha)
        .unwrap_or(64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_distribution_of_small_n() {
        // n = 3, all positive: P(S >= 6) = 1/8, p = 1/4.
        let t = signed_rank(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!((t.p, t.r_plus, t.r_minus), (0.25, 6.0, 0.0));
        assert_eq!(t.method, Method::Exact);
        // Symmetric in the sign.
        assert_eq!(signed_rank(&[-1.0, -2.0, -3.0]).unwrap().p, 0.25);
        assert_eq!(signed_rank(&[0.0, 0.0]), None);
        assert_eq!(min_seeds(0.05), 6);
        assert_eq!(min_seeds(0.01), 8);
        // n = 5 cannot go below 0.0625.
        assert_eq!(signed_rank(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap().p, 0.0625);
    }

    #[test]
    fn quantiles_interpolate_like_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile_sorted(&v, 0.5), 2.5);
        assert_eq!(quantile_sorted(&v, 0.025), 1.075);
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
    }
}
