//! YOLOv3-style target assignment: each ground truth to one anchor in the cell holding its
//! centre, encoded in the network's parametrisation.
//!
//! Rules (SPEC section 2, decisions documented here):
//! - **Objects**: every OD anchor of every scale is ranked by *shape IoU* with the box
//!   (both centred at the origin: `min(w, pw) min(h, ph) / (w h + pw ph - inter)`), best
//!   first, ties to the coarser scale then the lower anchor index. The object goes to the
//!   best one, in the cell of that scale holding its centre.
//! - **Grasps**: the orientation anchor is the nearest one modulo pi (ties to the lower
//!   index); the GD scales' size anchors are ranked by shape IoU of `(opening, jaw)` with
//!   the anchor's `(w, h)`; the grasp goes to the best one with that orientation, in the
//!   cell holding its centre. The angle target is `t_theta = wrap(theta - p_theta)` into
//!   `[-pi/2, pi/2)`, so `theta` and `theta + pi` give the same target (with the four
//!   paper orientations it lies in `[-pi/8, pi/8]`).
//! - **Encoding** (per positive): `s_x = x / stride - c_x`, `s_y = y / stride - c_y` (the
//!   targets of `sigmoid(t_x)`, `sigmoid(t_y)`, in `[0, 1]`), `t_w = ln(w / p_w)`,
//!   `t_h = ln(h / p_h)` with anchors in network pixels.
//! - **Collisions**: labels are taken in input order (objects, then grasps, image by
//!   image); when the chosen (anchor, cell) is already held, the label falls back to its
//!   next-ranked candidate (objects: the next anchor by shape IoU, at that anchor's scale;
//!   grasps: the next size anchor, same orientation). A label whose every candidate is held
//!   is dropped and counted in [`Targets::dropped`]. So the result is deterministic and no
//!   label overwrites another.
//! - Labels with a centre outside `[0, size)` are dropped (counted in `dropped`).
//! - For YOLOv3's optional "ignore" rule, each anchor also records the best match with any
//!   label centred in its cell (OD: shape IoU; GD: exact rotated-rectangle IoU of the
//!   anchor rectangle placed at the label's centre); [`crate::LossConfig::ignore_iou`]
//!   removes non-positive anchors above a threshold from the negatives.

use crate::ModelError;
use crate::config::{ClassActivation, GdAnchor, ModelConfig, scale_stride};
use crate::labels::{GraspLabel, Labels, ObjectLabel, multi_hot};
use crate::layout::AnchorLayout;
use burn::prelude::*;
use mtgrasp_geometry::{GraspRect, angle_diff_mod_pi, rect_iou, wrap_half_pi};

/// Which head a target belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadKind {
    /// Object detection + reasoning.
    Od,
    /// Grasp detection.
    Gd,
}

/// Where one prediction scale's anchors sit in a head's flattened anchor list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScaleLayout {
    /// Stride, network pixels per cell.
    pub stride: usize,
    /// Grid rows.
    pub grid_h: usize,
    /// Grid columns.
    pub grid_w: usize,
    /// Anchors per cell.
    pub anchors: usize,
    /// Index of this scale's first anchor in the head's flattened list.
    pub offset: usize,
}

impl ScaleLayout {
    /// Anchors of this scale over the whole batch.
    pub fn len(&self, batch: usize) -> usize {
        batch * self.anchors * self.grid_h * self.grid_w
    }

    /// Flat index of (image, anchor, row, column): `offset + ((b * A + a) * H + gy) * W + gx`,
    /// the order of the output reshaped `[B, A, V, H, W] -> [B, A, H, W, V]`.
    pub fn flat(&self, b: usize, a: usize, gy: usize, gx: usize) -> usize {
        self.offset + ((b * self.anchors + a) * self.grid_h + gy) * self.grid_w + gx
    }

