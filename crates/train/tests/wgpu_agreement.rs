//! The wgpu backend computes what flex computes (this crate's dev-dependency turns on
//! `mtgrasp-model/wgpu`). On a machine without a GPU these run on Mesa's lavapipe, a
//! Vulkan driver that executes on the CPU (`apt-get install mesa-vulkan-drivers
//! libvulkan1`); `MTGRASP_TEST_WGPU_DEVICE` names another adapter (for example `wgpu` for
//! the best GPU), default `wgpu:cpu`. Without an adapter the tests are skipped, and fail
//! under CI (`.ci/run` installs lavapipe).
//!
//! Tolerances. Both backends compute in f32; they differ only in the order of the
//! additions inside convolutions, reductions and batch-norm statistics. One such sum of K
//! terms differs by about sqrt(K) * 2^-24 relative (K = 9 * 1024 at most here: ~1e-5), and
//! the differences grow through the layers. The tests allow
//! - forward, inference mode: 1e-4 * max(1, max |flex output|) per output map (the same
//!   bound as the ONNX equality tests; lavapipe's measured worst case is below 1e-5);
//! - one training step: loss terms to 1e-4 relative, each parameter's gradient norm to
//!   1e-3 relative + 1e-6 absolute (batch statistics over a batch of 2 divide by small
//!   variances, and the focal loss amplifies tiny logit differences; measured: 5e-6), the
//!   weights after one SGD step (lr 1e-2) to 5e-6 * (1 + |w|) (measured: 5e-7): the
//!   update is lr * g, so the gradients' differences reach the weights scaled by lr.
//!   (Adam is not used for this
//!   comparison: its first step is lr * g / (|g| + eps), which moves a weight whose
//!   gradient is at the rounding-noise level by up to lr in either direction, depending on
//!   the sign the noise takes on each backend.)
//!
//! The networks are drawn from a fixed seed by `seeded_net`, not by burn's initialisers:
//! those share one generator with the tests running beside them, so each run compared
//! another network, and one such draw in CI (the tiny multi-task net) put the stem's
//! batch-norm scale gradient 1.4e-3 apart, where other draws stay below 5e-6: a network
//! with a near-constant channel over a batch of 2 divides by a variance near eps. The
//! fixed draws are measured at 4e-6 (gradient norms) and 6e-7 (weights).

use burn::module::{ModuleVisitor, Param};
use burn::optim::{GradientsParams, ModuleOptimizer, SgdConfig};
use burn::tensor::{Gradients, TensorData};
use mtgrasp_data::augment::AugmentConfig;
use mtgrasp_geometry::{BBox, GraspRect};
use mtgrasp_model::testing::{seeded_net, wgpu_test_device};
use mtgrasp_model::{
    Device, GraspLabel, InputMode, Labels, LossConfig, ModelConfig, Module, MultiTaskNet,
    ObjectLabel, Tensor, build_targets, loss,
};
mod common;
use common::{config, read_weights};
use mtgrasp_train::checkpoint::{MODEL_FILE, checkpoint_dir};
use mtgrasp_train::config::{MODEL_PRESETS, TrainConfig, model_preset};
use mtgrasp_train::trainer::{Outcome, TrainOptions, train};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// The wgpu device under test and its name (`mtgrasp_model::testing::wgpu_test_device`),
/// or `None`, the test skipped (failed under CI), where this machine has no adapter.
fn wgpu() -> Option<(String, Device)> {
    wgpu_test_device().map_or_else(|why| mtgrasp_testutil::unavailable(&why), Some)
}

/// A network of `cfg` with weights drawn on flex from `seed`, saved in `dir`.
fn saved_net(cfg: &ModelConfig, seed: u64, dir: &Path) -> std::path::PathBuf {
    // drawn from the seed alone: burn's generator is shared by the tests running beside
    // this one, and a network drawn from it differed from run to run
    let net = seeded_net(cfg, &Device::flex(), seed).unwrap();
    let path = dir.join("net.safetensors");
    net.save(&path).unwrap();
    path
}

