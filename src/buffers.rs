//! Buffer helpers, below everything that uses them: lists of borrowed
//! slices kept from call to call without allocating ([`recycle`]), a
//! thread's reusable value ([`with_reusable`]), outputs cut into the pieces
//! of a parallel loop ([`pieces_of`], [`chunked`]) and windows of a buffer
//! that start on a cache line ([`cache_aligned`]).

use std::cell::RefCell;
use std::thread::LocalKey;

/// Runs `f` with this thread's value of `key`, kept from call to call, or
/// with a fresh one when a call further up this thread's stack holds it (a
/// rayon task that this thread stole while waiting inside another).
pub fn with_reusable<T: Default, R>(
    key: &'static LocalKey<RefCell<T>>,
    f: impl FnOnce(&mut T) -> R,
) -> R {
    key.with(|cell| match cell.try_borrow_mut() {
        Ok(mut v) => f(&mut v),
        Err(_) => f(&mut T::default()),
    })
}

/// An empty vector with the allocation of `v`, for elements of the same
/// size and alignment: a list of borrowed slices, kept between calls as an
/// empty `Vec<&'static mut [f64]>`, is filled with slices of a shorter
/// lifetime for one call and handed back, so the list allocates only
/// when it grows. Elements of other sizes or alignments do not compile.
pub fn recycle<A, B>(mut v: Vec<A>) -> Vec<B> {
    const {
        assert!(
            std::mem::size_of::<A>() == std::mem::size_of::<B>()
                && std::mem::align_of::<A>() == std::mem::align_of::<B>()
        )
    };
    v.clear();
    let mut v = std::mem::ManuallyDrop::new(v);
    // SAFETY: the pointer and capacity are those of a `Vec<A>`'s allocation;
    // `B` has the size and alignment of `A`, so it is the allocation of a
    // `Vec<B>` of that capacity, which the new vector then owns alone (the
    // old one is not dropped). The length is 0: no `B` is claimed to exist.
    unsafe { Vec::from_raw_parts(v.as_mut_ptr().cast::<B>(), 0, v.capacity()) }
}

/// `v` in pieces of `size` (the last shorter), then empty pieces for ever;
/// so an empty `v` (an output or column not asked for) gives as many empty
/// pieces as the caller takes.
///
/// # Panics
/// If `size` is 0.
pub fn pieces_of<T>(v: &mut [T], size: usize) -> impl Iterator<Item = &mut [T]> {
    v.chunks_mut(size)
        .chain(std::iter::repeat_with(|| &mut [][..]))
}

/// The pieces of the first `n` values of every output for pieces of
/// `size` particles, into `flat` (cleared first): piece `c` of output `q`
/// at `c * stride + q`, where `stride` (returned) is the number of outputs,
/// at least 1 (an empty placeholder per piece where there are none). An
/// empty output (a value or column not asked for) gives empty pieces.
///
/// # Panics
/// If `size` is 0, or an output that is not empty holds fewer than `n`
/// values.
pub fn chunked<'a>(
    outs: &'a mut [&mut [f64]],
    n: usize,
    size: usize,
    flat: &mut Vec<&'a mut [f64]>,
) -> usize {
    let nchunks = n.div_ceil(size);
    let stride = outs.len().max(1);
    flat.clear();
    flat.resize_with(nchunks * stride, Default::default);
    for (q, o) in outs.iter_mut().enumerate() {
        let o: &mut [f64] = if o.is_empty() { o } else { &mut o[..n] };
        for (c, piece) in pieces_of(o, size).take(nchunks).enumerate() {
            flat[c * stride + q] = piece;
        }
    }
    stride
}

/// Values per cache line (64 bytes, the line of current x86_64 and
/// aarch64 processors): a lane group of two or four values then never
/// straddles two lines when the points hold a multiple of it.
pub const LINE: usize = 8;

