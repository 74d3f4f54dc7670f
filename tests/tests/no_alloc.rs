//! Nothing on the RT thread allocates (issue 3, item 4), counted at the malloc level.
//!
//! This test binary defines `malloc`, `calloc`, `realloc`, `free`, `posix_memalign`,
//! `aligned_alloc`, `memalign`, `valloc` and `pvalloc` itself. A definition in the executable
//! interposes the C library's for every shared object of the process, so the count includes
//! what the C plugins allocate with `malloc`, what Rust plugins allocate through their own
//! global allocator (which ends in `malloc` too), what glibc allocates internally (its
//! internal calls go through the interposable symbols), and what this binary's Rust code
//! allocates (std's `System` allocator calls the same symbols). Each one forwards to glibc's
//! `__libc_*` implementation and counts the call when a thread-local flag is set; the tests
//! set that flag on the RT thread only, and only around `rt_core::cycle::run`.
//!
//! Controls keep the test from passing vacuously: the counter must see a `Box`, C-level
//! `malloc`/`calloc`/`realloc`/`posix_memalign` calls, an allocation inside glibc (`strdup`),
//! and a deliberately allocating simulation plugin, compiled at test time, run through the
//! very same cycle.

mod common;

use std::cell::Cell;
use std::ffi::c_void;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread;
use std::time::Duration;

use rt_core::cycle::{
    self, Backpressure, CycleScratch, LoopConfig, RunSummary, Status, StopReason,
};
use rt_core::events::{Event, Events, Setter};
use rt_core::rates::{self, MultiRate, RateMode, Rates, SlowThread};
use rt_core::ring::{flags, Ring, SlotLayout, RING_CAPACITY};
use rt_core::supervisor::{InitialMeasurement, Libraries, PluginPaths, Supervisor};

use common::{output_ok, plugin, write_file, TempDir};

/// Cycles of each counted run: the issue asks for at least 10,000.
const STEPS: u64 = 10_000;

// ---------------------------------------------------------------------------------------
// The counting allocator, at the C level.
// ---------------------------------------------------------------------------------------

extern "C" {
    fn __libc_malloc(size: usize) -> *mut c_void;
    fn __libc_calloc(n: usize, size: usize) -> *mut c_void;
    fn __libc_realloc(p: *mut c_void, size: usize) -> *mut c_void;
    fn __libc_free(p: *mut c_void);
    fn __libc_memalign(align: usize, size: usize) -> *mut c_void;
    fn __libc_valloc(size: usize) -> *mut c_void;
    fn __libc_pvalloc(size: usize) -> *mut c_void;
}

thread_local! {
    // Const-initialised, no destructor: native TLS of the executable, so reading them inside
    // malloc neither allocates nor registers anything.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
    static FREES: Cell<u64> = const { Cell::new(0) };
}

#[inline(always)]
fn count(which: &'static std::thread::LocalKey<Cell<u64>>) {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = which.try_with(|c| c.set(c.get() + 1));
    }
}

/// Counts an allocation and forwards to glibc.
///
/// # Safety
/// The C `malloc` contract.
#[no_mangle]
pub unsafe extern "C" fn malloc(size: usize) -> *mut c_void {
    count(&ALLOCS);
    // SAFETY: forwarding the caller's arguments unchanged to glibc's implementation.
    unsafe { __libc_malloc(size) }
}

/// Counts an allocation and forwards to glibc.
///
/// # Safety
/// The C `calloc` contract.
#[no_mangle]
pub unsafe extern "C" fn calloc(n: usize, size: usize) -> *mut c_void {
    count(&ALLOCS);
    // SAFETY: forwarding the caller's arguments unchanged to glibc's implementation.
    unsafe { __libc_calloc(n, size) }
}

/// Counts a reallocation (an allocation, or a free for size 0) and forwards to glibc.
///
/// # Safety
/// The C `realloc` contract: `p` is NULL or from this allocator.
#[no_mangle]
pub unsafe extern "C" fn realloc(p: *mut c_void, size: usize) -> *mut c_void {
    count(&ALLOCS);
    // SAFETY: forwarding the caller's arguments unchanged to glibc's implementation.
    unsafe { __libc_realloc(p, size) }
}

/// Counts a free of a non-NULL pointer and forwards to glibc.
///
/// # Safety
/// The C `free` contract: `p` is NULL or from this allocator.
#[no_mangle]
pub unsafe extern "C" fn free(p: *mut c_void) {
    if !p.is_null() {
        count(&FREES);
    }
    // SAFETY: forwarding the caller's pointer unchanged to glibc's implementation.
    unsafe { __libc_free(p) }
}

