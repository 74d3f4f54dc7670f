//! ns per value of `gfmt` against glibc `snprintf("%g")` on realistic GEMS trace values.
//!
//! Run with `cargo bench -p rt-runner --bench gfmt`. The workload is the logger's: 10^6 trace
//! rows of 6 values (sine waves, a decaying exponential, constants, noisy measurements) plus
//! 3 * 10^6 integers (step numbers and `MEAS.log` durations).

use std::hint::black_box;
use std::time::{Duration, Instant};

use rt_runner::logs::gfmt::{gems_round, write_g, write_gems_value, write_u64};

const ROWS: usize = 1_000_000;
const COLS: usize = 6;
const REPEATS: usize = 9;

/// Deterministic raw (unrounded) trace values, row-major.
fn trace_values() -> Vec<f64> {
    let mut seed = 0x2545_f491_4f6c_dd1d_u64;
    let mut noise = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut v = Vec::with_capacity(ROWS * COLS);
    for k in 0..ROWS {
        let t = k as f64 * 1e-3;
        let pos = (t * 0.7).cos() * (-t * 1e-3).exp();
        let vel = -0.7 * (t * 0.7).sin() * 0.058;
        v.push(pos); // 0.99911 ...
        v.push(vel); // -0.05821 ...
        v.push(pos + 1e-4 * noise()); // measured position
        v.push((-(t % 10.0)).exp() * 1e-3); // decays to 4e-05, 1e-05, 0, again and again
        v.push(-2.0 + 0.12 * (t * 3.0).sin()); // force, -1.88101 ...
        v.push(1.0); // parameter
    }
    v
}

fn time(mut f: impl FnMut()) -> Duration {
    (0..REPEATS)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed()
        })
        .min()
        .unwrap()
}

/// Formats `values` with `write` into a reused line buffer, as the logger does.
fn run(values: &[f64], buf: &mut Vec<u8>, write: impl Fn(&mut Vec<u8>, f64)) {
    for row in values.chunks_exact(COLS) {
        buf.clear();
        for &v in row {
            write(buf, v);
            buf.push(b'\t');
        }
        black_box(&buf);
    }
}

fn snprintf_g(buf: &mut Vec<u8>, r: f64) {
    let mut tmp = [0u8; 64];
    // SAFETY: `tmp` is writable for `tmp.len()` bytes, snprintf writes at most that many
    // (NUL included); the literal format has one `double` conversion for the one argument.
    let n = unsafe { libc::snprintf(tmp.as_mut_ptr().cast(), tmp.len(), c"%g".as_ptr(), r) };
    buf.extend_from_slice(&tmp[..usize::try_from(n).unwrap_or(0)]);
}

fn ns_per(d: Duration, n: usize) -> f64 {
    d.as_secs_f64() * 1e9 / n as f64
}

fn main() {
    let raw = trace_values();
    let rounded: Vec<f64> = raw.iter().map(|&v| gems_round(v)).collect();
    let n = raw.len();
    let mut buf = Vec::with_capacity(256);

    // Values outside the fast path's [1e-5, 1e16): never produced by gems_round below 1e16.
    let outside: Vec<f64> = (0..60_000)
        .map(|i| {
            let k = f64::from(i);
            if i % 2 == 0 {
                (k * 0.37).sin() * 1e-9
            } else {
                (k * 0.37).sin() * 1e20
            }
        })
        .collect();

    // The two writers must agree before their speed means anything.
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for &r in rounded.iter().chain(&outside) {
        a.clear();
        b.clear();
        write_g(&mut a, r);
        snprintf_g(&mut b, r);
        assert_eq!(a, b, "r = {r:e}");
    }

    let t_value = time(|| run(&raw, &mut buf, write_gems_value));
    let t_g = time(|| run(&rounded, &mut buf, write_g));
    let t_c = time(|| run(&rounded, &mut buf, snprintf_g));
    let t_round = time(|| {
        for &v in &raw {
            black_box(gems_round(black_box(v)));
        }
    });

    let ints: Vec<u64> = (0..3 * ROWS as u64)
        .map(|i| {
            if i % 3 == 0 {
                i / 3
            } else {
                900 + (i * 7919) % 40_000
            }
        })
        .collect();
    let t_int = time(|| {
        buf.clear();
        for chunk in ints.chunks(64) {
            buf.clear();
            for &i in chunk {
                write_u64(&mut buf, i);
                buf.push(b'\t');
            }
            black_box(&buf);
        }
    });

    let t_slow = time(|| run(&outside, &mut buf, write_g));

    println!("gfmt benchmark: {ROWS} rows x {COLS} values, best of {REPEATS}");
    println!(
        "  write_gems_value (round + format): {:6.1} ns/value",
        ns_per(t_value, n)
    );
    println!(
        "  write_g (pre-rounded):             {:6.1} ns/value",
        ns_per(t_g, n)
    );
    println!(
        "  snprintf(\"%g\") (pre-rounded):      {:6.1} ns/value",
        ns_per(t_c, n)
    );
    println!(
        "  gems_round alone:                  {:6.1} ns/value",
        ns_per(t_round, n)
    );
    println!(
        "  write_g slow path (|r| < 1e-5, >= 1e16): {:6.0} ns/value",
        ns_per(t_slow, outside.len())
    );
    println!(
        "  write_u64 (3e6 integers):          {:6.1} ns/integer",
        ns_per(t_int, ints.len())
    );
    println!(
        "  total, 1e6 rows x 6 values + 3e6 integers: {:.3} s (snprintf for the values: {:.3} s)",
        (t_value + t_int).as_secs_f64(),
        (t_c + t_round + t_int).as_secs_f64()
    );
}
