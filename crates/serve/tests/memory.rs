//! The process's memory after a burst of large partial bodies: after one large request
//! read whole, several connections each send 20 MiB of a declared 30 MiB body, the server
//! buffers them, the clients go away, and the resident memory (`VmRSS` in
//! /proc/self/status; the server runs in this test's process, alone in this test binary so
//! that no other test moves it) comes back to within 32 MiB of where it started, within
//! 3 s. The burst itself is 120 MiB.
//!
//! Measured on the 2-core machine: 23 MiB before, 141 MiB at the peak, 24 MiB 0.1 s after
//! the clients closed. Bodies read as before (axum's `to_bytes` over hyper's chunks) kept
//! 137 MiB of a 176 MiB peak; bodies read into heap buffers of their declared length kept
//! 104 MiB of 137 MiB once the large request had raised glibc's mmap threshold.

mod common;
use common::*;

use mtgrasp_serve::Limits;
use std::io::Write;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Resident memory of this process, bytes.
fn rss() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

const MIB: u64 = 1 << 20;

#[test]
fn memory_goes_back_after_a_burst_of_large_partial_bodies() {
    if rss().is_none() {
        eprintln!("no /proc/self/status: skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let limits = Limits {
        max_body_bytes: 32 << 20,
        max_buffered_bytes: 512 << 20,
        body_timeout: Duration::from_secs(30),
        ..Limits::default()
    };
    let (server, c) = serve_tiny(dir.path(), limits);
    let addr = server.addr();
    assert_eq!(c.get("/healthz").unwrap().status, 200);
    // A large request read whole first (as a robot's frames are): after it, glibc serves
    // allocations of that size from its heap instead of mapping them (its mmap threshold
    // rises to the largest block freed), which is where freed pages stay resident.
    let mut whole = vec![b' '; 31 << 20];
    whole[0] = b'[';
    *whole.last_mut().unwrap() = b']';
    let r = c.post("/v1/pose", "application/json", &whole).unwrap();
    assert_eq!(r.status, 400, "{}", String::from_utf8_lossy(&r.body));
    drop(whole);
    const CONNECTIONS: usize = 6;
    const SENT_MIB: usize = 20;
    let chunk = Arc::new(vec![b' '; MIB as usize]);
    let base = rss().unwrap();
    let senders: Vec<_> = (0..CONNECTIONS)
        .map(|_| {
            let chunk = chunk.clone();
            std::thread::spawn(move || {
                let mut s = connect(addr, Duration::from_secs(10));
                s.write_all(
                    format!(
                        "POST /v1/detect HTTP/1.1\r\nHost: a\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
                        30 * MIB
                    )
                    .as_bytes(),
                )
                .unwrap();
                for _ in 0..SENT_MIB {
                    s.write_all(&chunk).unwrap();
                }
                s
            })
        })
        .collect();
    let conns: Vec<_> = senders.into_iter().map(|h| h.join().unwrap()).collect();
    let burst = (CONNECTIONS * SENT_MIB) as u64 * MIB;
    let t = Instant::now();
    let mut peak = rss().unwrap();
    while peak < base + burst * 9 / 10 && t.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
        peak = peak.max(rss().unwrap());
    }
    assert!(
        peak >= base + burst * 9 / 10,
        "the burst was buffered: {} MiB before, {} MiB at most",
        base / MIB,
        peak / MIB
    );
    drop(conns);
    let tolerance = 32 * MIB;
    let t = Instant::now();
    let mut after = rss().unwrap();
    while after > base + tolerance && t.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(50));
        after = rss().unwrap();
    }
    eprintln!(
        "RSS: {} MiB before the burst, {} MiB at its peak, {} MiB {:.1} s after the clients closed",
        base / MIB,
        peak / MIB,
        after / MIB,
        t.elapsed().as_secs_f64()
    );
    assert!(
        after <= base + tolerance,
        "RSS stayed at {} MiB after the burst ({} MiB before, {} MiB at the peak)",
        after / MIB,
        base / MIB,
        peak / MIB
    );
    // And the server still answers.
    assert_eq!(c.get("/healthz").unwrap().status, 200);
    server.shutdown().unwrap();
}
