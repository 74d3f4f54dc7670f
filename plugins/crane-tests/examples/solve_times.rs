//! Measures `makeOptStep`, `makeObsStep` and `makeSimStep` of the crane plugins in a
//! closed loop, and prints median, 99th percentile and maximum per call. A benchmark,
//! not a test: run it with `cargo run --release -p crane-tests --example solve_times`.
//!
//! The loop runs 2000 steps at the demo's 20 ms period with noise and a 10 % heavier
//! payload; the setpoint alternates every 400 steps between (1 m, 1.5 m) and
//! (0 m, 0.75 m), so that about a third of the steps are transients with active input
//! bounds. Wall-clock times on a shared machine include preemption: compare medians,
//! and read the maximum as an upper bound.
use std::time::{Duration, Instant};

use crane_tests::{median_p99_us, Loop, Scenario};
use embocon_sdk::{Model, Observer, Optimizer, Simulation};

fn measure(horizon: usize, period_s: f64) {
    let mut s = Scenario::default().with_noise_and_mismatch(1.1);
    s.mpc.horizon = horizon;
    s.plant.sample_period_s = period_s;
    let mut lp = Loop::new(&s).expect("plugins");
    let mut rng = crane_physics::NormalRng::new(7);
    let (mut u, mut y, mut x, mut p) = ([0.0; 2], [0.0; 3], [0.0; 6], [0.0; 8]);
    lp.model.initial_inputs(&mut u).unwrap();
    lp.sim.step(&u, &mut y, &mut p).unwrap();
    lp.model.initial_state(&u, &y, &mut x).unwrap();
    let steps = 2000;
    let (mut t_opt, mut t_obs, mut t_sim) = (Vec::new(), Vec::new(), Vec::new());
    let mut iters = Vec::new();
    for k in 0..steps {
        if k % 400 == 0 {
            let mut c = *lp.mpc_ctx.config();
            c.sample_period_s = period_s;
            c.setpoint = if (k / 400) % 2 == 0 {
                [1.0, 1.5]
            } else {
                [0.0, 0.75]
            };
            lp.mpc
                .set_parameters(&mut lp.mpc_ctx, &c.to_array())
                .unwrap();
        }
        let xp = x;
        let t0 = Instant::now();
        lp.ekf.step(&mut lp.ekf_ctx, &u, &y, &xp, &mut x).unwrap();
        let t1 = Instant::now();
        let up = u;
        lp.mpc.step(&mut lp.mpc_ctx, &x, &up, &mut u).unwrap();
        let t2 = Instant::now();
        lp.sim.step(&u, &mut y, &mut p).unwrap();
        let t3 = Instant::now();
        for (v, sd) in y.iter_mut().zip(Scenario::DEMO_NOISE) {
            *v += sd * rng.standard_normal();
        }
        t_obs.push(t1 - t0);
        t_opt.push(t2 - t1);
        t_sim.push(t3 - t2);
        iters.push(Duration::from_micros(u64::from(
            lp.mpc_ctx.last_iterations(),
        )));
    }
    let max = |v: &[Duration]| v.iter().max().unwrap().as_secs_f64() * 1e6;
    println!(
        "horizon {horizon}, period {:.0} ms, {steps} steps:",
        period_s * 1e3
    );
    for (name, v) in [
        ("makeOptStep", &t_opt),
        ("makeObsStep", &t_obs),
        ("makeSimStep", &t_sim),
    ] {
        let (m, p99) = median_p99_us(v);
        println!(
            "  {name}: median {m:8.1} us   p99 {p99:8.1} us   max {:8.1} us",
            max(v)
        );
    }
    let (m, p99) = median_p99_us(&iters);
    println!(
        "  active-set iterations: median {m:.0}, p99 {p99:.0}, max {:.0}; LQR fallbacks {}",
        max(&iters),
        lp.mpc_ctx.fallbacks()
    );
}

fn main() {
    measure(25, 0.02);
    measure(15, 0.02);
    measure(40, 0.02);
    measure(50, 0.01);
}
