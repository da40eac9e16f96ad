//! The multi-task loss of the paper (section III.E), every term separately.
//!
//! For each head (OD + reasoning, GD), over its positives `Omega` (anchors holding a label)
//! and negatives `Omega^c` (all other anchors, minus those the optional ignore rule
//! removes):
//! - **box**: squared error of `(sigmoid(t_x), sigmoid(t_y), t_w, t_h)` against
//!   `(s_x, s_y, ln(w / p_w), ln(h / p_h))` — YOLOv3's parametrisation of the paper's MSE on
//!   `x, y, w, h` in grid units (the offsets inside the cell; the log size ratios, which
//!   keep large and small boxes on one scale and avoid differentiating through `exp`);
//! - **objectness / graspability**: `-log(pr)` on positives and `lambda_n * -log(1 - pr)`
//!   on negatives, computed from the logit as `softplus(-t)` / `softplus(t)` (exact and
//!   finite for any logit: no clamping needed);
//! - **class** (OD and GD): focal loss `-(1 - p_t)^gamma log p_t` on the softmax
//!   ([`ClassLoss::Focal`], gamma 2), or plain cross-entropy; with the sigmoid activation
//!   ablation, binary focal loss / binary cross-entropy over the classes;
//! - **FC, CC** (OD): binary focal loss `-y (1 - p)^gamma log p - (1 - y) p^gamma log(1 - p)`
//!   over the `C + 1` labels (binary cross-entropy with [`ClassLoss::CrossEntropy`]);
//! - **theta** (GD): squared error of `t_theta` against the wrapped offset of the target
//!   assignment ([`crate::targets`]), which is pi-periodic by construction: a label at
//!   `theta + pi` has the same target.
//!
//! Normalisation ([`LossNormalization`]): by default each term is a mean — positive terms
//! are summed over their components (4 box values, the class labels) and averaged over the
//! head's positives, the negative term is averaged over the head's negatives, and `lambda_n`
//! multiplies that mean. This is the PyTorch YOLOv3 convention (`noobj_scale = 100`) the
//! paper's `lambda_n = 100` comes from; with plain sums `lambda_n = 100` would weigh tens
//! of thousands of negative anchors 100 times over. `SumPerImage` is the literal formula
//! of the paper divided by the batch size.

use crate::ModelError;
use crate::config::ClassActivation;
use crate::net::HeadOutputs;
use crate::targets::{HeadTargets, ScaleLayout, Targets};
use burn::prelude::*;
use burn::tensor::activation::{log_softmax, relu, sigmoid};
use serde::{Deserialize, Serialize};

/// Loss of the class logits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClassLoss {
    /// Focal loss (the paper; +2.2 mAPg in its ablation): softmax focal for classes,
    /// binary focal for FC / CC and for sigmoid classes.
    Focal,
    /// Cross-entropy (the ablation baseline): softmax cross-entropy for classes, binary
    /// cross-entropy for FC / CC and for sigmoid classes.
    CrossEntropy,
}

/// How the sums over anchors are normalised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossNormalization {
    /// Positive terms averaged over the head's positives, the negative term over its
    /// negatives (default; see the module doc).
    MeanPerTerm,
    /// Every term summed over anchors and divided by the batch size.
    SumPerImage,
}

/// Loss hyper-parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossConfig {
    /// Weight `lambda_n` of the negative objectness / graspability term. Default 100.
    pub lambda_noobj: f64,
    /// Focal loss or cross-entropy. Default focal.
    pub class_loss: ClassLoss,
    /// Focal loss `gamma`. Default 2.
    pub focal_gamma: f64,
    /// YOLOv3's ignore rule: a non-positive anchor whose best match with a label centred
    /// in its cell ([`HeadTargets::best_match`]) is above this is not a negative.
    /// Default `None`: every non-positive anchor is a negative, as the paper writes.
    pub ignore_iou: Option<f64>,
    /// Normalisation. Default [`LossNormalization::MeanPerTerm`].
    pub normalization: LossNormalization,
}

impl Default for LossConfig {
    fn default() -> Self {
        Self {
            lambda_noobj: 100.0,
            class_loss: ClassLoss::Focal,
            focal_gamma: 2.0,
            ignore_iou: None,
            normalization: LossNormalization::MeanPerTerm,
        }
    }
}

