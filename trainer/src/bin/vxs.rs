//! `vxs`: the DREAMer-VXS command line.
fn main() {
    println!("vxs {}", env!("CARGO_PKG_VERSION"));
}