    /// Cell holding a point (network pixels), clamped to the grid.
    fn cell(&self, x: f64, y: f64) -> (usize, usize) {
        let gx = ((x / self.stride as f64).floor().max(0.0) as usize).min(self.grid_w - 1);
        let gy = ((y / self.stride as f64).floor().max(0.0) as usize).min(self.grid_h - 1);
        (gx, gy)
    }
}

/// One ground truth placed on an anchor (the CPU record of the assignment).
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// OD or GD.
    pub head: HeadKind,
    /// Image in the batch.
    pub image: usize,
    /// Index of the label in that image's `objects` (OD) or `grasps` (GD).
    pub label: usize,
    /// Scale index within the head (0 = its first scale).
    pub scale: usize,
    /// Anchor index within the scale.
    pub anchor: usize,
    /// Cell column.
    pub cell_x: usize,
    /// Cell row.
    pub cell_y: usize,
    /// Flat index in the head's anchor list ([`ScaleLayout::flat`]).
    pub flat: usize,
    /// Encoded box `[s_x, s_y, t_w, t_h]` (see the module doc).
    pub boxes: [f64; 4],
    /// Encoded angle offset `t_theta`, radians (GD; 0 for OD).
    pub theta: f64,
    /// Class of the label (`None` for a GD-only grasp).
    pub class: Option<usize>,
    /// FC multi-hot target, `C + 1` values (OD only).
    pub fc: Option<Vec<f32>>,
    /// CC multi-hot target, `C + 1` values (OD only).
    pub cc: Option<Vec<f32>>,
}

/// Device tensors for the positives of one head (`P` of them).
#[derive(Debug, Clone)]
pub struct PositiveTargets {
    /// `P`.
    pub count: usize,
    /// Flat anchor indices `[P]`.
    pub index: Tensor<1, Int>,
    /// Encoded boxes `[P, 4]`.
    pub boxes: Tensor<2>,
    /// Angle offsets `[P]` (GD only).
    pub theta: Option<Tensor<1>>,
    /// One-hot classes `[P, C]` (when the head predicts classes).
    pub class: Option<Tensor<2>>,
    /// FC multi-hot `[P, C + 1]` (OD only).
    pub fc: Option<Tensor<2>>,
    /// CC multi-hot `[P, C + 1]` (OD only).
    pub cc: Option<Tensor<2>>,
}

/// Targets of one head over the batch.
#[derive(Debug, Clone)]
pub struct HeadTargets {
    /// The head's scales, in output order.
    pub scales: Vec<ScaleLayout>,
    /// Total anchors `N` over scales, cells and batch.
    pub num_anchors: usize,
    /// The channel layout of one anchor in the head's output.
    pub layout: AnchorLayout,
    /// The positives (`None` when no label was assigned).
    pub positives: Option<PositiveTargets>,
    /// 1 at positive anchors, 0 elsewhere, `[N]`.
    pub positive_mask: Tensor<1>,
    /// Best match of each anchor with a label centred in its cell, `[N]` (0 where none).
    pub best_match: Tensor<1>,
}

/// Everything the loss needs for one batch, plus the CPU record of the assignment.
#[derive(Debug, Clone)]
pub struct Targets {
    /// Batch size.
    pub batch: usize,
    /// Number of classes `C`.
    pub num_classes: usize,
    /// Class activation the loss must match.
    pub class_activation: ClassActivation,
    /// OD targets (`None` in GD-only mode).
    pub od: Option<HeadTargets>,
    /// GD targets.
    pub gd: HeadTargets,
    /// Every placed label.
    pub assignments: Vec<Assignment>,
    /// Labels that could not be placed (centre outside the input, or every candidate
    /// anchor already held).
    pub dropped: usize,
}

/// Shape IoU of two boxes centred at the same point.
pub fn shape_iou(w: f64, h: f64, pw: f64, ph: f64) -> f64 {
    let inter = w.min(pw).max(0.0) * h.min(ph).max(0.0);
    let union = w * h + pw * ph - inter;
    if union > 0.0 && inter.is_finite() {
        inter / union
    } else {
        0.0
    }
}

