//! Kernel throughput (placeholder; filled by the kernel work).
fn main() {}
