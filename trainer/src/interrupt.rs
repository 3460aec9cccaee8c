//! Ctrl-C and SIGTERM during training: the loop finishes its current round, writes a
//! checkpoint and returns, so `--resume` continues with nothing lost. A second signal ends
//! the process at once (exit code 130), losing only what the last checkpoint does not hold.
//!
//! Only the `vxs` binary installs the handler; library users (tests) never see it.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static AT_CHECKPOINT: AtomicBool = AtomicBool::new(false);

/// The environment variable that makes a stop wait for the next scheduled checkpoint
/// ([`at_checkpoint`]); the Slurm jobs of `vxs experiment` set it to 1.
pub const STOP_AT_CHECKPOINT_VAR: &str = "VXS_STOP_AT_CHECKPOINT";

/// Installs the handler (once; later calls do nothing). Errors when another handler owns
/// the signals.
pub fn install() -> Result<(), String> {
    static INSTALLED: AtomicBool = AtomicBool::new(false);
    if INSTALLED.swap(true, Ordering::SeqCst) {
        return Ok(());
    }
    let deferred = std::env::var_os(STOP_AT_CHECKPOINT_VAR).is_some_and(|v| v == "1");
    AT_CHECKPOINT.store(deferred, Ordering::SeqCst);
    ctrlc::set_handler(move || {
        if REQUESTED.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        if deferred {
            eprintln!(
                "\ninterrupt: stopping at the next scheduled checkpoint (again to quit at once)"
            );
        } else {
            eprintln!("\ninterrupt: checkpointing after this round (again to quit at once)");
        }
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

/// True when a stop should wait for the training loop's next scheduled checkpoint (every
/// `checkpoint_every` env steps, or the end) instead of checkpointing after the current
/// round: the run then resumes exactly as if it had never stopped, since a checkpoint off
/// the schedule cuts the running episodes where the uninterrupted run does not. Set by
/// [`STOP_AT_CHECKPOINT_VAR`]`=1` when the handler is installed, or [`set_at_checkpoint`].
pub fn at_checkpoint() -> bool {
    AT_CHECKPOINT.load(Ordering::SeqCst)
}

/// Sets [`at_checkpoint`] (for tests and embedders).
pub fn set_at_checkpoint(on: bool) {
    AT_CHECKPOINT.store(on, Ordering::SeqCst);
}