fn input(cfg: &ModelConfig, batch: usize, seed: u64, device: &Device) -> Tensor<4> {
    let (c, s) = (cfg.input.mode.channels(), cfg.input.size);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let v: Vec<f32> = (0..batch * c * s * s)
        .map(|_| rng.random_range(0.0..1.0))
        .collect();
    Tensor::from_data(TensorData::new(v, [batch, c, s, s]), device)
}

fn values<const D: usize>(t: Tensor<D>) -> (Vec<usize>, Vec<f32>) {
    (
        t.dims().to_vec(),
        t.into_data().try_to_vec::<f32>().unwrap(),
    )
}

/// The largest `|a - b|` and `max(1, max |a|)`.
fn worst_difference(a: &[f32], b: &[f32]) -> (f32, f32) {
    assert_eq!(a.len(), b.len());
    let scale = a.iter().fold(1.0f32, |m, v| m.max(v.abs()));
    let worst = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    (worst, scale)
}

#[test]
fn every_preset_forward_agrees_with_flex() {
    let Some((_, device)) = wgpu() else { return };
    let root = tempfile::tempdir().unwrap();
    for (i, name) in MODEL_PRESETS.iter().enumerate() {
        let mut cfg = model_preset(name).unwrap();
        cfg.input.size = 64;
        let path = saved_net(&cfg, 100 + i as u64, root.path());
        let on_flex = MultiTaskNet::load(&path, &Device::flex()).unwrap();
        let on_wgpu = MultiTaskNet::load(&path, &device).unwrap();
        let a = on_flex.forward(input(&cfg, 2, 7, &Device::flex())).unwrap();
        let b = on_wgpu.forward(input(&cfg, 2, 7, &device)).unwrap();
        let maps = |o: mtgrasp_model::HeadOutputs| {
            o.od.into_iter().chain(o.gd).map(values).collect::<Vec<_>>()
        };
        let (a, b) = (maps(a), maps(b));
        assert_eq!(a.len(), b.len(), "{name}: number of output maps");
        assert!(!a.is_empty());
        for (k, ((sa, va), (sb, vb))) in a.iter().zip(&b).enumerate() {
            assert_eq!(sa, sb, "{name} output {k}: shape");
            let (worst, scale) = worst_difference(va, vb);
            eprintln!("{name} output {k} {sa:?}: max |wgpu - flex| = {worst:e} (scale {scale})");
            assert!(
                worst <= 1e-4 * scale,
                "{name} output {k}: max |wgpu - flex| = {worst} (output scale {scale})"
            );
        }
    }
}

/// Labels for a 64 px multi-task image: two stacked objects with grasps.
fn pile_labels(shift: f64) -> Labels {
    let object =
        |cx: f64, cy: f64, class: usize, parents: Vec<usize>, children: Vec<usize>| ObjectLabel {
            bbox: BBox::from_centre(cx + shift, cy, 24.0, 18.0),
            class,
            parent_classes: parents,
            child_classes: children,
        };
    let grasp = |cx: f64, cy: f64, angle: f64, class: usize| GraspLabel {
        rect: GraspRect::new(cx + shift, cy, 14.0, 6.0, angle),
        class: Some(class),
    };
    Labels {
        objects: vec![
            object(20.0, 22.0, 0, vec![], vec![1]),
            object(40.0, 40.0, 1, vec![0], vec![]),
        ],
        grasps: vec![grasp(20.0, 22.0, 0.3, 0), grasp(41.0, 39.0, -1.2, 1)],
    }
}

fn cornell_labels(shift: f64) -> Labels {
    Labels {
        objects: vec![],
        grasps: vec![
            GraspLabel {
                rect: GraspRect::new(30.0 + shift, 32.0, 16.0, 7.0, 0.5),
                class: None,
            },
            GraspLabel {
                rect: GraspRect::new(34.0 + shift, 28.0, 12.0, 6.0, -0.9),
                class: None,
            },
        ],
    }
}