/// The layouts of the OD scales (empty in GD-only mode) and GD scales for an input of
/// `cfg.input.size`.
pub fn head_layouts(cfg: &ModelConfig, batch: usize) -> (Vec<ScaleLayout>, Vec<ScaleLayout>) {
    let size = cfg.input.size;
    let mut od = Vec::new();
    let mut offset = 0;
    if let Some(head) = cfg.od_head() {
        for (i, a) in head.anchors.iter().enumerate() {
            let stride = scale_stride(i + 1);
            let l = ScaleLayout {
                stride,
                grid_h: size / stride,
                grid_w: size / stride,
                anchors: a.len(),
                offset,
            };
            offset += l.len(batch);
            od.push(l);
        }
    }
    let mut gd = Vec::new();
    let mut offset = 0;
    let per_size = cfg.gd.orientations_deg.len();
    for (&s, sizes) in cfg.gd.scales.iter().zip(&cfg.gd.size_anchors) {
        let stride = scale_stride(s);
        let l = ScaleLayout {
            stride,
            grid_h: size / stride,
            grid_w: size / stride,
            anchors: sizes.len() * per_size,
            offset,
        };
        offset += l.len(batch);
        gd.push(l);
    }
    (od, gd)
}

/// Per-positive CPU data before it becomes tensors.
#[derive(Default)]
struct HeadBuild {
    index: Vec<i64>,
    boxes: Vec<f32>,
    theta: Vec<f32>,
    class: Vec<f32>,
    fc: Vec<f32>,
    cc: Vec<f32>,
    taken: std::collections::HashSet<usize>,
    best: Vec<f32>,
}

/// The anchor and cell a label was placed on.
struct Slot {
    scale: usize,
    anchor: usize,
    cell_x: usize,
    cell_y: usize,
    flat: usize,
    /// `[s_x, s_y]`: the centre's offset in its cell, in `[0, 1]`.
    offset: [f64; 2],
}

impl HeadBuild {
    /// Places a label centred at `(x, y)` (network pixels) of batch image `b` on the first
    /// of its `(match, scale, anchor)` candidates, ranked best first (a stable sort: ties
    /// keep their order), whose anchor in the cell holding the centre is still free, and
    /// marks it taken. `None` when every candidate is held.
    fn claim(
        &mut self,
        candidates: &mut [(f64, usize, usize)],
        layouts: &[ScaleLayout],
        b: usize,
        x: f64,
        y: f64,
    ) -> Option<Slot> {
        candidates.sort_by(|p, q| q.0.total_cmp(&p.0));
        let &(_, scale, anchor) = candidates.iter().find(|&&(_, s, a)| {
            let lay = &layouts[s];
            let (gx, gy) = lay.cell(x, y);
            !self.taken.contains(&lay.flat(b, a, gy, gx))
        })?;
        let lay = &layouts[scale];
        let (cell_x, cell_y) = lay.cell(x, y);
        let flat = lay.flat(b, anchor, cell_y, cell_x);
        self.taken.insert(flat);
        let st = lay.stride as f64;
        Some(Slot {
            scale,
            anchor,
            cell_x,
            cell_y,
            flat,
            offset: [
                (x / st - cell_x as f64).clamp(0.0, 1.0),
                (y / st - cell_y as f64).clamp(0.0, 1.0),
            ],
        })
    }

    /// Records a positive's anchor and encoded box.
    fn push_positive(&mut self, flat: usize, boxes: &[f64; 4]) {
        self.index.push(flat as i64);
        self.boxes.extend(boxes.iter().map(|&v| v as f32));
    }
}

/// `n` zeros with a 1 at `class`.
fn one_hot(class: usize, n: usize) -> Vec<f32> {
    let mut v = vec![0.0; n];
    v[class] = 1.0;
    v
}

