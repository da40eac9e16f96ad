//! A bounded load test of `mtgrasp serve`, loopback only, that stops by itself:
//! `clients` threads send detection requests for `seconds` (and at most `max_requests`
//! each), while one more thread interleaves malformed requests (bad base64, bad JSON,
//! unknown fields, bombs, oversize bodies). It reports throughput, p50 / p99 latency,
//! the status counts, and checks that every good request below the queue limit got 200
//! with the same scene as a lone request, and that no answer was a 5xx.
//!
//! ```sh
//! cargo run --release -p mtgrasp-serve --example load -- --model demo --clients 4 --seconds 30
//! cargo run --release -p mtgrasp-serve --example load -- --model paper --clients 2 --seconds 30
//! cargo run --release -p mtgrasp-serve --example load -- --weights runs/vmrd-demo --image pile.jpg
//! ```
//! `--model demo|paper|tiny` builds a random-weight network of that shape (the demo's
//! Darknet-53 at width 1/4 and 160 px, the paper's VMRD network at 608 px): timing does
//! not depend on the weights, only on the shape (and a little on how many detections
//! post-processing sees). `--max-batch N` lets the worker batch requests.

use mtgrasp_data::image_io::{RgbImage, encode_rgb};
use mtgrasp_model::{Device, ModelConfig, MultiTaskNet};
use mtgrasp_serve::{Client, DetectRequest, Limits, ServeConfig};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

struct Args {
    model: String,
    weights: Option<PathBuf>,
    image: Option<PathBuf>,
    clients: usize,
    seconds: f64,
    max_requests: usize,
    max_batch: usize,
    max_queue: usize,
    storm: bool,
}

fn args() -> Args {
    let mut a = Args {
        model: "demo".into(),
        weights: None,
        image: None,
        clients: 4,
        seconds: 30.0,
        max_requests: 100_000,
        max_batch: 1,
        max_queue: 16,
        storm: true,
    };
    let v: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < v.len() {
        let val = || v.get(i + 1).cloned().expect("a value after the flag");
        match v[i].as_str() {
            "--model" => a.model = val(),
            "--weights" => a.weights = Some(val().into()),
            "--image" => a.image = Some(val().into()),
            "--clients" => a.clients = val().parse().expect("--clients N"),
            "--seconds" => a.seconds = val().parse().expect("--seconds S"),
            "--max-requests" => a.max_requests = val().parse().expect("--max-requests N"),
            "--max-batch" => a.max_batch = val().parse().expect("--max-batch N"),
            "--max-queue" => a.max_queue = val().parse().expect("--max-queue N"),
            "--no-storm" => {
                a.storm = false;
                i += 1;
                continue;
            }
            other => panic!("unknown flag {other}"),
        }
        i += 2;
    }
    assert!(
        a.seconds > 0.0 && a.seconds <= 600.0,
        "--seconds in (0, 600]"
    );
    assert!(a.clients >= 1 && a.clients <= 64, "--clients in 1..=64");
    a
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// The served network's weights: --weights, or a random-weight network of --model's shape
/// saved in `dir`.
fn weights(a: &Args, dir: &std::path::Path) -> PathBuf {
    if let Some(w) = &a.weights {
        return w.clone();
    }
    let cfg = match a.model.as_str() {
        "paper" => ModelConfig::vmrd_paper(),
        "tiny" => ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES),
        "demo" => {
            let mut c = ModelConfig::tiny_vmrd(160, &mtgrasp_data::VMRD_CLASSES);
            c.backbone.width_multiplier = 0.25;
            c
        }
        m => panic!("--model demo|paper|tiny, not {m}"),
    };
    let p = dir.join("model.safetensors");
    MultiTaskNet::new(&cfg, &Device::flex())
        .unwrap()
        .save(&p)
        .unwrap();
    p
}

/// The request's image: --image's bytes, or a 640x480 PNG of stripes.
fn image(a: &Args) -> Vec<u8> {
    match &a.image {
        Some(p) => std::fs::read(p).unwrap(),
        None => {
            let (w, h) = (640u32, 480u32);
            let px: Vec<u8> = (0..w * h)
                .flat_map(|i| [(i % w * 3 % 256) as u8, (i / w * 5 % 256) as u8, 90])
                .collect();
            encode_rgb(&RgbImage::from_raw(w, h, px).unwrap(), true).unwrap()
        }
    }
}

/// What the good clients count, shared between their threads.
#[derive(Clone, Default)]
struct Tally {
    /// Answers by status.
    statuses: Arc<Mutex<BTreeMap<u16, usize>>>,
    /// 200 answers whose objects differ from the lone request's.
    wrong: Arc<Mutex<usize>>,
    /// Latencies of the 200 answers, ms.
    latencies: Arc<Mutex<Vec<f64>>>,
    /// Sum of the 200 answers' batch sizes.
    batch_sum: Arc<Mutex<usize>>,
}

/// One good client: sends `body` until `deadline` (at most `max` requests), counting
/// into `tally` and comparing each scene with `reference`.
fn good_client(
    c: Client,
    body: Arc<Vec<u8>>,
    tally: Tally,
    reference: Vec<mtgrasp_serve::DetectedObject>,
    max: usize,
    deadline: Instant,
) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        for _ in 0..max {
            if Instant::now() >= deadline {
                break;
            }
            let t = Instant::now();
            let r = c.post("/v1/detect", "application/json", &body).unwrap();
            let ms = t.elapsed().as_secs_f64() * 1e3;
            *tally.statuses.lock().unwrap().entry(r.status).or_default() += 1;
            if r.status == 200 {
                tally.latencies.lock().unwrap().push(ms);
                let ans: mtgrasp_serve::DetectResponse = serde_json::from_slice(&r.body).unwrap();
                *tally.batch_sum.lock().unwrap() += ans.batch_size;
                if ans.objects != reference {
                    *tally.wrong.lock().unwrap() += 1;
                }
            }
        }
    })
}

