//! Parameter identities across a checkpoint.
//!
//! burn's optimiser state ([`burn::optim::ModuleOptimizer::to_record`]) is keyed by each
//! parameter's [`ParamId`], but a safetensors file stores tensors by name only: a network
//! rebuilt and loaded from it gets fresh ids, and the saved momentum / Adam moments would
//! match nothing (burn would silently restart them from zero). So a checkpoint also stores
//! the ids in traversal order with the parameter paths ([`ParamIds`], `param_ids.json`),
//! and [`ParamIds::apply`] gives a freshly loaded network back the ids its optimiser state
//! refers to.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::tensor::Tensor;
use serde::{Deserialize, Serialize};

/// The float parameters of a network in traversal order: module path and id.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ParamIds {
    /// `(path, id)` per float parameter, in the order burn visits them.
    pub params: Vec<(String, u64)>,
}

/// Whether `path` is a batch norm's running statistic: a `RunningState` buffer, visited
/// like a parameter but no optimiser target, whose id burn draws at random and no mapper
/// can set. Its id is recorded as 0, so that identical runs write identical files.
fn is_running_buffer(path: &str) -> bool {
    path.ends_with(".running_mean") || path.ends_with(".running_var")
}

#[derive(Default)]
struct Collect {
    path: Vec<String>,
    out: Vec<(String, u64)>,
}

impl ModuleVisitor for Collect {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let path = self.path.join(".");
        let id = if is_running_buffer(&path) {
            0
        } else {
            param.id.val()
        };
        self.out.push((path, id));
    }
}

struct Assign<'a> {
    path: Vec<String>,
    want: &'a [(String, u64)],
    next: usize,
    mismatch: Option<String>,
}

impl ModuleMapper for Assign<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let here = self.path.join(".");
        let i = self.next;
        self.next += 1;
        match self.want.get(i) {
            Some((path, id)) if *path == here => {
                let (_, value, mapper) = param.consume();
                Param::from_mapped_value(ParamId::from(*id), value, mapper)
            }
            other => {
                if self.mismatch.is_none() {
                    self.mismatch = Some(match other {
                        Some((path, _)) => {
                            format!(
                                "parameter {i} is `{here}` in the network but `{path}` in the checkpoint"
                            )
                        }
                        None => format!(
                            "the network has more parameters than the checkpoint (`{here}`)"
                        ),
                    });
                }
                param
            }
        }
    }
}

impl ParamIds {
    /// Ids that depend only on each parameter's place in the network (a hash of its
    /// traversal index and path), instead of burn's random ones: a fresh training run
    /// gives its network these ([`ParamIds::apply`]), so that the optimiser state, which
    /// is keyed by id, and `param_ids.json` come out byte-identical from identical runs.
    pub fn stable<M: Module>(module: &M) -> Self {
        // FNV-1a over the path, then a splitmix64 finaliser with the index mixed in: ids
        // spread over all of u64 (no collision with burn's random ids in practice).
        let id = |index: usize, path: &str| -> u64 {
            let mut h: u64 = 0xcbf2_9ce4_8422_2325;
            for b in path.bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
            let mut z = h ^ (index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        };
        let params = Self::of(module)
            .params
            .into_iter()
            .enumerate()
            .map(|(i, (path, _))| {
                let v = if is_running_buffer(&path) {
                    0
                } else {
                    id(i, &path)
                };
                (path, v)
            })
            .collect();
        Self { params }
    }

    /// The ids of `module`'s float parameters.
    pub fn of<M: Module>(module: &M) -> Self {
        let mut c = Collect::default();
        module.visit(&mut c);
        Self { params: c.out }
    }

    /// Gives `module`'s parameters these ids (same paths, same order), so that optimiser
    /// state saved with them applies. A network of another shape is an error naming the
    /// first parameter that differs.
    pub fn apply<M: Module>(&self, module: M) -> Result<M, String> {
        let mut a = Assign {
            path: Vec::new(),
            want: &self.params,
            next: 0,
            mismatch: None,
        };
        let module = module.map(&mut a);
        if let Some(m) = a.mismatch {
            return Err(m);
        }
        if a.next != self.params.len() {
            return Err(format!(
                "the checkpoint lists {} parameters, the network has {}",
                self.params.len(),
                a.next
            ));
        }
        Ok(module)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::{Linear, LinearConfig};
    use burn::tensor::Device;

    #[derive(Module, Debug)]
    struct Two {
        a: Linear,
        b: Vec<Linear>,
    }

    fn two(device: &Device) -> Two {
        Two {
            a: LinearConfig::new(3, 2).init(device),
            b: vec![LinearConfig::new(2, 2).init(device)],
        }
    }

    #[test]
    fn stable_ids_are_the_same_for_every_build_and_all_distinct() {
        let device = Device::flex();
        let a = ParamIds::stable(&two(&device));
        let b = ParamIds::stable(&two(&device));
        assert_eq!(a, b);
        let mut ids: Vec<u64> = a.params.iter().map(|p| p.1).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), 4);
        let net = a.apply(two(&device)).unwrap();
        assert_eq!(ParamIds::of(&net), a);
    }

    #[test]
    fn ids_survive_a_rebuild() {
        let device = Device::flex();
        let first = two(&device);
        let ids = ParamIds::of(&first);
        assert_eq!(ids.params.len(), 4);
        assert!(ids.params[0].0.contains('a'), "{:?}", ids.params);
        let rebuilt = two(&device);
        assert_ne!(ParamIds::of(&rebuilt), ids);
        let rebuilt = ids.apply(rebuilt).unwrap();
        assert_eq!(ParamIds::of(&rebuilt), ids);
    }

    #[test]
    fn another_network_is_refused() {
        let device = Device::flex();
        let ids = ParamIds::of(&two(&device));
        let other = LinearConfig::new(3, 2).init(&device);
        let err = ids.apply(other).unwrap_err();
        assert!(err.contains("parameter"), "{err}");
    }
}
