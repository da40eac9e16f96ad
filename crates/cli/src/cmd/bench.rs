//! `mtgrasp bench`: the forward pass of burn (flex, the pure-Rust CPU backend), ONNX
//! Runtime (build feature `ort`) and PyTorch eager (`benches/torch_twin.py`, embedded in
//! the binary, run with `--python`) timed in one run on the same network and weights, one
//! training step of burn against PyTorch, the machine's GEMM floor, and the end-to-end
//! frame (image in, pick plan out) per backend: one table.

use anyhow::{Context, bail};
use clap::Args;
use mtgrasp_infer::weights::resolve_weights;
use mtgrasp_infer::{Backend, Predictor};
use mtgrasp_model::gemm_conv::{TrainingConv, with_training_conv};
use mtgrasp_model::{Device, InputMode, ModelConfig, MultiTaskNet, Tensor};
use mtgrasp_scene::{ConfidentView, PostprocessConfig, Target};
use mtgrasp_speed::{
    Stats, TimedPath, TorchTwin, TwinOptions, burn_sgemm_gflops, next_stats, time_in_turn,
};
use mtgrasp_train::step_timing::StepAdam;
use mtgrasp_train::step_timing::bench_values;
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Arguments of `mtgrasp bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// The network: `cornell-paper` or `vmrd-paper` (the paper's networks, freshly
    /// initialised), a training config (`.toml`), or trained weights (a `.safetensors`
    /// file, a checkpoint folder or a training run folder).
    #[arg(long, value_name = "PRESET_OR_FILE")]
    pub config: String,
    /// Batch sizes of the forward pass, comma-separated (1 to 64 each).
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub batch: Vec<usize>,
    /// Threads of every path (burn's rayon pool, ONNX Runtime's intra-op threads,
    /// torch.set_num_threads); default: one per core.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Timed runs of each measurement (1 to 1000), after --warmup untimed ones.
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Untimed runs first (0 to 100).
    #[arg(long, default_value_t = 2)]
    pub warmup: usize,
    /// Input side in pixels (a multiple of 32, at most 2048); default the network's.
    #[arg(long)]
    pub size: Option<usize>,
    /// Batch of the training-step comparison; 0 skips it.
    #[arg(long, default_value_t = 2)]
    pub train_batch: usize,
    /// Python with torch for the PyTorch twin (skipped, with a message, when torch is
    /// missing); `none` skips it.
    #[arg(long, default_value = "python3")]
    pub python: String,
    /// burn's device for its rows: `flex` (CPU), or a GPU of a GPU build (`wgpu`,
    /// `wgpu:N`, `cuda:N`, see `predict --device`); ONNX Runtime and PyTorch run on the CPU.
    #[arg(long, default_value = "flex")]
    pub device: String,
}

fn check_args(a: &BenchArgs) -> anyhow::Result<()> {
    if a.batch.is_empty() || a.batch.iter().any(|&b| b == 0 || b > 64) {
        bail!(
            "--batch: each batch size must be in 1..=64, got {:?}",
            a.batch
        );
    }
    if a.threads.is_some_and(|t| t == 0 || t > 256) {
        bail!("--threads must be in 1..=256");
    }
    if a.runs == 0 || a.runs > 1000 {
        bail!("--runs must be in 1..=1000");
    }
    if a.warmup > 100 {
        bail!("--warmup must be at most 100");
    }
    if a.train_batch > 64 {
        bail!("--train-batch must be at most 64");
    }
    if let Some(s) = a.size
        && (s == 0 || s % 32 != 0 || s > 2048)
    {
        bail!("--size must be a positive multiple of 32, at most 2048; got {s}");
    }
    Ok(())
}

/// The network to time and where it came from.
fn network(spec: &str) -> anyhow::Result<(MultiTaskNet, String)> {
    let dev = Device::flex();
    dev.seed(0);
    let fresh = |cfg: ModelConfig, what: &str| -> anyhow::Result<(MultiTaskNet, String)> {
        Ok((
            MultiTaskNet::new(&cfg, &dev)?,
            format!("{what} (freshly initialised)"),
        ))
    };
    match spec {
        "cornell-paper" => fresh(ModelConfig::cornell_paper(), "cornell-paper"),
        "vmrd-paper" => fresh(ModelConfig::vmrd_paper(), "vmrd-paper"),
        _ if spec.ends_with(".toml") => {
            let path = Path::new(spec);
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {spec}"))?;
            let cfg = mtgrasp_train::config::TrainConfig::from_toml(&text, path)?;
            fresh(cfg.model, spec)
        }
        _ => {
            let file = resolve_weights(Path::new(spec))?;
            let net = MultiTaskNet::load(&file, &dev)?;
            Ok((net, file.display().to_string()))
        }
    }
}

fn describe(cfg: &ModelConfig) -> String {
    let kind = format!("{:?}", cfg.backbone.kind);
    let heads = if cfg.od_head().is_some() {
        format!("OD + reasoning ({} classes) and GD", cfg.classes.len())
    } else {
        "GD only".to_string()
    };
    format!(
        "{kind} width {}, {heads}, {:?} input",
        cfg.backbone.width_multiplier, cfg.input.mode
    )
}

/// A frame like a robot's: a 640x480 image of noise and, for depth inputs, a flat table
/// 0.7 m away with a bump.
fn test_frame(
    mode: InputMode,
) -> (
    mtgrasp_data::image_io::RgbImage,
    Option<mtgrasp_data::DepthImage>,
) {
    let (w, h) = (640u32, 480u32);
    let rgb = mtgrasp_data::image_io::RgbImage::from_fn(w, h, |x, y| {
        let v = ((x * 31 + y * 17) % 251) as u8;
        image::Rgb([v, v.wrapping_mul(3), 255 - v])
    });
    let depth = mode.needs_depth().then(|| {
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                let r = ((x - 320.0).powi(2) + (y - 240.0).powi(2)).sqrt();
                if r < 80.0 { 0.65 } else { 0.7 }
            })
            .collect();
        mtgrasp_data::DepthImage {
            width: w,
            height: h,
            data,
        }
    });
    (rgb, depth)
}

/// ONNX Runtime's forward pass when built (feature `ort`); a stand-in otherwise.
#[cfg(feature = "ort")]
type OrtPath = mtgrasp_onnx::runtime::OrtNetwork;
/// ONNX Runtime's forward pass when built (feature `ort`); a stand-in otherwise.
#[cfg(not(feature = "ort"))]
type OrtPath = ();

/// A speed bench as it goes through its stages: set up (the network, its files, burn's
/// two networks on --device), then the forward pass taking turns with ONNX Runtime and
/// PyTorch, the training steps, the table, the end-to-end frame and the profiles.
struct SpeedBench<'a> {
    /// The command line.
    a: &'a BenchArgs,
    /// The network as built or loaded, on the CPU (ONNX Runtime's and the export's).
    net: MultiTaskNet,
    /// Its configuration.
    cfg: ModelConfig,
    /// Input side, pixels.
    size: usize,
    /// Input channels.
    channels: usize,
    /// burn's rows' name: `burn DEVICE`.
    burn: String,
    /// burn's device (--device).
    device: Device,
    /// The network on `device`, as predict and serve run it.
    burn_net: MultiTaskNet,
    /// The same with its batch norm folded into the convolutions.
    burn_folded: MultiTaskNet,
    /// The temporary folder of the weights, the ONNX file and the twin's files.
    dir: tempfile::TempDir,
    /// The weights file in `dir`.
    weights: std::path::PathBuf,
    /// The exported ONNX file in `dir`.
    onnx: std::path::PathBuf,
    /// Convolution FLOPs of one image.
    flops_per_image: f64,
    /// Whether PyTorch is timed (`--python none`: it is neither started nor mentioned).
    with_torch: bool,
}

/// The forward pass's timings, one entry per --batch.
struct ForwardRows {
    /// burn on --device.
    burn: Vec<Stats>,
    /// burn with batch norm folded.
    folded: Vec<Stats>,
    /// ONNX Runtime, or why it was not timed.
    ort: Vec<Result<Stats, String>>,
    /// PyTorch eager, or why it was not timed.
    torch: Vec<Result<Stats, String>>,
}

/// burn's training step with burn's convolutions and Adam, then with the GEMM
/// convolutions (mtgrasp_model::gemm_conv), the fused Adam (mtgrasp_train::fused_adam) and
/// both, and their rows' labels.
fn training_convs(burn: &str) -> [(TrainingConv, StepAdam, String); 4] {
    [
        (
            TrainingConv::Burn,
            StepAdam::Burn,
            format!("training step, {burn} (Adam)"),
        ),
        (
            TrainingConv::Gemm,
            StepAdam::Burn,
            format!("training step, {burn}, GEMM convolutions (Adam)"),
        ),
        (
            TrainingConv::Burn,
            StepAdam::Fused,
            format!("training step, {burn}, fused Adam"),
        ),
        (
            TrainingConv::Gemm,
            StepAdam::Fused,
            format!("training step, {burn}, GEMM convolutions, fused Adam"),
        ),
    ]
}

/// Prints one row of the speed table: `s` against PyTorch's `torch` and the GEMM `floor`
/// (ms), or why there is no timing.
fn print_row(
    path: &str,
    b: usize,
    s: Result<Stats, String>,
    torch: Option<Stats>,
    floor: Option<f64>,
) {
    match s {
        Ok(s) => {
            let vs = torch.map_or("n/a".to_string(), |t| {
                format!("{:.2}x", t.median / s.median)
            });
            let (fl, pct) = floor.map_or(("".to_string(), "".to_string()), |f| {
                (format!("{f:.0}"), format!("{:.0} %", 100.0 * f / s.median))
            });
            println!(
                "| {path} | {b} | {:.1} | {:.1} | {:.1} | {vs} | {fl} | {pct} |",
                s.median, s.min, s.max
            );
        }
        Err(e) => println!("| {path} | {b} | n/a: {e} | | | | | |"),
    }
}

/// Runs `mtgrasp bench`.
pub fn run(a: BenchArgs) -> anyhow::Result<ExitCode> {
    let bench = SpeedBench::set_up(&a)?;
    let burn_gflops = burn_sgemm_gflops(&bench.device);
    #[cfg(feature = "ort")]
    let ort =
        mtgrasp_onnx::runtime::OrtNetwork::new(&bench.net, a.threads).map_err(|e| e.to_string());
    #[cfg(not(feature = "ort"))]
    let ort: Result<OrtPath, String> =
        Err("not built (cargo build --release --features ort)".into());
    if bench.with_torch {
        eprintln!("starting PyTorch (benches/torch_twin.py) ...");
    }
    let mut twin = TorchTwin::start(
        &TwinOptions {
            python: a.python.clone(),
            threads: a.threads,
            warmup: a.warmup,
            train_batch: a.train_batch,
            train_runs: a.runs.min(5),
        },
        &bench.weights,
        &bench.onnx,
        bench.size,
        bench.dir.path(),
    );
    let forward = bench.time_forward(&ort, &mut twin)?;
    let torch = twin.and_then(TorchTwin::finish);
    let burn_train = bench.time_training()?;
    bench.print_table(&forward, &burn_train, burn_gflops, &torch);
    bench.print_end_to_end(ort.is_ok())?;
    bench.print_layer_profile();
    bench.print_training_profile()?;
    if let Err(e) = &torch
        && bench.with_torch
    {
        eprintln!("note: {e}");
    }
    Ok(ExitCode::SUCCESS)
}

impl<'a> SpeedBench<'a> {
    /// Checks the arguments, sets burn's thread pool, builds or loads the network, refuses
    /// a run that cannot fit in memory, writes the weights and the ONNX file, and prints
    /// the bench's first line.
    fn set_up(a: &'a BenchArgs) -> anyhow::Result<Self> {
        check_args(a)?;
        if let Some(t) = a.threads {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build_global()
                .context("setting burn's thread pool")?;
        }
        let threads = a.threads.unwrap_or_else(rayon::current_num_threads);
        let (net, origin) = network(&a.config)?;
        let cfg = net.config().clone();
        let size = a.size.unwrap_or(cfg.input.size);
        let channels = cfg.input.mode.channels();
        let model = mtgrasp_onnx::export(&net, &mtgrasp_onnx::ExportOptions::default())?;
        // refused before any input is allocated when it cannot fit (it would abort instead)
        let largest_batch = a.batch.iter().copied().max().unwrap_or(1);
        let estimate =
            super::bench_profile::memory_estimate(&model, largest_batch, a.train_batch, size)
                .map_err(|e| anyhow::anyhow!("estimating the memory of the run: {e}"))?;
        super::bench_profile::check_memory(&estimate, super::bench_profile::memory_limit())
            .map_err(anyhow::Error::msg)?;
        let dir = tempfile::tempdir().context("temporary folder")?;
        let weights = dir.path().join("net.safetensors");
        net.save(&weights)?;
        let onnx = dir.path().join("net.onnx");
        std::fs::write(&onnx, mtgrasp_onnx::to_bytes(&model)).context("writing the ONNX file")?;
        let flops_per_image = mtgrasp_onnx::conv_flops(&model, 1, size, size)?;
        // burn's rows run on --device: the same weights, read from the file.
        let device = mtgrasp_model::device_from_name(&a.device).context("--device")?;
        let burn = format!("burn {}", a.device.trim().to_ascii_lowercase());
        // as predict and serve run it; the same network with its batch norm folded into the
        // convolutions is timed beside it
        let burn_net = if matches!(burn.as_str(), "burn flex" | "burn cpu") {
            net.clone()
        } else {
            MultiTaskNet::load(&weights, &device)?
        };
        let burn_folded = burn_net.clone().fold_batch_norm();
        println!(
            "mtgrasp bench: {origin}: {}, {size} px; {threads} thread(s); median of {} runs after {} warm-up",
            describe(&cfg),
            a.runs,
            a.warmup
        );
        Ok(Self {
            a,
            net,
            cfg,
            size,
            channels,
            burn,
            device,
            burn_net,
            burn_folded,
            dir,
            weights,
            onnx,
            flops_per_image,
            with_torch: a.python != "none",
        })
    }

    /// burn (batch norm folded and not), ONNX Runtime and PyTorch on the same input,
    /// batch by batch, taking turns within every run.
    fn time_forward(
        &self,
        ort: &Result<OrtPath, String>,
        twin: &mut Result<TorchTwin, String>,
    ) -> anyhow::Result<ForwardRows> {
        let mut rows = ForwardRows {
            burn: Vec::new(),
            folded: Vec::new(),
            ort: Vec::new(),
            torch: Vec::new(),
        };
        for &b in &self.a.batch {
            self.time_forward_at(b, ort, twin, &mut rows)?;
        }
        Ok(rows)
    }

    /// The forward pass at batch `b`, every path taking turns; its timings pushed on
    /// `rows`.
    fn time_forward_at(
        &self,
        b: usize,
        ort: &Result<OrtPath, String>,
        twin: &mut Result<TorchTwin, String>,
        rows: &mut ForwardRows,
    ) -> anyhow::Result<()> {
        let (a, burn, c, size) = (self.a, &self.burn, self.channels, self.size);
        let paths = if self.with_torch {
            format!("{burn}, ONNX Runtime and PyTorch")
        } else {
            format!("{burn} and ONNX Runtime")
        };
        eprintln!("timing {paths} at batch {b}, taking turns ...");
        let values = bench_values(b * c * size * size);
        let x: Tensor<4> = Tensor::from_data(
            burn::tensor::TensorData::new(values.clone(), [b, c, size, size]),
            &self.device,
        );
        let burn_run = |net: &MultiTaskNet| -> anyhow::Result<Option<Duration>> {
            let out = net.forward(x.clone())?;
            for t in out.od.into_iter().chain(out.gd) {
                let _ = t.into_data();
            }
            Ok(None)
        };
        let mut paths: Vec<TimedPath<'_>> = vec![
            Box::new(|| burn_run(&self.burn_net)),
            Box::new(|| burn_run(&self.burn_folded)),
        ];
        #[cfg(feature = "ort")]
        if let Ok(session) = ort {
            paths.push(Box::new(|| {
                session.run(values.clone(), [b, c, size, size])?;
                Ok(None)
            }));
        }
        if let Ok(t) = twin.as_mut() {
            paths.push(Box::new(move || t.forward(b).map(Some)));
        }
        let mut stats = time_in_turn(a.warmup, a.runs, &mut paths).into_iter();
        drop(paths); // gives the twin back
        rows.burn.push(stats.next().expect("burn's path")?);
        rows.folded.push(stats.next().expect("burn's folded path")?);
        rows.ort.push(next_stats(&mut stats, ort, "ONNX Runtime"));
        rows.torch.push(next_stats(&mut stats, twin, "PyTorch"));
        Ok(())
    }

    /// burn's training step with each of [`training_convs`] (none with --train-batch 0).
    fn time_training(&self) -> anyhow::Result<Vec<(String, Stats)>> {
        let a = self.a;
        let mut burn_train = Vec::new();
        if a.train_batch > 0 {
            for (conv, adam, label) in &training_convs(&self.burn) {
                eprintln!(
                    "timing a {} training step ({conv:?} convolutions, {adam:?} Adam) ...",
                    self.burn
                );
                let times = with_training_conv(*conv, || {
                    mtgrasp_train::step_timing::time_train_steps(
                        &self.device,
                        &self.cfg,
                        a.train_batch,
                        self.size,
                        1.min(a.warmup),
                        a.runs.min(5),
                        *adam,
                    )
                })?;
                burn_train.push((label.clone(), Stats::of(&times)));
            }
        }
        Ok(burn_train)
    }

    /// Prints the SGEMM rates and the table of the forward passes and the training steps,
    /// then the twin's check against the exported graph.
    fn print_table(
        &self,
        forward: &ForwardRows,
        burn_train: &[(String, Stats)],
        burn_gflops: f64,
        torch: &Result<serde_json::Value, String>,
    ) {
        let (a, burn) = (self.a, &self.burn);
        let torch_fwd = |i: usize| -> Option<Stats> { forward.torch[i].as_ref().ok().copied() };
        let torch_gflops = torch.as_ref().ok().and_then(|v| v["sgemm_gflops"].as_f64());
        let gemm_rate = burn_gflops.max(torch_gflops.unwrap_or(0.0));
        let torch_train = torch
            .as_ref()
            .ok()
            .and_then(|v| Stats::from_json(&v["train_step_ms"]));
        let torch_rate = if self.with_torch {
            let g = torch_gflops.map_or("n/a".to_string(), |g| format!("{g:.1} GFLOP/s"));
            format!(", PyTorch (CPU) {g}")
        } else {
            String::new()
        };
        println!(
            "conv FLOPs per image: {:.2} GFLOP; SGEMM rate: {burn} {burn_gflops:.1} GFLOP/s{torch_rate}; GEMM floor at {gemm_rate:.1} GFLOP/s",
            self.flops_per_image / 1e9,
        );
        println!();
        println!(
            "| path | batch | median ms | min ms | max ms | vs PyTorch | GEMM floor ms | floor / median |"
        );
        println!("|---|---|---|---|---|---|---|---|");
        for (i, &b) in a.batch.iter().enumerate() {
            let floor = Some(self.flops_per_image * b as f64 / (gemm_rate * 1e9) * 1e3);
            let t = torch_fwd(i);
            print_row(
                &format!("forward, {burn}"),
                b,
                Ok(forward.burn[i]),
                t,
                floor,
            );
            print_row(
                &format!("forward, {burn}, batch norm folded"),
                b,
                Ok(forward.folded[i]),
                t,
                floor,
            );
            print_row("forward, ONNX Runtime", b, forward.ort[i].clone(), t, floor);
            if self.with_torch {
                print_row(
                    "forward, PyTorch eager",
                    b,
                    forward.torch[i].clone(),
                    t,
                    floor,
                );
            }
        }
        if !burn_train.is_empty() {
            let tb = a.train_batch;
            for (label, bt) in burn_train {
                print_row(label, tb, Ok(*bt), torch_train, None);
            }
            if self.with_torch {
                print_row(
                    "training step, PyTorch eager (Adam)",
                    tb,
                    torch_train.ok_or_else(|| {
                        torch
                            .as_ref()
                            .err()
                            .cloned()
                            .unwrap_or_else(|| "no timing".into())
                    }),
                    torch_train,
                    None,
                );
            }
        }
        if let Ok(v) = torch
            && let Some(chk) = v.get("onnx_check").filter(|c| !c.is_null())
        {
            println!("\nPyTorch twin vs the exported ONNX graph (onnxruntime): {chk}");
        }
    }

    /// End to end: image in, pick plan out, per backend (burn on --device, and ONNX
    /// Runtime where `with_ort`).
    fn print_end_to_end(&self, with_ort: bool) -> anyhow::Result<()> {
        let (a, cfg) = (self.a, &self.cfg);
        println!(
            "\nend-to-end frame (640x480 image{} in, pick plan out), median of {} runs:",
            if cfg.input.mode.needs_depth() {
                " + depth"
            } else {
                ""
            },
            a.runs
        );
        println!(
            "| backend | preprocess ms | network ms | post-process + plan ms | total ms | preprocess + post share |"
        );
        println!("|---|---|---|---|---|---|");
        let mut backends = vec![(
            self.burn.as_str(),
            Backend::Burn,
            &self.burn_net,
            self.device.clone(),
        )];
        if cfg!(feature = "ort") && with_ort {
            let threads = a.threads;
            backends.push((
                "ONNX Runtime",
                Backend::Ort { threads },
                &self.net,
                Device::flex(),
            ));
        }
        for (name, backend, on, dev) in backends {
            let predictor =
                Predictor::new(on, dev, PostprocessConfig::default()).with_backend(backend)?;
            self.print_frame_row(name, &predictor)?;
        }
        Ok(())
    }

    /// One row of the end-to-end table: the frame through `predictor`, then the plan.
    fn print_frame_row(&self, name: &str, predictor: &Predictor) -> anyhow::Result<()> {
        let a = self.a;
        let (rgb, depth) = test_frame(self.cfg.input.mode);
        let target = self.cfg.classes.first().map(|c| Target::Class(c.clone()));
        let mut pre = Vec::new();
        let mut netw = Vec::new();
        let mut post = Vec::new();
        for i in 0..a.warmup + a.runs {
            let (scene, t) = predictor.predict(&rgb, depth.as_ref())?;
            let t0 = Instant::now();
            if let Some(target) = &target {
                let view = ConfidentView::new(&scene, crate::cmd::DEFAULT_MIN_SCORE)?;
                let _ = view.plan("frame", target, None)?;
            }
            let plan = t0.elapsed();
            if i >= a.warmup {
                pre.push(t.preprocess);
                netw.push(t.network);
                post.push(t.postprocess + plan);
            }
        }
        let (p, n, q) = (
            Stats::of(&pre).median,
            Stats::of(&netw).median,
            Stats::of(&post).median,
        );
        let total = p + n + q;
        println!(
            "| {name} | {p:.1} | {n:.1} | {q:.1} | {total:.1} | {:.1} % |",
            100.0 * (p + q) / total
        );
        Ok(())
    }

    /// Where burn's time goes, batch 1, layer kind by layer kind.
    fn print_layer_profile(&self) {
        let (a, burn, c, size) = (self.a, &self.burn, self.channels, self.size);
        let values = bench_values(c * size * size);
        let x: Tensor<4> = Tensor::from_data(
            burn::tensor::TensorData::new(values, [1, c, size, size]),
            &self.device,
        );
        let mut profile = super::bench_profile::Profile::default();
        for i in 0..a.warmup + a.runs {
            if i == a.warmup {
                profile = super::bench_profile::Profile::default();
            }
            profile.run(&self.burn_net, x.clone());
        }
        let total: f64 = profile.kinds.values().map(|(d, _)| d.as_secs_f64()).sum();
        println!(
            "\n{burn}, batch 1, layer by layer (mean of {} runs):",
            a.runs
        );
        println!("| layer kind | layers | ms per forward | share |");
        println!("|---|---|---|---|");
        let mut kinds: Vec<_> = profile.kinds.iter().collect();
        kinds.sort_by_key(|k| std::cmp::Reverse(k.1.0));
        for (kind, (d, calls)) in kinds {
            let ms = d.as_secs_f64() * 1e3 / a.runs as f64;
            println!(
                "| {kind} | {} | {ms:.1} | {:.1} % |",
                calls / a.runs,
                100.0 * d.as_secs_f64() / total
            );
        }
    }

    /// Where burn's training step goes: its phases, and every layer kind forward and
    /// backward (mtgrasp_train::step_profile), with each of [`training_convs`].
    fn print_training_profile(&self) -> anyhow::Result<()> {
        let a = self.a;
        if a.train_batch == 0 {
            return Ok(());
        }
        let steps = a.runs.min(3);
        for (conv, adam, label) in &training_convs(&self.burn) {
            eprintln!(
                "profiling a {} training step ({conv:?} convolutions, {adam:?} Adam) ...",
                self.burn
            );
            let p = with_training_conv(*conv, || {
                mtgrasp_train::step_profile::profile_train_step(
                    &self.device,
                    &self.cfg,
                    a.train_batch,
                    self.size,
                    1.min(a.warmup),
                    steps,
                    *adam,
                )
            })?;
            println!(
                "\n{label}, batch {}, phase by phase and layer by layer (mean of {steps} steps):",
                a.train_batch
            );
            print!("{}", p.markdown());
        }
        Ok(())
    }
}