impl LossConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.lambda_noobj.is_finite() && self.lambda_noobj >= 0.0) {
            return Err(ModelError::config(
                "loss.lambda_noobj",
                format!("must be >= 0, got {}", self.lambda_noobj),
            ));
        }
        if !(self.focal_gamma.is_finite() && self.focal_gamma >= 0.0) {
            return Err(ModelError::config(
                "loss.focal_gamma",
                format!("must be >= 0, got {}", self.focal_gamma),
            ));
        }
        if let Some(t) = self.ignore_iou
            && !(0.0..=1.0).contains(&t)
        {
            return Err(ModelError::config(
                "loss.ignore_iou",
                format!("must be in [0, 1], got {t}"),
            ));
        }
        Ok(())
    }

    fn gamma(&self) -> f64 {
        match self.class_loss {
            ClassLoss::Focal => self.focal_gamma,
            ClassLoss::CrossEntropy => 0.0,
        }
    }
}

/// The value of every term, as it enters the total (the negative terms include
/// `lambda_n`); 0 for a head the model does not have or a term without positives.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LossValues {
    /// OD box.
    pub od_box: f32,
    /// OD `-log pr` on positives.
    pub od_objectness: f32,
    /// OD `lambda_n * -log(1 - pr)` on negatives.
    pub od_no_object: f32,
    /// OD class.
    pub od_class: f32,
    /// FC.
    pub od_fc: f32,
    /// CC.
    pub od_cc: f32,
    /// GD box.
    pub gd_box: f32,
    /// GD angle offset.
    pub gd_theta: f32,
    /// GD `-log pr` on positives.
    pub gd_graspability: f32,
    /// GD `lambda_n * -log(1 - pr)` on negatives.
    pub gd_no_grasp: f32,
    /// GD class.
    pub gd_class: f32,
    /// Sum of all terms.
    pub total: f32,
}

impl LossValues {
    /// Every value with its name (for logs and CSV columns), the total last.
    pub fn named(&self) -> [(&'static str, f32); 12] {
        [
            ("od_box", self.od_box),
            ("od_objectness", self.od_objectness),
            ("od_no_object", self.od_no_object),
            ("od_class", self.od_class),
            ("od_fc", self.od_fc),
            ("od_cc", self.od_cc),
            ("gd_box", self.gd_box),
            ("gd_theta", self.gd_theta),
            ("gd_graspability", self.gd_graspability),
            ("gd_no_grasp", self.gd_no_grasp),
            ("gd_class", self.gd_class),
            ("total", self.total),
        ]
    }
}

/// The loss of a batch: the total to call `backward` on, and every term's value.
#[derive(Debug, Clone)]
pub struct LossTerms {
    /// Total loss, shape `[1]`, on the outputs' device (autodiff when training).
    pub total: Tensor<1>,
    /// Each term's value (read back once).
    pub values: LossValues,
}

/// Numerically stable `ln(1 + e^x)`.
fn softplus<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    relu(x.clone()) + x.abs().neg().exp().log1p()
}

/// `base^gamma` for `base` in `[0, 1]` and `gamma > 0`.
fn pow_gamma<const D: usize>(base: Tensor<D>, gamma: f64) -> Tensor<D> {
    if gamma == 2.0 {
        base.square()
    } else {
        base.clamp_min(0.0).powf_scalar(gamma)
    }
}

/// Binary focal loss (binary cross-entropy for gamma 0) summed over all elements.
fn binary_focal_sum(logits: Tensor<2>, targets: Tensor<2>, gamma: f64) -> Tensor<1> {
    let mut pos = softplus(logits.clone().neg()); // -log p
    let mut neg = softplus(logits.clone()); // -log(1 - p)
    if gamma > 0.0 {
        let p = sigmoid(logits);
        pos = pos * pow_gamma(p.ones_like() - p.clone(), gamma);
        neg = neg * pow_gamma(p, gamma);
    }
    let ones = targets.ones_like();
    (targets.clone() * pos + (ones - targets) * neg).sum()
}

