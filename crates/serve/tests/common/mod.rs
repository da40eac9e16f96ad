//! Shared by the integration tests: a tiny random-weight network, a server on a free
//! loopback port, test images, and a checker of answers against the OpenAPI schemas.
#![allow(dead_code)]

use mtgrasp_data::image_io::{DepthImage, RgbImage, encode_depth_png_mm, encode_rgb};
use mtgrasp_model::{Device, ModelConfig, MultiTaskNet};
use mtgrasp_scene::PostprocessConfig;
use mtgrasp_serve::{Client, Limits, RunningServer, ServeConfig};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A tiny VMRD network with random weights (64 px input) saved under `dir`.
pub fn weights(dir: &Path) -> PathBuf {
    let p = dir.join("tiny.safetensors");
    let cfg = ModelConfig::tiny_vmrd(64, &mtgrasp_data::VMRD_CLASSES);
    MultiTaskNet::new(&cfg, &Device::flex())
        .unwrap()
        .save(&p)
        .unwrap();
    p
}

/// A server on a free loopback port that keeps every detection (thresholds 0), so that a
/// random network gives objects and paired grasps.
pub fn serve_tiny(dir: &Path, limits: Limits) -> (RunningServer, Client) {
    let mut cfg = ServeConfig::new(weights(dir));
    cfg.addr = "127.0.0.1:0".parse().unwrap();
    cfg.limits = limits;
    cfg.postprocess = PostprocessConfig {
        object_score_threshold: 0.0,
        grasp_score_threshold: 0.0,
        ..PostprocessConfig::default()
    };
    let s = mtgrasp_serve::start(cfg).unwrap();
    let mut c = Client::new(s.addr());
    c.timeout = Duration::from_secs(60);
    (s, c)
}

/// A `w x h` colour test image as PNG (or JPEG) bytes.
pub fn image(w: u32, h: u32, jpeg: bool) -> Vec<u8> {
    let px: Vec<u8> = (0..w * h)
        .flat_map(|i| [(i % w * 3 % 256) as u8, (i / w * 5 % 256) as u8, 90])
        .collect();
    encode_rgb(&RgbImage::from_raw(w, h, px).unwrap(), jpeg).unwrap()
}

/// A flat depth image at `d` metres as a 16-bit millimetre PNG.
pub fn flat_depth(w: u32, h: u32, d: f32) -> Vec<u8> {
    encode_depth_png_mm(&DepthImage::filled(w, h, d)).unwrap()
}

/// The OpenAPI document.
pub fn openapi(c: &Client) -> Value {
    let r = c.get("/openapi.json").unwrap();
    assert_eq!(r.status, 200);
    r.json().unwrap()
}

/// Checks `v` against schema `s` of `doc` (the subset of OpenAPI 3.0 schemas the document
/// uses: `$ref`, `allOf`, `oneOf`, `nullable`, `type`, `properties`, `required`,
/// `additionalProperties: false`, `items`, `minItems`, `maxItems`, `enum`); panics with
/// the path of the first mismatch.
pub fn check_schema(doc: &Value, s: &Value, v: &Value, path: &str) {
    if let Some(r) = s.get("$ref").and_then(Value::as_str) {
        let name = r.trim_start_matches("#/components/schemas/");
        return check_schema(doc, &doc["components"]["schemas"][name], v, path);
    }
    if v.is_null() && s.get("nullable") == Some(&Value::Bool(true)) {
        return;
    }
    if let Some(all) = s.get("allOf").and_then(Value::as_array) {
        for a in all {
            check_schema(doc, a, v, path);
        }
    }
    if let Some(one) = s.get("oneOf").and_then(Value::as_array) {
        let ok = one
            .iter()
            .filter(|a| std::panic::catch_unwind(|| check_schema(doc, a, v, path)).is_ok());
        assert_eq!(ok.count(), 1, "{path}: {v} must match exactly one of {s}");
    }
    if let Some(t) = s.get("type").and_then(Value::as_str) {
        let ok = match t {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            "number" => v.is_number(),
            "integer" => v.is_u64() || v.is_i64(),
            "boolean" => v.is_boolean(),
            _ => panic!("unknown type {t}"),
        };
        assert!(ok, "{path}: {v} is not of type {t}");
    }
    if let Some(e) = s.get("enum").and_then(Value::as_array) {
        assert!(e.contains(v), "{path}: {v} not in {e:?}");
    }
    if let Some(o) = v.as_object() {
        let props = s.get("properties").and_then(Value::as_object);
        for r in s
            .get("required")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            let r = r.as_str().unwrap();
            assert!(
                o.contains_key(r),
                "{path}: required field {r} missing in {v}"
            );
        }
        for (k, x) in o {
            if let Some(p) = props {
                let ps = p
                    .get(k)
                    .unwrap_or_else(|| panic!("{path}: field {k} is not described"));
                check_schema(doc, ps, x, &format!("{path}.{k}"));
            }
        }
    }
    if let Some(a) = v.as_array() {
        if let Some(n) = s.get("minItems").and_then(Value::as_u64) {
            assert!(a.len() as u64 >= n, "{path}: fewer than {n} items");
        }
        if let Some(n) = s.get("maxItems").and_then(Value::as_u64) {
            assert!(a.len() as u64 <= n, "{path}: more than {n} items");
        }
        if let Some(is) = s.get("items") {
            for (i, x) in a.iter().enumerate() {
                check_schema(doc, is, x, &format!("{path}[{i}]"));
            }
        }
    }
}

