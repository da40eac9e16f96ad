//! Writes a tiny synthetic data set (see `mtgrasp_testutil::synthetic`) for smoke runs:
//!
//! ```text
//! cargo run -p mtgrasp-train --example tiny_sets -- cornell OUT [N] [SIZE] [SEED]
//! cargo run -p mtgrasp-train --example tiny_sets -- vmrd    OUT [N] [SIZE] [SEED]
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: tiny_sets cornell|vmrd OUT [N=40] [SIZE=128] [SEED=0]";
    let (Some(kind), Some(out)) = (args.first(), args.get(1)) else {
        eprintln!("{usage}");
        return ExitCode::FAILURE;
    };
    let num = |i: usize, default: u64| -> Result<u64, String> {
        args.get(i).map_or(Ok(default), |s| {
            s.parse()
                .map_err(|_| format!("{s:?} is not a number\n{usage}"))
        })
    };
    let run = || -> Result<(), String> {
        let (n, size, seed) = (num(2, 40)? as usize, num(3, 128)? as u32, num(4, 0)?);
        let out = PathBuf::from(out);
        std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
        match kind.as_str() {
            "cornell" => mtgrasp_testutil::synthetic::write_tiny_cornell(&out, n, size, seed, true),
            "vmrd" => mtgrasp_testutil::synthetic::write_tiny_vmrd(&out, n, size, seed),
            _ => return Err(usage.into()),
        }
        .map_err(|e| e.to_string())?;
        println!(
            "wrote {n} {kind} samples of {size}x{size} into {}",
            out.display()
        );
        Ok(())
    };
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