/// Softmax focal loss (cross-entropy for gamma 0) summed over rows.
fn softmax_focal_sum(logits: Tensor<2>, onehot: Tensor<2>, gamma: f64) -> Tensor<1> {
    let logp = log_softmax(logits, 1);
    let mut nll = logp.clone().neg();
    if gamma > 0.0 {
        nll = nll * pow_gamma(logp.ones_like() - logp.exp(), gamma);
    }
    (onehot * nll).sum()
}

/// The head's outputs as one `[N, V]` matrix in the targets' flat order.
fn flatten(
    outputs: &[Tensor<4>],
    scales: &[ScaleLayout],
    values: usize,
    batch: usize,
    head: &str,
) -> Result<Tensor<2>, ModelError> {
    if outputs.len() != scales.len() {
        return Err(ModelError::Outputs(format!(
            "{head}: {} output scales, targets have {}",
            outputs.len(),
            scales.len()
        )));
    }
    let mut parts = Vec::with_capacity(outputs.len());
    for (i, (o, l)) in outputs.iter().zip(scales).enumerate() {
        let want = [batch, l.anchors * values, l.grid_h, l.grid_w];
        if o.dims() != want {
            return Err(ModelError::Outputs(format!(
                "{head} scale {i}: output {:?}, targets expect {want:?} (input size or \
                 batch differs from the targets')",
                o.dims()
            )));
        }
        let n = l.len(batch);
        parts.push(
            o.clone()
                .reshape([batch, l.anchors, values, l.grid_h, l.grid_w])
                .permute([0, 1, 3, 4, 2])
                .reshape([n, values]),
        );
    }
    Ok(if parts.len() == 1 {
        parts.remove(0)
    } else {
        Tensor::cat(parts, 0)
    })
}

/// The terms of one head, unweighted by lambda_n except the negative term.
struct HeadLoss {
    boxes: Tensor<1>,
    objectness: Tensor<1>,
    no_object: Tensor<1>,
    class: Option<Tensor<1>>,
    theta: Option<Tensor<1>>,
    fc: Option<Tensor<1>>,
    cc: Option<Tensor<1>>,
}

fn head_loss(
    flat: Tensor<2>,
    t: &HeadTargets,
    batch: usize,
    activation: ClassActivation,
    cfg: &LossConfig,
) -> HeadLoss {
    let device = flat.device();
    let layout = &t.layout;
    let n = t.num_anchors;
    let zero = || Tensor::<1>::zeros([1], &device);
    // ---- negatives
    let score = layout.score..layout.score + 1;
    let logit = flat.clone().slice([0..n, score.clone()]).reshape([n]);
    let mut neg_weight = t.positive_mask.ones_like() - t.positive_mask.clone();
    if let Some(thr) = cfg.ignore_iou {
        neg_weight = neg_weight * t.best_match.clone().lower_equal_elem(thr).float();
    }
    let neg_count = neg_weight.clone().sum();
    let mut no_object = (softplus(logit) * neg_weight).sum();
    no_object = match cfg.normalization {
        LossNormalization::MeanPerTerm => no_object.div(neg_count.clamp_min(1.0)),
        LossNormalization::SumPerImage => no_object.div_scalar(batch as f64),
    };
    no_object = no_object.mul_scalar(cfg.lambda_noobj);
    let Some(pos) = &t.positives else {
        return HeadLoss {
            boxes: zero(),
            objectness: zero(),
            no_object,
            class: None,
            theta: None,
            fc: None,
            cc: None,
        };
    };
    // ---- positives
    let p = pos.count;
    let norm = match cfg.normalization {
        LossNormalization::MeanPerTerm => p as f64,
        LossNormalization::SumPerImage => batch as f64,
    };
    let rows = flat.select(0, pos.index.clone()); // [P, V]
    let xy = sigmoid(rows.clone().slice([0..p, layout.centre()]));
    let wh = rows.clone().slice([0..p, layout.size()]);
    let boxes = (Tensor::cat(vec![xy, wh], 1) - pos.boxes.clone())
        .square()
        .sum()
        .div_scalar(norm);
    let objectness = softplus(rows.clone().slice([0..p, score]).neg())
        .sum()
        .div_scalar(norm);
    let theta = pos.theta.as_ref().zip(layout.theta).map(|(th, channel)| {
        (rows
            .clone()
            .slice([0..p, channel..channel + 1])
            .reshape([p])
            - th.clone())
        .square()
        .sum()
        .div_scalar(norm)
    });
    let gamma = cfg.gamma();
    let class = pos.class.as_ref().map(|onehot| {
        let logits = rows.clone().slice([0..p, layout.class.clone()]);
        match activation {
            ClassActivation::Softmax => softmax_focal_sum(logits, onehot.clone(), gamma),
            ClassActivation::Sigmoid => binary_focal_sum(logits, onehot.clone(), gamma),
        }
        .div_scalar(norm)
    });
    let relation = |target: &Option<Tensor<2>>, channels: &Option<std::ops::Range<usize>>| {
        target.as_ref().zip(channels.clone()).map(|(y, channels)| {
            binary_focal_sum(rows.clone().slice([0..p, channels]), y.clone(), gamma)
                .div_scalar(norm)
        })
    };
    let fc = relation(&pos.fc, &layout.fc);
    let cc = relation(&pos.cc, &layout.cc);
    HeadLoss {
        boxes,
        objectness,
        no_object,
        class,
        theta,
        fc,
        cc,
    }
}