/// The malformed storm: bad requests in turn every 5 ms until `deadline`; returns the
/// answers' statuses (0: no answer).
fn storm(c: Client, deadline: Instant) -> std::thread::JoinHandle<BTreeMap<u16, usize>> {
    std::thread::spawn(move || {
        let bad: Vec<(&str, Vec<u8>)> = vec![
            ("application/json", b"{\"image\": \"***\"}".to_vec()),
            ("application/json", b"{\"image\": ".to_vec()),
            (
                "application/json",
                b"{\"image\": \"AAAA\", \"bogus\": 1}".to_vec(),
            ),
            (
                "application/json",
                b"{\"image\": \"iVBORw0KGgo=\"}".to_vec(),
            ),
            ("text/plain", b"hello".to_vec()),
            ("application/json", vec![b' '; 9 << 20]),
            ("multipart/form-data; boundary=x", b"--x\r\nbroken".to_vec()),
        ];
        let mut counts = BTreeMap::<u16, usize>::new();
        for k in 0..100_000usize {
            if Instant::now() >= deadline {
                break;
            }
            let (ct, b) = &bad[k % bad.len()];
            let s = c.post("/v1/detect", ct, b).map(|r| r.status).unwrap_or(0);
            *counts.entry(s).or_default() += 1;
            std::thread::sleep(Duration::from_millis(5));
        }
        counts
    })
}

/// Prints the good requests' numbers and the storm's statuses; whether the run passed: no
/// 5xx but 503, no answer differing from the lone one, and no 503 below the queue limit.
fn report(a: &Args, tally: &Tally, elapsed: f64, storm: Option<&BTreeMap<u16, usize>>) -> bool {
    let mut lat = tally.latencies.lock().unwrap().clone();
    lat.sort_by(f64::total_cmp);
    let st = tally.statuses.lock().unwrap().clone();
    let ok = st.get(&200).copied().unwrap_or(0);
    let errors5 = st
        .iter()
        .filter(|(s, _)| **s >= 500 && **s != 503)
        .map(|(_, n)| n)
        .sum::<usize>();
    println!(
        "good requests: {:?}; throughput {:.2} req/s; latency p50 {:.0} ms, p99 {:.0} ms; mean batch {:.2}; answers differing from the lone one: {}",
        st,
        ok as f64 / elapsed,
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        *tally.batch_sum.lock().unwrap() as f64 / ok.max(1) as f64,
        tally.wrong.lock().unwrap()
    );
    if let Some(s) = storm {
        println!("malformed storm statuses: {s:?}");
    }
    let storm_5xx = storm
        .map(|s| {
            s.iter()
                .filter(|(k, _)| **k >= 500 || **k == 0)
                .map(|(_, n)| n)
                .sum::<usize>()
        })
        .unwrap_or(0);
    let busy = st.get(&503).copied().unwrap_or(0);
    errors5 == 0
        && storm_5xx == 0
        && *tally.wrong.lock().unwrap() == 0
        && (a.clients > a.max_queue || busy == 0)
}

fn main() {
    let a = args();
    let dir = tempfile::tempdir().unwrap();
    let weights = weights(&a, dir.path());
    let image = image(&a);
    let mut cfg = ServeConfig::new(weights);
    cfg.addr = "127.0.0.1:0".parse().unwrap();
    cfg.max_batch = a.max_batch;
    cfg.limits = Limits {
        max_queue: a.max_queue,
        max_body_bytes: 8 << 20,
        timeout: Duration::from_secs(120),
        ..Limits::default()
    };
    let server = mtgrasp_serve::start(cfg).unwrap();
    let client = Client::new(server.addr());
    let req = DetectRequest::new(&image);
    let reference = client.detect(&req).unwrap();
    println!(
        "model {} ({} px), {} clients for {} s, max batch {}, queue {}; lone request: {:.0} ms (network {:.0} ms)",
        a.weights
            .as_ref()
            .map(|w| w.display().to_string())
            .unwrap_or(a.model.clone()),
        client.model().unwrap().input_size,
        a.clients,
        a.seconds,
        a.max_batch,
        a.max_queue,
        reference.timings_ms.total,
        reference.timings_ms.network
    );
    let body = Arc::new(serde_json::to_vec(&req).unwrap());
    let deadline = Instant::now() + Duration::from_secs_f64(a.seconds);
    let tally = Tally::default();
    let t0 = Instant::now();
    let handles: Vec<_> = (0..a.clients)
        .map(|_| {
            good_client(
                client.clone(),
                body.clone(),
                tally.clone(),
                reference.objects.clone(),
                a.max_requests,
                deadline,
            )
        })
        .collect();
    let storm = a.storm.then(|| storm(client.clone(), deadline));
    for h in handles {
        h.join().unwrap();
    }
    let elapsed = t0.elapsed().as_secs_f64();
    let storm = storm.map(|h| h.join().unwrap());
    let fine = report(&a, &tally, elapsed, storm.as_ref());
    server.shutdown().unwrap();
    println!(
        "{}",
        if fine {
            "PASS: no errors, no 5xx"
        } else {
            "FAIL"
        }
    );
    if !fine {
        std::process::exit(1);
    }
}
