//! Guard zones: every vector the executive hands to a plugin is followed by [`GUARD_LEN`]
//! canary elements, allocated with it at setup. After each call the executive checks the
//! canaries of every vector of the call, so that a plugin that writes past the end of a
//! vector is caught at that call, instead of corrupting the neighbouring vector unseen.
//!
//! A zero-length vector is a valid, non-NULL pointer to its guard zone (as GEMS's
//! `new double[0]` was), never Rust's dangling pointer for empty slices: a plugin that tests
//! for NULL before writing keeps working, and a write there is caught like any other.

use std::ffi::c_int;
use std::fmt;
use std::ops::{Deref, DerefMut};

/// Canary elements behind every vector (64 bytes of doubles: one cache line).
pub const GUARD_LEN: usize = 8;

/// An element type that can stand guard: a canary value no computation produces.
pub trait Canary: Copy {
    /// The canary value.
    const CANARY: Self;
    /// The bits in which `self` differs from the canary: 0 when it is still the canary.
    fn diff(self) -> u64;
    /// Whether `self` is still the canary, bit for bit.
    #[inline]
    fn is_canary(self) -> bool {
        self.diff() == 0
    }
}

/// The `f64` canary: a signalling NaN with a payload no arithmetic produces.
const F64_CANARY_BITS: u64 = 0x7FF4_C0DE_DEAD_BEEF;

impl Canary for f64 {
    const CANARY: f64 = f64::from_bits(F64_CANARY_BITS);
    #[inline]
    fn diff(self) -> u64 {
        self.to_bits() ^ F64_CANARY_BITS
    }
}

impl Canary for c_int {
    const CANARY: c_int = 0x5AC0_DE5A;
    #[inline]
    fn diff(self) -> u64 {
        u64::from((self ^ Self::CANARY) as u32)
    }
}

/// A vector of `len` values followed by its guard zone of [`GUARD_LEN`] canaries.
///
/// It dereferences to the values only; the FFI layer hands the plugin a pointer to the whole
/// allocation ([`Guarded::as_ptr`]), which is never NULL and never dangling.
#[derive(Debug, Clone, PartialEq)]
pub struct Guarded<T: Canary = f64> {
    buf: Box<[T]>,
    len: usize,
}

impl<T: Canary + Default> Guarded<T> {
    /// `len` default values (0.0, 0) and the guard zone.
    pub fn zeros(len: usize) -> Self {
        Self::filled(len, T::default())
    }
}

impl<T: Canary> Guarded<T> {
    /// `len` copies of `value` and the guard zone.
    pub fn filled(len: usize, value: T) -> Self {
        let mut buf = vec![value; len + GUARD_LEN].into_boxed_slice();
        buf[len..].fill(T::CANARY);
        Guarded { buf, len }
    }

    /// A copy of `values` with a guard zone behind it.
    pub fn from_slice(values: &[T]) -> Self {
        let mut g = Self::filled(values.len(), T::CANARY);
        g.buf[..values.len()].copy_from_slice(values);
        g
    }

    /// The start of the allocation, for the plugin: the values, then the guard zone.
    ///
    /// # Real-time
    /// Pointer arithmetic only.
    #[inline]
    pub fn as_ptr(&self) -> *const T {
        self.buf.as_ptr()
    }

    /// The start of the allocation, writable, for the plugin.
    ///
    /// # Real-time
    /// Pointer arithmetic only.
    #[inline]
    pub fn as_mut_ptr(&mut self) -> *mut T {
        self.buf.as_mut_ptr()
    }

    /// How far past the end a plugin wrote: 0 when every canary is intact, else 1 + the
    /// index of the last changed canary (so [`GUARD_LEN`] means "the whole zone, perhaps
    /// more").
    ///
    /// # Real-time
    /// A scan of [`GUARD_LEN`] elements; no allocation, lock or I/O.
    #[inline]
    pub fn overrun(&self) -> usize {
        // A fixed-size zone: the fast path unrolls into branch-free XORs and ORs.
        let Ok(zone) = <&[T; GUARD_LEN]>::try_from(&self.buf[self.len..]) else {
            return 0; // unreachable: every constructor allocates len + GUARD_LEN
        };
        if zone.iter().fold(0, |any, v| any | v.diff()) == 0 {
            return 0;
        }
        zone.iter()
            .rposition(|v| !v.is_canary())
            .map_or(0, |i| i + 1)
    }

