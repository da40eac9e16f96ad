//! SIGTERM with a stalled client: the server (with its signal handling on, as
//! `mtgrasp serve` runs it) stops within its grace period although one client declared a
//! body it never sends and another sent half a head. In a test binary of its own, since it
//! signals its own process.

mod common;
use common::*;

use mtgrasp_serve::{Client, Limits, ServeConfig};
use std::io::Write;
use std::time::{Duration, Instant};

#[cfg(unix)]
#[test]
fn sigterm_stops_the_server_within_the_grace_period_with_stalled_clients() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = ServeConfig::new(weights(dir.path()));
    cfg.addr = "127.0.0.1:0".parse().unwrap();
    cfg.handle_signals = true;
    cfg.limits = Limits {
        header_timeout: Duration::from_secs(30),
        body_timeout: Duration::from_secs(30),
        shutdown_grace: Duration::from_secs(1),
        ..Limits::default()
    };
    let server = mtgrasp_serve::start(cfg).unwrap();
    let addr = server.addr();
    // The accept loop, and with it the signal handler, is running once this is answered;
    // a moment more so that the handler is surely in place before the signal.
    assert_eq!(Client::new(addr).get("/healthz").unwrap().status, 200);
    std::thread::sleep(Duration::from_millis(300));
    let mut body = connect(addr, Duration::from_secs(8));
    body.write_all(b"POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"grasp")
        .unwrap();
    let mut head = connect(addr, Duration::from_secs(8));
    head.write_all(b"GET /healthz HTTP/1.1\r\nHost: a\r\n")
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let t = Instant::now();
    let kill = std::process::Command::new("kill")
        .args(["-TERM", &std::process::id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    server.wait().unwrap();
    let took = t.elapsed();
    assert!(
        took < Duration::from_secs(3),
        "SIGTERM took {took:?} to stop the server with a 1 s grace period"
    );
    for (name, s) in [("body", &mut body), ("head", &mut head)] {
        assert!(
            closed_within(s, Duration::from_secs(1)),
            "{name}: still open"
        );
    }
    assert!(std::net::TcpStream::connect(addr).is_err(), "stopped");
}
