#!/usr/bin/env python3
"""A client of `mtgrasp serve`, standard library only (no requests, no numpy).

What a ROS node would call: `detect()` sends one RGB-D frame and returns the answer as a
dict: objects (box, class, score, CC/FC, paired grasp rectangle and metric pose), the
"lies on" relations, the pick plan for a target and the timings. Frames: OpenCV camera
frame (x right, y down, z forward, metres); `camera_to_robot` is the camera's pose in the
robot base frame (row-major 4x4, as GR-ConvNet's camera_pose.txt), so poses come back in
the robot frame too. See docs/SPEC.md, "Frames of the robot service".

    python3 examples/client.py --url http://127.0.0.1:8080 --image pile.jpg \
        --depth pile_depth.png --intrinsics 615,615,319.5,239.5 \
        --camera-pose camera_pose.txt --target cup
"""

import argparse
import base64
import json
import sys
import urllib.error
import urllib.request


class MtgraspError(Exception):
    """An error answer: HTTP status, the request field at fault, and the message."""

    def __init__(self, status, field, message):
        super().__init__(f"{status} ({field or 'request'}): {message}")
        self.status, self.field, self.message = status, field, message


def _call(url, path, body=None, timeout=30.0):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(
        url.rstrip("/") + path,
        data=data,
        headers={"Content-Type": "application/json"} if data is not None else {},
        method="POST" if data is not None else "GET",
    )
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return json.loads(r.read())
    except urllib.error.HTTPError as e:
        raw = e.read()
        try:
            err = json.loads(raw)["error"]
            raise MtgraspError(e.code, err.get("field"), err.get("message")) from None
        except (ValueError, KeyError, TypeError):
            raise MtgraspError(e.code, None, raw.decode(errors="replace")) from None


def model(url, timeout=30.0):
    """GET /v1/model: classes, input size, backend, limits."""
    return _call(url, "/v1/model", timeout=timeout)


def detect(url, image, depth=None, intrinsics=None, camera_to_robot=None, target=None,
           min_score=None, depth_scale=None, gripper_width_mm=None, image_id=None,
           timeout=30.0):
    """POST /v1/detect. `image` and `depth` are file bytes (PNG/JPEG; 16-bit PNG in
    millimetres or TIFF); `intrinsics` (fx, fy, cx, cy); `camera_to_robot` a 4x4 nested
    list; `target` a class name or object index. Returns the answer as a dict; raises
    MtgraspError on an error answer."""
    body = {"image": base64.b64encode(image).decode()}
    if depth is not None:
        body["depth"] = base64.b64encode(depth).decode()
    if intrinsics is not None:
        body["fx"], body["fy"], body["cx"], body["cy"] = (float(v) for v in intrinsics)
    for k, v in (("camera_to_robot", camera_to_robot), ("target", target),
                 ("min_score", min_score), ("depth_scale", depth_scale),
                 ("gripper_width_mm", gripper_width_mm), ("image_id", image_id)):
        if v is not None:
            body[k] = v
    return _call(url, "/v1/detect", body, timeout=timeout)


def read_camera_pose(path):
    """A 4x4 matrix from a text file of 4 rows of 4 numbers (GR-ConvNet's camera_pose.txt)."""
    rows = [[float(x) for x in line.replace(",", " ").split()]
            for line in open(path) if line.strip()]
    if len(rows) != 4 or any(len(r) != 4 for r in rows):
        raise ValueError(f"{path}: expected 4 rows of 4 numbers")
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--url", default="http://127.0.0.1:8080")
    p.add_argument("--image", required=True)
    p.add_argument("--depth")
    p.add_argument("--depth-scale", type=float)
    p.add_argument("--intrinsics", help="fx,fy,cx,cy in pixels")
    p.add_argument("--camera-pose", help="file with the 4x4 camera pose in the robot frame")
    p.add_argument("--target")
    p.add_argument("--min-score", type=float)
    p.add_argument("--gripper-width-mm", type=float)
    p.add_argument("--json", action="store_true", help="print the whole answer as JSON")
    a = p.parse_args(argv)
    with open(a.image, "rb") as f:
        image = f.read()
    depth = None
    if a.depth:
        with open(a.depth, "rb") as f:
            depth = f.read()
    k = [float(v) for v in a.intrinsics.split(",")] if a.intrinsics else None
    t = read_camera_pose(a.camera_pose) if a.camera_pose else None
    target = a.target
    if target is not None and target.isdigit():
        target = int(target)
    try:
        ans = detect(a.url, image, depth, k, t, target, a.min_score, a.depth_scale,
                     a.gripper_width_mm)
    except MtgraspError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if a.json:
        json.dump(ans, sys.stdout, indent=1)
        print()
        return 0
    print(f"{len(ans['objects'])} objects, {len(ans['relations'])} relations, "
          f"{ans['timings_ms']['total']:.0f} ms")
    for o in ans["objects"]:
        line = f"  {o['index']}: {o['class']} {o['score']:.2f}"
        pose = o.get("pose")
        if pose:
            frame = pose["robot"] or pose["camera"]
            x, y, z = frame["position"]
            line += (f"  grasp at ({x:.3f}, {y:.3f}, {z:.3f}) m, yaw {frame['yaw']:.2f} rad,"
                     f" opening {pose['opening_m'] * 1000:.0f} mm")
        print(line)
    plan = ans.get("plan")
    if plan:
        print("pick order: " + (" -> ".join(str(i) for i in plan["order"]) or "(nothing)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
