//! The PyTorch twin (`benches/torch_twin.py`, embedded): the same network in PyTorch
//! eager, started as a child process that takes turns with the other paths over a pipe
//! (one JSON line an answer).

use anyhow::Context;
use std::path::Path;
use std::time::Duration;

/// The twin script, written to a temporary folder when PyTorch is timed.
pub const TORCH_TWIN: &str = include_str!("../../../benches/torch_twin.py");

/// How the twin is run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TwinOptions {
    /// The Python interpreter with torch (`none`: PyTorch is not timed).
    pub python: String,
    /// Threads for torch (`None`: its default).
    pub threads: Option<usize>,
    /// Untimed forward passes first.
    pub warmup: usize,
    /// The training step's batch (0: none).
    pub train_batch: usize,
    /// Training steps timed.
    pub train_runs: usize,
}

/// The PyTorch twin, running with `--turns` so that it takes turns with the other paths:
/// it answers `forward B` with one forward pass it timed itself, `finish` with the
/// training step, the SGEMM rate and its versions.
pub struct TorchTwin {
    child: std::process::Child,
    stdin: std::process::ChildStdin,
    stdout: std::io::BufReader<std::process::ChildStdout>,
    /// Where its stderr goes (a file: a pipe nobody reads while it runs could fill up).
    stderr: std::path::PathBuf,
}

impl TorchTwin {
    /// Starts the twin on `weights`, checks it against `onnx`, and waits until it is ready;
    /// `Err` says why PyTorch is not timed (`python` "none", no torch, a failed check).
    pub fn start(
        o: &TwinOptions,
        weights: &Path,
        onnx: &Path,
        size: usize,
        dir: &Path,
    ) -> Result<Self, String> {
        use std::process::Stdio;
        if o.python == "none" {
            return Err("skipped (--python none)".into());
        }
        let script = dir.join("torch_twin.py");
        std::fs::write(&script, TORCH_TWIN)
            .map_err(|e| format!("writing {}: {e}", script.display()))?;
        let stderr = dir.join("torch_twin.stderr");
        let stderr_file = std::fs::File::create(&stderr)
            .map_err(|e| format!("creating {}: {e}", stderr.display()))?;
        let mut cmd = std::process::Command::new(&o.python);
        cmd.arg(&script)
            .arg("--weights")
            .arg(weights)
            .arg("--onnx")
            .arg(onnx)
            .args(["--size", &size.to_string(), "--turns"])
            .args([
                "--warmup",
                &o.warmup.to_string(),
                "--train-batch",
                &o.train_batch.to_string(),
                "--train-runs",
                &o.train_runs.to_string(),
            ])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(stderr_file);
        if let Some(t) = o.threads {
            cmd.args(["--threads", &t.to_string()]);
        }
        let mut child = cmd
            .spawn()
            .map_err(|e| format!("could not run {}: {e}", o.python))?;
        let mut stdin = child.stdin.take().expect("piped stdin");
        let mut stdout = std::io::BufReader::new(child.stdout.take().expect("piped stdout"));
        let head = exchange(&mut stdin, &mut stdout, None);
        if head.as_ref().map_or(true, check_failed) {
            drop(stdin);
            return Err(Self::failure(child, &stderr, head));
        }
        Ok(TorchTwin {
            child,
            stdin,
            stdout,
            stderr,
        })
    }

    /// Why the twin stopped, from its last line (`last`: a failed ONNX check, or why no
    /// usable line came), its exit code and its stderr.
    fn failure(
        mut child: std::process::Child,
        stderr: &Path,
        last: Result<serde_json::Value, String>,
    ) -> String {
        let status = child.wait();
        let stderr = std::fs::read_to_string(stderr).unwrap_or_default();
        let stderr = stderr.trim();
        match last {
            Ok(h) if check_failed(&h) => format!(
                "the PyTorch twin's outputs differ from the exported graph: {}",
                h["onnx_check"]
            ),
            _ if status.as_ref().ok().and_then(|s| s.code()) == Some(3) => {
                format!("PyTorch not timed: {stderr}")
            }
            last => format!(
                "the PyTorch twin failed ({}, {}): {stderr}",
                status.map_or_else(|e| e.to_string(), |s| s.to_string()),
                last.err().unwrap_or_else(|| "stopped".into())
            ),
        }
    }

    /// One forward pass at `batch`, as the twin timed it (the pipe is not in the time).
    pub fn forward(&mut self, batch: usize) -> anyhow::Result<Duration> {
        let v = exchange(
            &mut self.stdin,
            &mut self.stdout,
            Some(&format!("forward {batch}")),
        )
        .map_err(|e| anyhow::anyhow!("the PyTorch twin {e}"))?;
        let ms = v["ms"]
            .as_f64()
            .filter(|ms| ms.is_finite() && *ms >= 0.0)
            .with_context(|| format!("the PyTorch twin answered {v}"))?;
        Ok(Duration::from_secs_f64(ms / 1e3))
    }

    /// Ends the turns: the twin times its training step and the SGEMM rate and prints its
    /// report (the first line's fields with the rest).
    pub fn finish(self) -> Result<serde_json::Value, String> {
        let TorchTwin {
            mut child,
            mut stdin,
            mut stdout,
            stderr,
        } = self;
        let report = exchange(&mut stdin, &mut stdout, Some("finish"));
        // the twin exits after its report, or on the end of its input where it had none
        drop(stdin);
        match report {
            Ok(r) if r.is_object() => {
                let _ = child.wait();
                Ok(r)
            }
            Ok(_) => Err(Self::failure(
                child,
                &stderr,
                Err("sent a report that is not a JSON object".into()),
            )),
            Err(e) => Err(Self::failure(child, &stderr, Err(e))),
        }
    }
}

/// Sends `command` to the twin (none: only reads) and reads its one-line JSON answer; the
/// error reads after "the PyTorch twin".
fn exchange(
    stdin: &mut std::process::ChildStdin,
    stdout: &mut std::io::BufReader<std::process::ChildStdout>,
    command: Option<&str>,
) -> Result<serde_json::Value, String> {
    use std::io::{BufRead, Write};
    if let Some(c) = command {
        writeln!(stdin, "{c}")
            .and_then(|_| stdin.flush())
            .map_err(|e| format!("could not be written to: {e}"))?;
    }
    let mut line = String::new();
    match stdout.read_line(&mut line) {
        Ok(0) => Err("stopped".into()),
        Ok(_) => serde_json::from_str(&line)
            .map_err(|e| format!("answered with no JSON ({e}): {}", line.trim())),
        Err(e) => Err(format!("could not be read: {e}")),
    }
}

/// Whether the twin's first line reports a failed ONNX check.
fn check_failed(head: &serde_json::Value) -> bool {
    head["onnx_check"]["ok"] == serde_json::Value::Bool(false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_twin_is_the_repository_script() {
        let on_disk = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../benches/torch_twin.py"
        ))
        .unwrap();
        assert_eq!(on_disk, TORCH_TWIN);
        assert!(TORCH_TWIN.contains("def main"));
    }
}
