//! The closed loop plant + EKF + MPC (no executive) reaches the setpoint.
//!
//! Setpoint: cart 1 m, cable 1.5 m, from rest at cart 0 m, cable 0.5 m; sample period
//! 20 ms; 10 s (500 steps).
use crane_physics::{U_MAX, U_MIN};
use crane_tests::{run, Scenario, Trace};

fn scenario() -> Scenario {
    Scenario {
        steps: 500,
        ..Scenario::default()
    }
}

fn check_inputs(t: &Trace) {
    for u in &t.u {
        assert!(
            u.iter().all(|&v| (U_MIN..=U_MAX).contains(&v)),
            "input out of bounds: {u:?}"
        );
    }
    assert_eq!(t.fallbacks, 0, "the QP always gave a usable solution");
}

fn mean_error_last(t: &Trace, steps: usize, sp: [f64; 2]) -> [f64; 3] {
    let tail = &t.x_true[t.x_true.len() - steps..];
    let n = steps as f64;
    [
        tail.iter().map(|x| x[0] - sp[0]).sum::<f64>() / n,
        tail.iter().map(|x| x[2] - sp[1]).sum::<f64>() / n,
        tail.iter().map(|x| x[4]).sum::<f64>() / n,
    ]
}

#[test]
fn nominal_plant_settles_within_6_s_to_1_cm_with_swing_below_0_2_rad() {
    let s = scenario();
    let t = run(&s).expect("run");
    check_inputs(&t);
    let settle = t
        .settling_time(s.mpc.setpoint, 0.01, 0.01)
        .expect("settles");
    assert!(settle <= 6.0, "settling time {settle} s");
    assert!(t.max_swing() < 0.2, "max swing {} rad", t.max_swing());
    let e = mean_error_last(&t, 100, s.mpc.setpoint);
    assert!(e.iter().all(|v| v.abs() < 1e-3), "final error {e:?}");
}

#[test]
fn with_noise_and_a_10_percent_heavier_payload_it_settles_within_5_s_to_2_cm() {
    let s = scenario().with_noise_and_mismatch(1.1);
    let t = run(&s).expect("run");
    check_inputs(&t);
    let settle = t
        .settling_time(s.mpc.setpoint, 0.02, 0.02)
        .expect("settles");
    assert!(settle <= 5.0, "settling time {settle} s");
    assert!(t.max_swing() < 0.2, "max swing {} rad", t.max_swing());
    // offset-free on average despite the mismatch
    let e = mean_error_last(&t, 100, s.mpc.setpoint);
    assert!(
        e.iter().all(|v| v.abs() < 3e-3),
        "mean error over the last 2 s {e:?}"
    );
}

#[test]
fn a_heavier_payload_settles_within_6_s_and_leaves_no_offset() {
    let mut s = scenario();
    s.plant.params.payload_mass = 1.1;
    let t = run(&s).expect("run");
    check_inputs(&t);
    let settle = t
        .settling_time(s.mpc.setpoint, 0.01, 0.01)
        .expect("settles");
    assert!(settle <= 6.0, "settling time {settle} s");
    let e = mean_error_last(&t, 100, s.mpc.setpoint);
    assert!(e.iter().all(|v| v.abs() < 1e-3), "final error {e:?}");
}

#[test]
fn the_same_seed_gives_the_same_trajectory() {
    let s = scenario().with_noise_and_mismatch(1.1);
    let (a, b) = (run(&s).expect("run"), run(&s).expect("run"));
    assert_eq!(a.x_true, b.x_true);
    assert_eq!(a.u, b.u);
}
