//! The plots' unit tests.

use super::trajectories::{measured_state, panels, reference_spans};
use super::*;

#[test]
fn log_bins_count_every_sample() {
    let mut h = Histogram::<u32>::new_with_bounds(1, 100_000_000_000, 3).unwrap();
    for v in [1_000u64, 1_100, 20_000, 20_500, 5_000_000] {
        h.record(v).unwrap();
    }
    let bins = log_bins(&h);
    assert_eq!(bins.iter().map(|b| b.count).sum::<u64>(), 5);
    assert!(bins.windows(2).all(|w| w[0].hi <= w[1].lo * 1.000_001));
    for b in &bins {
        assert!(b.lo < b.hi);
    }
}

#[test]
fn svgs_carry_text_elements() {
    let mut stats = Stats::new(0);
    let mut series = TimingSeries::new(1_000_000);
    for step in 0..500u64 {
        let r = rt_core::ring::CycleRecord {
            step,
            release_ns: step * 1_000_000,
            wake_ns: step * 1_000_000 + 20_000 + step * 10,
            done_ns: step * 1_000_000 + 40_000,
            call_ns: [1_000, 5_000 + step, 2_000],
            ..Default::default()
        };
        stats.add(&r, Call::Obs);
        series.add(&r);
    }
    for svg in [
        latency_svg(&stats, 1_000_000).unwrap(),
        calls_svg(&stats).unwrap(),
        timeline_svg(&series).unwrap(),
        placeholder_svg("t", "m"),
    ] {
        assert!(svg.starts_with("<svg"), "{}", &svg[..40]);
        assert!(svg.contains("<text"));
    }
}

#[test]
fn numbers_read_like_g() {
    assert_eq!(fmt_num(1000.0), "1000");
    assert_eq!(fmt_num(12.34), "12.3");
    assert_eq!(fmt_num(0.5), "0.5");
    assert_eq!(fmt_num(2.0), "2");
    assert_eq!(fmt_num(0.0), "0");
}

#[test]
fn log_axes_have_five_ticks_per_decade() {
    let t = log_ticks(1.0, 1000.0);
    assert_eq!(t.len(), 16, "{t:?}");
    assert_eq!(&t[..6], &[1.0, 2.0, 3.0, 5.0, 7.0, 10.0]);
    assert_eq!(
        log_ticks(15.0, 600.0),
        [20.0, 30.0, 50.0, 70.0, 100.0, 200.0, 300.0, 500.0]
    );
}

#[test]
fn equal_percentiles_say_so_and_the_latency_title_counts_the_samples() {
    let mut stats = Stats::new(0);
    for step in 0..10u64 {
        stats.add(
            &rt_core::ring::CycleRecord {
                step,
                release_ns: step * 1_000_000,
                wake_ns: step * 1_000_000 + 5_000,
                done_ns: step * 1_000_000 + 9_000,
                ..Default::default()
            },
            Call::Obs,
        );
    }
    let labels: Vec<String> = markers(&stats.wake_latency)
        .into_iter()
        .map(|m| m.0)
        .collect();
    assert_eq!(labels[2], "p99.9 5 µs (= max)");
    assert_eq!(labels[0], "p50 5 µs (= p99 = p99.9 = max)");
    let svg = latency_svg(&stats, 1_000_000).unwrap();
    assert!(svg.contains("10 samples, period 1000 µs"), "title");
    assert!(svg.contains("period T = 1000 µs"), "the period line");
    assert!(svg.contains("(= max)"));
}

#[test]
fn the_timeline_marks_skipped_periods_and_names_period_and_deadline_apart() {
    let mut series = TimingSeries::new(1_000_000);
    for step in 0..20u64 {
        series.add(&rt_core::ring::CycleRecord {
            step,
            release_ns: step * 1_000_000,
            wake_ns: step * 1_000_000 + 1_000,
            done_ns: step * 1_000_000 + if step == 7 { 2_500_000 } else { 9_000 },
            skipped_before: if step == 8 { 2 } else { 0 },
            flags: u8::from(step == 7),
            ..Default::default()
        });
    }
    assert_eq!(series.skips, vec![(8, 2)]);
    let svg = timeline_svg(&series).unwrap();
    assert!(svg.contains("skipped periods: 2 (before 1 cycles)"));
    assert!(svg.contains("deadline: release + 1000 µs"));
    assert!(svg.contains("period T = 1000 µs"));
    assert!(svg.contains("<polygon"), "the skip marker");
}

fn named(name: &str, vals: &[f64]) -> Named {
    let mut values = Envelope::new(64);
    for (k, v) in vals.iter().enumerate() {
        values.push(k as u64, *v);
    }
    Named {
        name: name.into(),
        values,
    }
}

#[test]
fn trajectories_by_time_with_measurements_references_bounds_and_errors() {
    let mut t = Trajectories {
        states: vec![
            named("pos", &[0.0, 0.5, 0.9]),
            named("pos_rate", &[1.0, 1.0, 0.5]),
        ],
        outputs: vec![
            named("pos_meas", &[0.1, 0.4, 1.0]),
            named("force_m", &[1.0, 2.0]),
        ],
        inputs: vec![named("u", &[1.0, 0.0, -1.0])],
        sample_time_s: Some(0.5),
        lag: 1,
        ..Trajectories::default()
    };
    t.kpi.tracks.push(crate::report::kpi::TrackedSignal {
        column: "x.pos".into(),
        reference: 1.0,
        reference_from: None,
        band: Some(0.1),
        changes: Vec::new(),
    });
    t.kpi.input_bounds.push(crate::report::kpi::InputBounds {
        column: "u.u".into(),
        lower: -1.0,
        upper: 1.0,
    });
    assert_eq!(measured_state("pos_meas", &t.states), Some(0));
    assert_eq!(measured_state("force_m", &t.states), None);
    let p = panels(&t);
    assert_eq!(p.len(), 4, "pos, pos_rate, force_m, u");
    assert_eq!(p[0].dots.len(), 1);
    assert_eq!(p[0].refs, vec![(vec![(0, 1.0)], Some(0.1))]);
    assert_eq!(p[2].title, "output force_m  [m]");
    assert_eq!(p[3].bounds, Some((-1.0, 1.0)));
    let svg = trajectories_svg(&t).unwrap();
    for text in [
        "time [s]",
        "measurement y",
        "reference ± band",
        "input bounds",
    ] {
        assert!(svg.contains(text), "{text}");
    }
    assert!(!svg.contains("estimate − true state"));
    // A setpoint event at step 1: the reference and its band step with it.
    t.kpi.tracks[0].changes = vec![(1, 0.5)];
    assert_eq!(
        panels(&t)[0].refs,
        vec![(vec![(0, 1.0), (1, 0.5)], Some(0.1))]
    );
    let half = |step: f64| step * 0.5;
    assert_eq!(
        reference_spans(&[(0, 1.0), (1, 0.5), (9, 0.2)], &(0.0..1.5), &half),
        [(0.0, 0.5, 1.0), (0.5, 1.5, 0.5)]
    );
    let stepped = trajectories_svg(&t).unwrap();
    assert_eq!(
        stepped.matches("<rect").count(),
        svg.matches("<rect").count() + 1,
        "one band per reference segment"
    );
    let mut e = Envelope::new(8);
    e.push(1, 0.01);
    t.errors = vec![e, Envelope::new(8)];
    t.sample_time_s = None;
    let svg = trajectories_svg(&t).unwrap();
    assert!(svg.contains("estimate − true state"));
    assert!(svg.contains("step (free-run without [cycle] sample_time_s"));
}
