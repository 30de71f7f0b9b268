//! The storage of one particle column: a `Vec<f64>` whose first value is
//! placed at a chosen offset within its 4 KiB page.
//!
//! A large column (past glibc's `mmap` threshold: 128 KiB, 16 384 values, at
//! first, higher once large blocks have been freed) is its own `mmap`
//! allocation, and every such allocation starts at the same offset within
//! a page (16 bytes past a page boundary with glibc). A loop over several
//! columns at the same index then reads and writes addresses that agree
//! modulo 4096: the core's loads wait on stores to other columns that only
//! look the same (4K aliasing); with a power-of-two particle count (2²² at
//! 1024² × 4, the columns then 32 MiB + 4 KiB apart) it is far worse. The
//! volume phase (the seven-column deformation-gradient update) with every
//! column unplaced takes 12.6 ns per particle-step at 1024² × 4 against 5.5
//! at 1000² × 4 (best of two rounds of `cargo run --release --example
//! scaling -- --sizes 1000,1024 --ppc 4 --threads 1 --scenes kh --rounds
//! 2`, the code of 544024f), and 4.9 at 1024² × 4 with the columns placed
//! (best of three alternated passes of `--sizes 128,256,512,1024 --ppc 4,9
//! --threads 1,2 --scenes kh`, eaa9ba4), both on 2026-12-18
//! (docs/performance.md, "How the hot paths are built, and why").
//!
//! Each buffer therefore has a *class*, and starts at its class's offset:
//! class `c` at `(9 c mod 64) × 64` bytes past a page boundary. (So class
//! 0 sits 16 bytes from where every unplaced large `Vec`, such as the
//! step's work arrays, starts; shifting every class by four lines makes no
//! measurable difference, b015468, 2026-12-18.) Each offset
//! is a multiple of the 64-byte cache line (a column is line-aligned too);
//! any 64 successive classes take distinct offsets; and any 7 successive
//! classes are at least 9 lines (576 bytes) apart modulo the page (classes
//! `c` and `c + 7` are one line apart). The particle store gives each of
//! its columns a class of its own ([`crate::particles::Particles`]); a
//! buffer keeps its class when it grows, when it is cloned, and when the
//! sort swaps it with its scratch buffer, so the columns' offsets stay
//! distinct. (Each sort moves the classes round by one buffer, so which
//! two columns sit 9 lines apart, and which two one line, changes from
//! sort to sort.) A buffer whose capacity is below [`PLACED_FROM`] values is not
//! placed (it lives in the allocator's heap, at its own offsets).

/// The page size whose offsets are chosen.
const PAGE: usize = 4096;
/// Values in a page: the most padding a placed buffer carries.
const PAGE_VALUES: usize = PAGE / std::mem::size_of::<f64>();
/// The capacity (in values) from which a buffer is placed.
pub const PLACED_FROM: usize = 1024;
/// The stride between successive classes' offsets, in cache lines: 9 is
/// prime to the 64 lines of a page, so 64 successive classes take 64
/// distinct offsets, and 7 × 9 < 64 keeps 7 successive ones 9 lines apart.
const STRIDE_LINES: usize = 9;

/// The offset of class `class` within its page, in bytes.
fn offset_of(class: usize) -> usize {
    (class % (PAGE / 64) * STRIDE_LINES % (PAGE / 64)) * 64
}

/// One particle column's values, placed at its class's offset within its
/// page (see the module documentation). Derefs to `[f64]`; `push` grows
/// the capacity by doubling, as a `Vec`'s, while `resize` and `assign`
/// reserve exactly what they need; a buffer that must reallocate is placed
/// again.
#[derive(Default)]
pub struct ColumnBuf {
    /// `start` values of padding, then the column. Every method keeps
    /// `buf.len() >= start`, which [`Self::as_slice`] relies on.
    buf: Vec<f64>,
    start: usize,
    class: usize,
}

impl ColumnBuf {
    /// An empty column of class 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty column of class `class` (see the module documentation).
    pub fn with_class(class: usize) -> Self {
        Self {
            class,
            ..Self::default()
        }
    }

    /// The buffer's class.
    pub fn class(&self) -> usize {
        self.class
    }

    /// Gives the buffer class `class`, moving its values to that class's
    /// offset if it is placed there no longer (the tests' way to move a
    /// buffer; the store makes new ones with [`Self::with_class`]).
    #[cfg(test)]
    fn set_class(&mut self, class: usize) {
        let moved = offset_of(class) != offset_of(self.class);
        self.class = class;
        if moved && self.buf.capacity() >= PLACED_FROM {
            *self = Self::placed(self.buf.capacity() - self.start, self, class);
        }
    }

