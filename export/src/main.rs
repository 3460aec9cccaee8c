//! `vxs-export`: the exporter's command line.
fn main() {
    println!("vxs-export {}", env!("CARGO_PKG_VERSION"));
}
