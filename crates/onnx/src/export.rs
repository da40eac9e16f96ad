//! [`MultiTaskNet`] to an ONNX graph: every convolution with its batch norm folded in, the
//! same layer order and output layout as the burn network, weights as initializers.
//!
//! # The graph
//! - One input, `input`: `[batch, channels, height, width]` float32, NCHW, all three
//!   dimensions dynamic (`batch`, `height`, `width`; height and width multiples of 32, as
//!   the burn network). Its values are prepared as `mtgrasp_model::input` documents (colour
//!   / 255, depth relative to the median, clipped); the metadata says so.
//! - One output per head and scale, in [`output_names`]' order: `od_s32`, `od_s16`,
//!   `od_s8` (OD + reasoning, when the network has it), then `gd_s32`, `gd_s16`, ...
//!   (GD, in the order of `gd.scales`), each `[batch, anchors * values, h / s, w / s]`
//!   with the channel layout of [`mtgrasp_model::AnchorLayout`] (raw logits and offsets,
//!   exactly [`mtgrasp_model::HeadOutputs`]).
//! - Operators: `Conv` (batch norm folded: `w' = w * g / sqrt(v + eps)`, `b' = beta - m * g /
//!   sqrt(v + eps)`, computed in f64), `LeakyRelu`, `Add` (Darknet-53 residuals),
//!   `MaxPool` (Darknet-19), `Resize` (x2, `linear` + `half_pixel` for bilinear upsampling,
//!   `nearest` + `asymmetric` + `floor` for nearest) and `Concat`. Opsets 13 to 21
//!   (default 17): these operators have had the same meaning since opset 13.
//! - Metadata (`metadata_props`): [`META_CONFIG`] (the model configuration JSON, the same
//!   as in the weights file), [`META_INPUT`] (input size, channel names, scale, mean / std,
//!   depth normalisation, padding), [`META_CLASSES`] and [`META_OUTPUTS`] (each output's
//!   head, stride, anchors and channel layout).

use crate::OnnxError;
use crate::proto::*;
use burn::nn::conv::Conv2d;
use burn::nn::{BatchNorm, PaddingConfig2d};
use mtgrasp_model::config::scale_stride;
use mtgrasp_model::{
    AnchorLayout, Backbone, ConvBnLeaky, InputMode, ModelConfig, MultiTaskNet, PredictionHead,
    UpsampleMode,
};
use serde_json::json;
use std::path::Path;

/// Metadata key of the model configuration (JSON).
pub const META_CONFIG: &str = "mtgrasp.model_config";
/// Metadata key of the input description (JSON).
pub const META_INPUT: &str = "mtgrasp.input";
/// Metadata key of the class names (JSON list; empty in GD-only mode).
pub const META_CLASSES: &str = "mtgrasp.classes";
/// Metadata key of the outputs' description (JSON list, in output order).
pub const META_OUTPUTS: &str = "mtgrasp.outputs";
/// The input's name.
pub const INPUT_NAME: &str = "input";

/// The opsets the exporter writes.
pub const OPSETS: std::ops::RangeInclusive<i64> = 13..=21;

/// Export settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportOptions {
    /// ONNX opset of the default domain. Default 17; 13 to 21 allowed ([`OPSETS`]).
    pub opset: i64,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self { opset: 17 }
    }
}

/// The graph's output names, in order: OD scales (stride 32 first), then GD scales in the
/// order of `gd.scales`.
pub fn output_names(cfg: &ModelConfig) -> Vec<String> {
    let od = cfg.od_head().map_or(0, |o| o.anchors.len());
    (1..=od)
        .map(|s| format!("od_s{}", scale_stride(s)))
        .chain(
            cfg.gd
                .scales
                .iter()
                .map(|&s| format!("gd_s{}", scale_stride(s))),
        )
        .collect()
}

