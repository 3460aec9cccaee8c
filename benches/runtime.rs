//! Host step latency of the paper-size policy (filled in below).
fn main() {}
