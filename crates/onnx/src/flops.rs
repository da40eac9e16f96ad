//! The shapes through an exported graph, and its convolution FLOPs, for the benchmark's
//! GEMM floor and memory estimate.

use crate::OnnxError;
use crate::proto::{AttributeProto, ModelProto, NodeProto};
use std::collections::HashMap;

fn attr_ints<'a>(attrs: &'a [AttributeProto], name: &str) -> Option<&'a [i64]> {
    attrs
        .iter()
        .find(|a| a.name == name)
        .map(|a| a.ints.as_slice())
}

/// One node of an exported graph with the shapes that [`node_shapes`] found for it.
#[derive(Debug, Clone, Copy)]
pub struct NodeShape<'a> {
    /// The node.
    pub node: &'a NodeProto,
    /// Its first input, `[channels, height, width]` (the batch dimension left out).
    pub input: [i64; 3],
    /// Its output, `[channels, height, width]`.
    pub output: [i64; 3],
    /// A `Conv` node's weight dimensions `[c_out, c_in, k_h, k_w]`; `None` for the others.
    pub weight: Option<[i64; 4]>,
}

/// Every node of `model` (an [`crate::export`] graph) in order, with its input and output
/// shapes for a `height x width` input: the shape walk that the benchmark's FLOP count and
/// its memory estimate share. An unknown input, a `Conv` without a 4-D weight or a zero
/// stride is an error naming the node.
pub fn node_shapes(
    model: &ModelProto,
    height: usize,
    width: usize,
) -> Result<Vec<NodeShape<'_>>, OnnxError> {
    let graph = model
        .graph
        .as_ref()
        .ok_or_else(|| OnnxError::Invalid("the model has no graph".into()))?;
    let dims: HashMap<&str, &[i64]> = graph
        .initializer
        .iter()
        .map(|t| (t.name.as_str(), t.dims.as_slice()))
        .collect();
    let input = graph
        .input
        .first()
        .ok_or_else(|| OnnxError::Invalid("the graph has no input".into()))?;
    let channels = input
        .r#type
        .as_ref()
        .and_then(|t| t.tensor_type.as_ref())
        .and_then(|t| t.shape.as_ref())
        .and_then(|s| s.dim.get(1))
        .and_then(|d| d.dim_value)
        .ok_or_else(|| OnnxError::Invalid("the input's channel count is not fixed".into()))?;
    // name -> (channels, height, width)
    let mut shape: HashMap<String, [i64; 3]> = HashMap::new();
    shape.insert(input.name.clone(), [channels, height as i64, width as i64]);
    let mut out = Vec::with_capacity(graph.node.len());
    for n in &graph.node {
        let invalid = |what: &str| OnnxError::Invalid(format!("{}: {what}", n.name));
        let get = |i: usize| -> Result<[i64; 3], OnnxError> {
            n.input
                .get(i)
                .and_then(|x| shape.get(x))
                .copied()
                .ok_or_else(|| invalid("unknown input shape"))
        };
        let strides = || -> Result<&[i64], OnnxError> {
            let s = attr_ints(&n.attribute, "strides").unwrap_or(&[1, 1]);
            if s.len() < 2 || s.iter().any(|&v| v < 1) {
                return Err(invalid("strides must be two positive numbers"));
            }
            Ok(s)
        };
        let first = get(0)?;
        let mut weight = None;
        let output = match n.op_type.as_str() {
            "Conv" => {
                let [_, h, w] = first;
                let wd = n
                    .input
                    .get(1)
                    .and_then(|w| dims.get(w.as_str()))
                    .filter(|d| d.len() == 4)
                    .ok_or_else(|| invalid("no weight"))?;
                let wd = [wd[0], wd[1], wd[2], wd[3]];
                weight = Some(wd);
                let s = strides()?;
                let p = attr_ints(&n.attribute, "pads").unwrap_or(&[0, 0, 0, 0]);
                if p.len() < 4 {
                    return Err(invalid("pads must be four numbers"));
                }
                let oh = (h + p[0] + p[2] - wd[2]) / s[0] + 1;
                let ow = (w + p[1] + p[3] - wd[3]) / s[1] + 1;
                [wd[0], oh, ow]
            }
            "MaxPool" => {
                let [c, h, w] = first;
                let k = attr_ints(&n.attribute, "kernel_shape").unwrap_or(&[1, 1]);
                if k.len() < 2 {
                    return Err(invalid("kernel_shape must be two numbers"));
                }
                let s = strides()?;
                [c, (h - k[0]) / s[0] + 1, (w - k[1]) / s[1] + 1]
            }
            "Resize" => {
                let [c, h, w] = first;
                [c, 2 * h, 2 * w]
            }
            "Concat" => {
                let [a, h, w] = first;
                let [b, _, _] = get(1)?;
                [a + b, h, w]
            }
            _ => first,
        };
        for o in &n.output {
            shape.insert(o.clone(), output);
        }
        out.push(NodeShape {
            node: n,
            input: first,
            output,
            weight,
        });
    }
    Ok(out)
}

/// `2 x` multiply-adds of every `Conv` node of `model` (an [`crate::export`] graph) for a
/// `[batch, channels, height, width]` input: the arithmetic a convolution-as-GEMM
/// implementation cannot avoid. Other operators (activations, pooling, resizing) are
/// memory-bound and not counted.
pub fn conv_flops(
    model: &ModelProto,
    batch: usize,
    height: usize,
    width: usize,
) -> Result<f64, OnnxError> {
    Ok(node_shapes(model, height, width)?
        .iter()
        .filter_map(|n| {
            let [co, ci, kh, kw] = n.weight?;
            let [_, oh, ow] = n.output;
            Some(2.0 * (batch as f64) * (co * ci * kh * kw * oh * ow) as f64)
        })
        .sum())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ExportOptions, export};
    use mtgrasp_model::{Device, InputMode, ModelConfig, MultiTaskNet};

    #[test]
    fn flops_scale_with_batch_and_area() {
        let net = MultiTaskNet::new(
            &ModelConfig::tiny_cornell(64, InputMode::Rgd),
            &Device::flex(),
        )
        .unwrap();
        let m = export(&net, &ExportOptions::default()).unwrap();
        let f1 = conv_flops(&m, 1, 64, 64).unwrap();
        assert!(f1 > 0.0);
        assert_eq!(conv_flops(&m, 3, 64, 64).unwrap(), 3.0 * f1);
        // every convolution keeps or halves the size exactly at multiples of 32
        assert_eq!(conv_flops(&m, 1, 128, 128).unwrap(), 4.0 * f1);
        // the first convolution alone: 3x3, 3 -> c channels over 64x64
        let first = &m.graph.as_ref().unwrap().initializer[0];
        let c = first.dims[0] as f64;
        assert!(f1 > 2.0 * 9.0 * 3.0 * c * 64.0 * 64.0);
    }
}