/// The network as an ONNX model.
pub fn export(net: &MultiTaskNet, opts: &ExportOptions) -> Result<ModelProto, OnnxError> {
    if !OPSETS.contains(&opts.opset) {
        return Err(OnnxError::Invalid(format!(
            "opset {} is not supported; use {} to {}",
            opts.opset,
            OPSETS.start(),
            OPSETS.end()
        )));
    }
    let cfg = net.config();
    let mut g = Builder::default();
    let feats = g.backbone(&net.backbone, "backbone")?;
    let neck = g.neck(net, feats)?;
    let names = output_names(cfg);
    let mut outputs = Vec::new();
    // (head, its input, its module path, its stride), in output order
    let mut heads: Vec<(&PredictionHead, &String, String, usize)> = Vec::new();
    for (i, head) in net.od_heads.iter().enumerate() {
        heads.push((head, &neck[i], format!("od_heads.{i}"), scale_stride(i + 1)));
    }
    for (j, (head, &s)) in net.gd_heads.iter().zip(&cfg.gd.scales).enumerate() {
        let f = neck
            .get(s - 1)
            .ok_or_else(|| OnnxError::Invalid(format!("GD scale {s} has no neck output")))?;
        heads.push((head, f, format!("gd_heads.{j}"), scale_stride(s)));
    }
    if heads.len() != names.len() {
        return Err(OnnxError::Invalid(format!(
            "{} heads but {} outputs in the configuration",
            heads.len(),
            names.len()
        )));
    }
    for ((head, x, prefix, stride), name) in heads.into_iter().zip(&names) {
        let f = g.conv_bn_leaky(x, &head.feature, &format!("{prefix}.feature"))?;
        let y = g.conv(
            &f,
            &head.output,
            None,
            &format!("{prefix}.output"),
            Some(name),
        )?;
        outputs.push(output_info(&y, head.output.weight.dims()[0], stride));
    }
    let graph = GraphProto {
        node: g.nodes,
        name: "mtgrasp".into(),
        initializer: g.initializers,
        doc_string: "mtgrasp multi-task network (batch norm folded)".into(),
        input: vec![value_info_input(cfg.input.mode.channels())],
        output: outputs,
    };
    Ok(ModelProto {
        ir_version: IR_VERSION,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: opts.opset,
        }],
        producer_name: "mtgrasp".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        domain: "mtgrasp".into(),
        model_version: 1,
        doc_string: "Exported by `mtgrasp export`; see metadata_props for the input \
                     normalisation and the output layout."
            .into(),
        graph: Some(graph),
        metadata_props: metadata(cfg)?,
    })
}

/// The model's protobuf bytes.
pub fn to_bytes(model: &ModelProto) -> Vec<u8> {
    prost::Message::encode_to_vec(model)
}

/// Exports `net` to `path` atomically, through the workspace's one atomic writer
/// ([`mtgrasp_data::atomic::write_atomic_bytes`]: a temporary file in the same folder, then
/// rename; the permissions of any file the process creates).
pub fn write_onnx(net: &MultiTaskNet, path: &Path, opts: &ExportOptions) -> Result<(), OnnxError> {
    let bytes = to_bytes(&export(net, opts)?);
    mtgrasp_data::atomic::write_atomic_bytes(path, &bytes).map_err(|e| OnnxError::Io {
        path: e.path,
        source: std::io::Error::other(e.message),
    })
}

fn metadata(cfg: &ModelConfig) -> Result<Vec<StringStringEntryProto>, OnnxError> {
    let channels: &[&str] = match cfg.input.mode {
        InputMode::Rgb => &["red", "green", "blue"],
        InputMode::Rgbd => &["red", "green", "blue", "depth"],
        InputMode::Rgd => &["red", "green", "depth"],
    };
    let input = json!({
        "name": INPUT_NAME,
        "layout": "NCHW",
        "size": cfg.input.size,
        "channels": channels,
        "mode": cfg.input.mode,
        "colour": "value / 255 (mean 0, std 1 on that scale: no further normalisation)",
        "mean": vec![0.0; channels.len()],
        "std": vec![1.0; channels.len()],
        "depth": format!(
            "metres minus the median valid depth of the visible part, divided by {} and \
             clipped to [-1, 1]; invalid depth and padding 0",
            cfg.input.depth_clip_m
        ),
        "depth_clip_m": cfg.input.depth_clip_m,
        "padding_colour": mtgrasp_model::input::PAD_COLOUR,
        "resize": cfg.input.resize,
    });
    let layout = |l: &AnchorLayout| {
        json!({
            "values": l.values,
            "boxes": [l.boxes.start, l.boxes.end],
            "theta": l.theta,
            "score": l.score,
            "class": [l.class.start, l.class.end],
            "fc": l.fc.as_ref().map(|r| [r.start, r.end]),
            "cc": l.cc.as_ref().map(|r| [r.start, r.end]),
        })
    };
    let names = output_names(cfg);
    let od_anchors = cfg.od_anchors_px();
    let gd_anchors = cfg.gd_anchors_px();
    let mut outputs = Vec::new();
    for (i, a) in od_anchors.iter().enumerate() {
        outputs.push(json!({
            "name": names[i],
            "head": "od",
            "stride": scale_stride(i + 1),
            "anchors_px": a,
            "layout": layout(&cfg.od_layout()),
        }));
    }
    for (j, &s) in cfg.gd.scales.iter().enumerate() {
        let anchors: Vec<_> = gd_anchors
            .get(j)
            .map(|v| v.iter().map(|a| format!("{a:?}")).collect())
            .unwrap_or_default();
        outputs.push(json!({
            "name": names[od_anchors.len() + j],
            "head": "gd",
            "stride": scale_stride(s),
            "anchors": anchors,
            "layout": layout(&cfg.gd_layout()),
        }));
    }
    let j = |v: serde_json::Value| v.to_string();
    let config = serde_json::to_string(cfg)
        .map_err(|e| OnnxError::Invalid(format!("model configuration to JSON: {e}")))?;
    Ok([
        (META_CONFIG, config),
        (META_INPUT, j(input)),
        (META_CLASSES, j(json!(cfg.classes))),
        (META_OUTPUTS, j(json!(outputs))),
    ]
    .into_iter()
    .map(|(k, v)| StringStringEntryProto {
        key: k.into(),
        value: v,
    })
    .collect())
}