/// Counts an aligned allocation and forwards to glibc's `memalign`.
///
/// # Safety
/// The C `memalign` contract.
#[no_mangle]
pub unsafe extern "C" fn memalign(align: usize, size: usize) -> *mut c_void {
    count(&ALLOCS);
    // SAFETY: forwarding the caller's arguments unchanged to glibc's implementation.
    unsafe { __libc_memalign(align, size) }
}

/// Counts an aligned allocation and forwards to glibc's `memalign`.
///
/// # Safety
/// The C `aligned_alloc` contract.
#[no_mangle]
pub unsafe extern "C" fn aligned_alloc(align: usize, size: usize) -> *mut c_void {
    count(&ALLOCS);
    // SAFETY: forwarding the caller's arguments unchanged to glibc's implementation, which
    // accepts any power-of-two alignment (and rounds up others, as glibc's aligned_alloc does).
    unsafe { __libc_memalign(align, size) }
}

/// Counts an aligned allocation and forwards to glibc's `memalign`.
///
/// # Safety
/// The C `posix_memalign` contract: `out` points to writable storage for a pointer.
#[no_mangle]
pub unsafe extern "C" fn posix_memalign(out: *mut *mut c_void, align: usize, size: usize) -> i32 {
    count(&ALLOCS);
    if !align.is_power_of_two() || align & (std::mem::size_of::<*mut c_void>() - 1) != 0 {
        return libc::EINVAL;
    }
    // SAFETY: a valid power-of-two alignment and the caller's size.
    let p = unsafe { __libc_memalign(align, size) };
    if p.is_null() && size != 0 {
        return libc::ENOMEM;
    }
    // SAFETY: the caller guarantees `out` is writable.
    unsafe { *out = p };
    0
}

/// Counts a page-aligned allocation and forwards to glibc.
///
/// # Safety
/// The C `valloc` contract.
#[no_mangle]
pub unsafe extern "C" fn valloc(size: usize) -> *mut c_void {
    count(&ALLOCS);
    // SAFETY: forwarding the caller's argument unchanged to glibc's implementation.
    unsafe { __libc_valloc(size) }
}

/// Counts a page-aligned allocation and forwards to glibc.
///
/// # Safety
/// The C `pvalloc` contract.
#[no_mangle]
pub unsafe extern "C" fn pvalloc(size: usize) -> *mut c_void {
    count(&ALLOCS);
    // SAFETY: forwarding the caller's argument unchanged to glibc's implementation.
    unsafe { __libc_pvalloc(size) }
}

/// Allocations and frees counted on this thread so far.
fn counts() -> (u64, u64) {
    (ALLOCS.with(Cell::get), FREES.with(Cell::get))
}

/// Runs `f` on the calling thread with counting on; returns its result and what it
/// allocated and freed.
fn counted<T>(f: impl FnOnce() -> T) -> (T, u64, u64) {
    let (a0, f0) = counts();
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    let (a1, f1) = counts();
    (r, a1 - a0, f1 - f0)
}

// ---------------------------------------------------------------------------------------
// The cycle, with a consumer thread standing in for the logger.
// ---------------------------------------------------------------------------------------

fn di_paths(simulation: &Path) -> PluginPaths {
    PluginPaths::single(
        &plugin("libdi_model.so"),
        &plugin("libdi_opt.so"),
        &plugin("libdi_obs.so"),
        simulation,
    )
}

/// What one counted run gave.
#[derive(Debug)]
struct Counted {
    summary: RunSummary,
    /// Allocations on the RT thread inside `cycle::run`.
    allocs: u64,
    /// Frees of non-NULL pointers on the RT thread inside `cycle::run`.
    frees: u64,
    /// Records the consumer received.
    received: u64,
    /// Received records that carried `getOptStepDetails` values.
    with_details: u64,
    /// Received records of cycles before which scenario events were applied, and those
    /// events.
    with_events: u64,
    events: u64,
    /// Allocations and frees on the slower rates' threads inside `rates::run_slow`, and the
    /// calls they made.
    slow_allocs: u64,
    slow_frees: u64,
    slow_calls: u64,
}

/// Loads and initialises the supervisor, builds the ring as the engine does, starts a
/// consumer that drains and recycles (from the start, or only after the loop when `drain` is
/// false, to force the ring's drop path), and runs `cycle::run` on a thread of its own with
/// counting on only around the call.
fn run_counted(paths: &PluginPaths, cfg: LoopConfig, drain: bool) -> Counted {
    run_counted_with(paths, cfg, drain, |_| Vec::new())
}

/// [`run_counted_with`] with slower rates: in preemptive mode each runs `rates::run_slow` on
/// a thread of its own, counted like the base thread.
fn run_counted_rates(
    paths: &PluginPaths,
    cfg: LoopConfig,
    rates: Rates,
    events: fn(&Supervisor) -> Vec<Event>,
) -> Counted {
    on_setup_thread(paths, cfg, true, events, rates)
}

