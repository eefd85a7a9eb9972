//! Criterion benchmarks for the quantizer and the gossip law.
#![allow(missing_docs)]
fn main() {}