/// The error for label `i` (`what`: "object" / "grasp") of batch image `b`.
fn bad_label(b: usize, what: &str, i: usize, msg: String) -> ModelError {
    ModelError::Input(format!("labels of batch image {b}: {what} {i}: {msg}"))
}

/// Checks an object label: a valid box, and every class index (own, FC, CC) among the
/// model's `n_classes`.
fn check_object(b: usize, i: usize, o: &ObjectLabel, n_classes: usize) -> Result<(), ModelError> {
    o.bbox
        .validate()
        .map_err(|e| bad_label(b, "object", i, e.to_string()))?;
    if o.class >= n_classes
        || o.parent_classes
            .iter()
            .chain(&o.child_classes)
            .any(|&c| c >= n_classes)
    {
        return Err(bad_label(
            b,
            "object",
            i,
            format!("class index outside the model's {n_classes} classes"),
        ));
    }
    Ok(())
}

/// Checks a grasp label's rectangle, and returns its class when the model predicts
/// grasp classes (then it must have one among the model's `n_classes`).
fn check_grasp(
    b: usize,
    i: usize,
    g: &GraspLabel,
    cfg: &ModelConfig,
) -> Result<Option<usize>, ModelError> {
    g.rect
        .validate()
        .map_err(|e| bad_label(b, "grasp", i, e.to_string()))?;
    if !cfg.gd_has_class() {
        return Ok(None);
    }
    let n_classes = cfg.num_classes();
    match g.class {
        Some(c) if c < n_classes => Ok(Some(c)),
        Some(c) => Err(bad_label(
            b,
            "grasp",
            i,
            format!("class {c} outside the model's {n_classes} classes"),
        )),
        None => Err(bad_label(
            b,
            "grasp",
            i,
            "no class, but the model predicts grasp classes".into(),
        )),
    }
}

/// The orientation anchor nearest to `angle` modulo pi; ties to the lower index.
fn nearest_orientation(angle: f64, orientations: &[f64]) -> usize {
    let mut best = 0;
    for (o, &th) in orientations.iter().enumerate() {
        if angle_diff_mod_pi(angle, th) < angle_diff_mod_pi(angle, orientations[best]) {
            best = o;
        }
    }
    best
}

/// The assignment of one batch in progress: the model's anchors and layouts, and what
/// has been placed so far.
struct Assigner<'a> {
    cfg: &'a ModelConfig,
    batch: usize,
    od_layout: Vec<ScaleLayout>,
    gd_layout: Vec<ScaleLayout>,
    od_anchors: Vec<Vec<[f64; 2]>>,
    gd_anchors: Vec<Vec<GdAnchor>>,
    /// Orientation anchors, radians.
    orientations: Vec<f64>,
    od: HeadBuild,
    gd: HeadBuild,
    assignments: Vec<Assignment>,
    dropped: usize,
}

impl<'a> Assigner<'a> {
    fn new(cfg: &'a ModelConfig, batch: usize) -> Self {
        let (od_layout, gd_layout) = head_layouts(cfg, batch);
        let total = |l: &[ScaleLayout]| l.iter().map(|s| s.len(batch)).sum::<usize>();
        let od = HeadBuild {
            best: vec![0.0; total(&od_layout)],
            ..HeadBuild::default()
        };
        let gd = HeadBuild {
            best: vec![0.0; total(&gd_layout)],
            ..HeadBuild::default()
        };
        Self {
            cfg,
            batch,
            od_layout,
            gd_layout,
            od_anchors: cfg.od_anchors_px(),
            gd_anchors: cfg.gd_anchors_px(),
            orientations: cfg
                .gd
                .orientations_deg
                .iter()
                .map(|d| d.to_radians())
                .collect(),
            od,
            gd,
            assignments: Vec::new(),
            dropped: 0,
        }
    }

    /// Whether a centre lies on the network input (else the label is dropped).
    fn inside(&self, x: f64, y: f64) -> bool {
        let size = self.cfg.input.size as f64;
        (0.0..size).contains(&x) && (0.0..size).contains(&y)
    }

