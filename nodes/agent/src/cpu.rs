//! The CPU settings training runs under: one code path for the arithmetic,
//! so the same seed gives the same bits on any x86-64 CPU;
//! glibc's allocator keeping freed memory; and subnormal floats flushed to
//! zero during the update. This module, the AVX2 dispatch of the kernels and of
//! Adam, and the kernels' unchecked block loop are the only `unsafe` in the
//! workspace.
//!
//! - **One code path on every CPU.** libtorch picks its elementwise kernels
//!   by the CPU it finds (`ATEN_CPU_CAPABILITY`: default, avx2, avx512), and
//!   MKL its GEMM kernels likewise; their AVX2 and AVX-512 paths fuse
//!   multiply-adds and reorder sums, so trained weights differed between an
//!   AVX-512 Intel and an AVX2 AMD machine, and one seed passed on one and
//!   failed on the other. The DQN's arithmetic now runs in
//!   [`crate::kernels`], whose every level ([`simd_level`]: baseline or
//!   AVX2) computes the same bits; [`pin_kernels`] also pins libtorch to its
//!   baseline kernels and MKL to its `COMPATIBLE` path in strict mode, for
//!   whatever libtorch op a caller still runs (docs/reproducibility.md).
//!
//! The other two come from profiling one sweep cell (20 agents, 500
//! episodes, `perf record`).
//!
//! - **Allocator.** A team update allocates and frees the same libtorch
//!   buffers (gradients, Adam temporaries, activations) thousands of times a
//!   second, each a few hundred KB at 20 agents. Under glibc's defaults such
//!   a buffer is mapped fresh, or the heap top is trimmed and regrown, so the
//!   update page-faults its memory back in again and again. Raising the
//!   thresholds keeps those pages. The arithmetic is untouched.
//! - **Subnormals.** Adam's moments of a parameter whose gradient is exactly
//!   zero (a dead ReLU unit) decay into the subnormal range and stay there:
//!   below about 1e-38, `0.9 * m` rounds back to `m`. Every elementwise op
//!   on such values takes the CPU's slow microcode path, and in that cell
//!   Adam's `lerp`, `mul` and `sqrt` were 34 % of all samples. Inside
//!   [`FlushSubnormals`] the CPU treats subnormal inputs and results as zero
//!   (MXCSR's DAZ and FTZ bits, what `torch.set_flush_denormal(True)` sets).
//!   That changes a value only where it is below 1.2e-38, and a step of that
//!   size is lost against any normal parameter anyway: the trained weights
//!   of the cells compared were bit for bit those of the unflushed update
//!   (docs/sweep.md, "Timing").

/// What [`pin_kernels`] sets: libtorch's baseline kernels, MKL's
/// conditional-numerical-reproducibility mode for any x86-64 CPU (strict:
/// also independent of memory alignment), oneDNN capped at SSE4.1, and one
/// MKL and OpenMP thread (our threads are the seeds' stacks).
pub const PINNED_KERNEL_ENV: [(&str, &str); 6] = [
    ("ATEN_CPU_CAPABILITY", "default"),
    ("MKL_CBWR", "COMPATIBLE,STRICT"),
    ("ONEDNN_MAX_CPU_ISA", "SSE41"),
    ("MKL_NUM_THREADS", "1"),
    ("MKL_DYNAMIC", "FALSE"),
    ("OMP_NUM_THREADS", "1"),
];

/// Pins libtorch's and MKL's code paths (see the module docs), overriding
/// what the environment says: a variable that would pick a CPU-specific
/// path must not decide any bits. Call it first thing in `main`, while the
/// process has one thread and before libtorch or MKL have run: both read
/// these variables once, at their first use. Child processes inherit them.
pub fn pin_kernels() {
    for (key, value) in PINNED_KERNEL_ENV {
        std::env::set_var(key, value);
    }
}

/// The environment variable that caps the vector unit of the DQN kernels
/// (`baseline`: the x86-64 baseline, as the oldest CPUs run it).
pub const SIMD_ENV: &str = "BOXPUSH_SIMD";

