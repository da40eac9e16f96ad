//! The network worker: one thread that owns the network and runs what the queue holds,
//! up to `max_batch` requests per forward pass.

use crate::ServeError;
use mtgrasp_infer::Predictor;
use mtgrasp_model::{InputTransform, ModelConfig};
use mtgrasp_scene::{PostprocessConfig, Scene};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, oneshot};

/// One prepared input waiting for the network.
pub(crate) struct Job {
    pub input: Vec<f32>,
    pub transform: InputTransform,
    pub reply: oneshot::Sender<JobOutput>,
}

/// What the network made of a job.
pub(crate) struct JobOutput {
    pub scene: Result<Scene, String>,
    /// When the worker took the job.
    pub started: Instant,
    /// The forward pass of the batch.
    pub network: Duration,
    /// Decoding and post-processing of the batch.
    pub postprocess: Duration,
    /// Jobs in the batch.
    pub batch: usize,
}

/// The running worker.
pub(crate) struct Worker {
    pub jobs: mpsc::Sender<Job>,
    pub config: ModelConfig,
    pub weights: PathBuf,
    /// The answers' gates when a request leaves `min_score` out: the weights'
    /// calibration's, else the defaults.
    pub gates: mtgrasp_api::answer::Gates,
    pub thread: JoinHandle<()>,
}

/// Loads the network on a new thread and starts serving `capacity` queued jobs.
pub(crate) fn spawn(
    weights: &Path,
    device: &str,
    backend: mtgrasp_infer::Backend,
    postprocess: PostprocessConfig,
    max_batch: usize,
    capacity: usize,
) -> Result<Worker, ServeError> {
    let (tx, mut rx) = mpsc::channel::<Job>(capacity.max(1));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let weights = weights.to_path_buf();
    let device = device.to_string();
    let thread = std::thread::Builder::new()
        .name("mtgrasp-network".into())
        .spawn(move || {
            let loaded = mtgrasp_model::device_from_name(&device)
                .map_err(|e| e.to_string())
                .and_then(|d| Predictor::load(&weights, d, postprocess).map_err(|e| e.to_string()))
                .and_then(|(p, file)| match p.with_backend(backend) {
                    Ok(p) => Ok((p, file)),
                    Err(e) => Err(e.to_string()),
                });
            let predictor = match loaded {
                Ok((p, file)) => {
                    let _ = ready_tx.send(Ok((p.config().clone(), file, p.gates())));
                    p
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                    return;
                }
            };
            while let Some(first) = rx.blocking_recv() {
                let mut batch = vec![first];
                while batch.len() < max_batch.max(1) {
                    match rx.try_recv() {
                        Ok(j) => batch.push(j),
                        Err(_) => break,
                    }
                }
                // A request that timed out or whose client left is not run.
                batch.retain(|j| !j.reply.is_closed());
                if batch.is_empty() {
                    continue;
                }
                run_batch(&predictor, batch);
            }
        })
        .map_err(|e| ServeError::Io(format!("cannot start the network thread: {e}")))?;
    match ready_rx.recv() {
        Ok(Ok((config, weights, gates))) => Ok(Worker {
            jobs: tx,
            config,
            weights,
            gates,
            thread,
        }),
        Ok(Err(e)) => {
            let _ = thread.join();
            Err(ServeError::Load(e))
        }
        Err(_) => {
            let _ = thread.join();
            Err(ServeError::Load(
                "the network thread stopped while loading".into(),
            ))
        }
    }
}

fn run_batch(predictor: &Predictor, batch: Vec<Job>) {
    let started = Instant::now();
    let n = batch.len();
    let mut inputs = Vec::with_capacity(n);
    let mut transforms = Vec::with_capacity(n);
    let mut rest = Vec::with_capacity(n);
    for j in batch {
        inputs.push(j.input);
        transforms.push(j.transform);
        rest.push(j.reply);
    }
    // A panic in the network must not take the server down: it becomes an error answer.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        predictor.run_prepared(&inputs, &transforms)
    }));
    match result {
        Ok(Ok((scenes, network, postprocess))) => {
            for (scene, reply) in scenes.into_iter().zip(rest) {
                let _ = reply.send(JobOutput {
                    scene: Ok(scene),
                    started,
                    network,
                    postprocess,
                    batch: n,
                });
            }
        }
        other => {
            let msg = match other {
                Ok(Err(e)) => e.to_string(),
                _ => "the network panicked".to_string(),
            };
            for reply in rest {
                let _ = reply.send(JobOutput {
                    scene: Err(msg.clone()),
                    started,
                    network: started.elapsed(),
                    postprocess: Duration::ZERO,
                    batch: n,
                });
            }
        }
    }
}