fn value_info_input(channels: usize) -> ValueInfoProto {
    let dims = vec![
        Dimension {
            dim_value: None,
            dim_param: Some("batch".into()),
        },
        Dimension {
            dim_value: Some(channels as i64),
            dim_param: None,
        },
        Dimension {
            dim_value: None,
            dim_param: Some("height".into()),
        },
        Dimension {
            dim_value: None,
            dim_param: Some("width".into()),
        },
    ];
    ValueInfoProto {
        name: INPUT_NAME.into(),
        r#type: Some(tensor_type(dims)),
        doc_string: "prepared image, NCHW; see metadata mtgrasp.input".into(),
    }
}

/// An output `[batch, channels, height / stride, width / stride]`, the spatial sizes named
/// after the input's.
fn output_info(name: &str, channels: usize, stride: usize) -> ValueInfoProto {
    let param = |p: String| Dimension {
        dim_value: None,
        dim_param: Some(p),
    };
    let dims = vec![
        param("batch".into()),
        Dimension {
            dim_value: Some(channels as i64),
            dim_param: None,
        },
        param(format!("height/{stride}")),
        param(format!("width/{stride}")),
    ];
    ValueInfoProto {
        name: name.into(),
        r#type: Some(tensor_type(dims)),
        doc_string: format!("raw head outputs at stride {stride}; see metadata mtgrasp.outputs"),
    }
}

fn tensor_type(dims: Vec<Dimension>) -> TypeProto {
    TypeProto {
        tensor_type: Some(TypeProtoTensor {
            elem_type: DATA_TYPE_FLOAT,
            shape: Some(TensorShapeProto { dim: dims }),
        }),
    }
}

fn ints(name: &str, v: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: attribute_type::INTS,
        ints: v.to_vec(),
        ..Default::default()
    }
}

fn int(name: &str, v: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: attribute_type::INT,
        i: v,
        ..Default::default()
    }
}

fn float(name: &str, v: f32) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: attribute_type::FLOAT,
        f: v,
        ..Default::default()
    }
}

fn string(name: &str, v: &str) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: attribute_type::STRING,
        s: v.as_bytes().to_vec(),
        ..Default::default()
    }
}

fn values<const D: usize>(t: burn::Tensor<D>, what: &str) -> Result<Vec<f32>, OnnxError> {
    t.into_data()
        .try_to_vec::<f32>()
        .map_err(|e| OnnxError::Invalid(format!("reading {what}: {e:?}")))
}

/// burn's padding as ONNX `pads`: burn's `Explicit` is (top, left, bottom, right), ONNX's
/// (y begin, x begin, y end, x end), the same order. `Same` depends on the input size and is
/// not exported (the network does not use it).
fn onnx_pads(p: &PaddingConfig2d, name: &str) -> Result<[usize; 4], OnnxError> {
    match *p {
        PaddingConfig2d::Valid => Ok([0; 4]),
        PaddingConfig2d::Explicit(t, l, b, r) => Ok([t, l, b, r]),
        PaddingConfig2d::Same => Err(OnnxError::Invalid(format!(
            "{name}: 'same' padding is not exported"
        ))),
    }
}

/// Nodes and initializers, with unique names.
#[derive(Default)]
struct Builder {
    nodes: Vec<NodeProto>,
    initializers: Vec<TensorProto>,
}