/// [`run_counted`] with the scenario events `events` makes from the supervisor.
fn run_counted_with(
    paths: &PluginPaths,
    cfg: LoopConfig,
    drain: bool,
    events: fn(&Supervisor) -> Vec<Event>,
) -> Counted {
    on_setup_thread(paths, cfg, drain, events, Rates::default())
}

/// [`run_counted_inner`] on a setup thread of its own. Ring::new builds its queues in place
/// before boxing them (about 0.7 MB): give the setup a stack like the runner's main thread.
fn on_setup_thread(
    paths: &PluginPaths,
    cfg: LoopConfig,
    drain: bool,
    events: fn(&Supervisor) -> Vec<Event>,
    rates: Rates,
) -> Counted {
    let paths = paths.clone();
    thread::Builder::new()
        .name("setup".into())
        .stack_size(32 << 20)
        .spawn(move || run_counted_inner(&paths, cfg, drain, events, rates))
        .expect("spawn setup thread")
        .join()
        .expect("setup thread panicked")
}

fn run_counted_inner(
    paths: &PluginPaths,
    cfg: LoopConfig,
    drain: bool,
    events: fn(&Supervisor) -> Vec<Event>,
    rates: Rates,
) -> Counted {
    let libs = Libraries::load(paths).expect("load the plugins");
    // A plant over UDP waits up to 200 ms for each reply: a loaded test machine is slow.
    let io = rt_core::udp::IoSettings {
        timeout_us: 200_000,
        ..Default::default()
    };
    let mut sup = Supervisor::with_io(libs, io).expect("set up the supervisor");
    sup.initialize(InitialMeasurement::SimStep)
        .expect("initialise the supervisor");
    let c = sup.counts;
    let layout = SlotLayout {
        nx: c.states,
        ny: c.outputs,
        nu: c.inputs,
        np: c.parameters,
        details_horizon: cfg.details_horizon,
    };
    let mut ring = Ring::new(layout, RING_CAPACITY - 1);
    let mut scratch = CycleScratch::new(&sup, cfg.details_horizon);
    scratch.events = Events::new(events(&sup));
    let slow_threads = if rates.is_multi() {
        let (m, threads) = MultiRate::new(rates, c, &mut scratch.events);
        scratch.rates = Some(m);
        threads
    } else {
        Vec::new()
    };
    let away: Vec<_> = slow_threads.iter().flat_map(|t| t.lane.calls()).collect();
    let (mut parts, mut opt_away, mut obs_away) = sup.split(&away);
    let status = Status::default();
    let done = AtomicBool::new(false);
    let (mut rt_end, mut log_end) = ring.split();

    thread::scope(|s| {
        let consumer = s.spawn(|| {
            let (mut received, mut with_details) = (0u64, 0u64);
            let (mut with_events, mut events) = (0u64, 0u64);
            loop {
                let finished = done.load(Ordering::Acquire);
                let mut n = 0;
                if drain || finished {
                    while let Some(e) = log_end.receive() {
                        while log_end.receive_slow(e.record.step).is_some() {}
                        received += 1;
                        if e.record.flags & flags::OPT_DETAILS != 0 {
                            with_details += 1;
                        }
                        if e.record.flags & flags::EVENT != 0 {
                            with_events += 1;
                            events += u64::from(e.record.event_count);
                        }
                        log_end.recycle(e.data);
                        n += 1;
                    }
                }
                if finished && log_end.pending() == 0 {
                    break (received, with_details, with_events, events);
                }
                if n == 0 {
                    thread::sleep(Duration::from_micros(200));
                }
            }
        });
        let slow: Vec<_> = slow_threads
            .into_iter()
            .map(|t| {
                let mut plugins = t
                    .plugins(&mut opt_away, &mut obs_away)
                    .expect("the slow thread's plugins");
                let cfg = &cfg;
                thread::Builder::new()
                    .name(format!("rt-rate-{}", t.lane.divisor()))
                    .stack_size(8 << 20)
                    .spawn_scoped(s, move || {
                        let SlowThread { lane, mut calls } = t;
                        let (stop, allocs, frees) =
                            counted(|| rates::run_slow(&mut plugins, &mut calls, &lane, cfg));
                        assert_eq!(stop, None, "the slow thread failed");
                        (allocs, frees, lane.status.cycles.load(Ordering::Relaxed))
                    })
                    .expect("spawn a slow thread")
            })
            .collect();
        let rt = thread::Builder::new()
            .name("rt-cycle".into())
            .stack_size(8 << 20)
            .spawn_scoped(s, || {
                // The flag is thread-local: only this thread's calls are counted, and only
                // inside cycle::run.
                let (summary, allocs, frees) = counted(|| {
                    cycle::run_parts(&mut parts, &mut scratch, &cfg, &mut rt_end, &status)
                });
                if let Some(m) = scratch.rates.as_ref() {
                    m.stop_threads();
                }
                done.store(true, Ordering::Release);
                (summary, allocs, frees)
            })
            .expect("spawn RT thread");
        let (summary, allocs, frees) = rt.join().expect("RT thread panicked");
        let (mut slow_allocs, mut slow_frees, mut slow_calls) = (0, 0, 0);
        for t in slow {
            let (a, f, n) = t.join().expect("slow thread panicked");
            (slow_allocs, slow_frees, slow_calls) =
                (slow_allocs + a, slow_frees + f, slow_calls + n);
        }
        let (received, with_details, with_events, events) =
            consumer.join().expect("consumer panicked");
        Counted {
            summary,
            allocs,
            frees,
            received,
            with_details,
            with_events,
            events,
            slow_allocs,
            slow_frees,
            slow_calls,
        }
    })
}

