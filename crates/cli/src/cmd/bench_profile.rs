//! Where burn's forward pass spends its time, by layer kind: the network's layers run one
//! by one in the order of `MultiTaskNet::forward`, each operation timed on its own
//! (burn's CPU backend is eager, so an operation's time ends when it returns; on a GPU
//! backend each operation is followed by a device synchronisation, which adds its own
//! latency to every layer).

use mtgrasp_model::{Backbone, ConvBnLeaky, MultiTaskNet, Tensor};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Accumulated time per layer kind.
#[derive(Default)]
pub struct Profile {
    /// kind -> (time, calls)
    pub kinds: BTreeMap<String, (Duration, usize)>,
}

impl Profile {
    fn time(&mut self, kind: &str, f: impl FnOnce() -> Tensor<4>) -> Tensor<4> {
        let t = Instant::now();
        let out = f();
        let _ = out.device().sync();
        let e = self.kinds.entry(kind.to_string()).or_default();
        e.0 += t.elapsed();
        e.1 += 1;
        out
    }

    fn conv_bn_leaky(&mut self, x: Tensor<4>, m: &ConvBnLeaky) -> Tensor<4> {
        let k = m.conv.kernel_size[0];
        let kind = if m.conv.stride[0] > 1 {
            format!("conv {k}x{k} stride {}", m.conv.stride[0])
        } else {
            format!("conv {k}x{k}")
        };
        let y = self.time(&kind, || m.conv.forward(x));
        let y = match &m.bn {
            Some(bn) => self.time("batch norm", || bn.forward(y)),
            None => y,
        };
        self.time("leaky ReLU", || {
            burn::tensor::activation::leaky_relu(y, m.negative_slope)
        })
    }

    /// Runs `net` on `x` layer by layer, adding each operation's time.
    pub fn run(&mut self, net: &MultiTaskNet, x: Tensor<4>) {
        let mut outs = Vec::new();
        match &net.backbone {
            Backbone::Darknet53(n) => {
                let mut x = self.conv_bn_leaky(x, &n.stem);
                for s in &n.stages {
                    x = self.conv_bn_leaky(x, &s.down);
                    for b in &s.blocks {
                        let y = self.conv_bn_leaky(x.clone(), &b.reduce);
                        let y = self.conv_bn_leaky(y, &b.expand);
                        x = self.time("residual add", || x + y);
                    }
                    outs.push(x.clone());
                }
            }
            Backbone::Darknet19(n) => {
                let mut x = x;
                for (i, s) in n.stages.iter().enumerate() {
                    if i > 0 {
                        x = self.time("max pool", || mtgrasp_model::backbone::max_pool(&n.pool, x));
                    }
                    for c in &s.convs {
                        x = self.conv_bn_leaky(x, c);
                    }
                    outs.push(x.clone());
                }
            }
        }
        let k = outs.len();
        let lateral = [
            outs[k - 1].clone(),
            outs[k - 2].clone(),
            outs[k - 3].clone(),
        ];
        let mut feats: Vec<Tensor<4>> = Vec::new();
        for (i, set) in net.neck.sets.iter().enumerate() {
            let mut x = if i == 0 {
                lateral[0].clone()
            } else {
                let y = self.conv_bn_leaky(feats[i - 1].clone(), &net.neck.laterals[i - 1]);
                let up = self.time("upsample x2", || net.neck.upsample_x2(y));
                let l = lateral[i].clone();
                self.time("concat", || Tensor::cat(vec![up, l], 1))
            };
            for c in &set.convs {
                x = self.conv_bn_leaky(x, c);
            }
            feats.push(x);
        }
        let cfg = net.config();
        let heads = net.od_heads.iter().zip(feats.iter()).chain(
            net.gd_heads
                .iter()
                .zip(cfg.gd.scales.iter().map(|&s| &feats[s - 1])),
        );
        for (head, f) in heads {
            let y = self.conv_bn_leaky(f.clone(), &head.feature);
            let _ = self.time("conv 1x1 + bias (head output)", || head.output.forward(y));
        }
    }
}
