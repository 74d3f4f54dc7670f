//! [`Envelope`]: min and max of a series per bucket of consecutive steps.

/// Buckets an [`Envelope`] keeps at most: up to this many steps are plotted exactly.
pub const ENVELOPE_BUCKETS: usize = 4096;

/// Min and max of a series per bucket of consecutive steps. The bucket width starts at one
/// step and doubles (neighbouring buckets merge) whenever more than `cap` buckets would be
/// needed, so memory and plot size stay bounded and the extremes are never lost.
/// Non-finite values are left out (a gap in the line).
///
/// ```
/// use rt_runner::report::plots::Envelope;
/// let mut e = Envelope::new(4);
/// for step in 0..10 {
///     e.push(step, step as f64);
/// }
/// assert_eq!(e.width(), 4); // 10 steps in at most 4 buckets
/// assert_eq!(e.y_range(), Some((0.0, 9.0)));
/// ```
#[derive(Debug, Clone)]
pub struct Envelope {
    width: u64,
    cap: usize,
    pub(super) buckets: Vec<Bucket>,
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Bucket {
    key: u64,
    min: f64,
    max: f64,
}

impl Envelope {
    /// An empty envelope of at most `cap` buckets (at least 2).
    pub fn new(cap: usize) -> Self {
        Envelope {
            width: 1,
            cap: cap.max(2),
            buckets: Vec::new(),
        }
    }

    /// Adds the value of `step`; steps come in increasing order.
    pub fn push(&mut self, step: u64, v: f64) {
        if !v.is_finite() {
            return;
        }
        let mut key = step / self.width;
        if let Some(last) = self.buckets.last_mut() {
            if key <= last.key {
                last.min = last.min.min(v);
                last.max = last.max.max(v);
                return;
            }
        }
        if self.buckets.len() == self.cap {
            self.merge();
            key = step / self.width;
            if let Some(last) = self.buckets.last_mut() {
                if key <= last.key {
                    last.min = last.min.min(v);
                    last.max = last.max.max(v);
                    return;
                }
            }
        }
        self.buckets.push(Bucket {
            key,
            min: v,
            max: v,
        });
    }

    fn merge(&mut self) {
        self.width *= 2;
        let mut out: Vec<Bucket> = Vec::with_capacity(self.cap);
        for b in &self.buckets {
            let key = b.key / 2;
            match out.last_mut() {
                Some(last) if last.key == key => {
                    last.min = last.min.min(b.min);
                    last.max = last.max.max(b.max);
                }
                _ => out.push(Bucket { key, ..*b }),
            }
        }
        self.buckets = out;
    }

    /// Steps per bucket (1 while the series is plotted exactly).
    pub fn width(&self) -> u64 {
        self.width
    }

    /// Whether no finite value was added.
    pub fn is_empty(&self) -> bool {
        self.buckets.is_empty()
    }

    /// The smallest and largest value.
    pub fn y_range(&self) -> Option<(f64, f64)> {
        let lo = self.buckets.iter().map(|b| b.min).reduce(f64::min)?;
        let hi = self.buckets.iter().map(|b| b.max).reduce(f64::max)?;
        Some((lo, hi))
    }

    /// The first and last step covered.
    pub fn x_range(&self) -> Option<(u64, u64)> {
        let first = self.buckets.first()?.key * self.width;
        let last = (self.buckets.last()?.key + 1) * self.width - 1;
        Some((first, last))
    }

    /// Polylines through each bucket's min and max (a zig-zag that draws the band the
    /// values filled), split where buckets are missing.
    pub fn segments(&self) -> Vec<Vec<(f64, f64)>> {
        let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
        let mut prev: Option<u64> = None;
        for b in &self.buckets {
            if prev.is_none_or(|p| b.key != p + 1) {
                out.push(Vec::new());
            }
            let seg = out.last_mut().expect("a segment was just pushed");
            let x = (b.key * self.width) as f64 + (self.width - 1) as f64 / 2.0;
            seg.push((x, b.min));
            if b.max > b.min {
                seg.push((x, b.max));
            }
            prev = Some(b.key);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn envelope_is_exact_up_to_its_cap_and_keeps_extremes_beyond() {
        let mut e = Envelope::new(8);
        for s in 0..8 {
            e.push(s, s as f64);
        }
        assert_eq!(e.width(), 1);
        assert_eq!(
            e.segments(),
            vec![(0..8).map(|s| (s as f64, s as f64)).collect::<Vec<_>>()]
        );
        let mut e = Envelope::new(8);
        for s in 0..1000u64 {
            e.push(s, if s == 777 { 1e6 } else { (s % 3) as f64 });
        }
        assert!(
            e.buckets.len() <= 8 && e.buckets.len() > 4,
            "{}",
            e.buckets.len()
        );
        assert_eq!(e.y_range(), Some((0.0, 1e6)));
        assert_eq!(e.x_range().map(|r| r.0), Some(0));
    }

    #[test]
    fn envelope_gaps_split_the_line() {
        let mut e = Envelope::new(16);
        for s in [0, 1, 2, 5, 6] {
            e.push(s, 1.0);
        }
        e.push(7, f64::NAN);
        e.push(8, 2.0);
        let segs = e.segments();
        assert_eq!(segs.len(), 3, "{segs:?}");
    }
}