impl Builder {
    fn node(
        &mut self,
        op: &str,
        inputs: &[&str],
        output: String,
        name: &str,
        attribute: Vec<AttributeProto>,
    ) -> String {
        self.nodes.push(NodeProto {
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.clone()],
            name: name.into(),
            op_type: op.into(),
            attribute,
            domain: String::new(),
        });
        output
    }

    fn initializer(&mut self, name: String, dims: &[usize], data: &[f32]) -> String {
        let raw_data = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.initializers.push(TensorProto {
            dims: dims.iter().map(|&d| d as i64).collect(),
            data_type: DATA_TYPE_FLOAT,
            name: name.clone(),
            raw_data,
        });
        name
    }

    /// A `Conv` node; `bn` = (scale, shift) per output channel folds a batch norm in.
    fn conv(
        &mut self,
        x: &str,
        conv: &Conv2d,
        bn: Option<(Vec<f64>, Vec<f64>)>,
        name: &str,
        output: Option<&str>,
    ) -> Result<String, OnnxError> {
        if conv.groups != 1 || conv.dilation != [1, 1] {
            return Err(OnnxError::Invalid(format!(
                "{name}: grouped or dilated convolutions are not exported"
            )));
        }
        let dims = conv.weight.val().dims();
        let [cout, cin, kh, kw] = dims;
        let w = values(conv.weight.val(), &format!("{name}.weight"))?;
        let bias = match &conv.bias {
            Some(b) => values(b.val(), &format!("{name}.bias"))?
                .into_iter()
                .map(f64::from)
                .collect(),
            None => vec![0.0; cout],
        };
        let per_out = cin * kh * kw;
        let (w, b): (Vec<f32>, Vec<f32>) = match bn {
            None => (w, bias.iter().map(|&v| v as f32).collect()),
            Some((scale, shift)) => {
                let w = w
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| (f64::from(v) * scale[i / per_out]) as f32)
                    .collect();
                let b = (0..cout)
                    .map(|c| (bias[c] * scale[c] + shift[c]) as f32)
                    .collect();
                (w, b)
            }
        };
        let pads = onnx_pads(&conv.padding, name)?;
        let wn = self.initializer(format!("{name}.weight"), &dims, &w);
        let bn_ = self.initializer(format!("{name}.bias"), &[cout], &b);
        let out = output.map_or_else(|| format!("{name}.out"), str::to_string);
        Ok(self.node(
            "Conv",
            &[x, &wn, &bn_],
            out,
            name,
            vec![
                ints("kernel_shape", &[kh as i64, kw as i64]),
                ints("strides", &conv.stride.map(|s| s as i64)),
                ints("pads", &pads.map(|p| p as i64)),
                ints("dilations", &[1, 1]),
                int("group", 1),
            ],
        ))
    }

    fn conv_bn_leaky(&mut self, x: &str, m: &ConvBnLeaky, name: &str) -> Result<String, OnnxError> {
        let folded = match &m.bn {
            // already folded (ConvBnLeaky::fold_batch_norm): the convolution carries the bias
            None => None,
            Some(bn) => Some(batch_norm_scale_shift(bn, name)?),
        };
        let c = self.conv(x, &m.conv, folded, &format!("{name}.conv"), None)?;
        Ok(self.node(
            "LeakyRelu",
            &[&c],
            format!("{name}.out"),
            &format!("{name}.leaky"),
            vec![float("alpha", m.negative_slope as f32)],
        ))
    }

    /// The backbone; returns the stride-8, -16 and -32 features.
    fn backbone(&mut self, b: &Backbone, p: &str) -> Result<[String; 3], OnnxError> {
        let mut outs = Vec::new();
        match b {
            Backbone::Darknet53(n) => {
                let p = format!("{p}.Darknet53");
                let mut x = self.conv_bn_leaky(INPUT_NAME, &n.stem, &format!("{p}.stem"))?;
                for (i, s) in n.stages.iter().enumerate() {
                    let sp = format!("{p}.stages.{i}");
                    x = self.conv_bn_leaky(&x, &s.down, &format!("{sp}.down"))?;
                    for (j, r) in s.blocks.iter().enumerate() {
                        let rp = format!("{sp}.blocks.{j}");
                        let y = self.conv_bn_leaky(&x, &r.reduce, &format!("{rp}.reduce"))?;
                        let y = self.conv_bn_leaky(&y, &r.expand, &format!("{rp}.expand"))?;
                        x = self.node(
                            "Add",
                            &[&x, &y],
                            format!("{rp}.out"),
                            &format!("{rp}.add"),
                            vec![],
                        );
                    }
                    outs.push(x.clone());
                }
            }
            Backbone::Darknet19(n) => {
                let p = format!("{p}.Darknet19");
                let mut x = INPUT_NAME.to_string();
                for (i, s) in n.stages.iter().enumerate() {
                    let sp = format!("{p}.stages.{i}");
                    if i > 0 {
                        let pads = onnx_pads(&n.pool.padding, &format!("{sp}.pool"))?;
                        x = self.node(
                            "MaxPool",
                            &[&x],
                            format!("{sp}.pool"),
                            &format!("{sp}.pool"),
                            vec![
                                ints("kernel_shape", &n.pool.kernel_size.map(|k| k as i64)),
                                ints("strides", &n.pool.stride.map(|k| k as i64)),
                                ints("pads", &pads.map(|k| k as i64)),
                                int("ceil_mode", i64::from(n.pool.ceil_mode)),
                            ],
                        );
                    }
                    for (j, c) in s.convs.iter().enumerate() {
                        x = self.conv_bn_leaky(&x, c, &format!("{sp}.convs.{j}"))?;
                    }
                    outs.push(x.clone());
                }
            }
        }
        let n = outs.len();
        if n < 3 {
            return Err(OnnxError::Invalid(format!(
                "backbone has {n} stages, fewer than 3"
            )));
        }
        Ok([
            outs[n - 3].clone(),
            outs[n - 2].clone(),
            outs[n - 1].clone(),
        ])
    }

    /// The neck's outputs, scale 1 (stride 32) first.
    fn neck(&mut self, net: &MultiTaskNet, f: [String; 3]) -> Result<Vec<String>, OnnxError> {
        let neck = &net.neck;
        let lateral = [&f[2], &f[1], &f[0]];
        let scales = self.initializer("neck.upsample_scales".into(), &[4], &[1.0, 1.0, 2.0, 2.0]);
        let mut outs: Vec<String> = Vec::new();
        for (i, set) in neck.sets.iter().enumerate() {
            let sp = format!("neck.sets.{i}");
            let mut x = if i == 0 {
                lateral[0].clone()
            } else {
                let lp = format!("neck.laterals.{}", i - 1);
                let l = neck.laterals.get(i - 1).ok_or_else(|| {
                    OnnxError::Invalid(format!("neck scale {i} has no lateral convolution"))
                })?;
                let y = self.conv_bn_leaky(&outs[i - 1], l, &lp)?;
                let attrs = match neck.upsample {
                    UpsampleMode::Bilinear => vec![
                        string("mode", "linear"),
                        string("coordinate_transformation_mode", "half_pixel"),
                    ],
                    UpsampleMode::Nearest => vec![
                        string("mode", "nearest"),
                        string("coordinate_transformation_mode", "asymmetric"),
                        string("nearest_mode", "floor"),
                    ],
                };
                let up = self.node(
                    "Resize",
                    &[&y, "", &scales],
                    format!("{lp}.up"),
                    &format!("{lp}.upsample"),
                    attrs,
                );
                self.node(
                    "Concat",
                    &[&up, lateral[i]],
                    format!("{sp}.in"),
                    &format!("{sp}.concat"),
                    vec![int("axis", 1)],
                )
            };
            for (j, c) in set.convs.iter().enumerate() {
                x = self.conv_bn_leaky(&x, c, &format!("{sp}.convs.{j}"))?;
            }
            outs.push(x);
        }
        Ok(outs)
    }
}

