//! The HTTP layer under the routes, against the real server on a loopback port over raw
//! sockets: every refusal of a malformed or oversized request is the service's JSON error
//! body; slow clients get 408 at the header and body deadlines; connections past the cap
//! and bodies past the buffer budget get 503; shutdown is bounded with stalled clients;
//! error messages quote a bounded prefix of what the client sent; keep-alive, pipelining,
//! chunked bodies and `Expect: 100-continue` still work.
//!
//! Each test uses a few connections and ends a few seconds past its deadlines at most.

mod common;
use common::*;

use mtgrasp_serve::Limits;
use serde_json::{Value, json};
use std::io::{BufReader, Write};
use std::time::{Duration, Instant};

#[test]
fn every_http_layer_refusal_is_a_json_error() {
    let dir = tempfile::tempdir().unwrap();
    let limits = Limits {
        max_body_bytes: 256 << 10,
        ..Limits::default()
    };
    let (server, _c) = serve_tiny(dir.path(), limits);
    let addr = server.addr();
    let many: String = (0..150).map(|i| format!("X-{i}: y\r\n")).collect();
    let cases: Vec<(String, u16, Option<&str>)> = vec![
        (
            format!("GET /{} HTTP/1.1\r\nHost: a\r\n\r\n", "a".repeat(10_000)),
            414,
            None,
        ),
        (
            format!("GET /healthz HTTP/1.1\r\nHost: a\r\n{many}\r\n"),
            431,
            Some("headers"),
        ),
        (
            format!(
                "GET /healthz HTTP/1.1\r\nHost: a\r\nX-Big: {}\r\n\r\n",
                "b".repeat(40_000)
            ),
            431,
            Some("headers"),
        ),
        ("\x01\x02 garbage\r\n\r\n".into(), 400, None),
        ("GET / HTTP/9.9\r\nHost: a\r\n\r\n".into(), 400, None),
        ("GET /a b HTTP/1.1\r\nHost: a\r\n\r\n".into(), 400, None),
        (
            "POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Length: -1\r\n\r\n".into(),
            400,
            Some("content-length"),
        ),
        (
            "POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Length: ten\r\n\r\n".into(),
            400,
            Some("content-length"),
        ),
        (
            "POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Length: 2\r\nContent-Length: 3\r\n\r\n{}"
                .into(),
            400,
            Some("content-length"),
        ),
        (
            "POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Length: 2\r\nTransfer-Encoding: chunked\r\n\r\n{}"
                .into(),
            400,
            Some("transfer-encoding"),
        ),
        // A declared body past --max-body: refused before any of it is read, on any route.
        (
            "GET /healthz HTTP/1.1\r\nHost: a\r\nContent-Length: 1073741824\r\n\r\n".into(),
            413,
            Some("body"),
        ),
    ];
    for (req, status, field) in &cases {
        let a = exchange(addr, req.as_bytes());
        let v = a.json_error(*status);
        if let Some(f) = field {
            assert_eq!(v["error"]["field"], *f, "{v}");
        }
        assert_eq!(a.header("connection"), Some("close"));
    }
    // A chunked body past --max-body: refused as it comes.
    let mut s = connect(addr, Duration::from_secs(5));
    s.write_all(b"POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n")
        .unwrap();
    let chunk = vec![b' '; 64 << 10];
    for _ in 0..5 {
        if s.write_all(format!("{:x}\r\n", chunk.len()).as_bytes())
            .is_err()
            || s.write_all(&chunk).is_err()
            || s.write_all(b"\r\n").is_err()
        {
            break;
        }
    }
    let v = read_answer(&mut BufReader::new(s)).unwrap().json_error(413);
    assert_eq!(v["error"]["field"], "body");
    // The server is still well, and counted what it refused.
    let a = exchange(addr, b"GET /metrics HTTP/1.1\r\nHost: a\r\n\r\n");
    let m = String::from_utf8(a.body).unwrap();
    assert!(
        m.contains("mtgrasp_http_requests_total{route=\"other\",status=\"414\"} 1"),
        "{m}"
    );
    server.shutdown().unwrap();
}

