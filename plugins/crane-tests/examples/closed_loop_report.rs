//! Prints the closed-loop figures of the standard scenarios (for tuning).
use crane_tests::{run, Scenario};

fn main() {
    for (name, s) in [
        ("nominal", Scenario::default()),
        (
            "noise+mismatch 1.1",
            Scenario::default().with_noise_and_mismatch(1.1),
        ),
        ("mismatch 1.1 only", {
            let mut s = Scenario::default();
            s.plant.params.payload_mass = 1.1;
            s
        }),
    ] {
        let t = run(&s).expect("run");
        let last = t.x_true.last().unwrap();
        println!(
            "{name}: settle(2cm,0.01rad)={:?} max_swing={:.3} final s={:.4} l={:.4} th={:.4} fallbacks={} est_max(after 1s)={:?}",
            t.settling_time(s.mpc.setpoint, 0.02, 0.01),
            t.max_swing(),
            last[0],
            last[2],
            last[4],
            t.fallbacks,
            t.max_estimation_error(50).map(|v| (v * 1e4).round() / 1e4)
        );
        let (m, p) = crane_tests::median_p99_us(&t.opt_time);
        println!("   opt median {m:.1} us p99 {p:.1} us");
    }
}