    /// Places object label `i` of image `b` on the best-matching free OD anchor (shape
    /// IoU; ties to the coarser scale, then the lower anchor), or counts it dropped.
    fn assign_object(&mut self, b: usize, i: usize, o: &ObjectLabel) {
        let n_classes = self.cfg.num_classes();
        let c = o.bbox.centre();
        let (w, h) = (o.bbox.width(), o.bbox.height());
        if !self.inside(c.x, c.y) {
            self.dropped += 1;
            return;
        }
        let mut cands: Vec<(f64, usize, usize)> = Vec::new();
        for (s, list) in self.od_anchors.iter().enumerate() {
            let lay = &self.od_layout[s];
            let (gx, gy) = lay.cell(c.x, c.y);
            for (a, p) in list.iter().enumerate() {
                let iou = shape_iou(w, h, p[0], p[1]);
                let f = lay.flat(b, a, gy, gx);
                self.od.best[f] = self.od.best[f].max(iou as f32);
                cands.push((iou, s, a));
            }
        }
        // best first; ties to the coarser scale, then the lower anchor (stable sort)
        let Some(slot) = self.od.claim(&mut cands, &self.od_layout, b, c.x, c.y) else {
            self.dropped += 1;
            return;
        };
        let p = self.od_anchors[slot.scale][slot.anchor];
        let boxes = [
            slot.offset[0],
            slot.offset[1],
            (w / p[0]).ln(),
            (h / p[1]).ln(),
        ];
        self.od.push_positive(slot.flat, &boxes);
        self.od.class.extend(one_hot(o.class, n_classes));
        let fc = multi_hot(&o.parent_classes, n_classes);
        let cc = multi_hot(&o.child_classes, n_classes);
        self.od.fc.extend_from_slice(&fc);
        self.od.cc.extend_from_slice(&cc);
        self.assignments.push(Assignment {
            head: HeadKind::Od,
            image: b,
            label: i,
            scale: slot.scale,
            anchor: slot.anchor,
            cell_x: slot.cell_x,
            cell_y: slot.cell_y,
            flat: slot.flat,
            boxes,
            theta: 0.0,
            class: Some(o.class),
            fc: Some(fc),
            cc: Some(cc),
        });
    }

    /// Places grasp label `i` of image `b` (of grasp class `class`) on the free GD anchor
    /// of the nearest orientation whose size matches best, or counts it dropped.
    fn assign_grasp(&mut self, b: usize, i: usize, g: &GraspLabel, class: Option<usize>) {
        let r = g.rect;
        if !self.inside(r.cx, r.cy) {
            self.dropped += 1;
            return;
        }
        let per_size = self.orientations.len();
        let o_best = nearest_orientation(r.angle, &self.orientations);
        let mut cands: Vec<(f64, usize, usize)> = Vec::new();
        for (s, list) in self.gd_anchors.iter().enumerate() {
            let lay = &self.gd_layout[s];
            let (gx, gy) = lay.cell(r.cx, r.cy);
            for (a, p) in list.iter().enumerate() {
                let f = lay.flat(b, a, gy, gx);
                let m = anchor_rect_iou(&r, p);
                self.gd.best[f] = self.gd.best[f].max(m as f32);
                if a % per_size == o_best {
                    cands.push((shape_iou(r.width, r.height, p.width, p.height), s, a));
                }
            }
        }
        let Some(slot) = self.gd.claim(&mut cands, &self.gd_layout, b, r.cx, r.cy) else {
            self.dropped += 1;
            return;
        };
        let p = self.gd_anchors[slot.scale][slot.anchor];
        let boxes = [
            slot.offset[0],
            slot.offset[1],
            (r.width / p.width).ln(),
            (r.height / p.height).ln(),
        ];
        let theta = wrap_half_pi(r.angle - p.theta);
        self.gd.push_positive(slot.flat, &boxes);
        self.gd.theta.push(theta as f32);
        if let Some(c) = class {
            self.gd.class.extend(one_hot(c, self.cfg.num_classes()));
        }
        self.assignments.push(Assignment {
            head: HeadKind::Gd,
            image: b,
            label: i,
            scale: slot.scale,
            anchor: slot.anchor,
            cell_x: slot.cell_x,
            cell_y: slot.cell_y,
            flat: slot.flat,
            boxes,
            theta,
            class,
            fc: None,
            cc: None,
        });
    }

