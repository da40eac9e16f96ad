//! Convolution FLOPs of an exported graph, for the benchmark's GEMM floor.

use crate::OnnxError;
use crate::proto::{AttributeProto, ModelProto};
use std::collections::HashMap;

fn attr_ints<'a>(attrs: &'a [AttributeProto], name: &str) -> Option<&'a [i64]> {
    attrs
        .iter()
        .find(|a| a.name == name)
        .map(|a| a.ints.as_slice())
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
    let mut flops = 0.0;
    for n in &graph.node {
        let get = |i: usize| -> Result<[i64; 3], OnnxError> {
            n.input
                .get(i)
                .and_then(|x| shape.get(x))
                .copied()
                .ok_or_else(|| OnnxError::Invalid(format!("{}: unknown input shape", n.name)))
        };
        let out = match n.op_type.as_str() {
            "Conv" => {
                let [_, h, w] = get(0)?;
                let wd = n
                    .input
                    .get(1)
                    .and_then(|w| dims.get(w.as_str()))
                    .ok_or_else(|| OnnxError::Invalid(format!("{}: no weight", n.name)))?;
                let (co, ci, kh, kw) = (wd[0], wd[1], wd[2], wd[3]);
                let s = attr_ints(&n.attribute, "strides").unwrap_or(&[1, 1]);
                let p = attr_ints(&n.attribute, "pads").unwrap_or(&[0, 0, 0, 0]);
                let oh = (h + p[0] + p[2] - kh) / s[0] + 1;
                let ow = (w + p[1] + p[3] - kw) / s[1] + 1;
                flops += 2.0 * (batch as f64) * (co * ci * kh * kw * oh * ow) as f64;
                [co, oh, ow]
            }
            "MaxPool" => {
                let [c, h, w] = get(0)?;
                let k = attr_ints(&n.attribute, "kernel_shape").unwrap_or(&[1, 1]);
                let s = attr_ints(&n.attribute, "strides").unwrap_or(&[1, 1]);
                [c, (h - k[0]) / s[0] + 1, (w - k[1]) / s[1] + 1]
            }
            "Resize" => {
                let [c, h, w] = get(0)?;
                [c, 2 * h, 2 * w]
            }
            "Concat" => {
                let [a, h, w] = get(0)?;
                let [b, _, _] = get(1)?;
                [a + b, h, w]
            }
            _ => get(0)?,
        };
        for o in &n.output {
            shape.insert(o.clone(), out);
        }
    }
    Ok(flops)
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
