//! The OpenAPI 3.0 description of the whole API, served at `GET /openapi.json`. The
//! integration tests check that every route is described and that real answers (and
//! errors) validate against the schemas given here; `.ci/run` runs schemathesis with it.

use serde_json::{Value, json};

/// The routes the server answers, as `(method, path)`: the paths of [`document`].
pub const ROUTES: [(&str, &str); 7] = [
    ("get", "/"),
    ("get", "/healthz"),
    ("get", "/metrics"),
    ("get", "/openapi.json"),
    ("get", "/v1/model"),
    ("post", "/v1/detect"),
    ("post", "/v1/pose"),
];

fn r(name: &str) -> Value {
    json!({"$ref": format!("#/components/schemas/{name}")})
}

fn num() -> Value {
    json!({"type": "number"})
}

fn nullable(mut v: Value) -> Value {
    if v.get("$ref").is_some() {
        return json!({"allOf": [v], "nullable": true});
    }
    v["nullable"] = json!(true);
    v
}

fn error_response(what: &str) -> Value {
    json!({"description": what, "content": {"application/json": {"schema": r("Error")}}})
}

/// 503 with `Retry-After`: the network's queue is full (detect only), or the connection
/// layer is at --max-connections or --max-buffered-bytes.
fn busy() -> Value {
    json!({"description": "busy: the queue is full, or too many connections are open or too many body bytes are buffered; retry after `Retry-After` seconds",
        "headers": {"Retry-After": {"schema": {"type": "integer"}}},
        "content": {"application/json": {"schema": r("Error")}}})
}

fn object(props: Value, required: &[&str]) -> Value {
    json!({"type": "object", "properties": props, "required": required})
}

/// The request's fields (`binary` says how the images travel: base64 text in JSON, file
/// parts in multipart).
fn request_schema(binary: bool) -> Value {
    let file = if binary {
        json!({"type": "string", "format": "binary", "minLength": 1})
    } else {
        json!({"type": "string", "format": "byte", "minLength": 1, "description": "the file's bytes in base64 (a data: URL prefix is allowed)"})
    };
    let matrix = if binary {
        json!({"type": "string", "minLength": 1, "description": "JSON text of a 4x4 array or 16 numbers"})
    } else {
        json!({"oneOf": [
            {"type": "array", "items": {"type": "array", "items": num(), "minItems": 4, "maxItems": 4}, "minItems": 4, "maxItems": 4},
            {"type": "array", "items": num(), "minItems": 16, "maxItems": 16}
        ]})
    };
    let last_seen = if binary {
        json!({"type": "string", "minLength": 1, "description": "JSON text [xmin, ymin, xmax, ymax]"})
    } else {
        json!({"type": "array", "items": num(), "minItems": 4, "maxItems": 4})
    };
    let depth_range = if binary {
        json!({"type": "string", "minLength": 1, "description": "JSON text [min, max], metres"})
    } else {
        json!({"type": "array", "items": {"type": "number", "minimum": 0.001, "maximum": 100},
            "minItems": 2, "maxItems": 2,
            "description": "the depth sensor's range [min, max] in metres, default [0.05, 10]: a grasp whose depth lies outside gets a pose_error"})
    };
    // A JSON field may be null (taken as absent); a multipart part is text or a file,
    // never null: leave it out instead.
    let opt = |v: Value| if binary { v } else { nullable(v) };
    let mut props = json!({
        "image": file.clone(),
        "depth": opt(file),
        "depth_scale": opt(json!({"type": "number", "minimum": 0, "exclusiveMinimum": true,
            "description": "metres per depth unit; default 0.001 for 16-bit values, 1 for float TIFF"})),
        "fx": opt(json!({"type": "number", "minimum": 0, "exclusiveMinimum": true})),
        "fy": opt(json!({"type": "number", "minimum": 0, "exclusiveMinimum": true})),
        "cx": opt(num()),
        "cy": opt(num()),
        "camera_to_robot": opt(matrix),
        "target": opt(json!({"oneOf": [{"type": "string", "minLength": 1}, {"type": "integer", "minimum": 0}]})),
        "last_seen": opt(last_seen),
        "min_score": opt(json!({"type": "number", "minimum": 0, "maximum": 1, "description": "objects and grasps scoring above it are answered; left out: the network's calibrated gates (calibration.toml beside its weights), else 0.25"})),
        "depth_offset_m": opt(json!({"type": "number", "minimum": -10, "maximum": 10})),
        "gripper_width_mm": opt(json!({"type": "number", "minimum": 0, "exclusiveMinimum": true})),
        "image_id": opt(json!({"type": "string", "maxLength": 256})),
        "depth_range_m": opt(depth_range),
    });
    if !binary {
        props["intrinsics"] = nullable(object(
            json!({"fx": num(), "fy": num(), "cx": num(), "cy": num()}),
            &["fx", "fy", "cx", "cy"],
        ));
    }
    json!({"type": "object", "properties": props, "required": ["image"], "additionalProperties": false})
}