    /// The targets as tensors on `device`.
    fn finish(self, device: &Device) -> Targets {
        let cfg = self.cfg;
        let od = cfg.od_head().map(|_| {
            finish(
                self.od,
                self.od_layout,
                cfg.od_layout(),
                HeadKind::Od,
                device,
            )
        });
        let gd = finish(
            self.gd,
            self.gd_layout,
            cfg.gd_layout(),
            HeadKind::Gd,
            device,
        );
        Targets {
            batch: self.batch,
            num_classes: cfg.num_classes(),
            class_activation: cfg.class_activation,
            od,
            gd,
            assignments: self.assignments,
            dropped: self.dropped,
        }
    }
}

/// Assigns the labels of a batch (one [`Labels`] per image, network-input pixels of a
/// `cfg.input.size` input) to anchors and builds the loss targets on `device`.
///
/// Steps, per image: check and place each object label on an OD anchor (a GD-only model
/// ignores object labels), then each grasp label on a GD anchor; then the targets become
/// tensors. A label whose centre lies off the input, or whose every candidate anchor is
/// already taken, is dropped and counted ([`Targets::dropped`]).
///
/// Errors on a class index outside the model's classes, a GD label without class when the
/// model predicts GD classes, and non-finite or degenerate boxes / rectangles (each error
/// names the image and label).
pub fn build_targets(
    labels: &[Labels],
    cfg: &ModelConfig,
    device: &Device,
) -> Result<Targets, ModelError> {
    cfg.validate()?;
    let batch = labels.len();
    if batch == 0 {
        return Err(ModelError::Input("build_targets: empty batch".into()));
    }
    let n_classes = cfg.num_classes();
    let mut assigner = Assigner::new(cfg, batch);
    for (b, l) in labels.iter().enumerate() {
        if cfg.od_head().is_some() {
            for (i, o) in l.objects.iter().enumerate() {
                check_object(b, i, o, n_classes)?;
                assigner.assign_object(b, i, o);
            }
        }
        for (i, g) in l.grasps.iter().enumerate() {
            let class = check_grasp(b, i, g, cfg)?;
            assigner.assign_grasp(b, i, g, class);
        }
    }
    Ok(assigner.finish(device))
}

/// Rotated IoU of a label rectangle and an anchor rectangle placed at its centre.
fn anchor_rect_iou(r: &GraspRect, p: &GdAnchor) -> f64 {
    rect_iou(r, &GraspRect::new(r.cx, r.cy, p.width, p.height, p.theta))
}

fn finish(
    h: HeadBuild,
    scales: Vec<ScaleLayout>,
    layout: AnchorLayout,
    kind: HeadKind,
    device: &Device,
) -> HeadTargets {
    let n_classes = layout.classes();
    // FC / CC have one entry per object class plus "none".
    let relation_values = layout.fc.as_ref().map_or(0, |r| r.len());
    let n = h.best.len();
    let p = h.index.len();
    let mut mask = vec![0.0f32; n];
    for &i in &h.index {
        mask[i as usize] = 1.0;
    }
    let positives = (p > 0).then(|| {
        let t2 = |v: Vec<f32>, cols: usize| {
            Tensor::<2>::from_data(TensorData::new(v, [p, cols]), device)
        };
        PositiveTargets {
            count: p,
            index: Tensor::<1, Int>::from_data(TensorData::new(h.index, [p]), device),
            boxes: t2(h.boxes, 4),
            theta: (kind == HeadKind::Gd)
                .then(|| Tensor::<1>::from_data(TensorData::new(h.theta, [p]), device)),
            class: (n_classes > 0).then(|| t2(h.class, n_classes)),
            fc: layout.fc.is_some().then(|| t2(h.fc, relation_values)),
            cc: layout.cc.is_some().then(|| t2(h.cc, relation_values)),
        }
    });
    HeadTargets {
        scales,
        num_anchors: n,
        layout,
        positives,
        positive_mask: Tensor::from_data(TensorData::new(mask, [n]), device),
        best_match: Tensor::from_data(TensorData::new(h.best, [n]), device),
    }
}