fn loop_config(period_ns: u64, backpressure: Backpressure, details_horizon: usize) -> LoopConfig {
    LoopConfig {
        period_ns,
        steps: Some(STEPS),
        backpressure,
        details_horizon,
        ..LoopConfig::default()
    }
}

fn assert_no_allocation(what: &str, r: &Counted) {
    eprintln!("{what}: {r:?}");
    assert_eq!(
        r.summary.stop,
        StopReason::Steps,
        "{what}: the run did not complete"
    );
    assert_eq!(r.summary.cycles, STEPS, "{what}: cycles");
    assert_eq!(
        r.allocs, 0,
        "{what}: {} heap allocations on the RT thread during {} cycles",
        r.allocs, r.summary.cycles
    );
    assert_eq!(
        r.frees, 0,
        "{what}: {} frees on the RT thread during {} cycles",
        r.frees, r.summary.cycles
    );
    assert_eq!(
        r.received + r.summary.dropped,
        STEPS,
        "{what}: every cycle is either received or counted as dropped"
    );
}

// ---------------------------------------------------------------------------------------
// The tests.
// ---------------------------------------------------------------------------------------

/// The positive control: with the flag set the counter sees Rust and C allocations, also
/// one made inside glibc; with it clear, or on another thread, it sees nothing.
#[test]
fn the_counter_sees_rust_c_and_library_allocations() {
    let (_, a, f) = counted(|| drop(std::hint::black_box(Box::new(1u64))));
    assert!(a >= 1 && f >= 1, "Box::new: {a} allocations, {f} frees");

    let (_, a, f) = counted(|| {
        let mut v: Vec<u8> = Vec::with_capacity(1);
        for i in 0..4096 {
            v.push(std::hint::black_box(i as u8)); // grows: realloc
        }
        let z = vec![0u64; 1000]; // alloc_zeroed: calloc
        let layout = std::alloc::Layout::from_size_align(64, 4096).expect("layout");
        // SAFETY: a non-zero-size layout; freed right away with the same layout.
        unsafe {
            let p = std::alloc::alloc(layout); // over-aligned: posix_memalign
            assert!(!p.is_null());
            std::alloc::dealloc(p, layout);
        }
        std::hint::black_box((&v, &z));
    });
    assert!(
        a >= 4,
        "Vec growth, vec!, over-aligned alloc: {a} allocations"
    );
    assert!(f >= 3, "their frees: {f}");

    let (_, a, f) = counted(|| {
        // SAFETY: plain C calls with valid arguments; every pointer is freed once.
        unsafe {
            let p = libc::malloc(100);
            let q = libc::calloc(10, 10);
            let r = libc::realloc(p, 1000);
            let mut m = std::ptr::null_mut();
            assert_eq!(libc::posix_memalign(&mut m, 64, 100), 0);
            let s = libc::strdup(c"allocated inside glibc".as_ptr());
            for x in [q, r, m, s.cast()] {
                assert!(!x.is_null());
                libc::free(x);
            }
        }
    });
    assert!(
        a >= 5,
        "malloc, calloc, realloc, posix_memalign, strdup: {a} allocations"
    );
    assert!(f >= 4, "four frees: {f}");

    thread::spawn(|| ()).join().expect("join"); // warm-up: one-time lazy state of spawning
    let (_, a, _) = counted(|| {
        thread::spawn(|| drop(std::hint::black_box(vec![1u8; 1000])))
            .join()
            .expect("join")
    });
    // Spawning allocates on this thread; the vector is allocated on the other thread, which
    // must not be counted here.
    let (_, b, _) = counted(|| thread::spawn(|| ()).join().expect("join"));
    assert_eq!(a, b, "another thread's allocation was counted on this one");

    let (a0, f0) = counts();
    drop(std::hint::black_box(Box::new(2u64)));
    assert_eq!(counts(), (a0, f0), "counted with the flag clear");
}