/// Checks an answer of `POST /v1/detect` with status `status` against the document.
pub fn check_detect_answer(doc: &Value, status: u16, body: &Value) {
    check_post_answer(doc, "/v1/detect", status, body);
}

/// Checks an answer of `POST path` with status `status` against the document: the status
/// is described for that operation and the body validates against its schema.
pub fn check_post_answer(doc: &Value, path: &str, status: u16, body: &Value) {
    let s = &doc["paths"][path]["post"]["responses"][status.to_string()];
    assert!(
        s.is_object(),
        "status {status} of POST {path} is not described"
    );
    check_schema(
        doc,
        &s["content"]["application/json"]["schema"],
        body,
        "answer",
    );
}

/// A PNG whose header claims `w x h` pixels (with a valid header checksum) and holds a
/// 4x4 image: a decompression bomb's header.
pub fn png_claiming(w: u32, h: u32) -> Vec<u8> {
    mtgrasp_testutil::png_with_size(&image(4, 4, false), w, h)
}

/// One answer read off a raw socket.
#[derive(Debug)]
pub struct RawAnswer {
    /// Status code.
    pub status: u16,
    /// Headers, names lower-cased.
    pub headers: Vec<(String, String)>,
    /// The body.
    pub body: Vec<u8>,
}

impl RawAnswer {
    /// The first header named `name` (lower-case).
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }

    /// Asserts that this is the service's JSON error body with `status` and returns it.
    pub fn json_error(&self, status: u16) -> Value {
        assert_eq!(
            self.status,
            status,
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        assert!(
            self.header("content-type")
                .is_some_and(|c| c.starts_with("application/json")),
            "{:?}",
            self.headers
        );
        let v: Value = serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("{e}: {:?}", String::from_utf8_lossy(&self.body)));
        assert_eq!(v["error"]["status"], status, "{v}");
        assert!(
            v["error"]["message"]
                .as_str()
                .is_some_and(|m| !m.is_empty()),
            "{v}"
        );
        assert!(v["error"]["field"].is_null() || v["error"]["field"].is_string());
        v
    }
}

/// Reads one HTTP/1.1 answer (a body framed by `Content-Length`, else by the close).
pub fn read_answer(r: &mut impl std::io::BufRead) -> std::io::Result<RawAnswer> {
    let mut line = String::new();
    loop {
        line.clear();
        if r.read_line(&mut line)? == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        // Interim answers (100 Continue) are skipped with their blank line.
        let status: u16 = line
            .split(' ')
            .nth(1)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| std::io::Error::other(format!("status line {line:?}")))?;
        let mut headers = Vec::new();
        loop {
            let mut h = String::new();
            r.read_line(&mut h)?;
            let h = h.trim_end();
            if h.is_empty() {
                break;
            }
            let (k, v) = h.split_once(':').unwrap_or((h, ""));
            headers.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
        }
        if (100..200).contains(&status) {
            continue;
        }
        let len = headers
            .iter()
            .find(|(k, _)| k == "content-length")
            .and_then(|(_, v)| v.parse::<usize>().ok());
        let mut body = Vec::new();
        match len {
            Some(n) => {
                body.resize(n, 0);
                r.read_exact(&mut body)?;
            }
            None => {
                r.read_to_end(&mut body)?;
            }
        }
        return Ok(RawAnswer {
            status,
            headers,
            body,
        });
    }
}

/// A loopback connection to `addr` with a read timeout.
pub fn connect(addr: std::net::SocketAddr, read_timeout: Duration) -> std::net::TcpStream {
    let s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(read_timeout)).unwrap();
    s.set_nodelay(true).unwrap();
    s
}

/// Sends `request` on a new connection and reads one answer (5 s at most).
pub fn exchange(addr: std::net::SocketAddr, request: &[u8]) -> RawAnswer {
    use std::io::Write;
    let mut s = connect(addr, Duration::from_secs(5));
    // The server may answer and close before it has read everything.
    let _ = s.write_all(request);
    let mut r = std::io::BufReader::new(s);
    read_answer(&mut r).unwrap_or_else(|e| {
        panic!(
            "no answer to {:?}: {e}",
            String::from_utf8_lossy(&request[..request.len().min(120)])
        )
    })
}

/// Whether the peer closed `s` (a read gives end of stream or a reset) within `within`.
pub fn closed_within(s: &mut std::net::TcpStream, within: Duration) -> bool {
    use std::io::Read;
    s.set_read_timeout(Some(within)).unwrap();
    let mut b = [0u8; 4096];
    let t = std::time::Instant::now();
    loop {
        match s.read(&mut b) {
            Ok(0) => return true,
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return false;
            }
            Err(_) => return true,
        }
        if t.elapsed() > within {
            return false;
        }
    }
}
