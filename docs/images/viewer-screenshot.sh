#!/usr/bin/env bash
# Makes docs/images/viewer.png: the viewer page (GET /) of `mtgrasp serve` with a VMRD
# photo, in headless Chromium, as the viewer test drives it (a link /#image=data:...).
#   docs/images/viewer-screenshot.sh WEIGHTS PHOTO.jpg [TARGET]
# e.g. docs/images/viewer-screenshot.sh models/vmrd-sim ../shared/data/vmrd-photos/01121.jpg box
set -euo pipefail
cd "$(dirname "$0")/../.."
weights=${1:?weights file or run folder}; photo=${2:?a colour photo}; target=${3:-}
port=18931
cargo build --release -q --bin mtgrasp
target/release/mtgrasp serve --weights "$weights" --addr 127.0.0.1:$port >/dev/null 2>&1 &
server=$!
trap 'kill $server 2>/dev/null' EXIT
for _ in $(seq 50); do curl -sf http://127.0.0.1:$port/healthz >/dev/null && break; sleep 0.2; done
b64=$(base64 -w0 "$photo" | sed 's/+/%2B/g')
name=$(basename "$photo")
chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
  --disable-background-networking --disable-component-update --disable-sync \
  --disable-dev-shm-usage --user-data-dir="$(mktemp -d)" --virtual-time-budget=60000 \
  --window-size=1400,900 --screenshot=docs/images/viewer.png \
  "http://127.0.0.1:$port/#image=data:image/jpeg;base64,$b64&name=$name&target=$target"
echo "wrote docs/images/viewer.png"
