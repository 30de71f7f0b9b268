//! The worker pool a run executes on.

use super::error::RunError;
use super::summary::Summary;

/// Runs `f` on a pool of `threads` workers (`None`: the caller's pool when
/// called from inside one, else rayon's default count, `RAYON_NUM_THREADS`
/// or one per core).
///
/// The run loop always executes on a worker thread, so each parallel loop
/// of the step starts without handing its work to another thread first;
/// called from the main thread, every loop of every step pays that
/// hand-off. The field loop on a worker against from the main thread:
/// 8.8–9.3 s against 10.1–11.3 s (`flipmhd run scenarios/field_loop.json
/// --no-snapshots`, default threads, alternated runs, 9a69c73,
/// 2026-12-15).
pub(super) fn with_threads(
    threads: Option<usize>,
    f: impl FnOnce() -> Result<Summary, RunError> + Send,
) -> Result<Summary, RunError> {
    if threads.is_none() && rayon::current_thread_index().is_some() {
        return f();
    }
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        builder = builder.num_threads(n);
    }
    let pool = builder.build().map_err(|e| {
        let n = threads.unwrap_or_else(rayon::current_num_threads);
        RunError::Threads(n, e.to_string())
    })?;
    pool.install(f)
}
