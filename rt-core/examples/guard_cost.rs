//! What the guard zones cost: the checks the cycle makes after each call, timed on vectors of
//! the crane demo's sizes (nx 6, nu 2, ny 3, np 8, details horizon 25).
//!
//! ```sh
//! cargo run --release -p rt-core --example guard_cost
//! ```
//!
//! It prints the time of one guard-zone check, of the checks after each step call (the guard
//! zones of every vector of the call, then the copy and comparison of its const inputs), and
//! of a whole cycle's checks, the queries' included. Each figure is the best of 7 rounds of
//! 2,000,000 repetitions, so that it shows the cost, not the machine's noise.

use std::hint::black_box;
use std::time::Instant;

use rt_core::guard::{check, Guarded, InputShadow};
use rt_core::supervisor::args;

const ROUNDS: usize = 7;
const REPS: u32 = 2_000_000;

/// The best time of `f` per repetition, in ns.
fn best_ns(mut f: impl FnMut()) -> f64 {
    (0..ROUNDS)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..REPS {
                f();
            }
            t.elapsed().as_nanos() as f64 / f64::from(REPS)
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let (nx, nu, ny, np, h) = (6, 2, 3, 8, 25);
    let v = |n| Guarded::zeros(n);
    let (x, x_prev, u, u_prev, y, p) = (v(nx), v(nx), v(nu), v(nu), v(ny), v(np));
    let (x_true, p_true) = (v(nx), v(np));
    let (du, dy, dx) = (v(h * nu), v(h * ny), v(h * nx));
    let mut shadow = InputShadow::new(nu + ny + nx);
    let ok = |r: Result<(), _>| {
        black_box(r).expect("nothing wrote past an end");
    };

    let one = best_ns(|| ok(check(args::OBS_X, black_box(&x))));
    let empty = best_ns(|| {});
    let obs_in = [args::OBS_U, args::OBS_Y, args::OBS_XPREV];
    let obs = best_ns(|| {
        shadow.save(&[black_box(&u), &y, &x_prev]);
        for (a, g) in [
            (args::OBS_U, &u),
            (args::OBS_Y, &y),
            (args::OBS_XPREV, &x_prev),
            (args::OBS_X, &x),
        ] {
            ok(check(a, black_box(g)));
        }
        ok(shadow.compare(&obs_in, &[&u, &y, &x_prev]));
    });
    let opt_in = [args::OPT_X, args::OPT_UPREV];
    let opt = best_ns(|| {
        shadow.save(&[black_box(&x), &u_prev]);
        for (a, g) in [
            (args::OPT_X, &x),
            (args::OPT_UPREV, &u_prev),
            (args::OPT_U, &u),
        ] {
            ok(check(a, black_box(g)));
        }
        ok(shadow.compare(&opt_in, &[&x, &u_prev]));
    });
    let sim_in = [args::SIM_U];
    let sim = best_ns(|| {
        shadow.save(&[black_box(&u)]);
        for (a, g) in [(args::SIM_U, &u), (args::SIM_Y, &y), (args::SIM_P, &p)] {
            ok(check(a, black_box(g)));
        }
        ok(shadow.compare(&sim_in, &[&u]));
    });
    let queries = best_ns(|| {
        for (a, g) in [
            (args::TRUE_X, &x_true),
            (args::TRUE_P, &p_true),
            (args::OPT_DETAILS_U, &du),
            (args::OPT_DETAILS_Y, &dy),
            (args::OPT_DETAILS_X, &dx),
        ] {
            ok(check(a, black_box(g)));
        }
    });
    let consts = best_ns(|| {
        shadow.save(&[black_box(&u), &y, &x_prev]);
        ok(shadow.compare(&obs_in, &[&u, &y, &x_prev]));
        shadow.save(&[black_box(&x), &u_prev]);
        ok(shadow.compare(&opt_in, &[&x, &u_prev]));
        shadow.save(&[black_box(&u)]);
        ok(shadow.compare(&sim_in, &[&u]));
    });
    let net = |t: f64| (t - empty).max(0.0);
    println!(
        "guard-zone check of one vector:          {:6.1} ns",
        net(one)
    );
    println!(
        "after makeObsStep (4 zones, 3 inputs):   {:6.1} ns",
        net(obs)
    );
    println!(
        "after makeOptStep (3 zones, 2 inputs):   {:6.1} ns",
        net(opt)
    );
    println!(
        "after makeSimStep (3 zones, 1 input):    {:6.1} ns",
        net(sim)
    );
    println!(
        "after the 5 queries (5 zones):           {:6.1} ns",
        net(queries)
    );
    println!(
        "per cycle, all checks:                   {:6.1} ns",
        net(obs) + net(opt) + net(sim) + net(queries)
    );
    println!(
        "  of which the const-input checks:       {:6.1} ns",
        net(consts)
    );
}