    /// `data` in a new buffer of class `class` with room for `capacity`
    /// values, placed when `capacity` is at least [`PLACED_FROM`].
    fn placed(capacity: usize, data: &[f64], class: usize) -> Self {
        let capacity = capacity.max(data.len());
        if capacity < PLACED_FROM {
            let mut buf = Vec::with_capacity(capacity);
            buf.extend_from_slice(data);
            return Self {
                buf,
                start: 0,
                class,
            };
        }
        let mut buf: Vec<f64> = Vec::with_capacity(
            capacity
                .checked_add(PAGE_VALUES)
                .expect("ColumnBuf capacity overflow"),
        );
        // An f64 allocation is 8-byte aligned, and the offset wanted is a
        // multiple of 64, so the padding is a whole number of values.
        let at = buf.as_ptr() as usize % PAGE;
        let start = (offset_of(class) + PAGE - at) % PAGE / std::mem::size_of::<f64>();
        buf.resize(start, 0.0);
        buf.extend_from_slice(data);
        Self { buf, start, class }
    }

    /// Makes room for `n` values in all, placing the buffer again (and
    /// moving the values) if it must grow; returns `start + n`, the
    /// length of `buf` that holds `n` values.
    ///
    /// # Panics
    /// If `start + n` overflows (as `Vec` panics on a capacity overflow):
    /// wrapping would let `buf` shrink below `start`.
    fn reserve_total(&mut self, n: usize) -> usize {
        let total = self
            .start
            .checked_add(n)
            .expect("ColumnBuf capacity overflow");
        if total > self.buf.capacity() {
            *self = Self::placed(n, self, self.class);
            // The new padding is below a page, and `placed` reserved a
            // page beyond `n`, so this cannot overflow.
            return self.start + n;
        }
        total
    }

    /// The column's values.
    #[inline(always)]
    pub fn as_slice(&self) -> &[f64] {
        debug_assert!(self.start <= self.buf.len());
        // SAFETY: every method keeps `start <= buf.len()` (see the field).
        // Unchecked, so that a loop indexing a column (`p.x[k]`) carries no
        // second bounds check for the deref and the compiler hoists it.
        unsafe { self.buf.get_unchecked(self.start..) }
    }

    /// The column's values, mutably.
    #[inline(always)]
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        debug_assert!(self.start <= self.buf.len());
        // SAFETY: as in `as_slice`.
        unsafe { self.buf.get_unchecked_mut(self.start..) }
    }

    /// Appends a value (capacity doubles as a `Vec`'s would).
    #[inline]
    pub fn push(&mut self, value: f64) {
        let n = self.len();
        if self.start + n == self.buf.capacity() {
            self.reserve_total(n.saturating_mul(2).max(8));
        }
        self.buf.push(value);
    }

    /// Sets the length to `n`, filling new values with `value`.
    pub fn resize(&mut self, n: usize, value: f64) {
        let total = self.reserve_total(n);
        self.buf.resize(total, value);
    }

    /// Replaces the values by `data`.
    pub fn assign(&mut self, data: &[f64]) {
        self.buf.truncate(self.start);
        self.reserve_total(data.len());
        self.buf.extend_from_slice(data);
    }

    /// Keeps the values `k` for which `keep[k]` is true (and those past
    /// the end of `keep`), in order.
    pub fn retain_where(&mut self, keep: &[bool]) {
        let mut kept = 0;
        let values = self.as_mut_slice();
        for k in 0..values.len() {
            if keep.get(k).copied().unwrap_or(true) {
                values[kept] = values[k];
                kept += 1;
            }
        }
        self.buf.truncate(self.start + kept);
    }

    /// The offset of the first value within its 4 KiB page, in bytes:
    /// its class's offset once the buffer is placed.
    pub fn page_offset(&self) -> usize {
        self.as_slice().as_ptr() as usize % PAGE
    }
}

impl std::ops::Deref for ColumnBuf {
    type Target = [f64];
    #[inline(always)]
    fn deref(&self) -> &[f64] {
        self.as_slice()
    }
}

impl std::ops::DerefMut for ColumnBuf {
    #[inline(always)]
    fn deref_mut(&mut self) -> &mut [f64] {
        self.as_mut_slice()
    }
}

impl<'a> IntoIterator for &'a ColumnBuf {
    type Item = &'a f64;
    type IntoIter = std::slice::Iter<'a, f64>;
    fn into_iter(self) -> Self::IntoIter {
        self.as_slice().iter()
    }
}

impl<'a> IntoIterator for &'a mut ColumnBuf {
    type Item = &'a mut f64;
    type IntoIter = std::slice::IterMut<'a, f64>;
    fn into_iter(self) -> Self::IntoIter {
        self.as_mut_slice().iter_mut()
    }
}

impl Clone for ColumnBuf {
    /// A copy in a buffer of its own, of the same class.
    fn clone(&self) -> Self {
        Self::placed(self.len(), self, self.class)
    }
}

impl std::fmt::Debug for ColumnBuf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.as_slice().fmt(f)
    }
}

