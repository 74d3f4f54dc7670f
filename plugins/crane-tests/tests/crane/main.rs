//! Tests of the crane plugins as a set: closed loop, estimation, allocation and the
//! C ABI. One test binary, because it wraps the C allocator at link time (see
//! `build.rs`).
mod abi;
mod allocation;
mod closed_loop;
mod estimation;
mod malloc_count;
mod qp_reference;