    /// Restores the canaries, for a caller that goes on after reporting an overrun.
    pub fn rearm(&mut self) {
        self.buf[self.len..].fill(T::CANARY);
    }

    /// The guard zone itself, for tests that play a plugin writing past the end.
    #[cfg(test)]
    fn zone_mut(&mut self) -> &mut [T] {
        &mut self.buf[self.len..]
    }
}

impl<T: Canary> Deref for Guarded<T> {
    type Target = [T];
    #[inline]
    fn deref(&self) -> &[T] {
        &self.buf[..self.len]
    }
}

impl<T: Canary> DerefMut for Guarded<T> {
    #[inline]
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.buf[..self.len]
    }
}

/// A vector argument of a C function, as the interface names it: the parameter (`ucur`)
/// and the count that sizes it (`nu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Arg {
    /// The C parameter name.
    pub name: &'static str,
    /// The count that sizes it.
    pub count: &'static str,
}

impl Arg {
    /// An argument named `name`, sized by `count`.
    pub const fn new(name: &'static str, count: &'static str) -> Self {
        Arg { name, count }
    }
}

/// What a plugin did to a vector it was handed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Violation {
    /// It wrote past the end: `reach` canaries changed (see [`Guarded::overrun`]).
    PastEnd {
        /// The vector.
        arg: Arg,
        /// Its length.
        len: usize,
        /// 1 + the last changed canary.
        reach: usize,
    },
    /// It wrote to a vector the interface declares `const`.
    ConstWritten {
        /// The vector.
        arg: Arg,
        /// Its length.
        len: usize,
        /// The first element that changed.
        index: usize,
    },
}

impl Violation {
    /// The vector, its count and its length: `ucur (nu = 1)`, `a zero-length meascur (ny = 0)`.
    pub fn target(&self) -> Target {
        match *self {
            Violation::PastEnd { arg, len, .. } | Violation::ConstWritten { arg, len, .. } => {
                Target { arg, len }
            }
        }
    }

    /// What changed: `2 values`, `8 or more values` (past the end), `element 0` (a const
    /// input).
    pub fn extent(&self) -> Extent {
        match *self {
            Violation::PastEnd { reach, .. } => Extent::Past(reach),
            Violation::ConstWritten { index, .. } => Extent::Element(index),
        }
    }
}

/// [`Violation::target`]'s text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Target {
    arg: Arg,
    len: usize,
}

impl fmt::Display for Target {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let zero = if self.len == 0 { "a zero-length " } else { "" };
        write!(
            f,
            "{zero}{} ({} = {})",
            self.arg.name, self.arg.count, self.len
        )
    }
}

/// [`Violation::extent`]'s text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extent {
    /// Values past the end.
    Past(usize),
    /// The first changed element of a const input.
    Element(usize),
}

impl fmt::Display for Extent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Extent::Past(1) => f.write_str("1 value"),
            Extent::Past(n) if n >= GUARD_LEN => write!(f, "{n} or more values"),
            Extent::Past(n) => write!(f, "{n} values"),
            Extent::Element(i) => write!(f, "element {i}"),
        }
    }
}

/// The sentence without the function and the step: `wrote 2 values past the end of a
/// zero-length meascur (ny = 0)`, `wrote to its const input ycur (ny = 2), element 0`.
impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Violation::PastEnd { .. } => write!(
                f,
                "wrote {} past the end of {}",
                self.extent(),
                self.target()
            ),
            Violation::ConstWritten { .. } => write!(
                f,
                "wrote to its const input {}, {}",
                self.target(),
                self.extent()
            ),
        }
    }
}

/// Checks the guard zone of `v`, the argument `arg`.
///
/// # Real-time
/// A scan of [`GUARD_LEN`] elements; no allocation, lock or I/O.
#[inline]
pub fn check<T: Canary>(arg: Arg, v: &Guarded<T>) -> Result<(), Violation> {
    match v.overrun() {
        0 => Ok(()),
        reach => Err(Violation::PastEnd {
            arg,
            len: v.len(),
            reach,
        }),
    }
}

