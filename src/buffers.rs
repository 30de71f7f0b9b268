//! Buffer helpers shared by the particle loops: per-thread values reused
//! from call to call, pieces of arrays for parallel loops, and lists of
//! borrowed slices kept between calls without reallocating.

/// Runs `f` with this thread's value of `key`, kept from call to call, or
/// with a fresh one when a call further up this thread's stack holds it (a
/// rayon task that this thread stole while waiting inside another).
pub fn with_reusable<T: Default, R>(
    key: &'static std::thread::LocalKey<std::cell::RefCell<T>>,
    f: impl FnOnce(&mut T) -> R,
) -> R {
    key.with(|cell| match cell.try_borrow_mut() {
        Ok(mut v) => f(&mut v),
        Err(_) => f(&mut T::default()),
    })
}

/// `v` in pieces of `size` (the last shorter), then empty pieces for ever;
/// so an empty `v` (an output or column not asked for) gives as many empty
/// pieces as the caller takes.
pub fn pieces_of<T>(v: &mut [T], size: usize) -> impl Iterator<Item = &mut [T]> {
    v.chunks_mut(size)
        .chain(std::iter::repeat_with(|| &mut [][..]))
}

/// An empty vector with the allocation of `v`, for elements of the same
/// size and alignment: a list of borrowed slices, kept between calls as an
/// empty `Vec<&'static mut [f64]>`, is filled with slices of a shorter
/// lifetime for one call and handed back, so the list allocates only
/// when it grows.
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

/// The pieces of the first `n` values of every output for pieces of
/// `size` particles, into `flat` (cleared first): piece `c` of output `q`
/// at `c * stride + q`, where `stride` (returned) is the number of outputs,
/// at least 1 (an empty placeholder per piece where there are none). An
/// empty output (a value or column not asked for) gives empty pieces.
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
