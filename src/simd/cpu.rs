//! What the processor can do, found at run time and held as proof values.

/// Proof that the processor running this program has AVX2.
///
/// [`Avx2::detect`] is the only way to make one, so a value exists only
/// where the instructions were found: code that holds one may call a
/// function compiled with `#[target_feature(enable = "avx2")]` (its
/// `// SAFETY:` comment citing the value) or build the four-lane type of
/// the transfers, which holds one itself. It has no bytes; copying it
/// copies the proof.
#[derive(Clone, Copy, Debug)]
pub struct Avx2 {
    /// Private, so that no code outside this file can make one.
    _proof: (),
}

impl Avx2 {
    /// The proof, where the processor has AVX2; `None` elsewhere, and on
    /// every processor that is not x86_64. The standard library asks the
    /// processor once and caches the answer, so a call costs a load.
    #[inline]
    pub fn detect() -> Option<Avx2> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Some(Avx2 { _proof: () });
        }
        None
    }
}