/// Copies of a call's const inputs, taken before the call and compared after it.
#[derive(Debug, Clone)]
pub struct InputShadow {
    buf: Vec<f64>,
    used: usize,
}

impl InputShadow {
    /// Room for `capacity` values in all (the longest sum of one call's inputs).
    pub fn new(capacity: usize) -> Self {
        InputShadow {
            buf: vec![0.0; capacity],
            used: 0,
        }
    }

    /// Copies `inputs`, in order, replacing what was saved before.
    ///
    /// # Real-time
    /// Slice copies into the preallocated buffer; inputs beyond its capacity are not saved
    /// (and then not compared). No allocation, lock or I/O.
    #[inline]
    pub fn save(&mut self, inputs: &[&[f64]]) {
        let mut at = 0;
        for v in inputs {
            let end = at + v.len();
            if end > self.buf.len() {
                break;
            }
            self.buf[at..end].copy_from_slice(v);
            at = end;
        }
        self.used = at;
    }

    /// The first input (with its [`Arg`] from `args`) that differs, bit for bit, from what
    /// [`InputShadow::save`] saved of the same `inputs`.
    ///
    /// # Real-time
    /// A comparison of the saved values; no allocation, lock or I/O.
    #[inline]
    pub fn compare(&self, args: &[Arg], inputs: &[&[f64]]) -> Result<(), Violation> {
        let mut at = 0;
        for (arg, v) in args.iter().zip(inputs) {
            let end = at + v.len();
            if end > self.used {
                break;
            }
            let saved = &self.buf[at..end];
            if let Some(index) = v
                .iter()
                .zip(saved)
                .position(|(a, b)| a.to_bits() != b.to_bits())
            {
                return Err(Violation::ConstWritten {
                    arg: *arg,
                    len: v.len(),
                    index,
                });
            }
            at = end;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zero_length_vector_is_a_real_pointer_to_its_guard_zone() {
        let mut g = Guarded::<f64>::zeros(0);
        assert!(g.is_empty());
        assert!(!g.as_ptr().is_null());
        assert_eq!(g.overrun(), 0);
        // What a plugin does with meascur when it assumes two outputs.
        g.zone_mut()[..2].copy_from_slice(&[1.0, 2.0]);
        let v = check(Arg::new("meascur", "ny"), &g).unwrap_err();
        assert_eq!(
            v.to_string(),
            "wrote 2 values past the end of a zero-length meascur (ny = 0)"
        );
        g.rearm();
        assert_eq!(g.overrun(), 0);
    }

    #[test]
    fn overrun_reports_the_reach_and_values_stay_apart() {
        let mut g = Guarded::from_slice(&[1.0, 2.0]);
        assert_eq!(&*g, &[1.0, 2.0]);
        g[1] = f64::NAN;
        assert_eq!(g.overrun(), 0, "a NaN in the values is no overrun");
        g.zone_mut()[GUARD_LEN - 1] = 0.0;
        assert_eq!(g.overrun(), GUARD_LEN);
        let v = check(Arg::new("ucur", "nu"), &g).unwrap_err();
        assert_eq!(
            v.to_string(),
            "wrote 8 or more values past the end of ucur (nu = 2)"
        );
        let ints = Guarded::<c_int>::filled(3, -1);
        assert_eq!(ints.overrun(), 0);
    }

    #[test]
    fn the_shadow_sees_a_written_const_input() {
        let u = [1.0, 2.0];
        let mut y = [3.0, f64::NAN];
        let mut s = InputShadow::new(4);
        let args = [Arg::new("ucur", "nu"), Arg::new("ycur", "ny")];
        s.save(&[&u, &y]);
        assert_eq!(
            s.compare(&args, &[&u, &y]),
            Ok(()),
            "NaN equals itself bitwise"
        );
        y[1] = 0.0;
        let v = s.compare(&args, &[&u, &y]).unwrap_err();
        assert_eq!(
            v.to_string(),
            "wrote to its const input ycur (ny = 2), element 1"
        );
    }
}
