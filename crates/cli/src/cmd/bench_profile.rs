//! Where burn's forward pass spends its time, by layer kind: the network's layers run one
//! by one in the order of `MultiTaskNet::forward`, each operation timed on its own
//! (burn's CPU backend is eager, so an operation's time ends when it returns; on a GPU
//! backend each operation is followed by a device synchronisation, which adds its own
//! latency to every layer).

use mtgrasp_model::layer_walk::{LayerHook, walk};
use mtgrasp_model::{MultiTaskNet, Tensor};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Accumulated time per layer kind.
#[derive(Default)]
pub struct Profile {
    /// kind -> (time, calls)
    pub kinds: BTreeMap<String, (Duration, usize)>,
}

impl LayerHook for Profile {
    fn layer(
        &mut self,
        kind: &str,
        inputs: Vec<Tensor<4>>,
        op: &dyn Fn(Vec<Tensor<4>>) -> Tensor<4>,
    ) -> Tensor<4> {
        let t = Instant::now();
        let out = op(inputs);
        let _ = out.device().sync();
        let e = self.kinds.entry(kind.to_string()).or_default();
        e.0 += t.elapsed();
        e.1 += 1;
        out
    }
}

impl Profile {
    /// Runs `net` on `x` layer by layer ([`mtgrasp_model::layer_walk::walk`]), adding each
    /// operation's time.
    pub fn run(&mut self, net: &MultiTaskNet, x: Tensor<4>) {
        let _ = walk(net, x, self);
    }
}

/// What `bench` needs in memory, estimated from the exported graph's shapes before any
/// input is allocated (a lower estimate: allocator overhead and the end-to-end frames are
/// not counted).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    /// The parameters, in bytes, times the five copies a run holds (the network, burn's
    /// copy on `--device`, its batch-norm-folded copy, ONNX Runtime's session and the
    /// PyTorch twin's).
    pub weights: f64,
    /// The forward pass at the largest batch: the largest convolution's input, its
    /// unfolded (im2col) input and its output, for burn and again for ONNX Runtime's
    /// arena.
    pub forward: f64,
    /// The training step at `--train-batch`: every activation kept for the backward
    /// pass, with its gradient and batch norm's saved input (three times the sum).
    pub train: f64,
}

impl MemoryEstimate {
    /// The estimate in bytes.
    pub fn total(&self) -> f64 {
        self.weights + self.forward + self.train
    }
}

/// The [`MemoryEstimate`] of timing `model` (an exported graph) on `size x size` inputs
/// at batch `batch` (the largest) and a training step at `train_batch` (0: none).
pub fn memory_estimate(
    model: &mtgrasp_onnx::proto::ModelProto,
    batch: usize,
    train_batch: usize,
    size: usize,
) -> Result<MemoryEstimate, String> {
    let graph = model.graph.as_ref().ok_or("the model has no graph")?;
    let params: f64 = graph
        .initializer
        .iter()
        .map(|t| t.dims.iter().product::<i64>() as f64)
        .sum();
    let nodes = mtgrasp_onnx::node_shapes(model, size, size).map_err(|e| e.to_string())?;
    let (mut largest_conv, mut all) = (0.0f64, 0.0f64);
    for n in &nodes {
        if let Some([co, _, kh, kw]) = n.weight {
            let [ci, h, w] = n.input;
            let [_, oh, ow] = n.output;
            let step = (ci * h * w + ci * kh * kw * oh * ow + co * oh * ow) as f64;
            largest_conv = largest_conv.max(step);
        }
        all += n.output.iter().product::<i64>() as f64;
    }
    const F32: f64 = 4.0;
    Ok(MemoryEstimate {
        weights: 5.0 * params * F32,
        forward: 2.0 * batch as f64 * largest_conv * F32,
        train: 3.0 * train_batch as f64 * all * F32,
    })
}

/// The memory this process may still use, bytes, and where the limit comes from: the
/// least of the machine's available memory (`MemAvailable` of `/proc/meminfo`), the
/// cgroup's room (`memory.max` less `memory.current`, cgroup v2) and the address-space
/// limit (`ulimit -v`, from `/proc/self/limits`). `None` where none can be read.
pub fn memory_limit() -> Option<(f64, String)> {
    let mut limits: Vec<(f64, String)> = Vec::new();
    if let Ok(text) = std::fs::read_to_string("/proc/meminfo")
        && let Some(kb) = text
            .lines()
            .find_map(|l| l.strip_prefix("MemAvailable:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
    {
        limits.push((kb * 1024.0, "available memory (MemAvailable)".into()));
    }
    let read = |p: &str| -> Option<f64> { std::fs::read_to_string(p).ok()?.trim().parse().ok() };
    if let (Some(max), Some(cur)) = (
        read("/sys/fs/cgroup/memory.max"),
        read("/sys/fs/cgroup/memory.current"),
    ) {
        limits.push(((max - cur).max(0.0), "the cgroup's memory.max".into()));
    }
    if let Ok(text) = std::fs::read_to_string("/proc/self/limits")
        && let Some(v) = text
            .lines()
            .find(|l| l.starts_with("Max address space"))
            .and_then(|l| l.split_whitespace().nth(3))
            .and_then(|v| v.parse::<f64>().ok())
    {
        limits.push((v, "the address-space limit (ulimit -v)".into()));
    }
    limits.into_iter().min_by(|a, b| a.0.total_cmp(&b.0))
}

/// Refuses a run whose [`MemoryEstimate`] exceeds `limit` (bytes, and what it is), naming
/// both.
pub fn check_memory(est: &MemoryEstimate, limit: Option<(f64, String)>) -> Result<(), String> {
    let gib = |b: f64| b / f64::from(1u32 << 30);
    match limit {
        Some((avail, what)) if est.total() > avail => Err(format!(
            "this run needs about {:.1} GiB of memory (weights {:.1}, forward pass {:.1}, \
             training step {:.1}), more than {what}: {:.1} GiB; use a smaller --batch, \
             --size or --train-batch",
            gib(est.total()),
            gib(est.weights),
            gib(est.forward),
            gib(est.train),
            gib(avail)
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_memory_estimate_grows_with_batch_and_area_and_is_refused_beyond_the_limit() {
        let net = MultiTaskNet::new(
            &mtgrasp_model::ModelConfig::vmrd_paper(),
            &mtgrasp_model::Device::flex(),
        )
        .unwrap();
        let model = mtgrasp_onnx::export(&net, &mtgrasp_onnx::ExportOptions::default()).unwrap();
        let small = memory_estimate(&model, 1, 0, 608).unwrap();
        let big = memory_estimate(&model, 64, 2, 2048).unwrap();
        assert_eq!(small.train, 0.0);
        let trained = memory_estimate(&model, 1, 2, 608).unwrap();
        assert!(trained.train > trained.forward, "{trained:?}");
        assert_eq!(small.weights, big.weights);
        // 64 times the batch, (2048 / 608)^2 the area
        let ratio = big.forward / small.forward;
        assert!(
            (ratio - 64.0 * (2048.0f64 / 608.0).powi(2)).abs() < 0.05 * ratio,
            "{ratio}"
        );
        // the paper's network at 608 px, batch 1, fits 6 GiB; 2048 px at batch 64 does not
        let six = Some((6.0 * f64::from(1u32 << 30), "the limit".to_string()));
        assert!(check_memory(&small, six.clone()).is_ok(), "{small:?}");
        let e = check_memory(&big, six).unwrap_err();
        assert!(e.contains("GiB") && e.contains("the limit: 6.0 GiB"), "{e}");
        assert!(check_memory(&big, None).is_ok());
    }
}
