//! The instruction set of the KKT kernels, chosen at run time.
//!
//! The build stays portable (baseline x86-64, SSE2; see docs/DECISIONS.md), but the
//! stage-structured LDLᵀ's elimination kernels also exist compiled for AVX2 + FMA, used when
//! the CPU has both: a rank-4 update of a row of four columns is then one fused
//! multiply-add per pivot instead of two SSE2 multiplies and two adds.
//! `DMPC_SOLVER_ISA=portable` in the environment forces the baseline kernels (to compare).

use std::sync::OnceLock;

/// Whether the AVX2 + FMA kernels run on this machine (detected once per process).
#[must_use]
pub fn avx2_fma() -> bool {
    static CHOICE: OnceLock<bool> = OnceLock::new();
    *CHOICE.get_or_init(|| {
        let forced_portable = std::env::var("DMPC_SOLVER_ISA").is_ok_and(|v| v == "portable");
        !forced_portable && detected()
    })
}

#[cfg(target_arch = "x86_64")]
fn detected() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

#[cfg(not(target_arch = "x86_64"))]
fn detected() -> bool {
    false
}