/// `buf` grown to hold `len` values from a cache-line boundary; returns
/// those. They start at [`line_offset`] while `buf` is not changed. Where
/// `buf` grew, and so may have moved (the boundary with it), the new
/// values are zero and the old ones keep their place in `buf`, not in the
/// window: callers keep `buf` all zero, or refill the window.
///
/// # Panics
/// If `len + LINE - 1` overflows.
pub fn cache_aligned(buf: &mut Vec<f64>, len: usize) -> &mut [f64] {
    let need = len
        .checked_add(LINE - 1)
        .expect("a buffer that fits in memory");
    if buf.len() < need {
        buf.resize(need, 0.0);
    }
    let at = line_offset(buf);
    &mut buf[at..at + len]
}

/// Values from the start of `buf` to its first cache-line boundary.
pub fn line_offset(buf: &[f64]) -> usize {
    buf.as_ptr().align_offset(8 * LINE).min(LINE - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recycled list is empty, keeps its allocation, and takes elements
    /// of another type of the same size.
    #[test]
    fn recycle_keeps_the_allocation_and_nothing_else() {
        let mut a = [1.0, 2.0];
        let mut v: Vec<&mut f64> = Vec::with_capacity(5);
        v.push(&mut a[0]);
        let p = v.as_ptr() as usize;
        let w: Vec<&mut [f64]> = recycle(vec![&mut [0u8][..]]);
        assert!(w.is_empty());
        let u: Vec<usize> = recycle(v);
        assert_eq!((u.len(), u.capacity(), u.as_ptr() as usize), (0, 5, p));
    }

    /// The thread's value is kept between calls; a call inside another
    /// gets a fresh one.
    #[test]
    fn with_reusable_keeps_a_value_and_nests() {
        thread_local! {
            static V: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
        }
        with_reusable(&V, |v| v.push(1));
        with_reusable(&V, |v| {
            v.push(2);
            with_reusable(&V, |inner| assert!(inner.is_empty()));
        });
        with_reusable(&V, |v| assert_eq!(v, &[1, 2]));
    }

    /// Pieces cover the slice in order, then empty pieces follow; an empty
    /// slice gives only empty pieces.
    #[test]
    fn pieces_of_gives_empty_pieces_past_the_end() {
        let mut v = [0, 1, 2, 3, 4];
        let lens: Vec<usize> = pieces_of(&mut v, 2).take(5).map(|p| p.len()).collect();
        assert_eq!(lens, [2, 2, 1, 0, 0]);
        let mut none: [u8; 0] = [];
        assert!(pieces_of(&mut none, 3).take(4).all(|p| p.is_empty()));
    }

    /// Piece `c` of output `q` stands at `c * stride + q`; an empty output
    /// gives empty pieces, no outputs an empty placeholder per piece.
    #[test]
    fn chunked_lays_out_pieces_by_piece_then_output() {
        let (mut a, mut b) = (vec![0.0; 7], vec![9.0; 8]);
        let mut empty: Vec<f64> = Vec::new();
        let mut outs: Vec<&mut [f64]> = vec![&mut a, &mut empty, &mut b];
        let mut flat = Vec::new();
        let stride = chunked(&mut outs, 5, 2, &mut flat);
        assert_eq!(stride, 3);
        let lens: Vec<usize> = flat.iter().map(|p| p.len()).collect();
        assert_eq!(lens, [2, 0, 2, 2, 0, 2, 1, 0, 1]);
        flat[6][0] = 1.0;
        drop(flat);
        assert_eq!(a[4], 1.0);
        let mut flat = Vec::new();
        assert_eq!(chunked(&mut [], 5, 2, &mut flat), 1);
        assert_eq!(flat.len(), 3);
    }

    /// The window starts on a cache line, holds `len` values, and is zero
    /// where the buffer grew.
    #[test]
    fn cache_aligned_windows_start_on_a_line() {
        let mut buf = Vec::new();
        for len in [0, 1, 13, 1000] {
            let at = {
                let w = cache_aligned(&mut buf, len);
                assert_eq!(w.len(), len);
                assert!(w.iter().all(|&v| v == 0.0));
                assert_eq!(w.as_ptr() as usize % (8 * LINE), 0);
                w.as_ptr() as usize
            };
            let off = line_offset(&buf);
            assert_eq!(buf[off..].as_ptr() as usize, at);
        }
    }
}