/// The loss of `outputs` against `targets` (built for the same batch and input size).
///
/// Errors when the outputs' shapes do not match the targets (another input size, batch
/// or configuration) or on a bad [`LossConfig`].
pub fn loss(
    outputs: &HeadOutputs,
    targets: &Targets,
    cfg: &LossConfig,
) -> Result<LossTerms, ModelError> {
    cfg.validate()?;
    let b = targets.batch;
    let act = targets.class_activation;
    let device = outputs
        .gd
        .first()
        .map(Tensor::device)
        .ok_or_else(|| ModelError::Outputs("no GD output".into()))?;
    let zero = || Tensor::<1>::zeros([1], &device);
    let od = match (&targets.od, outputs.od.is_empty()) {
        (Some(t), false) => {
            let flat = flatten(&outputs.od, &t.scales, t.layout.values, b, "OD")?;
            Some(head_loss(flat, t, b, act, cfg))
        }
        (None, true) => None,
        (Some(_), true) => {
            return Err(ModelError::Outputs(
                "targets have OD labels but the outputs no OD head".into(),
            ));
        }
        (None, false) => {
            return Err(ModelError::Outputs(
                "outputs have an OD head but the targets were built for GD only".into(),
            ));
        }
    };
    let gd_flat = flatten(
        &outputs.gd,
        &targets.gd.scales,
        targets.gd.layout.values,
        b,
        "GD",
    )?;
    let gd = head_loss(gd_flat, &targets.gd, b, act, cfg);

    let or_zero = |t: Option<Tensor<1>>| t.unwrap_or_else(zero);
    let (od_box, od_obj, od_noobj, od_class, od_fc, od_cc) = match od {
        Some(h) => (
            h.boxes,
            h.objectness,
            h.no_object,
            or_zero(h.class),
            or_zero(h.fc),
            or_zero(h.cc),
        ),
        None => (zero(), zero(), zero(), zero(), zero(), zero()),
    };
    let terms = vec![
        od_box,
        od_obj,
        od_noobj,
        od_class,
        od_fc,
        od_cc,
        gd.boxes,
        or_zero(gd.theta),
        gd.objectness,
        gd.no_object,
        or_zero(gd.class),
    ];
    let mut total = terms[0].clone();
    for t in &terms[1..] {
        total = total + t.clone();
    }
    let mut read = terms.iter().map(|t| t.clone().detach()).collect::<Vec<_>>();
    read.push(total.clone().detach());
    let v: Vec<f32> = Tensor::cat(read, 0)
        .try_into_vec_as::<f32>()
        .map_err(|e| ModelError::Outputs(format!("reading the loss back: {e:?}")))?;
    let g = |i: usize| v.get(i).copied().unwrap_or(f32::NAN);
    let values = LossValues {
        od_box: g(0),
        od_objectness: g(1),
        od_no_object: g(2),
        od_class: g(3),
        od_fc: g(4),
        od_cc: g(5),
        gd_box: g(6),
        gd_theta: g(7),
        gd_graspability: g(8),
        gd_no_grasp: g(9),
        gd_class: g(10),
        total: g(11),
    };
    Ok(LossTerms { total, values })
}