/// The FMU adapter as the plant: co-simulation (`di2.fmu`), model exchange integrated by the
/// adapter (`di2.fmu` with `interface = "model-exchange"`) and a plant with a state event
/// (`bounce2.fmu`: event location and event iteration on the RT thread). 10,000 cycles each
/// at 100 µs; nothing on the RT thread allocates.
#[test]
fn rt_thread_allocates_nothing_with_an_fmu_plant() {
    let adapter = common::artifact("libembocon_fmu.so");
    let fmus = Path::new(env!("EMB_TEST_FMUS"));
    let dir = TempDir::new("noalloc-fmu");
    let me = write_file(
        dir.path(),
        "me.toml",
        &format!(
            "fmu = '{}'\ninterface = \"model-exchange\"\n",
            fmus.join("di2.fmu").display()
        ),
    );
    for sim in [fmus.join("di2.fmu"), me, fmus.join("bounce2.fmu")] {
        // Read by the adapter's createSimApp in `run_counted`; no other test of this file
        // reads it.
        std::env::set_var("EMBOCON_FMU_SIM", &sim);
        let r = run_counted(
            &di_paths(&adapter),
            loop_config(100_000, Backpressure::Drop, 0),
            true,
        );
        assert_no_allocation(&format!("FMU plant {}", sim.display()), &r);
    }
}

/// `libembocon_model_sim.so` as the plant: the DI model library integrated by the
/// preallocated Dormand–Prince on the RT thread. Nothing allocates.
#[test]
fn rt_thread_allocates_nothing_with_a_model_library_as_the_plant() {
    let dir = TempDir::new("noalloc-msim");
    let settings = write_file(
        dir.path(),
        "plant.toml",
        &format!(
            "model = '{}'\nstep_s = 0.01\noutputs = [\"pos\", \"vel\"]\n[parameters]\nmass = 1.0\n",
            plugin("libdi_model.so").display()
        ),
    );
    // Read by the plant's createSimApp in `run_counted`; no other test of this file reads it.
    std::env::set_var("EMBOCON_MODEL_SIM", &settings);
    let r = run_counted(
        &di_paths(&common::artifact("libembocon_model_sim.so")),
        loop_config(100_000, Backpressure::Drop, 0),
        true,
    );
    assert_no_allocation("libembocon_model_sim.so", &r);
}

