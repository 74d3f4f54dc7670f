//! Integration tests count every heap allocation, Rust's and C's, by
//! wrapping the C allocator's entry points at link time (`tests/crane/malloc_count.rs`
//! defines the `__wrap_*` functions).
fn main() {
    for f in [
        "malloc",
        "calloc",
        "realloc",
        "posix_memalign",
        "aligned_alloc",
        "memalign",
    ] {
        println!("cargo:rustc-link-arg-tests=-Wl,--wrap={f}");
    }
    println!("cargo:rerun-if-changed=build.rs");
}
