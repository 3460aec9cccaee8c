//! `vxs`: the DREAMer-VXS command line. Parses arguments and hands over to the library.
use clap::Parser;

fn main() -> anyhow::Result<()> {
    let cli = vxs_trainer::cli::Cli::parse();
    vxs_trainer::cli::run(cli)?;
    Ok(())
}