/// The body of `POST /v1/pose`: the depth image, intrinsics (four numbers or the
/// `intrinsics` object, not both), optional transform, and the rectangles.
fn pose_request_schema(corners: &Value) -> Value {
    let detect = request_schema(false);
    let mut props = serde_json::Map::new();
    for k in [
        "depth",
        "depth_scale",
        "fx",
        "fy",
        "cx",
        "cy",
        "intrinsics",
        "camera_to_robot",
        "depth_offset_m",
        "depth_range_m",
        "gripper_width_mm",
    ] {
        let mut v = detect["properties"][k].clone();
        // Required here, so never null.
        if k == "depth"
            && let Some(o) = v.as_object_mut()
        {
            o.remove("nullable");
        }
        props.insert(k.into(), v);
    }
    props.insert(
        "grasps".into(),
        json!({"type": "array", "items": corners, "maxItems": crate::api::MAX_POSE_GRASPS}),
    );
    let four = json!({"required": ["fx", "fy", "cx", "cy"], "properties": {
        "fx": {"type": "number"}, "fy": {"type": "number"}, "cx": {"type": "number"}, "cy": {"type": "number"},
        "intrinsics": {"not": {}}}});
    let nested = json!({"required": ["intrinsics"], "properties": {
        "intrinsics": {"type": "object"},
        "fx": {"not": {}}, "fy": {"not": {}}, "cx": {"not": {}}, "cy": {"not": {}}}});
    json!({"type": "object", "properties": props, "required": ["depth", "grasps"],
        "additionalProperties": false, "oneOf": [four, nested]})
}

/// The grasp rectangle's corners, as requests and answers give them.
fn corners() -> Value {
    json!({"type": "array", "minItems": 4, "maxItems": 4,
        "items": {"type": "array", "minItems": 2, "maxItems": 2, "items": num()},
        "description": "[[x, y] x 4] image pixels; p0 -> p1 is the opening (closing axis), p1 -> p2 the jaw"})
}

