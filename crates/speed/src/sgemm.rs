//! The GEMM rate of burn's backend, the floor of the convolutions' time.

use crate::Stats;
use mtgrasp_model::{Device, Tensor};
use std::time::Instant;

/// float32 GEMM rate of burn on `dev`, GFLOP/s (median of 5 products of 1024x1024).
pub fn burn_sgemm_gflops(dev: &Device) -> f64 {
    let n = 1024;
    let a: Tensor<2> = Tensor::ones([n, n], dev);
    let b: Tensor<2> = Tensor::ones([n, n], dev);
    let mut times = Vec::new();
    for i in 0..7 {
        let t = Instant::now();
        let c = a.clone().matmul(b.clone());
        let _ = c.into_data();
        if i >= 2 {
            times.push(t.elapsed());
        }
    }
    let s = Stats::of(&times).median / 1e3;
    2.0 * (n as f64).powi(3) / s / 1e9
}
