//! The paired statistics against SciPy and NumPy: `tests/fixtures/stats/reference.json`,
//! written by `tests/fixtures/stats/make_fixtures.py` (run once; this test needs no Python).

use rt_offline::stats::{bootstrap_median_ci, signed_rank, Method, BOOTSTRAP_SEED};
use serde_json::Value;

fn reference() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/stats/reference.json"
    );
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap()
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn signed_rank_p_values_match_scipy_to_1e_9() {
    let r = reference();
    let cases = r["wilcoxon"].as_array().unwrap();
    assert!(cases.len() >= 10);
    let (mut exact, mut normal) = (0, 0);
    for c in cases {
        let name = c["name"].as_str().unwrap();
        let d = numbers(&c["d"]);
        let t = signed_rank(&d).unwrap();
        let p = c["p"].as_f64().unwrap();
        assert!(
            (t.p - p).abs() <= 1e-9,
            "{name}: p {} here, SciPy {p} ({:?})",
            t.p,
            t.method
        );
        // SciPy's statistic is the smaller rank sum.
        assert_eq!(
            t.r_plus.min(t.r_minus),
            c["statistic"].as_f64().unwrap(),
            "{name}"
        );
        match t.method {
            Method::Exact => exact += 1,
            Method::Normal => normal += 1,
        }
        if c["scipy_method"] == "asymptotic" {
            assert_eq!(t.method, Method::Normal, "{name}");
        }
    }
    assert!(exact >= 4 && normal >= 3, "{exact} exact, {normal} normal");
}

#[test]
fn bootstrap_intervals_lie_within_the_monte_carlo_error_of_numpy_with_1e6_resamples() {
    let r = reference();
    let mut seed_matters = false;
    for c in r["bootstrap"].as_array().unwrap() {
        let name = c["name"].as_str().unwrap();
        let d = numbers(&c["d"]);
        let level = c["level"].as_f64().unwrap();
        let (lo, hi) = bootstrap_median_ci(&d, 10_000, BOOTSTRAP_SEED, level);
        let (rlo, rhi) = (
            c["ci_low"].as_f64().unwrap(),
            c["ci_high"].as_f64().unwrap(),
        );
        let tol = 0.02 * (rhi - rlo);
        // Each end lies within 2 % of the interval's width of NumPy's, or, where the
        // medians of a small sample take few values and an end sits at a jump between two,
        // within the Monte-Carlo error of 10^4 resamples: between NumPy's quantiles three
        // standard errors of coverage below and above.
        for (end, here, refv, band) in [
            ("low", lo, rlo, &c["ci_low_mc_band"]),
            ("high", hi, rhi, &c["ci_high_mc_band"]),
        ] {
            let band = numbers(band);
            assert!(
                (here - refv).abs() <= tol || (band[0] <= here && here <= band[1]),
                "{name}: {end} end {here} here, NumPy {refv} (2 % of the width: {tol}, \
                 Monte-Carlo band {band:?}); interval [{lo}, {hi}], NumPy [{rlo}, {rhi}]"
            );
        }
        // The same seed gives the same interval, bit for bit.
        let again = bootstrap_median_ci(&d, 10_000, BOOTSTRAP_SEED, level);
        assert_eq!(
            (lo.to_bits(), hi.to_bits()),
            (again.0.to_bits(), again.1.to_bits()),
            "{name}"
        );
        if bootstrap_median_ci(&d, 10_000, BOOTSTRAP_SEED + 1, level) != (lo, hi) {
            seed_matters = true;
        }
    }
    assert!(seed_matters, "another seed gives the same intervals");
}