/// The schemas of a scene: errors, poses, objects, relations, grasps and the pick plan.
fn scene_schemas(corners: &Value) -> Value {
    let vec3 = json!({"type": "array", "items": num(), "minItems": 3, "maxItems": 3});
    let index = json!({"type": "integer", "minimum": 0});
    json!({
        "Error": object(json!({"error": object(json!({
            "status": {"type": "integer"},
            "field": nullable(json!({"type": "string"})),
            "message": {"type": "string"}
        }), &["status", "field", "message"])}), &["error"]),
        "FramePose": object(json!({
            "position": vec3.clone(),
            "orientation": {"type": "array", "items": num(), "minItems": 4, "maxItems": 4, "description": "unit quaternion [x, y, z, w]: gripper axes in this frame"},
            "closing_axis": vec3.clone(),
            "approach": vec3,
            "yaw": num()
        }), &["position", "orientation", "closing_axis", "approach", "yaw"]),
        "GraspPose": object(json!({
            "camera": r("FramePose"),
            "robot": nullable(r("FramePose")),
            "opening_m": num(),
            "jaw_m": num(),
            "surface_depth_m": num(),
            "depth_pixels": {"type": "integer", "minimum": 0}
        }), &["camera", "robot", "opening_m", "jaw_m", "surface_depth_m", "depth_pixels"]),
        "PairedGrasp": object(json!({"corners": corners.clone(), "score": num()}), &["corners", "score"]),
        "Object": object(json!({
            "index": index.clone(),
            "bbox": {"type": "array", "items": num(), "minItems": 4, "maxItems": 4},
            "class": {"type": "string"},
            "score": num(),
            "grasp": nullable(r("PairedGrasp")),
            "children": {"type": "array", "items": {"type": "string"}, "description": "CC: classes of the objects on top"},
            "parents": {"type": "array", "items": {"type": "string"}, "description": "FC: classes of the objects underneath"},
            "pose": nullable(r("GraspPose")),
            "pose_error": nullable(json!({"type": "string"})),
            "fits_gripper": nullable(json!({"type": "boolean"}))
        }), &["index", "bbox", "class", "score", "grasp", "children", "parents", "pose", "pose_error", "fits_gripper"]),
        "Relation": object(json!({"parent": index.clone(), "child": index.clone(), "score": num()}), &["parent", "child", "score"]),
        "Grasp": object(json!({"corners": corners.clone(), "score": num(), "class": {"type": "string"}}), &["corners", "score"]),
        "PickStep": object(json!({
            "object": index.clone(),
            "class": {"type": "string"},
            "score": num(),
            "grasp": nullable(corners.clone()),
            "grasp_score": nullable(num()),
            "reason": {"type": "string", "enum": ["above_target", "target", "above_candidate", "covers_last_seen", "top_most"]}
        }), &["object", "class", "score", "grasp", "grasp_score", "reason"]),
        "PickPlan": object(json!({
            "image": {"type": "string"},
            "target": {"oneOf": [{"type": "integer"}, {"type": "string"}]},
            "target_visible": {"type": "boolean"},
            "target_object": nullable(index.clone()),
            "order": {"type": "array", "items": index.clone()},
            "steps": {"type": "array", "items": r("PickStep")},
            "dropped_relations": {"type": "array", "items": object(json!({
                "relation": r("Relation"),
                "cycle": {"type": "array", "items": index}
            }), &["relation", "cycle"])}
        }), &["image", "target", "target_visible", "target_object", "order", "steps", "dropped_relations"]),
        "Timings": object(json!({"queue": num(), "preprocess": num(), "network": num(), "postprocess": num(), "total": num()}),
            &["queue", "preprocess", "network", "postprocess", "total"]),
    })
}

/// The schemas of the requests and the answers that carry a scene.
fn answer_schemas(corners: &Value) -> Value {
    json!({
        "DetectResponse": object(json!({
            "image": {"type": "string"},
            "width": {"type": "integer"},
            "height": {"type": "integer"},
            "min_score": num(),
            "objects": {"type": "array", "items": r("Object")},
            "relations": {"type": "array", "items": r("Relation")},
            "grasps": {"type": "array", "items": r("Grasp")},
            "plan": nullable(r("PickPlan")),
            "batch_size": {"type": "integer", "minimum": 1},
            "timings_ms": r("Timings"),
            "notes": {"type": "array", "items": {"type": "string"}}
        }), &["image", "width", "height", "min_score", "objects", "relations", "grasps", "plan", "batch_size", "timings_ms", "notes"]),
        "DetectJson": request_schema(false),
        "PoseJson": pose_request_schema(corners),
        "PoseResponse": object(json!({
            "poses": {"type": "array", "items": object(json!({
                "pose": nullable(r("GraspPose")),
                "pose_error": nullable(json!({"type": "string"})),
                "fits_gripper": nullable(json!({"type": "boolean"}))
            }), &["pose", "pose_error", "fits_gripper"])},
            "notes": {"type": "array", "items": {"type": "string"}}
        }), &["poses", "notes"]),
        "DetectForm": request_schema(true),
        "ModelInfo": object(json!({
            "weights": {"type": "string"},
            "backend": {"type": "string"},
            "classes": {"type": "array", "items": {"type": "string"}},
            "input_size": {"type": "integer"},
            "input_mode": {"type": "string"},
            "needs_depth": {"type": "boolean"},
            "max_batch": {"type": "integer"},
            "config": {"type": "object"},
            "postprocess": {"type": "object"},
            "limits": {"type": "object"},
            "version": {"type": "string"}
        }), &["weights", "backend", "classes", "input_size", "input_mode", "needs_depth", "max_batch", "config", "postprocess", "limits", "version"]),
    })
}

