//! The EKF's estimate tracks the true state.
use crane_tests::{run, Scenario};

/// Bounds on the largest estimation error after the first second, per state:
/// cart position m, velocity m/s, cable m, cable rate m/s, swing rad, swing rate rad/s.
const MAX_ERROR_NOISY: [f64; 6] = [0.006, 0.04, 0.006, 0.03, 0.012, 0.05];

#[test]
fn with_noise_and_mismatch_the_estimate_stays_within_stated_errors() {
    let s = Scenario {
        steps: 500,
        ..Scenario::default()
    }
    .with_noise_and_mismatch(1.1);
    let t = run(&s).expect("run");
    let max = t.max_estimation_error(50);
    for i in 0..6 {
        assert!(
            max[i] < MAX_ERROR_NOISY[i],
            "state {i}: max error {} >= {}",
            max[i],
            MAX_ERROR_NOISY[i]
        );
    }
    // and the positions are filtered: RMS error below the measurement noise
    let rms = t.rms_estimation_error(50);
    let noise = Scenario::DEMO_NOISE;
    assert!(
        rms[0] < noise[0] && rms[2] < noise[1] && rms[4] < noise[2],
        "rms {rms:?}"
    );
}

#[test]
fn without_noise_or_mismatch_the_estimate_is_exact() {
    let s = Scenario {
        steps: 300,
        ..Scenario::default()
    };
    let t = run(&s).expect("run");
    let max = t.max_estimation_error(50);
    assert!(max.iter().all(|&e| e < 1e-6), "{max:?}");
}
