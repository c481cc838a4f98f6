//! `boxpush-bench`: the throughput benchmarks (`boxpush-bench --help`), a program of their
//! own so that the product `boxpush` neither ships them nor links libtorch. Only this
//! program links libtorch: its `mm` is the update benchmark's floor.

use std::hint::black_box;
use std::process::ExitCode;
use std::time::Instant;

use boxpush::{Sgemm, GEMM_CALLS, GEMM_SIZE};

/// `boxpush-bench update`'s floor: libtorch's `mm`, the only libtorch call in boxpush's programs.
struct LibtorchMm {
    a: tch::Tensor,
    b: tch::Tensor,
}

impl Sgemm for LibtorchMm {
    fn sample(&mut self) -> f64 {
        let started = Instant::now();
        for _ in 0..GEMM_CALLS {
            let _ = black_box(self.a.mm(&self.b));
        }
        let flop = 2.0 * (GEMM_SIZE as f64).powi(3) * f64::from(GEMM_CALLS);
        flop / started.elapsed().as_secs_f64() / 1e9
    }
}

fn libtorch_mm(a: &[f32], b: &[f32]) -> Box<dyn Sgemm> {
    tch::set_num_threads(1);
    let side = GEMM_SIZE as i64;
    let matrix = |values: &[f32]| tch::Tensor::from_slice(values).reshape([side, side]);
    Box::new(LibtorchMm {
        a: matrix(a),
        b: matrix(b),
    })
}

fn main() -> ExitCode {
    // Before anything starts libtorch or a second thread (see the cpu module).
    boxpush_agent::cpu::pin_kernels();
    boxpush_agent::cpu::keep_freed_memory();
    boxpush::provide_sgemm(libtorch_mm);
    match boxpush::run_bench() {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("boxpush-bench: error: {:#}", failure.error);
            ExitCode::from(failure.exit_code())
        }
    }
}