/// The raw outputs a perfect network would produce for `targets`: every positive anchor
/// encodes its label exactly (`t_x = logit(s_x)` with `s_x` kept `1e-6` inside `(0, 1)`,
/// `t_w = ln(w / p_w)`, `t_theta` as assigned), objectness / graspability and class, FC,
/// CC logits are `+confidence` where the target is 1 and `-confidence` elsewhere, and
/// every other anchor has objectness `-confidence`.
///
/// Decoding it gives back the ground truth and its loss is near the minimum: this is how
/// the tests prove that assignment, decoding and loss agree.
pub fn ideal_outputs(
    targets: &Targets,
    cfg: &ModelConfig,
    confidence: f32,
    device: &Device,
) -> Result<crate::HeadOutputs, ModelError> {
    cfg.validate()?;
    let b = targets.batch;
    let logit = |s: f64| {
        let s = s.clamp(1e-6, 1.0 - 1e-6);
        (s / (1.0 - s)).ln() as f32
    };
    let sign = |on: bool| if on { confidence } else { -confidence };
    let build = |head: &HeadTargets, kind: HeadKind| -> Vec<Tensor<4>> {
        let layout = &head.layout;
        let v = layout.values;
        let pr = layout.score;
        head.scales
            .iter()
            .enumerate()
            .map(|(si, l)| {
                let plane = l.grid_h * l.grid_w;
                let mut data = vec![0.0f32; b * l.anchors * v * plane];
                for img in 0..b {
                    for a in 0..l.anchors {
                        let base = (img * l.anchors + a) * v * plane;
                        data[base + pr * plane..base + (pr + 1) * plane].fill(-confidence);
                    }
                }
                for asg in targets
                    .assignments
                    .iter()
                    .filter(|x| x.head == kind && x.scale == si)
                {
                    let base = (asg.image * l.anchors + asg.anchor) * v * plane
                        + asg.cell_y * l.grid_w
                        + asg.cell_x;
                    let mut set = |k: usize, x: f32| data[base + k * plane] = x;
                    let [cx, cy] = [layout.centre().start, layout.centre().start + 1];
                    let [w, h] = [layout.size().start, layout.size().start + 1];
                    set(cx, logit(asg.boxes[0]));
                    set(cy, logit(asg.boxes[1]));
                    set(w, asg.boxes[2] as f32);
                    set(h, asg.boxes[3] as f32);
                    set(pr, confidence);
                    if let Some(t) = layout.theta {
                        set(t, asg.theta as f32);
                    }
                    for (c, k) in layout.class.clone().enumerate() {
                        set(k, sign(asg.class == Some(c)));
                    }
                    for (channels, hot) in [(&layout.fc, &asg.fc), (&layout.cc, &asg.cc)] {
                        if let (Some(channels), Some(hot)) = (channels, hot) {
                            for (k, &y) in channels.clone().zip(hot.iter()) {
                                set(k, sign(y > 0.5));
                            }
                        }
                    }
                }
                Tensor::from_data(
                    TensorData::new(data, [b, l.anchors * v, l.grid_h, l.grid_w]),
                    device,
                )
            })
            .collect()
    };
    Ok(crate::HeadOutputs {
        od: targets
            .od
            .as_ref()
            .map(|h| build(h, HeadKind::Od))
            .unwrap_or_default(),
        gd: build(&targets.gd, HeadKind::Gd),
    })
}
