//! `vxs`: the DREAMer-VXS command line. Parses arguments and hands over to the library.
use std::process::ExitCode;

use clap::Parser;

// Training allocates and frees many tensors of a few MB each per update. With glibc's
// malloc every one of them is a fresh mmap whose pages fault in zeroed, which cost up to
// half of a world-model update in system time (docs/training-speed.md). mimalloc keeps and
// reuses that memory.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    vxs_trainer::tuning::configure_threads();
    vxs_trainer::tuning::configure_allocator();
    let cli = vxs_trainer::cli::Cli::parse();
    if matches!(
        cli.command,
        vxs_trainer::cli::Command::Train(_) | vxs_trainer::cli::Command::Experiment(_)
    ) {
        // Training (alone or inside a suite) checkpoints and stops on Ctrl-C / SIGTERM
        // instead of dying mid-round.
        if let Err(e) = vxs_trainer::interrupt::install() {
            eprintln!("warning: {e}");
        }
    }
    match vxs_trainer::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Library errors already name the file and the problem; one line is enough.
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