impl PartialEq for ColumnBuf {
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl PartialEq<Vec<f64>> for ColumnBuf {
    fn eq(&self, other: &Vec<f64>) -> bool {
        self.as_slice() == other.as_slice()
    }
}

impl PartialEq<[f64]> for ColumnBuf {
    fn eq(&self, other: &[f64]) -> bool {
        self.as_slice() == other
    }
}

impl From<&[f64]> for ColumnBuf {
    /// A copy of `data`, of class 0 (the class `Particles` gives `x`:
    /// assigned to a store's column, it shares that class until the next
    /// sort's scratch takes it).
    fn from(data: &[f64]) -> Self {
        Self::placed(data.len(), data, 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Any 64 successive classes take 64 distinct line-aligned offsets,
    /// 576 bytes apart (modulo the page) from one to the next, and any 7
    /// are at least 576 bytes apart.
    #[test]
    fn successive_offsets_are_distinct_and_line_aligned() {
        for first in [0, 1, 63, 64, 1000, usize::MAX - 70] {
            let mut seen: Vec<usize> = (first..first + 64).map(offset_of).collect();
            for w in seen.windows(2) {
                assert_eq!((w[1] + PAGE - w[0]) % PAGE, 576, "from {first}");
            }
            assert!(seen.iter().all(|o| o % 64 == 0 && *o < PAGE));
            seen.sort_unstable();
            seen.dedup();
            assert_eq!(seen.len(), 64, "from {first}");
            // Any 7 successive classes: at least 9 lines apart, each pair.
            let window: Vec<usize> = (first..first + 7).map(offset_of).collect();
            for a in &window {
                for b in window.iter().filter(|b| *b != a) {
                    let d = (a + PAGE - b) % PAGE;
                    assert!(d.min(PAGE - d) >= 9 * 64, "from {first}: {a} {b}");
                }
            }
        }
    }

    /// A large buffer starts at its class's offset, and keeps it when it
    /// grows, is cloned or changes class; a small one is not placed.
    #[test]
    fn large_buffers_start_at_their_class_offset() {
        for class in [0, 1, 7, 63, 64, 100] {
            let mut c = ColumnBuf::with_class(class);
            c.resize(5000, class as f64);
            assert_eq!(c.page_offset(), offset_of(class), "class {class}");
            for k in 0..20_000 {
                c.push(k as f64);
            }
            assert_eq!(c.page_offset(), offset_of(class), "grown, class {class}");
            assert_eq!(c.clone().page_offset(), offset_of(class));
            assert_eq!(c.clone(), c);
            let before = c.clone();
            c.set_class(class + 1);
            assert_eq!(c.page_offset(), offset_of(class + 1));
            assert_eq!((c.class(), &c), (class + 1, &before), "values kept");
        }
        let mut small = ColumnBuf::from(&[1.0, 2.0][..]);
        assert_eq!((small.as_slice(), small.start), (&[1.0, 2.0][..], 0));
        small.set_class(3);
        assert_eq!((small.as_slice(), small.start), (&[1.0, 2.0][..], 0));
        // Empty buffers, placed or not, stay empty through every method.
        for mut e in [ColumnBuf::with_class(5), {
            let mut c = ColumnBuf::new();
            c.resize(4000, 1.0);
            c.resize(0, 0.0);
            c
        }] {
            e.assign(&[]);
            e.set_class(9);
            e.retain_where(&[false]);
            assert!(e.is_empty());
            e.push(1.5);
            assert_eq!(e.as_slice(), &[1.5]);
        }
    }

    /// A length past what memory can hold panics, as a `Vec`'s does,
    /// rather than wrapping the length below the padding.
    #[test]
    #[should_panic(expected = "capacity overflow")]
    fn resize_past_the_address_space_panics() {
        let mut c = ColumnBuf::with_class(1);
        c.resize(5000, 0.0);
        assert!(c.start > 0 || offset_of(1) == c.page_offset());
        c.resize(usize::MAX, 0.0);
    }

    /// Growing, resizing, assigning and filtering keep the values a `Vec`
    /// would hold, across reallocations and the placing threshold.
    #[test]
    fn grows_and_filters_like_a_vec() {
        let mut c = ColumnBuf::new();
        let mut v: Vec<f64> = Vec::new();
        for k in 0..3000 {
            c.push(k as f64);
            v.push(k as f64);
            assert_eq!(c.len(), v.len());
        }
        assert_eq!(c, v);
        assert_eq!(c.page_offset(), offset_of(0), "placed past the threshold");
        c.resize(3500, -1.0);
        v.resize(3500, -1.0);
        assert_eq!(c, v);
        c.resize(10, 0.0);
        v.resize(10, 0.0);
        assert_eq!(c, v);
        let keep: Vec<bool> = (0..8).map(|k| k % 3 != 1).collect();
        c.retain_where(&keep);
        let mut k = keep.iter();
        v.retain(|_| *k.next().unwrap_or(&true));
        assert_eq!(c, v);
        let big: Vec<f64> = (0..4000).map(|k| (k * k) as f64).collect();
        c.assign(&big);
        assert_eq!(c, big);
        assert_eq!(c.page_offset(), offset_of(0));
        c.assign(&[1.0, 2.0]);
        assert_eq!(c, vec![1.0, 2.0]);
        let d = c.clone();
        assert_eq!(d, c);
        c.as_mut_slice()[0] = 9.0;
        assert_ne!(d, c, "a clone owns its buffer");
    }
}