/// Every schema of `components.schemas`, in the document's order.
fn schemas() -> Value {
    let corners = corners();
    let mut all = serde_json::Map::new();
    for part in [scene_schemas(&corners), answer_schemas(&corners)] {
        if let Value::Object(m) = part {
            all.extend(m);
        }
    }
    Value::Object(all)
}

/// The document's `paths`: one entry per route of [`ROUTES`].
fn paths() -> Value {
    json!({
        "/": {"get": {"operationId": "viewer", "summary": "The browser viewer (one self-contained page)",
            "responses": {"200": {"description": "HTML", "content": {"text/html": {"schema": {"type": "string"}}}}}}},
        "/healthz": {"get": {"operationId": "healthz", "summary": "Liveness",
            "responses": {"200": {"description": "alive", "content": {"application/json": {"schema":
                object(json!({"status": {"type": "string", "enum": ["ok"]}}), &["status"])}}}}}},
        "/metrics": {"get": {"operationId": "metrics", "summary": "Prometheus text format: request counts by route and status, latency histogram, queue",
            "responses": {"200": {"description": "metrics", "content": {"text/plain": {"schema": {"type": "string"}}}}}}},
        "/openapi.json": {"get": {"operationId": "openapi", "summary": "This document",
            "responses": {"200": {"description": "OpenAPI 3.0", "content": {"application/json": {"schema": {"type": "object"}}}}}}},
        "/v1/model": {"get": {"operationId": "model", "summary": "The network served: configuration, classes, input size, backend, limits",
            "responses": {"200": {"description": "the model", "content": {"application/json": {"schema": r("ModelInfo")}}}}}},
        "/v1/pose": {"post": {
            "operationId": "pose",
            "summary": "Metric gripper poses for grasp rectangles the client has (its own detector, a simulator's ground truth): same depth, intrinsics, frames as /v1/detect; no network runs",
            "requestBody": {"required": true, "content": {
                "application/json": {"schema": r("PoseJson")}
            }},
            "responses": {
                "200": {"description": "one answer per rectangle, in order", "content": {"application/json": {"schema": r("PoseResponse")}}},
                "400": error_response("a field is wrong: `field` names it"),
                "408": error_response("the request head or body did not arrive within --header-timeout / --body-timeout"),
                "413": error_response("the body or the depth image is too large"),
                "415": error_response("the body is not JSON"),
                "503": busy(),
            }
        }},
        "/v1/detect": {"post": {
            "operationId": "detect",
            "summary": "Detect objects, relations and grasps in one frame; plan the picks for a target; metric poses given depth and intrinsics",
            "requestBody": {"required": true, "content": {
                "application/json": {"schema": r("DetectJson")},
                "multipart/form-data": {"schema": r("DetectForm"),
                    "encoding": {"image": {"contentType": "image/png, image/jpeg"}, "depth": {"contentType": "image/png, image/tiff"}}}
            }},
            "responses": {
                "200": {"description": "the scene", "content": {"application/json": {"schema": r("DetectResponse")}}},
                "400": error_response("a field is wrong: `field` names it"),
                "408": error_response("the request head or body did not arrive within --header-timeout / --body-timeout"),
                "413": error_response("the body or an image is too large"),
                "415": error_response("the body is neither JSON nor multipart"),
                "503": busy(),
                "504": error_response("the request took longer than the server's timeout")
            }
        }}
    })
}

/// The document.
pub fn document() -> Value {
    json!({
        "openapi": "3.0.3",
        "info": {
            "title": "mtgrasp serve",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Objects, \"lies on\" relations, pick plans and metric 6-DoF grasp poses from RGB-D frames. Frames: OpenCV camera frame (x right, y down, z forward, metres); camera_to_robot is the camera's pose in the robot base frame (p_robot = R p_cam + t); gripper x = closing axis (along the rectangle's p0 -> p1), z = approach (the optical axis, into the scene), y = z x x."
        },
        "servers": [{"url": "/"}],
        "paths": paths(),
        "components": {"schemas": schemas()}
    })
}
