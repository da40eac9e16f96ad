//! From raw outputs to [`ObjectDet`] / [`GraspDet`] (the inverse of target encoding).
//!
//! Per anchor at cell `(c_x, c_y)` of a scale with stride `s` (network pixels):
//! `x = (sigmoid(t_x) + c_x) s`, `y = (sigmoid(t_y) + c_y) s`, `w = p_w exp(t_w)`,
//! `h = p_h exp(t_h)`, `theta = p_theta + t_theta` (wrapped into `[-pi/2, pi/2)`),
//! class = softmax (or sigmoid, the ablation), FC / CC = sigmoid, objectness /
//! graspability = sigmoid. Each output tensor is read back once and decoded in plain Rust.

use crate::ModelError;
use crate::config::{ClassActivation, ModelConfig, scale_stride};
use crate::input::InputTransform;
use crate::layout::AnchorLayout;
use crate::net::HeadOutputs;
use burn::prelude::*;
use mtgrasp_detections::{GraspDet, ObjectDet};
use mtgrasp_geometry::{BBox, GraspRect, wrap_half_pi};

/// `t_w`, `t_h` are clamped to this before `exp` so that a wild output gives a huge but
/// finite box (e^20 anchors) instead of infinity.
const MAX_LOG_SCALE: f32 = 20.0;

/// The decoded detections of one image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detections {
    /// Object detections (empty in GD-only mode).
    pub objects: Vec<ObjectDet>,
    /// Grasp detections.
    pub grasps: Vec<GraspDet>,
}

