//! Shared pieces of the benchmarks: the multirotor QP compared with HPIPM
//! (`benches/hpipm.md`, `examples/dump_qp.rs`, `benches/qp_iter.rs`).

pub mod qp;