/// The vector unit the DQN kernels ([`crate::kernels`]) run on. Every level
/// computes the same bits; the wider is faster.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdLevel {
    /// The x86-64 baseline (SSE2), which every x86-64 CPU has.
    Baseline,
    /// 256-bit AVX2 (without FMA, which would change the bits).
    Avx2,
}

impl SimdLevel {
    /// How run summaries name it.
    pub fn label(self) -> &'static str {
        match self {
            SimdLevel::Baseline => "baseline x86-64",
            SimdLevel::Avx2 => "AVX2 (the same bits as baseline x86-64)",
        }
    }
}

/// This process's level: AVX2 where the CPU has it, unless
/// `BOXPUSH_SIMD=baseline`. Decided once.
pub fn simd_level() -> SimdLevel {
    static LEVEL: std::sync::OnceLock<SimdLevel> = std::sync::OnceLock::new();
    *LEVEL.get_or_init(|| {
        let capped = std::env::var(SIMD_ENV).is_ok_and(|v| v == "baseline");
        #[cfg(target_arch = "x86_64")]
        if !capped && std::arch::is_x86_feature_detected!("avx2") {
            return SimdLevel::Avx2;
        }
        let _ = capped;
        SimdLevel::Baseline
    })
}

/// Buffers up to this size come from the heap, not their own mapping.
const MMAP_THRESHOLD_BYTES: i32 = 64 << 20;
/// Free memory at the heap top kept before it is handed back to the OS.
const TRIM_THRESHOLD_BYTES: i32 = 256 << 20;

/// Sets the allocator thresholds (see the module docs). Call it once, first
/// thing in `main`, before libtorch allocates. A no-op off glibc.
#[allow(unsafe_code)]
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets two of glibc's tuning parameters; it takes
    // plain integers and may be called at any time, on any thread.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES);
    }
}

/// While alive, the current thread flushes subnormal floats to zero (see the
/// module docs); dropping it restores the thread's previous mode. A no-op
/// off x86-64.
#[derive(Debug)]
#[must_use = "the mode is restored when the guard is dropped"]
pub struct FlushSubnormals {
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

/// MXCSR flush-to-zero (results) and denormals-are-zero (inputs).
#[cfg(target_arch = "x86_64")]
const FTZ_DAZ: u32 = 0x8000 | 0x0040;

impl FlushSubnormals {
    /// Starts flushing on this thread.
    pub fn on_this_thread() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let saved = mxcsr::read();
            mxcsr::write(saved | FTZ_DAZ);
            Self { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Self {}
    }
}

impl Drop for FlushSubnormals {
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        mxcsr::write(self.saved);
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod mxcsr {
    use std::arch::asm;

    pub fn read() -> u32 {
        let mut value: u32 = 0;
        // SAFETY: stmxcsr stores the 4-byte control register to the
        // address given, which is a live, aligned u32 of ours.
        unsafe { asm!("stmxcsr [{}]", in(reg) &mut value, options(nostack, preserves_flags)) };
        value
    }

    pub fn write(value: u32) {
        // SAFETY: ldmxcsr loads the control register from a live u32; the
        // values written are the saved one or it with only FTZ and DAZ set,
        // both valid modes that cannot fault.
        unsafe {
            asm!("ldmxcsr [{}]", in(reg) &value, options(nostack, readonly, preserves_flags))
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::hint::black_box;

    fn halve_smallest_normal() -> f32 {
        black_box(f32::MIN_POSITIVE) * black_box(0.5)
    }

    #[test]
    fn subnormals_flush_only_inside_the_guard() {
        let before = halve_smallest_normal();
        assert!(before > 0.0 && !before.is_normal(), "{before}");
        {
            let _flush = FlushSubnormals::on_this_thread();
            #[cfg(target_arch = "x86_64")]
            assert_eq!(halve_smallest_normal(), 0.0);
        }
        assert_eq!(halve_smallest_normal(), before);
    }
}
