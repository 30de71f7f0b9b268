//! The identity of the running code, and the fingerprint hash that studies
//! and checkpoints use.

/// The identity of the running code: a hash of the executable file, so
/// that any change to the code (a plugin's default, a stored reference, a
/// fix) makes a study rerun its runs rather than reuse stale ones, while a
/// rebuild of the same code does not. Computed once per process.
pub fn build_id() -> String {
    static ID: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    ID.get_or_init(|| {
        let exe = std::env::current_exe().and_then(std::fs::read);
        match exe {
            Ok(bytes) => format!("{:016x}", fnv1a(&bytes)),
            // Without the executable, nothing can be vouched for: a unique
            // id, so nothing is reused.
            Err(_) => format!("unknown-{}", std::process::id()),
        }
    })
    .clone()
}

/// FNV-1a, 64 bit: a stable fingerprint (not a cryptographic one).
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}