/// 10,000 cycles with the plant over UDP: `rt-runner plant serve` with the double
/// integrator's simulation in another process, on 127.0.0.1. The send, the bounded wait and
/// every receive happen on the counted RT thread.
#[test]
fn rt_thread_allocates_nothing_with_a_plant_over_udp() {
    use std::io::BufRead;
    let mut child = std::process::Command::new(common::rt_runner())
        .args(["plant", "serve"])
        .arg(plugin("libdi_sim.so"))
        .args(["--listen", "127.0.0.1:0"])
        .stdin(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start rt-runner plant serve");
    let mut err = std::io::BufReader::new(child.stderr.take().expect("stderr"));
    let mut line = String::new();
    err.read_line(&mut line).expect("the plant's first line");
    let addr = line
        .split_whitespace()
        .find(|w| w.starts_with("127.0.0.1:"))
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    let r = run_counted(
        &di_paths(Path::new(&format!("udp://{addr}"))),
        loop_config(0, Backpressure::Wait, 0),
        true,
    );
    let _ = child.kill();
    let _ = child.wait();
    assert_no_allocation("a plant over UDP, free-run", &r);
}

/// 10,000 cycles at 100 µs (ring backpressure Drop, the periodic mode), step details off.
#[test]
fn rt_thread_allocates_nothing_periodic() {
    let sim = plugin("libdi_sim.so");
    let r = run_counted(
        &di_paths(&sim),
        loop_config(100_000, Backpressure::Drop, 0),
        true,
    );
    assert_no_allocation("periodic 100 us, details off", &r);
    assert_eq!(r.with_details, 0);
}

/// 10,000 cycles at 100 µs as a run with a control socket has them: a host sends a new
/// optimizer gain every few milliseconds (the RT thread applies each between cycles, into
/// the full vector, after the scenario events), the logger's side feeds the live tap with
/// one subscriber reading its frames and writes the host changes' `events.csv` rows. The RT
/// thread allocates nothing, and the changes and frames did flow.
#[test]
fn rt_thread_allocates_nothing_with_a_live_client_and_host_changes() {
    use rt_core::host_changes::{HostChanges, HostQueue, SlotState};
    use rt_runner::logs::events_csv::{HostRow, HostRows};
    use rt_runner::logs::live::{self, Subscription};
    use std::sync::{Arc, Mutex};

    let paths = di_paths(&plugin("libdi_sim.so"));
    let cfg = loop_config(100_000, Backpressure::Drop, 0);
    let r = thread::Builder::new()
        .stack_size(32 << 20)
        .spawn(move || {
            let libs = Libraries::load(&paths).expect("load the plugins");
            let mut sup = Supervisor::new(libs).expect("set up the supervisor");
            sup.initialize(InitialMeasurement::SimStep)
                .expect("initialise the supervisor");
            let c = sup.counts;
            let layout = SlotLayout {
                nx: c.states,
                ny: c.outputs,
                nu: c.inputs,
                np: c.parameters,
                details_horizon: 0,
            };
            let mut ring = Ring::new(layout, RING_CAPACITY - 1);
            let mut scratch = CycleScratch::new(&sup, 0);
            scratch.events = Events::new(di_events(&sup));
            let queue = HostQueue::new(4, 2);
            scratch.host = Some(HostChanges::new(
                queue.clone(),
                &[(Setter::OptimizerParameters, &[2.0, 3.0], &[])],
            ));
            let rows: Arc<[Mutex<Vec<HostRow>>]> = (0..queue.slots())
                .map(|_| {
                    Mutex::new(vec![HostRow {
                        target: "optimizer.parameters",
                        names: vec!["kp".into()],
                        values: vec![2.0],
                    }])
                })
                .collect();
            let mut host_rows = HostRows::new(queue.clone(), rows, None);
            let (mut tap, handle) = live::tap(None);
            let (frames_tx, frames_rx) = std::sync::mpsc::sync_channel(8);
            handle
                .subscribe
                .send(Subscription {
                    columns: vec![("x.0".into(), 0), ("u.0".into(), c.states + c.outputs)],
                    max_fps: 30,
                    frames: frames_tx,
                })
                .unwrap();
            let mut parts = sup.parts();
            let status = Status::default();
            let done = AtomicBool::new(false);
            let (mut rt_end, mut log_end) = ring.split();
            thread::scope(|s| {
                let client = s.spawn(move || frames_rx.iter().count());
                let producer = s.spawn(|| {
                    let mut applied = 0u64;
                    while !done.load(Ordering::Acquire) {
                        let id = queue
                            .push(&[(Setter::OptimizerParameters, 0, 2.0 + applied as f64 * 1e-3)])
                            .expect("a free slot");
                        loop {
                            match queue.state(id) {
                                SlotState::Logged => break,
                                SlotState::Failed => panic!("the setter failed"),
                                _ if done.load(Ordering::Acquire) => return applied,
                                _ => thread::sleep(Duration::from_micros(100)),
                            }
                        }
                        queue.release(id);
                        applied += 1;
                        thread::sleep(Duration::from_millis(5));
                    }
                    applied
                });
                let (done_r, status_r, log_end) = (&done, &status, &mut log_end);
                let logger = s.spawn(move || {
                    let (done, status) = (done_r, status_r);
                    let mut received = 0u64;
                    let mut buf = Vec::new();
                    loop {
                        let finished = done.load(Ordering::Acquire);
                        let mut n = 0;
                        while let Some(e) = log_end.receive() {
                            tap.add(&e.record, &layout.split(&e.data));
                            host_rows.append(&mut buf, Some(e.record.step));
                            log_end.recycle(e.data);
                            received += 1;
                            n += 1;
                        }
                        tap.poll(status);
                        if finished && log_end.pending() == 0 {
                            host_rows.append(&mut buf, None);
                            tap.flush(status);
                            // Without the tap, the client's frames end.
                            drop(tap);
                            break (received, buf);
                        }
                        if n == 0 {
                            thread::sleep(Duration::from_micros(200));
                        }
                    }
                });
                let rt = thread::Builder::new()
                    .stack_size(8 << 20)
                    .spawn_scoped(s, || {
                        let r = counted(|| {
                            cycle::run_parts(&mut parts, &mut scratch, &cfg, &mut rt_end, &status)
                        });
                        done.store(true, Ordering::Release);
                        r
                    })
                    .expect("spawn RT thread");
                let (summary, allocs, frees) = rt.join().expect("RT thread panicked");
                let applied = producer.join().expect("producer panicked");
                let (received, rows) = logger.join().expect("logger panicked");
                let frames = client.join().expect("client panicked");
                (summary, allocs, frees, applied, received, rows, frames)
            })
        })
        .expect("spawn")
        .join()
        .expect("setup thread panicked");
    let (summary, allocs, frees, applied, received, rows, frames) = r;
    eprintln!("host changes applied {applied}, frames {frames}, records {received}");
    assert_eq!(summary.stop, StopReason::Steps, "{summary:?}");
    assert_eq!(summary.cycles, STEPS);
    assert_eq!(
        (allocs, frees),
        (0, 0),
        "allocations and frees on the RT thread"
    );
    assert_eq!(received + summary.dropped, STEPS);
    assert!(applied >= 10, "only {applied} host changes were applied");
    let host_lines = String::from_utf8(rows).unwrap().lines().count() as u64;
    assert!(
        host_lines >= applied,
        "{host_lines} rows for {applied} changes"
    );
    assert!(
        frames >= 5,
        "the live client got {frames} frames in a 1 s run"
    );
}

/// The four setters the double integrator's scenario events call: new gains at steps 100
/// and 5000, new model parameters for both models at step 2000 (two events in one cycle),
/// observer parameters (none: a zero-length vector) at step 7000, and an event at step 0.
fn di_events(sup: &Supervisor) -> Vec<Event> {
    let np = sup.counts.parameters;
    let no = sup.observer_parameters;
    assert_eq!(
        sup.optimizer_parameters, 2,
        "the DI optimizer has kp and kd"
    );
    vec![
        Event::new(5000, Setter::OptimizerParameters, &[2.0, 3.0], &[]),
        Event::new(100, Setter::OptimizerParameters, &[3.0, 2.5], &[]),
        Event::new(2000, Setter::OptimizerModel, &vec![1.0; np], &vec![0; np]),
        Event::new(2000, Setter::ObserverModel, &vec![1.0; np], &vec![1; np]),
        Event::new(7000, Setter::ObserverParameters, &vec![0.0; no], &[]),
        Event::new(0, Setter::OptimizerParameters, &[2.0, 3.0], &[]),
    ]
}

/// 10,000 cycles at 100 µs with scenario events applied between cycles by all four setters:
/// nothing allocates, every event is applied once and flagged in its cycle's record.
/// Multi-rate: the optimizer every 10 base periods, the observer every 2, with the scenario
/// events (those aimed at a slower plugin applied on its rate); and both every 5 base periods,
/// on the one thread of that rate. Nothing allocates on the base thread or on a slower rate's
/// thread, in either mode, periodic or free-running; the counts are 0 after 10,000 cycles, so
/// flat in the run length.
#[test]
fn rt_threads_allocate_nothing_with_slower_rates() {
    let sim = plugin("libdi_sim.so");
    for ((optimizer, observer), mode, period_ns, backpressure) in [
        ((10, 2), RateMode::Preemptive, 200_000, Backpressure::Drop),
        ((10, 2), RateMode::Preemptive, 0, Backpressure::Wait),
        ((10, 2), RateMode::Inline, 0, Backpressure::Wait),
        ((5, 5), RateMode::Preemptive, 0, Backpressure::Wait),
    ] {
        let rates = Rates {
            optimizer,
            observer,
            mode,
        };
        let r = run_counted_rates(
            &di_paths(&sim),
            loop_config(period_ns, backpressure, 0),
            rates,
            di_events,
        );
        let what = format!(
            "{} rates {optimizer}/{observer}, period {period_ns} ns",
            mode.name()
        );
        assert_no_allocation(&what, &r);
        if mode == RateMode::Preemptive {
            // Every slow tick launched a call on the slow threads, less what a stall
            // skipped: the counted loops did run.
            let launched = STEPS / u64::from(optimizer) + STEPS / u64::from(observer);
            assert!(
                r.slow_calls >= launched / 2,
                "{what}: {} slow calls of {launched}",
                r.slow_calls
            );
            assert_eq!(
                (r.slow_allocs, r.slow_frees),
                (0, 0),
                "{what}: allocations and frees on the slower rates' threads"
            );
        }
    }
}

#[test]
fn rt_thread_allocates_nothing_with_scenario_events() {
    let sim = plugin("libdi_sim.so");
    for (period, backpressure) in [(100_000, Backpressure::Drop), (0, Backpressure::Wait)] {
        let r = run_counted_with(
            &di_paths(&sim),
            loop_config(period, backpressure, 0),
            true,
            di_events,
        );
        assert_no_allocation(&format!("events, period {period} ns"), &r);
        if r.summary.dropped == 0 {
            assert_eq!((r.with_events, r.events), (5, 6), "{r:?}");
        }
    }
}

/// 10,000 cycles at 100 µs with step details on: `getOptStepDetails` is called every cycle.
#[test]
fn rt_thread_allocates_nothing_periodic_with_details() {
    let sim = plugin("libdi_sim.so");
    let r = run_counted(
        &di_paths(&sim),
        loop_config(100_000, Backpressure::Drop, 1),
        true,
    );
    assert_no_allocation("periodic 100 us, details on", &r);
    assert_eq!(
        r.with_details, r.received,
        "every received record carries the step details"
    );
}

/// 10,000 free-running cycles with backpressure Wait (GEMS's `-r` mode, the RT thread
/// yields while the consumer catches up), details off and on; nothing may be dropped.
#[test]
fn rt_thread_allocates_nothing_free_run_wait() {
    let sim = plugin("libdi_sim.so");
    for details in [0, 1] {
        let r = run_counted(
            &di_paths(&sim),
            loop_config(0, Backpressure::Wait, details),
            true,
        );
        assert_no_allocation(&format!("free-run wait, details {details}"), &r);
        assert_eq!(r.summary.dropped, 0, "free-run Wait must not drop");
        assert_eq!(r.received, STEPS);
        assert_eq!(r.with_details, if details > 0 { STEPS } else { 0 });
    }
}

/// The drop path: a consumer that does not drain during the loop leaves no free slot after
/// `RING_CAPACITY - 1` cycles; the rest are counted as dropped, still without allocating.
#[test]
fn rt_thread_allocates_nothing_when_the_ring_is_full() {
    let sim = plugin("libdi_sim.so");
    let r = run_counted(
        &di_paths(&sim),
        loop_config(0, Backpressure::Drop, 1),
        false,
    );
    assert_no_allocation("free-run drop, ring full", &r);
    assert!(
        r.summary.dropped >= STEPS - (RING_CAPACITY as u64 - 1),
        "dropped {} of {STEPS} with {} slots",
        r.summary.dropped,
        RING_CAPACITY - 1
    );
}

/// A simulation plugin that allocates and frees in every `makeSimStep`, compiled now into a
/// temporary folder: run through the same cycle, every one of its allocations is counted, so
/// an allocating plugin cannot slip through the tests above.
#[test]
fn an_allocating_plugin_is_caught() {
    let dir = TempDir::new("allocating-sim");
    let sim = build_allocating_sim(dir.path());
    let steps = 1000;
    let cfg = LoopConfig {
        steps: Some(steps),
        ..loop_config(0, Backpressure::Wait, 0)
    };
    let r = run_counted(&di_paths(&sim), cfg, true);
    eprintln!("allocating simulation: {r:?}");
    assert_eq!(r.summary.cycles, steps);
    assert!(
        r.allocs >= steps && r.frees >= steps,
        "the plugin allocates and frees once per makeSimStep, yet the counter saw {} allocations and {} frees in {steps} cycles",
        r.allocs,
        r.frees
    );
}

/// The SimulationApplication interface of the double integrator (8 functions), with one
/// `malloc`/`free` pair per step. `-O0 -fno-builtin` keep the compiler from eliding the pair.
const ALLOCATING_SIM_C: &str = r#"
#include <stdlib.h>
typedef unsigned int emb_size_type;
struct plant { double pos, vel, mass; };
static void *volatile keep;
void *createSimApp(void) {
    struct plant *s = malloc(sizeof *s);
    if (s) { s->pos = 1.0; s->vel = 0.0; s->mass = 1.0; }
    return s;
}
void freeSimApp(void *h) { free(h); }
void initSimApp(void *h) {
    struct plant *s = h;
    if (s) { s->pos = 1.0; s->vel = 0.0; s->mass = 1.0; }
}
int makeSimStep(void *h, const double *ucur, double *meascur, double *pcur) {
    struct plant *s = h;
    double *scratch, a, dt = 0.01;
    if (!s || !ucur || !meascur) return 2;
    scratch = malloc(64 * sizeof(double)); /* the deliberate fault */
    if (!scratch) return 5;
    keep = scratch;
    scratch[0] = ucur[0] / s->mass;
    a = scratch[0];
    free(scratch);
    s->pos += s->vel * dt + 0.5 * a * dt * dt;
    s->vel += a * dt;
    meascur[0] = s->pos;
    meascur[1] = s->vel;
    if (pcur) pcur[0] = s->mass;
    return 0;
}
emb_size_type getSimParameterCount(void *h) { (void)h; return 1; }
emb_size_type getSimStateCount(void *h) { (void)h; return 2; }
int getTrueStates(void *h, double *x) {
    struct plant *s = h;
    if (!s || !x) return 2;
    x[0] = s->pos; x[1] = s->vel;
    return 0;
}
int getTrueParameters(void *h, double *p) {
    struct plant *s = h;
    if (!s || !p) return 2;
    p[0] = s->mass;
    return 0;
}
"#;

fn build_allocating_sim(dir: &Path) -> PathBuf {
    let src = write_file(dir, "allocating_sim.c", ALLOCATING_SIM_C);
    let lib = dir.join("liballocating_sim.so");
    let cc = std::env::var_os("CC").unwrap_or_else(|| "cc".into());
    output_ok(
        Command::new(&cc)
            .args(["-shared", "-fPIC", "-O0", "-fno-builtin", "-std=c99"])
            .arg(&src)
            .arg("-o")
            .arg(&lib),
        "compiling the allocating simulation",
    );
    lib
}