#[test]
fn slow_clients_get_408_at_the_header_and_body_deadlines() {
    let dir = tempfile::tempdir().unwrap();
    let limits = Limits {
        header_timeout: Duration::from_secs(1),
        body_timeout: Duration::from_secs(1),
        ..Limits::default()
    };
    let (server, c) = serve_tiny(dir.path(), limits);
    let doc = openapi(&c);
    let addr = server.addr();
    // Three slow clients at once: one trickles its head a byte every 100 ms, one sends
    // nothing, one declares 100 bytes of body and sends 7.
    let trickle = std::thread::spawn(move || {
        let mut s = connect(addr, Duration::from_secs(5));
        let t = Instant::now();
        let mut w = s.try_clone().unwrap();
        let writer = std::thread::spawn(move || {
            let head = b"GET /healthz HTTP/1.1\r\nHost: a\r\nX-Slow: ".iter();
            for b in head.chain(std::iter::repeat(&b'z')).take(40) {
                if w.write_all(&[*b]).is_err() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        });
        let a = read_answer(&mut BufReader::new(&mut s)).unwrap();
        let took = t.elapsed();
        writer.join().unwrap();
        (a, took)
    });
    let idle = std::thread::spawn(move || {
        let s = connect(addr, Duration::from_secs(5));
        let t = Instant::now();
        let a = read_answer(&mut BufReader::new(s)).unwrap();
        (a, t.elapsed())
    });
    let body = std::thread::spawn(move || {
        let mut s = connect(addr, Duration::from_secs(5));
        let t = Instant::now();
        s.write_all(b"POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"grasp")
            .unwrap();
        let a = read_answer(&mut BufReader::new(s)).unwrap();
        (a, t.elapsed())
    });
    for (name, h, field) in [
        ("trickled head", trickle, Value::Null),
        ("idle", idle, Value::Null),
        ("short body", body, json!("body")),
    ] {
        let (a, took) = h.join().unwrap();
        let v = a.json_error(408);
        assert_eq!(v["error"]["field"], field, "{name}: {v}");
        if name == "short body" {
            check_post_answer(&doc, "/v1/pose", 408, &v);
        }
        assert!(
            took >= Duration::from_millis(900) && took < Duration::from_millis(2500),
            "{name}: answered after {took:?}, the deadline is 1 s"
        );
    }
    server.shutdown().unwrap();
}

#[test]
fn connections_past_the_cap_get_503_and_a_closed_one_frees_its_slot() {
    let dir = tempfile::tempdir().unwrap();
    let limits = Limits {
        max_connections: 2,
        header_timeout: Duration::from_secs(5),
        ..Limits::default()
    };
    let (server, c) = serve_tiny(dir.path(), limits);
    let addr = server.addr();
    let held: Vec<_> = (0..2)
        .map(|_| connect(addr, Duration::from_secs(5)))
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    let t = Instant::now();
    let a = exchange(addr, b"GET /healthz HTTP/1.1\r\nHost: a\r\n\r\n");
    let v = a.json_error(503);
    assert_eq!(a.header("retry-after"), Some("1"));
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("--max-connections")
    );
    assert!(t.elapsed() < Duration::from_secs(2), "answered at once");
    drop(held);
    let t = Instant::now();
    loop {
        let r = c.get("/healthz").unwrap();
        if r.status == 200 {
            break;
        }
        assert_eq!(r.status, 503);
        assert!(t.elapsed() < Duration::from_secs(3), "the slots were freed");
        std::thread::sleep(Duration::from_millis(50));
    }
    server.shutdown().unwrap();
}

#[test]
fn bodies_past_the_buffer_budget_get_503_until_the_budget_frees() {
    let dir = tempfile::tempdir().unwrap();
    let limits = Limits {
        max_body_bytes: 1 << 20,
        max_buffered_bytes: 1 << 20,
        body_timeout: Duration::from_secs(10),
        ..Limits::default()
    };
    let (server, c) = serve_tiny(dir.path(), limits);
    let doc = openapi(&c);
    let addr = server.addr();
    let head = |n: usize| {
        format!(
            "POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Type: application/json\r\nContent-Length: {n}\r\n\r\n"
        )
    };
    // One client holds 800 KiB of the 1 MiB budget with a body it does not send.
    let mut holder = connect(addr, Duration::from_secs(5));
    holder.write_all(head(800 << 10).as_bytes()).unwrap();
    holder.write_all(b"{").unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let t = Instant::now();
    let a = exchange(addr, head(800 << 10).as_bytes());
    let v = a.json_error(503);
    check_post_answer(&doc, "/v1/pose", 503, &v);
    assert_eq!(a.header("retry-after"), Some("1"));
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("--max-buffered-bytes"),
        "{v}"
    );
    assert!(t.elapsed() < Duration::from_secs(2), "refused at once");
    // A small body still fits beside it.
    let small = br#"{"grasps": []}"#;
    let mut req = head(small.len()).into_bytes();
    req.extend_from_slice(small);
    let v = exchange(addr, &req).json_error(400);
    assert_eq!(v["error"]["field"], "depth", "{v}");
    // Once the holder goes, the large body is read (and answered on its content).
    drop(holder);
    let t = Instant::now();
    let mut big = head(800 << 10).into_bytes();
    big.extend_from_slice(br#"{"grasps": []"#);
    big.resize(big.len() + (800 << 10) - 14, b' ');
    big.push(b'}');
    loop {
        let a = exchange(addr, &big);
        if a.status == 400 {
            assert_eq!(a.json_error(400)["error"]["field"], "depth");
            break;
        }
        a.json_error(503);
        assert!(t.elapsed() < Duration::from_secs(3), "the budget was freed");
        std::thread::sleep(Duration::from_millis(50));
    }
    server.shutdown().unwrap();
}

#[test]
fn shutdown_is_bounded_with_stalled_clients() {
    let dir = tempfile::tempdir().unwrap();
    let limits = Limits {
        header_timeout: Duration::from_secs(30),
        body_timeout: Duration::from_secs(30),
        shutdown_grace: Duration::from_secs(1),
        ..Limits::default()
    };
    let (server, _c) = serve_tiny(dir.path(), limits);
    let addr = server.addr();
    // A body that never comes, a head that never ends, a connection that sends nothing.
    let mut body = connect(addr, Duration::from_secs(8));
    body.write_all(b"POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{\"grasp")
        .unwrap();
    let mut head = connect(addr, Duration::from_secs(8));
    head.write_all(b"GET /healthz HTTP/1.1\r\nHost: a\r\n")
        .unwrap();
    let mut idle = connect(addr, Duration::from_secs(8));
    std::thread::sleep(Duration::from_millis(300));
    let t = Instant::now();
    server.shutdown().unwrap();
    let took = t.elapsed();
    assert!(
        took < Duration::from_secs(3),
        "shutdown took {took:?} with a 1 s grace period"
    );
    for (name, s) in [
        ("body", &mut body),
        ("head", &mut head),
        ("idle", &mut idle),
    ] {
        assert!(
            closed_within(s, Duration::from_secs(1)),
            "{name}: still open after shutdown"
        );
    }
    assert!(std::net::TcpStream::connect(addr).is_err(), "stopped");
}

#[test]
fn error_messages_quote_a_bounded_prefix_of_the_input() {
    let dir = tempfile::tempdir().unwrap();
    let limits = Limits {
        max_body_bytes: 4 << 20,
        ..Limits::default()
    };
    let (server, c) = serve_tiny(dir.path(), limits);
    let png = {
        use base64::Engine;
        base64::engine::general_purpose::STANDARD.encode(image(64, 48, false))
    };
    let huge = "x".repeat(1 << 20);
    let mut unknown = serde_json::Map::new();
    unknown.insert("image".into(), json!(png));
    unknown.insert(huge.clone(), json!(1));
    let cases = [
        (json!({"image": png, "target": huge}), "target"),
        (Value::Object(unknown), "x"),
    ];
    for (body, field) in cases {
        let r = c
            .post(
                "/v1/detect",
                "application/json",
                &serde_json::to_vec(&body).unwrap(),
            )
            .unwrap();
        assert_eq!(r.status, 400, "{}", String::from_utf8_lossy(&r.body[..200]));
        assert!(r.body.len() < 2000, "{} bytes of error", r.body.len());
        let v = r.json().unwrap();
        let m = v["error"]["message"].as_str().unwrap();
        assert!(
            m.contains("xxxxxxxxxx\"…") && m.chars().count() < 600,
            "{m}"
        );
        let f = v["error"]["field"].as_str().unwrap();
        assert!(f.starts_with(field) && f.chars().count() <= 201, "{f}");
    }
    // A multipart part with a huge name, too.
    let (ct, form) = mtgrasp_serve::client::multipart(&[(&huge, None, b"1")]);
    let r = c.post("/v1/detect", &ct, &form).unwrap();
    assert_eq!(r.status, 400);
    assert!(r.body.len() < 2000, "{} bytes of error", r.body.len());
    server.shutdown().unwrap();
}

#[test]
fn keep_alive_pipelining_chunked_bodies_and_100_continue_still_work() {
    let dir = tempfile::tempdir().unwrap();
    let (server, _c) = serve_tiny(dir.path(), Limits::default());
    let addr = server.addr();
    let mut s = connect(addr, Duration::from_secs(5));
    // Two requests in one write, answered in order on the same connection.
    s.write_all(
        b"GET /healthz HTTP/1.1\r\nHost: a\r\n\r\nGET /v2/none HTTP/1.1\r\nHost: a\r\n\r\n",
    )
    .unwrap();
    let mut r = BufReader::new(s.try_clone().unwrap());
    let a = read_answer(&mut r).unwrap();
    assert_eq!(a.status, 200);
    assert_eq!(
        serde_json::from_slice::<Value>(&a.body).unwrap()["status"],
        "ok"
    );
    assert_ne!(a.header("connection"), Some("close"));
    read_answer(&mut r).unwrap().json_error(404);
    // A body with a keep-alive request after it on the same connection.
    let body = br#"{"grasps": []}"#;
    s.write_all(
        format!(
            "POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
            body.len()
        )
        .as_bytes(),
    )
    .unwrap();
    s.write_all(body).unwrap();
    let v = read_answer(&mut r).unwrap().json_error(400);
    assert_eq!(v["error"]["field"], "depth");
    // `Expect: 100-continue`: the interim answer comes before the body is sent.
    s.write_all(
        format!(
            "POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Type: application/json\r\nExpect: 100-continue\r\nContent-Length: {}\r\n\r\n",
            body.len()
        )
        .as_bytes(),
    )
    .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(&mut r, &mut line).unwrap();
    assert!(line.starts_with("HTTP/1.1 100"), "{line:?}");
    std::io::BufRead::read_line(&mut r, &mut line).unwrap();
    s.write_all(body).unwrap();
    let v = read_answer(&mut r).unwrap().json_error(400);
    assert_eq!(v["error"]["field"], "depth");
    // A malformed request later on a kept-alive connection is answered as JSON too.
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: a\r\nContent-Length: -5\r\n\r\n")
        .unwrap();
    read_answer(&mut r).unwrap().json_error(400);
    assert!(closed_within(&mut s, Duration::from_secs(2)));
    // A chunked body is read, and its connection closes after the answer.
    let mut s = connect(addr, Duration::from_secs(5));
    s.write_all(b"POST /v1/pose HTTP/1.1\r\nHost: a\r\nContent-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n6\r\n{\"gras\r\n8\r\nps\": []}\r\n0\r\n\r\n")
        .unwrap();
    let a = read_answer(&mut BufReader::new(s.try_clone().unwrap())).unwrap();
    assert_eq!(a.json_error(400)["error"]["field"], "depth");
    assert_eq!(a.header("connection"), Some("close"));
    assert!(closed_within(&mut s, Duration::from_secs(2)));
    server.shutdown().unwrap();
}
