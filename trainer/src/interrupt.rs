//! Ctrl-C and SIGTERM during training: the loop finishes its current round, writes a
//! checkpoint and returns, so `--resume` continues with nothing lost. A second signal ends
//! the process at once (exit code 130), losing only what the last checkpoint does not hold.
//!
//! Only the `vxs` binary installs the handler; library users (tests) never see it.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Installs the handler (once; later calls do nothing). Errors when another handler owns
/// the signals.
pub fn install() -> Result<(), String> {
    static INSTALLED: AtomicBool = AtomicBool::new(false);
    if INSTALLED.swap(true, Ordering::SeqCst) {
        return Ok(());
    }
    ctrlc::set_handler(|| {
        if REQUESTED.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\ninterrupt: checkpointing after this round (again to quit at once)");
    })
    .map_err(|e| format!("cannot install the interrupt handler: {e}"))
}

/// True once a stop was requested.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

/// Asks the training loops to stop, as the signal does (for tests and embedders).
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}