/// A batch norm as a per-channel `(scale, shift)`: `scale = gamma / sqrt(var + eps)`,
/// `shift = beta - mean * scale`, in f64.
fn batch_norm_scale_shift(bn: &BatchNorm, name: &str) -> Result<(Vec<f64>, Vec<f64>), OnnxError> {
    let g = values(bn.gamma.val(), &format!("{name}.bn.gamma"))?;
    let beta = values(bn.beta.val(), &format!("{name}.bn.beta"))?;
    let mean = values(bn.running_mean.value(), &format!("{name}.bn.running_mean"))?;
    let var = values(bn.running_var.value(), &format!("{name}.bn.running_var"))?;
    let eps = bn.epsilon;
    let scale: Vec<f64> = g
        .iter()
        .zip(&var)
        .map(|(&g, &v)| f64::from(g) / (f64::from(v) + eps).sqrt())
        .collect();
    let shift: Vec<f64> = beta
        .iter()
        .zip(&mean)
        .zip(&scale)
        .map(|((&b, &m), &s)| f64::from(b) - f64::from(m) * s)
        .collect();
    if scale.iter().chain(&shift).any(|v| !v.is_finite()) {
        return Err(OnnxError::Invalid(format!(
            "{name}: batch norm statistics give a non-finite scale or shift"
        )));
    }
    Ok((scale, shift))
}
