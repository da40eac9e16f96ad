//! The viewer page (`GET /`) in a real headless Chromium (Debian package `chromium`;
//! `.ci/run` installs it): the page is loaded from a running server with a real VMRD photo
//! linked in its address (`/#image=data:...`, the same path as choosing a file), detects,
//! and the test reads the page back after its scripts ran: the status line, the object
//! table, and the canvas's record of what was drawn. (`docs/images/viewer-screenshot.sh`
//! takes the README's picture the same way, with a trained network.)

mod common;
use common::*;

use base64::Engine;
use mtgrasp_serve::Limits;
use std::process::Command;

/// Chromium's flags for a quiet, sandbox-free, network-free headless run.
const FLAGS: [&str; 10] = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--virtual-time-budget=60000",
];

/// `name="value"` attribute of the first element holding `marker`.
fn attribute(dom: &str, marker: &str, name: &str) -> Option<String> {
    let at = dom.find(marker)?;
    let start = dom[..at].rfind('<')?;
    let end = at + dom[at..].find('>')?;
    let tag = &dom[start..end];
    let key = format!("{name}=\"");
    let v = tag.find(&key)? + key.len();
    Some(tag[v..v + tag[v..].find('"')?].to_string())
}

#[test]
fn the_viewer_detects_a_vmrd_photo_in_headless_chromium() {
    let Some(chromium) = mtgrasp_testutil::external_tool(
        "MTGRASP_CHROMIUM",
        &["chromium", "chromium-browser", "google-chrome"],
        "apt-get install chromium",
    ) else {
        return;
    };
    let Some(photos) = mtgrasp_testutil::real_data("vmrd-photos") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (server, _c) = serve_tiny(dir.path(), Limits::default());
    let photo = std::fs::read(photos.join("01121.jpg")).unwrap();
    let b64 = base64::engine::general_purpose::STANDARD.encode(&photo);
    let url = format!(
        "{}/#image=data:image/jpeg;base64,{}&name=01121.jpg&target=cup&min_score=0",
        server.url(),
        b64.replace('+', "%2B")
    );
    let profile = dir.path().join("profile");
    let out = Command::new(&chromium)
        .args(FLAGS)
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(&url)
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && dom.contains("id=\"status\""),
        "chromium failed: {}\n{dom}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The answer arrived and was shown.
    let status = attribute(&dom, "id=\"status\"", "data-done");
    assert_eq!(status.as_deref(), Some("1"), "no answer shown:\n{dom}");
    let objects: usize = attribute(&dom, "id=\"canvas\"", "data-objects")
        .expect("the canvas records what it drew")
        .parse()
        .unwrap();
    let changed: usize = attribute(&dom, "id=\"canvas\"", "data-changed-pixels")
        .unwrap()
        .parse()
        .unwrap();
    let rows = dom.matches("class=\"object-row\"").count();
    assert!(objects > 0, "the network (thresholds 0) found nothing");
    assert_eq!(rows, objects, "one table row per object");
    assert!(
        changed > 500,
        "only {changed} pixels drawn for {objects} objects"
    );
    assert!(dom.contains(&format!("done: {objects} objects")), "{dom}");
    // The JSON beside the picture is the server's answer for this image.
    assert!(dom.contains("\"image\": \"01121\""), "{dom}");
}