impl Detections {
    /// The detections moved from network pixels to the original image's pixels.
    pub fn to_image(&self, t: &InputTransform) -> Self {
        Self {
            objects: self.objects.iter().map(|d| t.object_to_image(d)).collect(),
            grasps: self.grasps.iter().map(|d| t.grasp_to_image(d)).collect(),
        }
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Geometry is decoded in f64 (the outputs are f32) so that encode -> decode is exact to
/// well below a pixel at any input size.
fn sigmoid64(x: f32) -> f64 {
    1.0 / (1.0 + (-(x as f64)).exp())
}

fn exp_clamped(t: f32) -> f64 {
    (t.min(MAX_LOG_SCALE) as f64).exp()
}

fn class_probs(logits: &[f32], act: ClassActivation) -> Vec<f32> {
    match act {
        ClassActivation::Sigmoid => logits.iter().map(|&x| sigmoid(x)).collect(),
        ClassActivation::Softmax => {
            let m = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let e: Vec<f32> = logits.iter().map(|&x| (x - m).exp()).collect();
            let s: f32 = e.iter().sum();
            e.into_iter().map(|v| v / s).collect()
        }
    }
}

/// One output tensor read back: `[batch, anchors * values, h, w]`.
struct Raw {
    data: Vec<f32>,
    batch: usize,
    values: usize,
    h: usize,
    w: usize,
    anchors: usize,
}

impl Raw {
    fn read(t: &Tensor<4>, anchors: usize, values: usize, what: &str) -> Result<Self, ModelError> {
        let [batch, ch, h, w] = t.dims();
        if ch != anchors * values {
            return Err(ModelError::Outputs(format!(
                "{what}: {ch} channels, the configuration gives {anchors} anchors x {values} \
                 values"
            )));
        }
        let data = t
            .clone()
            .try_into_vec_as::<f32>()
            .map_err(|e| ModelError::Outputs(format!("{what}: reading the tensor: {e:?}")))?;
        Ok(Self {
            data,
            batch,
            values,
            h,
            w,
            anchors,
        })
    }

    /// The `values` numbers of (image, anchor, row, column).
    fn anchor(&self, b: usize, a: usize, gy: usize, gx: usize) -> impl Iterator<Item = f32> + '_ {
        let plane = self.h * self.w;
        let base = (b * self.anchors + a) * self.values * plane + gy * self.w + gx;
        (0..self.values).map(move |v| self.data[base + v * plane])
    }

    /// Calls `f(image, anchor, column, row, values)` for every anchor of every cell, image
    /// by image, anchor by anchor, row by row. Errors (naming `what` and the anchor) on
    /// the first NaN or infinite value.
    fn for_each_anchor(
        &self,
        what: &str,
        mut f: impl FnMut(usize, usize, usize, usize, &[f32]),
    ) -> Result<(), ModelError> {
        let mut buf = Vec::with_capacity(self.values);
        for b in 0..self.batch {
            for a in 0..self.anchors {
                for gy in 0..self.h {
                    for gx in 0..self.w {
                        buf.clear();
                        buf.extend(self.anchor(b, a, gy, gx));
                        if buf.iter().any(|v| !v.is_finite()) {
                            return Err(non_finite(what, b, a, gy, gx));
                        }
                        f(b, a, gx, gy, &buf);
                    }
                }
            }
        }
        Ok(())
    }
}

/// The box centre of an anchor in cell `(gx, gy)` of a scale with this stride, network
/// pixels: `((sigmoid(t_x) + c_x) s, (sigmoid(t_y) + c_y) s)`.
fn cell_centre(
    values: &[f32],
    layout: &AnchorLayout,
    gx: usize,
    gy: usize,
    stride: f64,
) -> (f64, f64) {
    let c = layout.centre().start;
    (
        (sigmoid64(values[c]) + gx as f64) * stride,
        (sigmoid64(values[c + 1]) + gy as f64) * stride,
    )
}

/// Decodes a batch of outputs into detections in network-input pixels, one
/// [`Detections`] per image.
///
/// `min_score` pre-filters: an anchor is kept only if its score (objectness or
/// graspability times the best class probability, as [`ObjectDet::score`] /
/// [`GraspDet::score`]) is at least `min_score`; 0 keeps every anchor. Errors when the
/// outputs do not have the configuration's shapes or contain NaN / infinite values (a
/// diverged network), naming the head and scale.
pub fn decode(
    outputs: &HeadOutputs,
    cfg: &ModelConfig,
    min_score: f32,
) -> Result<Vec<Detections>, ModelError> {
    let act = cfg.class_activation;
    let od_anchors = cfg.od_anchors_px();
    let gd_anchors = cfg.gd_anchors_px();
    if outputs.od.len() != od_anchors.len() || outputs.gd.len() != gd_anchors.len() {
        return Err(ModelError::Outputs(format!(
            "{} OD and {} GD output scales, the configuration has {} and {}",
            outputs.od.len(),
            outputs.gd.len(),
            od_anchors.len(),
            gd_anchors.len()
        )));
    }
    let batch = outputs
        .gd
        .first()
        .map(|t| t.dims()[0])
        .ok_or_else(|| ModelError::Outputs("no GD output".into()))?;
    let mut dets = vec![Detections::default(); batch];

    let od = cfg.od_layout();
    let (fc_channels, cc_channels) = (od.fc.clone().unwrap_or(0..0), od.cc.clone().unwrap_or(0..0));
    for (s, (t, anchors)) in outputs.od.iter().zip(&od_anchors).enumerate() {
        let what = format!("OD scale {}", s + 1);
        let raw = Raw::read(t, anchors.len(), od.values, &what)?;
        check_batch(&raw, batch, &what)?;
        let stride = scale_stride(s + 1) as f64;
        raw.for_each_anchor(&what, |b, a, gx, gy, buf| {
            let objectness = sigmoid(buf[od.score]);
            if objectness < min_score {
                return;
            }
            let class_probs = class_probs(&buf[od.class.clone()], act);
            let best = class_probs.iter().copied().fold(0.0f32, f32::max);
            if objectness * best < min_score {
                return;
            }
            let p = anchors[a];
            let (cx, cy) = cell_centre(buf, &od, gx, gy, stride);
            let [tw, th] = [buf[od.size().start], buf[od.size().start + 1]];
            let w = p[0] * exp_clamped(tw);
            let h = p[1] * exp_clamped(th);
            dets[b].objects.push(ObjectDet {
                bbox: BBox::from_centre(cx, cy, w, h),
                objectness,
                class_probs,
                fc: buf[fc_channels.clone()]
                    .iter()
                    .map(|&x| sigmoid(x))
                    .collect(),
                cc: buf[cc_channels.clone()]
                    .iter()
                    .map(|&x| sigmoid(x))
                    .collect(),
            });
        })?;
    }

    let gd = cfg.gd_layout();
    let theta_channel = gd.theta.unwrap_or(4);
    for (j, (t, anchors)) in outputs.gd.iter().zip(&gd_anchors).enumerate() {
        let scale = cfg.gd.scales[j];
        let what = format!("GD scale {scale}");
        let raw = Raw::read(t, anchors.len(), gd.values, &what)?;
        check_batch(&raw, batch, &what)?;
        let stride = scale_stride(scale) as f64;
        raw.for_each_anchor(&what, |b, a, gx, gy, buf| {
            let graspability = sigmoid(buf[gd.score]);
            if graspability < min_score {
                return;
            }
            let class_probs = if gd.classes() > 0 {
                class_probs(&buf[gd.class.clone()], act)
            } else {
                Vec::new()
            };
            let best = class_probs.iter().copied().fold(0.0f32, f32::max);
            if gd.classes() > 0 && graspability * best < min_score {
                return;
            }
            let p = &anchors[a];
            let (cx, cy) = cell_centre(buf, &gd, gx, gy, stride);
            let [tw, th] = [buf[gd.size().start], buf[gd.size().start + 1]];
            let w = p.width * exp_clamped(tw);
            let h = p.height * exp_clamped(th);
            let theta = wrap_half_pi(p.theta + buf[theta_channel] as f64);
            dets[b].grasps.push(GraspDet {
                rect: GraspRect::new(cx, cy, w, h, theta),
                graspability,
                class_probs,
            });
        })?;
    }
    Ok(dets)
}

fn check_batch(raw: &Raw, batch: usize, what: &str) -> Result<(), ModelError> {
    if raw.batch != batch {
        return Err(ModelError::Outputs(format!(
            "{what}: batch {} differs from the other outputs' {batch}",
            raw.batch
        )));
    }
    Ok(())
}

fn non_finite(what: &str, b: usize, a: usize, gy: usize, gx: usize) -> ModelError {
    ModelError::Outputs(format!(
        "{what}: NaN or infinite output at image {b}, anchor {a}, cell ({gx}, {gy}) — the \
         network has diverged or its weights are corrupt"
    ))
}
