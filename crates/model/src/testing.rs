//! Networks for the tests of the crates above (feature `testing`, enabled by their
//! dev-dependencies only; nothing a user runs links it).

use crate::{Module, MultiTaskNet, Tensor};
use burn::module::{ModuleMapper, Param};
use burn::tensor::TensorData;

/// `net` with every rank-1 tensor (batch-norm scale, shift, running mean and variance;
/// the heads' output biases) replaced by values in [0.5, 1.5) drawn from `seed`. A fresh
/// network's inference-mode batch norm is the identity and its scores all sit at the
/// prior; after this, batch norm folding and score ordering are exercised.
pub fn randomise_rank1(net: MultiTaskNet, seed: u64) -> MultiTaskNet {
    net.map(&mut Rank1(seed))
}

/// A fresh network of `cfg` on `device` whose every float tensor is drawn from `seed`
/// alone: the weights of rank 2 and more uniform in `±1 / sqrt(fan_in)` (the bound of
/// burn's default Kaiming-uniform initialisation), the rank-1 tensors as
/// [`randomise_rank1`]. burn's own initialisation draws from one generator per backend,
/// which tests running in parallel threads share, so the same seed can give different
/// networks from run to run; this one does not.
pub fn seeded_net(
    cfg: &crate::ModelConfig,
    device: &crate::Device,
    seed: u64,
) -> Result<MultiTaskNet, crate::ModelError> {
    seeded_net_with_gain(cfg, device, seed, 1.0)
}

/// [`seeded_net`] with the weights of rank 2 and more multiplied by `gain`. At gain 1 the
/// signal shrinks layer by layer (uniform weights in `±1 / sqrt(fan_in)` keep a third of
/// the variance, leaky ReLU about half of that), so a deep network's scores hardly depend
/// on the input: neighbouring cells score alike to the last digits and NMS keeps one of a
/// tie. `sqrt(6)` keeps the variance through a convolution and leaky ReLU (He's gain), so
/// the scores follow the image.
pub fn seeded_net_with_gain(
    cfg: &crate::ModelConfig,
    device: &crate::Device,
    seed: u64,
    gain: f32,
) -> Result<MultiTaskNet, crate::ModelError> {
    Ok(MultiTaskNet::new(cfg, device)?.map(&mut AllFloats(Rank1(seed), gain)))
}

/// The mapper: a splitmix64 stream (deterministic, no generator crate needed).
struct Rank1(u64);

/// [`seeded_net`]'s mapper: every float tensor, rank 1 as [`Rank1`].
struct AllFloats(Rank1, f32);

impl ModuleMapper for AllFloats {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if D == 1 {
            return self.0.map_float(param);
        }
        param.map(|t| {
            let dims = t.dims();
            let fan_in: usize = dims[1..].iter().product();
            let bound = self.1 / (fan_in.max(1) as f32).sqrt();
            let v: Vec<f32> = (0..dims.iter().product::<usize>())
                .map(|_| (2.0 * self.0.next_unit() - 1.0) * bound)
                .collect();
            Tensor::from_data(TensorData::new(v, dims), &t.device())
        })
    }
}

impl Rank1 {
    fn next_unit(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 40) as f32 / (1u64 << 24) as f32
    }
}

impl ModuleMapper for Rank1 {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        if D != 1 {
            return param;
        }
        param.map(|t| {
            let dims = t.dims();
            let v: Vec<f32> = (0..dims[0]).map(|_| 0.5 + self.next_unit()).collect();
            Tensor::from_data(TensorData::new(v, dims), &t.device())
        })
    }
}

/// The variable naming the wgpu adapter the agreement tests run on (default `wgpu:cpu`,
/// Mesa's lavapipe, which executes Vulkan on the CPU).
pub const WGPU_TEST_DEVICE_VAR: &str = "MTGRASP_TEST_WGPU_DEVICE";

/// The wgpu device of the agreement tests (`$MTGRASP_TEST_WGPU_DEVICE`, default
/// `wgpu:cpu`) with its name, checked to run a kernel; `Err` says why not (no wgpu in this
/// build, no Vulkan adapter), for the test to skip or fail with that message instead of a
/// panic deep inside wgpu.
pub fn wgpu_test_device() -> Result<(String, crate::Device), String> {
    let name = std::env::var(WGPU_TEST_DEVICE_VAR).unwrap_or_else(|_| "wgpu:cpu".to_string());
    let device = crate::device_from_name(&name).map_err(|e| format!("{name}: {e}"))?;
    let probe = std::panic::catch_unwind(|| {
        let t = Tensor::<1>::from_data(TensorData::new(vec![1.0f32, 2.0], [2]), &device);
        t.sum().into_data().try_to_vec::<f32>().ok().map(|v| v[0])
    });
    match probe {
        Ok(Some(3.0)) => Ok((name, device)),
        other => Err(format!(
            "the wgpu device {name:?} (it does not run: {other:?}; on a machine without a GPU \
             install Mesa's software Vulkan driver, apt-get install mesa-vulkan-drivers \
             libvulkan1, or name an adapter with {WGPU_TEST_DEVICE_VAR})"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Device, ModelConfig};

    #[test]
    fn rank1_values_are_spread_in_range_and_seeded() {
        let cfg = ModelConfig::tiny_cornell(64, crate::InputMode::Rgb);
        let dev = Device::flex();
        let a = randomise_rank1(MultiTaskNet::new(&cfg, &dev).unwrap(), 1);
        let b = randomise_rank1(MultiTaskNet::new(&cfg, &dev).unwrap(), 1);
        let v = |n: &MultiTaskNet| {
            let bias = n.gd_heads[0].output.bias.as_ref().unwrap().val();
            bias.into_data().try_to_vec::<f32>().unwrap()
        };
        let (va, vb) = (v(&a), v(&b));
        assert_eq!(va, vb);
        assert!(va.iter().all(|x| (0.5..1.5).contains(x)));
        let mean = va.iter().sum::<f32>() / va.len() as f32;
        assert!((mean - 1.0).abs() < 0.2, "{mean}");
    }
}