/// Each float parameter's gradient norm, in visiting order.
struct GradNorms<'a> {
    grads: &'a Gradients,
    norms: Vec<f64>,
}

impl ModuleVisitor for GradNorms<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = param.val().grad(self.grads) {
            let v = g.into_data().try_to_vec::<f32>().unwrap();
            self.norms
                .push(v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt());
        }
    }
}

struct StepResult {
    loss: Vec<(&'static str, f32)>,
    grad_norms: Vec<f64>,
    updated: std::path::PathBuf,
}

/// One training step (forward in training mode, the real loss, backward, SGD at 1e-2)
/// of the network in `weights` on `device`; the updated network is saved as `out`.
fn train_step(weights: &Path, labels: &[Labels], device: &Device, out: &Path) -> StepResult {
    let device = device.clone().autodiff();
    let net = MultiTaskNet::load(weights, &device).unwrap();
    let cfg = net.config().clone();
    let x = input(&cfg, labels.len(), 3, &device);
    let targets = build_targets(labels, &cfg, &device).unwrap();
    let outputs = net.forward(x).unwrap();
    let terms = loss(&outputs, &targets, &LossConfig::default()).unwrap();
    let grads = terms.total.backward();
    let mut visitor = GradNorms {
        grads: &grads,
        norms: Vec::new(),
    };
    net.visit(&mut visitor);
    let grad_norms = visitor.norms;
    let params = GradientsParams::from_grads(grads, &net);
    let mut optim: ModuleOptimizer = SgdConfig::new().init();
    let net = optim.step(1e-2, net, params);
    net.save(out).unwrap();
    StepResult {
        loss: terms.values.named().to_vec(),
        grad_norms,
        updated: out.to_path_buf(),
    }
}

fn assert_weights_close(a: &Path, b: &Path, tol: f32, what: &str) {
    let (wa, wb) = (read_weights(a), read_weights(b));
    assert_eq!(wa.len(), wb.len(), "{what}: tensor count");
    let mut worst = 0.0f32;
    for ((na, va), (nb, vb)) in wa.iter().zip(&wb) {
        assert_eq!(na, nb, "{what}");
        for (x, y) in va.iter().zip(vb) {
            let d = (x - y).abs() / (1.0 + x.abs());
            worst = worst.max(d);
            assert!(d <= tol, "{what}: {na}: {x} vs {y}");
        }
    }
    eprintln!("{what}: worst |a - b| / (1 + |a|) = {worst:e}");
}

#[test]
fn one_training_step_agrees_with_flex() {
    let Some((_, device)) = wgpu() else { return };
    let root = tempfile::tempdir().unwrap();
    let cases = [
        (
            "tiny multi-task",
            ModelConfig::tiny_vmrd(64, &["box", "cup", "apple"]),
            vec![pile_labels(0.0), pile_labels(4.0)],
        ),
        (
            "tiny Cornell RG-D",
            ModelConfig::tiny_cornell(64, InputMode::Rgd),
            vec![cornell_labels(0.0), cornell_labels(-3.0)],
        ),
    ];
    for (i, (what, cfg, labels)) in cases.into_iter().enumerate() {
        let dir = root.path().join(i.to_string());
        std::fs::create_dir_all(&dir).unwrap();
        let w = saved_net(&cfg, 40 + i as u64, &dir);
        let a = train_step(&w, &labels, &Device::flex(), &dir.join("flex.safetensors"));
        let b = train_step(&w, &labels, &device, &dir.join("wgpu.safetensors"));
        assert!(a.loss.iter().any(|(n, v)| *n == "total" && *v > 0.0));
        for ((name, x), (_, y)) in a.loss.iter().zip(&b.loss) {
            assert!(
                (x - y).abs() <= 1e-4 * x.abs().max(1e-3),
                "{what}: loss {name}: flex {x}, wgpu {y}"
            );
        }
        assert_eq!(a.grad_norms.len(), b.grad_norms.len(), "{what}");
        assert!(a.grad_norms.iter().any(|g| *g > 0.0), "{what}: no gradient");
        let rel: Vec<f64> = a
            .grad_norms
            .iter()
            .zip(&b.grad_norms)
            .map(|(x, y)| (x - y).abs() / x.max(1e-12))
            .collect();
        let mut order: Vec<usize> = (0..rel.len()).collect();
        order.sort_by(|&i, &j| rel[j].total_cmp(&rel[i]));
        let worst: Vec<String> = order
            .iter()
            .take(5)
            .map(|&k| format!("#{k} {:.2e} (norm {:.3e})", rel[k], a.grad_norms[k]))
            .collect();
        eprintln!(
            "{what}: worst relative gradient-norm differences: {}",
            worst.join(", ")
        );
        for (k, (x, y)) in a.grad_norms.iter().zip(&b.grad_norms).enumerate() {
            let d = (x - y).abs();
            assert!(
                d <= 1e-3 * x + 1e-6,
                "{what}: gradient norm of parameter {k}: flex {x}, wgpu {y}"
            );
        }
        assert_weights_close(&a.updated, &b.updated, 5e-6, what);
    }
}

/// [`config`] with RG-D input, seed 5, the default augmentation, on `device`.
fn tiny_run(data: &Path, out: &Path, epochs: u32, device: &str) -> TrainConfig {
    let mut c = config(data, out, epochs);
    c.model = ModelConfig::tiny_cornell(64, InputMode::Rgd);
    c.train.seed = 5;
    c.train.device = device.to_string();
    c.augment = AugmentConfig::default();
    c
}

#[test]
fn training_on_wgpu_resumes_and_its_checkpoint_loads_on_flex() {
    let Some((name, device)) = wgpu() else { return };
    let root = tempfile::tempdir().unwrap();
    let data = root.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    mtgrasp_testutil::synthetic::write_tiny_cornell(&data, 8, 80, 3, true).unwrap();
    let quiet = || TrainOptions {
        quiet: true,
        ..TrainOptions::default()
    };
    let straight = root.path().join("straight");
    let split = root.path().join("split");
    let p = Path::new("test.toml");

    let a = train(&tiny_run(&data, &straight, 2, &name), p, quiet()).unwrap();
    assert_eq!(a.outcome, Outcome::Finished);
    assert_eq!(a.state.step, 6, "6 training images, batch 2, 2 epochs");
    train(&tiny_run(&data, &split, 1, &name), p, quiet()).unwrap();
    let resumed = train(
        &tiny_run(&data, &split, 2, &name),
        p,
        TrainOptions {
            resume: true,
            ..quiet()
        },
    )
    .unwrap();
    assert_eq!(resumed.state.step, 6);
    let last = |out: &Path| checkpoint_dir(out, "last").join(MODEL_FILE);
    assert_weights_close(&last(&straight), &last(&split), 1e-5, "straight vs resumed");

    // The wgpu run's checkpoint loads on flex and computes what it computes on wgpu.
    let on_flex = MultiTaskNet::load(&last(&straight), &Device::flex()).unwrap();
    let on_wgpu = MultiTaskNet::load(&last(&straight), &device).unwrap();
    let cfg = on_flex.config().clone();
    let a = on_flex.forward(input(&cfg, 1, 9, &Device::flex())).unwrap();
    let b = on_wgpu.forward(input(&cfg, 1, 9, &device)).unwrap();
    for (x, y) in a.gd.into_iter().zip(b.gd) {
        let ((_, x), (_, y)) = (values(x), values(y));
        let (worst, scale) = worst_difference(&x, &y);
        assert!(
            worst <= 1e-4 * scale,
            "checkpoint forward: {worst} (scale {scale})"
        );
    }
}
