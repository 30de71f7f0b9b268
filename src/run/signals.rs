//! SIGINT and SIGTERM during a run.

/// SIGINT and SIGTERM, caught for the length of a run: the run stops at the
/// next step boundary with its outputs written. A second signal of either
/// kind ends the process at once (exit 1), as an impatient user expects.
pub(super) struct Signals {
    caught: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    ids: Vec<signal_hook::SigId>,
}

impl Signals {
    pub(super) fn catch() -> Signals {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let caught = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let mut ids = Vec::new();
        // One flag for both signals: whichever comes second ends the process.
        let stopping = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        for sig in [SIGINT, SIGTERM] {
            // Registration fails only for forbidden signals; then the
            // default action simply stays. Per signal, the handlers run in
            // the order registered: the shutdown check before the flag is set.
            if let Ok(id) =
                signal_hook::flag::register_conditional_shutdown(sig, 1, stopping.clone())
            {
                ids.push(id);
            }
            if let Ok(id) = signal_hook::flag::register(sig, stopping.clone()) {
                ids.push(id);
            }
            if let Ok(id) = signal_hook::flag::register_usize(sig, caught.clone(), sig as usize) {
                ids.push(id);
            }
        }
        Signals { caught, ids }
    }

    /// The signal caught so far, if any.
    pub(super) fn caught(&self) -> Option<&'static str> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        match self.caught.load(std::sync::atomic::Ordering::SeqCst) {
            0 => None,
            s if s == SIGTERM as usize => Some("SIGTERM"),
            s if s == SIGINT as usize => Some("SIGINT"),
            _ => Some("a signal"),
        }
    }
}

impl Drop for Signals {
    fn drop(&mut self) {
        for id in self.ids.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}
