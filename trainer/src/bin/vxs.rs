//! `vxs`: the DREAMer-VXS command line. Parses arguments and hands over to the library.
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = vxs_trainer::cli::Cli::parse();
    match vxs_trainer::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Library errors already name the file and the problem; one line is enough.
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
