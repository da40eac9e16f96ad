#!/usr/bin/env python3
"""PyTorch twin of mtgrasp's multi-task network, for `mtgrasp bench`.

Loads an mtgrasp weights file (safetensors; the model configuration is the JSON under the
metadata key `mtgrasp.model_config`, tensor names are burn's module paths), builds the
same network as `crates/model` (backbone.rs, blocks.rs, net.rs) with torch layers, loads
every tensor by name (strictly: a missing, unexpected or misshapen tensor is an error) and
times, on the CPU:

- the eval-mode forward pass under `torch.inference_mode()` at each `--batch`;
- one training step (forward in train mode, the surrogate loss below, backward, Adam);
- a float32 2048x2048 matmul (`sgemm_gflops`), a yardstick of the machine's BLAS;

and optionally (`--onnx`) runs an ONNX export of the same network with onnxruntime and
compares its outputs with the twin's.

It prints one JSON object on stdout (see benches/README.md); messages go to stderr.

With `--turns` it times the forward pass on request instead, so that `mtgrasp bench` can
time PyTorch taking turns with its own paths: it prints a first JSON line (versions and
the ONNX check), then answers each `forward B` line on stdin with `{"ms": t}` (one
eval-mode forward at batch B, timed here, so the pipe is not in the time), and `finish`
with the last line, the report above with `forward_ms` null.

Exit codes: 0 ok; 2 bad arguments or a bad weights file (the message names the file);
3 torch is not installed; 4 the ONNX outputs differ from the twin's (the JSON is printed
all the same).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import struct
import sys
import time

CONFIG_KEY = "mtgrasp.model_config"
MAX_STRIDE = 32
# Largest batch a `--turns` request may ask for, as `mtgrasp bench --batch`.
MAX_TURN_BATCH = 64
# Largest weights file read, as crates/model/src/weights.rs (MAX_WEIGHTS_BYTES).
MAX_WEIGHTS_BYTES = 4 << 30

TORCH_MISSING = (
    "torch is not installed: pip install torch "
    "(CPU wheel: pip install torch --index-url https://download.pytorch.org/whl/cpu)"
)

# mtgrasp_data::VMRD_CLASSES: the default `classes` of ModelConfig (ModelConfig::default()
# is vmrd_paper()), used only when a stored configuration omits the field.
VMRD_CLASSES = [
    "box", "banana", "notebook", "screwdriver", "toothpaste", "apple", "stapler",
    "mobile phone", "bottle", "pen", "mouse", "umbrella", "remote controller", "cans",
    "tape", "knife", "wrench", "cup", "charger", "badminton", "wallet", "wrist developer",
    "glasses", "pliers", "headset", "toothbrush", "card", "paper", "towel", "shaver",
    "watch",
]


class WeightsError(Exception):
    """An expected problem with the weights file (exit 2, no traceback)."""


class UsageError(Exception):
    """An expected problem with the arguments (exit 2, no traceback)."""


# ---------------------------------------------------------------------------------------
# Configuration (crates/model/src/config.rs)
# ---------------------------------------------------------------------------------------

PAPER_DEPTH = {"darknet53": [1, 2, 8, 8, 4], "darknet19": [0, 0, 1, 1, 2, 2]}
STAGE_CHANNELS = {
    "darknet53": [64, 128, 256, 512, 1024],
    "darknet19": [32, 64, 128, 256, 512, 1024],
}
INPUT_CHANNELS = {"rgb": 3, "rgd": 3, "rgbd": 4}
# net.rs NECK_WIDTHS: nominal neck widths at scales 1, 2, 3 (strides 32, 16, 8).
NECK_WIDTHS = [512, 256, 128]


def rust_round(x: float) -> int:
    """f64::round for x >= 0: half away from zero (Python's round() is half-to-even)."""
    f = math.floor(x)
    return int(f) + (1 if x - f >= 0.5 else 0)


def section(cfg: dict, key: str) -> dict:
    v = cfg.get(key, {})
    if not isinstance(v, dict):
        raise ValueError(f"`{key}` must be a table")
    return v


class Config:
    """The fields of ModelConfig that shape the network, with serde's defaults (every
    section is `#[serde(default)]`; a missing top-level field takes vmrd_paper()'s)."""

    def __init__(self, raw: dict):
        if not isinstance(raw, dict):
            raise ValueError("the configuration is not a JSON object")
        bb = section(raw, "backbone")
        self.kind = bb.get("kind", "darknet53")
        if self.kind not in PAPER_DEPTH:
            raise ValueError(f"backbone.kind: unknown backbone {self.kind!r}")
        self.width_multiplier = float(bb.get("width_multiplier", 1.0))
        m = self.width_multiplier
        if not (math.isfinite(m) and 0.0 < m <= 4.0):
            raise ValueError(f"backbone.width_multiplier: must be in (0, 4], got {m}")
        depth = bb.get("depth")
        self.depth = list(PAPER_DEPTH[self.kind]) if depth is None else [int(d) for d in depth]
        if len(self.depth) != len(STAGE_CHANNELS[self.kind]):
            raise ValueError(
                f"backbone.depth: {self.kind} has {len(STAGE_CHANNELS[self.kind])} stages, "
                f"got {len(self.depth)} entries"
            )
        if any(d < 0 or d > 64 for d in self.depth):
            raise ValueError(f"backbone.depth: {self.depth} is outside 0..=64")

        inp = section(raw, "input")
        self.size = int(inp.get("size", 608))
        self.mode = inp.get("mode", "rgb")
        if self.mode not in INPUT_CHANNELS:
            raise ValueError(f"input.mode: unknown mode {self.mode!r}")
        if self.size <= 0 or self.size % MAX_STRIDE or self.size > 4096:
            raise ValueError(
                f"input.size: must be a positive multiple of {MAX_STRIDE} up to 4096, "
                f"got {self.size}"
            )

        neck = section(raw, "neck")
        self.convs_per_scale = int(neck.get("convs_per_scale", 5))
        if self.convs_per_scale % 2 == 0 or not 0 < self.convs_per_scale <= 15:
            raise ValueError(
                f"neck.convs_per_scale: must be odd, at most 15, got {self.convs_per_scale}"
            )
        self.upsample = neck.get("upsample", "bilinear")
        if self.upsample not in ("bilinear", "nearest"):
            raise ValueError(f"neck.upsample: unknown mode {self.upsample!r}")

        self.classes = list(raw.get("classes", VMRD_CLASSES))

        od = section(raw, "od")
        self.od_enabled = bool(od.get("enabled", True))
        default_od = [[[540.0, 540.0], [480.0, 480.0], [420.0, 420.0]],
                      [[360.0, 360.0], [300.0, 300.0], [240.0, 240.0]],
                      [[180.0, 180.0], [120.0, 120.0], [60.0, 60.0]]]
        self.od_anchors = od.get("anchors", default_od)
        if self.od_enabled:
            if not self.classes:
                raise ValueError("classes: the OD head needs at least one class")
            if not 1 <= len(self.od_anchors) <= 3 or any(not a for a in self.od_anchors):
                raise ValueError("od.anchors: needs 1 to 3 scales, each with an anchor")

        gd = section(raw, "gd")
        self.gd_scales = [int(s) for s in gd.get("scales", [1, 2])]
        self.gd_size_anchors = gd.get("size_anchors", [[[300.0, 300.0]], [[100.0, 100.0]]])
        self.orientations = gd.get("orientations_deg", [0.0, 45.0, 90.0, 135.0])
        self.gd_predict_class = bool(gd.get("predict_class", True))
        s = self.gd_scales
        if not s or any(not 1 <= v <= 3 for v in s) or any(a >= b for a, b in zip(s, s[1:])):
            raise ValueError(f"gd.scales: must be strictly increasing values in 1..=3, got {s}")
        if len(self.gd_size_anchors) != len(s) or any(not a for a in self.gd_size_anchors):
            raise ValueError("gd.size_anchors: needs one non-empty list per GD scale")
        if not self.orientations:
            raise ValueError("gd.orientations_deg: needs at least one orientation")

    def channels(self, nominal: int) -> int:
        """BackboneConfig::channels: max(8, round(nominal * m / 8) * 8)."""
        return max(8, rust_round(nominal * self.width_multiplier / 8.0) * 8)

    def in_channels(self) -> int:
        return INPUT_CHANNELS[self.mode]

    def od_head_anchors(self) -> list:
        """ModelConfig::od_head(): the OD anchor lists, none in GD-only mode."""
        return self.od_anchors if self.od_enabled else []

    def neck_scales(self) -> int:
        return max(len(self.od_head_anchors()), max(self.gd_scales))

    def od_values(self) -> int:
        """AnchorLayout::od(C): 4 box, 1 objectness, C class, C + 1 FC, C + 1 CC."""
        c = len(self.classes)
        return 7 + 3 * c

    def gd_values(self) -> int:
        """AnchorLayout::gd: 4 box, 1 theta, 1 graspability, C class when predicted."""
        c = len(self.classes) if (self.gd_predict_class and self.classes) else 0
        return 6 + c


# ---------------------------------------------------------------------------------------
# Weights file (safetensors, parsed here: only json and struct are needed)
# ---------------------------------------------------------------------------------------


def read_weights(path: str):
    """Returns (config JSON object, {name: (shape, bytes)}). Raises WeightsError."""
    try:
        size = os.path.getsize(path)
        if size > MAX_WEIGHTS_BYTES:
            raise WeightsError(f"{size} bytes, more than the limit of {MAX_WEIGHTS_BYTES}")
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise WeightsError(f"cannot read weights: {e.strerror or e}") from None
    if len(data) < 8:
        raise WeightsError("not a safetensors weights file: shorter than its header length")
    (n,) = struct.unpack("<Q", data[:8])
    if n > len(data) - 8:
        raise WeightsError("not a safetensors weights file: header longer than the file")
    try:
        header = json.loads(data[8 : 8 + n].decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise WeightsError(f"not a safetensors weights file: header is not JSON ({e})") from None
    if not isinstance(header, dict):
        raise WeightsError("not a safetensors weights file: header is not a JSON object")
    meta = header.pop("__metadata__", None) or {}
    if CONFIG_KEY not in meta:
        raise WeightsError(
            f"no model configuration in the metadata (key {CONFIG_KEY!r}); "
            "not an mtgrasp weights file"
        )
    try:
        config = json.loads(meta[CONFIG_KEY])
    except (TypeError, ValueError) as e:
        raise WeightsError(f"model configuration in the metadata: {e}") from None
    body = memoryview(data)[8 + n :]
    tensors = {}
    for name, info in header.items():
        try:
            dtype, shape, (start, end) = info["dtype"], info["shape"], info["data_offsets"]
            shape = [int(d) for d in shape]
        except (KeyError, TypeError, ValueError):
            raise WeightsError(f"tensor {name}: malformed header entry") from None
        if dtype != "F32":
            raise WeightsError(f"tensor {name} is {dtype}, expected F32")
        if not (0 <= start <= end <= len(body)) or end - start != 4 * math.prod(shape):
            raise WeightsError(f"tensor {name}: data offsets do not fit its shape or the file")
        tensors[name] = (shape, body[start:end])
    return config, tensors


# ---------------------------------------------------------------------------------------
# The network (crates/model/src/{blocks,backbone,net}.rs)
# ---------------------------------------------------------------------------------------


def define_modules(torch):
    nn = torch.nn
    F = torch.nn.functional

    class ConvBnLeaky(nn.Module):
        """blocks.rs ConvBnLeaky: bias-free conv with k/2 zero padding, BatchNorm (burn's
        defaults: eps 1e-5, momentum 0.1), leaky ReLU 0.1."""

        def __init__(self, cin, cout, k, stride=1):
            super().__init__()
            self.conv = nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=False)
            self.bn = nn.BatchNorm2d(cout, eps=1e-5, momentum=0.1)

        def forward(self, x):
            return F.leaky_relu(self.bn(self.conv(x)), 0.1)

    class Residual(nn.Module):
        """Darknet-53 block: 1x1 to hidden, 3x3 back, added to the input."""

        def __init__(self, c, hidden):
            super().__init__()
            self.reduce = ConvBnLeaky(c, hidden, 1)
            self.expand = ConvBnLeaky(hidden, c, 3)

        def forward(self, x):
            return x + self.expand(self.reduce(x))

    class ConvSet(nn.Module):
        """n (odd) convs alternating 1x1 to width and 3x3 to 2 * width."""

        def __init__(self, cin, width, n):
            super().__init__()
            convs, c = [], cin
            for i in range(n):
                out, k = (width, 1) if i % 2 == 0 else (2 * width, 3)
                convs.append(ConvBnLeaky(c, out, k))
                c = out
            self.convs = nn.ModuleList(convs)

        def forward(self, x):
            for c in self.convs:
                x = c(x)
            return x

    class PredictionHead(nn.Module):
        """3x3 ConvBnLeaky to 2 * width, then a linear 1x1 conv with bias."""

        def __init__(self, width, outputs):
            super().__init__()
            self.feature = ConvBnLeaky(width, 2 * width, 3)
            self.output = nn.Conv2d(2 * width, outputs, 1, bias=True)

        def forward(self, x):
            return self.output(self.feature(x))

    class Darknet53Stage(nn.Module):
        def __init__(self, cin, out, hidden, blocks):
            super().__init__()
            self.down = ConvBnLeaky(cin, out, 3, stride=2)
            self.blocks = nn.ModuleList([Residual(out, hidden) for _ in range(blocks)])

        def forward(self, x):
            x = self.down(x)
            for b in self.blocks:
                x = b(x)
            return x

    class Darknet53(nn.Module):
        def __init__(self, cfg: Config):
            super().__init__()
            stem_c = cfg.channels(32)
            self.stem = ConvBnLeaky(cfg.in_channels(), stem_c, 3)
            stages, c = [], stem_c
            for i, n in enumerate(STAGE_CHANNELS["darknet53"]):
                out, hidden = cfg.channels(n), cfg.channels(n // 2)
                stages.append(Darknet53Stage(c, out, hidden, cfg.depth[i]))
                c = out
            self.stages = nn.ModuleList(stages)

        def forward(self, x):
            x = self.stem(x)
            outs = []
            for s in self.stages:  # strides 2, 4, 8, 16, 32
                x = s(x)
                outs.append(x)
            return outs

    class Darknet19Stage(nn.Module):
        def __init__(self, cin, out, hidden, pairs):
            super().__init__()
            convs = [ConvBnLeaky(cin, out, 3)]
            for _ in range(pairs):
                convs.append(ConvBnLeaky(out, hidden, 1))
                convs.append(ConvBnLeaky(hidden, out, 3))
            self.convs = nn.ModuleList(convs)

        def forward(self, x):
            for c in self.convs:
                x = c(x)
            return x

    class Darknet19(nn.Module):
        def __init__(self, cfg: Config):
            super().__init__()
            stages, c = [], cfg.in_channels()
            for i, n in enumerate(STAGE_CHANNELS["darknet19"]):
                out, hidden = cfg.channels(n), cfg.channels(n // 2)
                stages.append(Darknet19Stage(c, out, hidden, cfg.depth[i]))
                c = out
            self.stages = nn.ModuleList(stages)
            # MaxPool2dConfig::new([2, 2]): strides default to the kernel, no padding.
            self.pool = nn.MaxPool2d(2, 2)

        def forward(self, x):
            outs = []
            for i, s in enumerate(self.stages):  # strides 1, 2, 4, 8, 16, 32
                if i > 0:
                    x = self.pool(x)
                x = s(x)
                outs.append(x)
            return outs

        def feature_channels(self):
            return [s.convs[-1].conv.out_channels for s in self.stages[3:6]]

    def d53_feature_channels(self):
        return [s.down.conv.out_channels for s in self.stages[2:5]]

    Darknet53.feature_channels = d53_feature_channels

    class Backbone(nn.Module):
        """burn's `enum Backbone` saves under the variant's name: backbone.Darknet53.* or
        backbone.Darknet19.*; the attribute of the same name gives the same paths."""

        def __init__(self, cfg: Config):
            super().__init__()
            self.variant = "Darknet53" if cfg.kind == "darknet53" else "Darknet19"
            net = Darknet53(cfg) if cfg.kind == "darknet53" else Darknet19(cfg)
            self.add_module(self.variant, net)

        def net(self):
            return getattr(self, self.variant)

        def forward(self, x):
            outs = self.net()(x)
            return outs[-3], outs[-2], outs[-1]  # strides 8, 16, 32

    class Neck(nn.Module):
        def __init__(self, cfg: Config, feature_channels):
            super().__init__()
            scales = min(max(cfg.neck_scales(), 1), 3)
            n = cfg.convs_per_scale
            widths = [cfg.channels(w) for w in NECK_WIDTHS]
            lateral_in = [feature_channels[2], feature_channels[1], feature_channels[0]]
            sets = [ConvSet(lateral_in[0], widths[0], n)]
            laterals = []
            for i in range(1, scales):
                laterals.append(ConvBnLeaky(widths[i - 1], widths[i], 1))
                sets.append(ConvSet(widths[i] + lateral_in[i], widths[i], n))
            self.sets = nn.ModuleList(sets)
            self.laterals = nn.ModuleList(laterals)
            self.upsample = cfg.upsample

        def widths(self):
            return [s.convs[-1].conv.out_channels for s in self.sets]

        def up2(self, x):
            h, w = x.shape[-2:]
            if self.upsample == "bilinear":
                # burn: half-pixel centres, source coordinates clamped at 0, as torch's.
                return F.interpolate(x, size=(2 * h, 2 * w), mode="bilinear",
                                     align_corners=False)
            # burn's nearest: floor(out * in / out_size), torch's "nearest".
            return F.interpolate(x, size=(2 * h, 2 * w), mode="nearest")

        def forward(self, s8, s16, s32):
            lateral = [s32, s16, s8]
            outs = []
            for i, conv_set in enumerate(self.sets):
                if i == 0:
                    x = lateral[0]
                else:
                    up = self.up2(self.laterals[i - 1](outs[i - 1]))
                    x = torch.cat([up, lateral[i]], dim=1)
                outs.append(conv_set(x))
            return outs

    class MultiTaskNet(nn.Module):
        """net.rs MultiTaskNet. forward returns a list: the OD outputs (scale 1 first),
        then the GD outputs in the order of gd.scales; each [B, anchors * values, H, W]."""

        def __init__(self, cfg: Config):
            super().__init__()
            self.cfg = cfg
            self.backbone = Backbone(cfg)
            self.neck = Neck(cfg, self.backbone.net().feature_channels())
            widths = self.neck.widths()
            self.od_heads = nn.ModuleList(
                [PredictionHead(widths[i], len(a) * cfg.od_values())
                 for i, a in enumerate(cfg.od_head_anchors())]
            )
            per_size = len(cfg.orientations)
            self.gd_heads = nn.ModuleList(
                [PredictionHead(widths[s - 1], len(sizes) * per_size * cfg.gd_values())
                 for s, sizes in zip(cfg.gd_scales, cfg.gd_size_anchors)]
            )
            self.gd_scales = list(cfg.gd_scales)

        def forward(self, x):
            feats = self.neck(*self.backbone(x))
            od = [h(f) for h, f in zip(self.od_heads, feats)]
            gd = [h(feats[s - 1]) for h, s in zip(self.gd_heads, self.gd_scales)]
            return od + gd

    return MultiTaskNet


def burn_name(torch_name: str) -> str | None:
    """The burn module path of a torch state_dict entry (None: not stored by burn)."""
    if torch_name.endswith(".num_batches_tracked"):
        return None
    if ".bn." in torch_name or torch_name.startswith("bn."):
        head, _, leaf = torch_name.rpartition(".")
        leaf = {"weight": "gamma", "bias": "beta"}.get(leaf, leaf)
        return f"{head}.{leaf}"
    return torch_name


def summarise(items, shown=5):
    more = len(items) - shown
    s = "; ".join(items[:shown])
    return s + (f"; and {more} more" if more > 0 else "")


def load_net(torch, path: str):
    """Builds the twin from a weights file. Raises WeightsError."""
    raw, tensors = read_weights(path)
    try:
        cfg = Config(raw)
    except (ValueError, TypeError) as e:
        raise WeightsError(f"stored configuration: {e}") from None
    net = define_modules(torch)(cfg)
    state = net.state_dict()
    problems, wanted, targets = [], set(), {}
    for tname, t in state.items():
        name = burn_name(tname)
        if name is None:
            continue
        wanted.add(name)
        want = list(t.shape)
        if name not in tensors:
            problems.append(f"tensor {name} {want} is missing")
        elif tensors[name][0] != want:
            problems.append(
                f"tensor {name} has shape {tensors[name][0]}, the network needs {want}"
            )
        else:
            targets[tname] = name
    for name in sorted(tensors):
        if name not in wanted:
            problems.append(f"tensor {name} is not part of the network")
    if problems:
        raise WeightsError(f"weights do not fit the network: {summarise(problems)}")
    with torch.no_grad():
        for tname, name in targets.items():
            shape, buf = tensors[name]
            src = torch.frombuffer(bytearray(buf), dtype=torch.float32).reshape(shape)
            if sys.byteorder != "little":
                src = src.byteswap()
            state[tname].copy_(src)
    net.eval()
    return net, cfg


# ---------------------------------------------------------------------------------------
# Measurements
# ---------------------------------------------------------------------------------------


def stats(times_s):
    ms = sorted(t * 1000.0 for t in times_s)
    n = len(ms)
    median = ms[n // 2] if n % 2 else 0.5 * (ms[n // 2 - 1] + ms[n // 2])
    return {"median": round(median, 4), "min": round(ms[0], 4), "max": round(ms[-1], 4),
            "runs": n}


def time_forward(torch, net, cfg, size, batch, runs, warmup, seed):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, cfg.in_channels(), size, size, generator=g)
    net.eval()
    times = []
    with torch.inference_mode():
        for i in range(warmup + runs):
            t0 = time.perf_counter()
            out = net(x)
            dt = time.perf_counter() - t0
            del out
            if i >= warmup:
                times.append(dt)
    return stats(times)


def serve_turns(torch, net, cfg, size, seed, stdin, stdout):
    """The `--turns` loop: one timed forward per `forward B` line, until `finish` or the
    end of stdin. Returns whether `finish` came."""
    inputs = {}
    net.eval()
    for line in stdin:
        words = line.split()
        if words == ["finish"]:
            return True
        if len(words) != 2 or words[0] != "forward" or not words[1].isdigit() \
                or not 1 <= int(words[1]) <= MAX_TURN_BATCH:
            raise UsageError(f"--turns: expected 'forward B' (1 <= B <= {MAX_TURN_BATCH}) "
                             f"or 'finish', got {line.strip()!r}")
        b = int(words[1])
        if b not in inputs:
            g = torch.Generator().manual_seed(seed)
            inputs[b] = torch.randn(b, cfg.in_channels(), size, size, generator=g)
        with torch.inference_mode():
            t0 = time.perf_counter()
            out = net(inputs[b])
            dt = time.perf_counter() - t0
        del out
        stdout.write(json.dumps({"ms": round(dt * 1000.0, 4)}) + "\n")
        stdout.flush()
    return False


def time_train_step(torch, net, cfg, size, batch, runs, warmup, seed):
    """One training step: train-mode forward, surrogate loss, backward, Adam step,
    zero_grad; timed whole.

    The surrogate loss, sum over outputs of mean(out^2), stands in for mtgrasp's YOLO
    losses; the Rust side of `mtgrasp bench` times the same surrogate loss, so both
    measure the network's forward + backward + optimizer cost, not the loss code.
    """
    import copy

    net = copy.deepcopy(net)  # keep the loaded weights for anything measured after this
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, cfg.in_channels(), size, size, generator=g)
    times = []
    for i in range(warmup + runs):
        t0 = time.perf_counter()
        outs = net(x)
        loss = sum(o.square().mean() for o in outs)
        loss.backward()
        opt.step()
        opt.zero_grad(set_to_none=True)
        dt = time.perf_counter() - t0
        if i >= warmup:
            times.append(dt)
    out = stats(times)
    return {"batch": batch, **out}


def sgemm_gflops(torch, n=2048, runs=5):
    """Median float32 n x n matmul rate, GFLOP/s (2 n^3 operations each)."""
    g = torch.Generator().manual_seed(1)
    a = torch.randn(n, n, generator=g)
    b = torch.randn(n, n, generator=g)
    c = torch.empty(n, n)
    torch.matmul(a, b, out=c)  # warm-up
    rates = []
    for _ in range(runs):
        t0 = time.perf_counter()
        torch.matmul(a, b, out=c)
        rates.append(2.0 * n**3 / (time.perf_counter() - t0) / 1e9)
    rates.sort()
    return round(rates[len(rates) // 2], 3)


def onnx_check(torch, net, cfg, size, onnx_path, threads, seed):
    """Twin vs onnxruntime on one seeded batch-1 input. None when onnxruntime is missing."""
    try:
        import onnxruntime as ort
    except ImportError:
        print("onnxruntime is not installed (pip install onnxruntime): ONNX check skipped",
              file=sys.stderr)
        return None
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(1, cfg.in_channels(), size, size, generator=g)
    net.eval()
    with torch.inference_mode():
        twin = [o.numpy() for o in net(x)]
    max_abs = max(float(abs(o).max()) for o in twin)
    result = {"max_abs_diff": None, "max_abs": round(max_abs, 8), "ok": False}
    try:
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
        sess = ort.InferenceSession(onnx_path, sess_options=opts,
                                    providers=["CPUExecutionProvider"])
        names = [i.name for i in sess.get_inputs()]
        if "input" not in names:
            raise ValueError(f"the model has no input named 'input' (inputs: {names})")
        onnx_out = sess.run(None, {"input": x.numpy()})
    except Exception as e:  # any onnxruntime failure is a failed check, reported
        result["error"] = f"onnxruntime: {e}".strip()
        print(f"ONNX check failed: {result['error']}", file=sys.stderr)
        return result
    if len(onnx_out) != len(twin):
        result["error"] = f"the ONNX model has {len(onnx_out)} outputs, the twin {len(twin)}"
    else:
        for i, (a, b) in enumerate(zip(onnx_out, twin)):
            if tuple(a.shape) != tuple(b.shape):
                result["error"] = (f"output {i} has shape {list(a.shape)} in ONNX, "
                                   f"{list(b.shape)} in the twin")
                break
    if "error" in result:
        print(f"ONNX check failed: {result['error']}", file=sys.stderr)
        return result
    diff = max(float(abs(a.astype("float32") - b).max()) for a, b in zip(onnx_out, twin))
    result["max_abs_diff"] = diff
    result["ok"] = bool(diff <= 1e-4 * max(1.0, max_abs))
    if not result["ok"]:
        print(f"ONNX check failed: max |onnx - twin| = {diff:g} (max |twin| = {max_abs:g})",
              file=sys.stderr)
    return result


# ---------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------


def int_at_least(lo):
    """An argparse type: an integer >= lo."""
    def parse(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{s!r} is not an integer") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be at least {lo}, got {v}")
        return v
    return parse


positive_int = int_at_least(1)
non_negative_int = int_at_least(0)


def batch_list(s):
    try:
        vals = [int(p) for p in s.split(",") if p.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s!r} is not a comma-separated list of batch sizes") from None
    if not vals or any(v < 1 for v in vals):
        raise argparse.ArgumentTypeError(f"batch sizes must be at least 1, got {s!r}")
    return list(dict.fromkeys(vals))


def parse_args(argv):
    p = argparse.ArgumentParser(
        description="PyTorch twin of mtgrasp's network: CPU forward / training-step timings "
                    "and an optional ONNX comparison, as one JSON object on stdout.")
    p.add_argument("--weights", required=True, help="mtgrasp weights file (.safetensors)")
    p.add_argument("--onnx", help="ONNX export of the same network to compare with "
                                  "(input 'input'; outputs OD scale 1.., then GD)")
    p.add_argument("--size", type=positive_int,
                   help="input side in pixels, a multiple of 32 (default: input.size of the "
                        "stored configuration)")
    p.add_argument("--batch", type=batch_list, default=[1],
                   help="comma-separated forward batch sizes (default 1)")
    p.add_argument("--threads", type=positive_int, help="torch.set_num_threads(N)")
    p.add_argument("--runs", type=positive_int, default=10, help="timed runs (default 10)")
    p.add_argument("--warmup", type=non_negative_int, default=2,
                   help="untimed runs before the timed ones, forward and training step "
                        "(default 2)")
    p.add_argument("--train-batch", type=non_negative_int, default=2,
                   help="training-step batch size, 0 skips it (default 2)")
    p.add_argument("--train-runs", type=positive_int, default=3,
                   help="timed training steps (default 3)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random inputs (default 0)")
    p.add_argument("--turns", action="store_true",
                   help="time forward passes on request from stdin ('forward B', then "
                        "'finish'; see the module doc) instead of --batch/--runs")
    args = p.parse_args(argv)
    if args.size is not None and args.size % MAX_STRIDE:
        p.error(f"--size must be a multiple of {MAX_STRIDE}, got {args.size}")
    if args.onnx is not None and not os.path.isfile(args.onnx):
        p.error(f"--onnx {args.onnx}: no such file")
    return args


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        import torch
    except ImportError:
        print(TORCH_MISSING, file=sys.stderr)
        return 3
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    try:
        net, cfg = load_net(torch, args.weights)
    except WeightsError as e:
        print(f"error: weights file {args.weights}: {e}", file=sys.stderr)
        return 2
    size = args.size or cfg.size

    check = None
    if args.onnx:
        check = onnx_check(torch, net, cfg, size, args.onnx, args.threads, args.seed)
    head = {"torch": torch.__version__, "threads": torch.get_num_threads(), "size": size}
    if args.turns:
        print(json.dumps({**head, "onnx_check": check}))
        sys.stdout.flush()
        if check is not None and not check["ok"]:
            return 4
        try:
            if not serve_turns(torch, net, cfg, size, args.seed, sys.stdin, sys.stdout):
                return 0  # stdin closed: the caller is gone or wants nothing more
        except UsageError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        forward = None
    else:
        forward = {
            str(b): time_forward(torch, net, cfg, size, b, args.runs, args.warmup, args.seed)
            for b in args.batch
        }
    train = None
    if args.train_batch > 0:
        train = time_train_step(torch, net, cfg, size, args.train_batch, args.train_runs,
                                args.warmup, args.seed)
    report = {
        **head,
        "forward_ms": forward,
        "train_step_ms": train,
        "sgemm_gflops": sgemm_gflops(torch),
        "onnx_check": check,
    }
    print(json.dumps(report))
    sys.stdout.flush()
    if check is not None and not check["ok"]:
        return 4
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(130)
