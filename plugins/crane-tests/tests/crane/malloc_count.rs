//! Counts calls of the C allocator's entry points on the current thread.
//!
//! `build.rs` links this test binary with `-Wl,--wrap=malloc` (and `calloc`,
//! `realloc`, `posix_memalign`, `aligned_alloc`, `memalign`): every reference to
//! those functions from the objects linked into the binary, Rust's standard library
//! and any C code included, calls the `__wrap_*` function below, which
//! counts and forwards to the real one (`__real_*`).
use std::cell::Cell;
use std::ffi::{c_int, c_void};

thread_local! {
    static CALLS: Cell<u64> = const { Cell::new(0) };
}

fn bump() {
    // A `const` thread-local without destructor: no allocation, no registration.
    let _ = CALLS.try_with(|c| c.set(c.get() + 1));
}

/// Allocator calls made on this thread so far.
pub fn calls() -> u64 {
    CALLS.with(Cell::get)
}

/// Allocator calls made on this thread while `f` ran.
pub fn calls_in<R>(f: impl FnOnce() -> R) -> (u64, R) {
    let before = calls();
    let r = f();
    (calls() - before, r)
}

extern "C" {
    fn __real_malloc(size: usize) -> *mut c_void;
    fn __real_calloc(n: usize, size: usize) -> *mut c_void;
    fn __real_realloc(p: *mut c_void, size: usize) -> *mut c_void;
    fn __real_posix_memalign(out: *mut *mut c_void, align: usize, size: usize) -> c_int;
    fn __real_aligned_alloc(align: usize, size: usize) -> *mut c_void;
    fn __real_memalign(align: usize, size: usize) -> *mut c_void;
}

/// # Safety
/// The C `malloc` contract.
#[no_mangle]
pub unsafe extern "C" fn __wrap_malloc(size: usize) -> *mut c_void {
    bump();
    // SAFETY: forwarded to the real allocator with the caller's arguments.
    unsafe { __real_malloc(size) }
}

/// # Safety
/// The C `calloc` contract.
#[no_mangle]
pub unsafe extern "C" fn __wrap_calloc(n: usize, size: usize) -> *mut c_void {
    bump();
    // SAFETY: forwarded to the real allocator with the caller's arguments.
    unsafe { __real_calloc(n, size) }
}

/// # Safety
/// The C `realloc` contract.
#[no_mangle]
pub unsafe extern "C" fn __wrap_realloc(p: *mut c_void, size: usize) -> *mut c_void {
    bump();
    // SAFETY: forwarded to the real allocator with the caller's arguments.
    unsafe { __real_realloc(p, size) }
}

/// # Safety
/// The C `posix_memalign` contract.
#[no_mangle]
pub unsafe extern "C" fn __wrap_posix_memalign(
    out: *mut *mut c_void,
    align: usize,
    size: usize,
) -> c_int {
    bump();
    // SAFETY: forwarded to the real allocator with the caller's arguments.
    unsafe { __real_posix_memalign(out, align, size) }
}

/// # Safety
/// The C `aligned_alloc` contract.
#[no_mangle]
pub unsafe extern "C" fn __wrap_aligned_alloc(align: usize, size: usize) -> *mut c_void {
    bump();
    // SAFETY: forwarded to the real allocator with the caller's arguments.
    unsafe { __real_aligned_alloc(align, size) }
}

/// # Safety
/// The C `memalign` contract.
#[no_mangle]
pub unsafe extern "C" fn __wrap_memalign(align: usize, size: usize) -> *mut c_void {
    bump();
    // SAFETY: forwarded to the real allocator with the caller's arguments.
    unsafe { __real_memalign(align, size) }
}

extern "C" {
    fn malloc(size: usize) -> *mut c_void;
    fn free(p: *mut c_void);
}

#[test]
fn the_counter_sees_rust_and_c_allocations() {
    let (n, v) = calls_in(|| Vec::<u64>::with_capacity(100));
    assert!(n >= 1, "a Vec allocation must be counted");
    drop(v);
    // a direct call of the C library's malloc, as C code in a plugin makes it
    // SAFETY: malloc and free of one block of 64 bytes.
    let (n, ()) = calls_in(|| unsafe { free(malloc(64)) });
    assert_eq!(n, 1, "a C malloc must be counted");
    // the MPC's setup allocates its QP
    let (n, ctx) = calls_in(|| {
        crane_mpc::MpcContext::new(
            crane_physics::CraneParams::default(),
            crane_mpc::MpcConfig::default(),
        )
    });
    assert!(n >= 5, "the MPC's setup must be counted, got {n}");
    drop(ctx);
}
