//! The node on the wire (feature `dds`): a DDS participant through `ros2-client`
//! (RustDDS, no ROS install), the subscriptions and publishers, the pairing loop on the
//! calling thread and the network on a thread of its own.
//!
//! # Threads and the latest-frame policy
//! The calling thread takes every message as it arrives, pairs colour and depth
//! ([`Pairer`]) and puts the pair into a one-frame slot; the network thread takes the
//! slot's frame, runs it and publishes. A frame paired while the network is busy replaces
//! the one waiting in the slot (counted in the next log line), so the node always answers
//! the newest frame and nothing grows.
//!
//! # QoS
//! | topic | reliability | durability | history |
//! |---|---|---|---|
//! | colour, depth, camera info (subscribed) | best effort (sensor data; matches reliable and best-effort publishers) | volatile | keep last 4 |
//! | target (subscribed) | reliable | volatile | keep last 4 |
//! | grasps, next pick, detections (published) | reliable | volatile | keep last 5 |

use crate::msg::{CameraInfo, Image, PoseArray, PoseStamped, StringMsg};
use crate::pairing::Pairer;
use crate::params::{Params, Topics};
use crate::process::{self, Frame, Outputs};
use crate::{NodeConfig, Ros2Error, log};
use mtgrasp_api::answer::{check_target_class, ms};
use mtgrasp_api::{ApiError, TimingsMs};
use mtgrasp_infer::Predictor;
use mtgrasp_model::ModelConfig;
use mtgrasp_scene::Target;
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::dds::rustdds::{DomainParticipantBuilder, mio1};
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The QoS of the camera's topics: best effort, volatile, keep last 4.
pub fn sensor_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 4 })
}

/// The QoS of the target topic: reliable, volatile, keep last 4.
pub fn command_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 4 })
}

/// The QoS of the results: reliable, volatile, keep last 5.
pub fn result_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 5 })
}

/// The one-frame slot between the pairing loop and the network.
#[derive(Default)]
struct Slot {
    state: Mutex<SlotState>,
    ready: Condvar,
}

#[derive(Default)]
struct SlotState {
    frame: Option<(Frame, Instant)>,
    replaced: u64,
    closed: bool,
}

impl Slot {
    fn put(&self, f: Frame) {
        let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        if s.frame.replace((f, Instant::now())).is_some() {
            s.replaced += 1;
        }
        self.ready.notify_one();
    }

    fn close(&self) {
        self.state.lock().unwrap_or_else(|p| p.into_inner()).closed = true;
        self.ready.notify_all();
    }

    /// The next frame and the count of frames replaced before it; `None` once closed.
    fn take(&self) -> Option<(Frame, Instant, u64)> {
        let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        loop {
            if s.closed {
                return None;
            }
            if let Some((f, t)) = s.frame.take() {
                let n = std::mem::take(&mut s.replaced);
                return Some((f, t, n));
            }
            s = self.ready.wait(s).unwrap_or_else(|p| p.into_inner());
        }
    }
}

/// The result publishers, owned by the network thread.
struct Outlets {
    grasps: Publisher<PoseArray>,
    next_pick: Publisher<PoseStamped>,
    detections: Publisher<StringMsg>,
}

fn topic(
    node: &Node,
    name: &str,
    pkg: &str,
    ty: &str,
    qos: &QosProfile,
) -> Result<ros2_client::dds::rustdds::Topic, Ros2Error> {
    let n = Name::parse(name).map_err(|e| Ros2Error::Config(format!("topic {name:?}: {e:?}")))?;
    node.create_topic(&n, MessageTypeName::new(pkg, ty), qos)
        .map_err(|e| Ros2Error::Dds(format!("topic {name}: {e:?}")))
}

fn dds<E: std::fmt::Debug>(what: &str) -> impl Fn(E) -> Ros2Error + '_ {
    move |e| Ros2Error::Dds(format!("{what}: {e:?}"))
}

/// Runs the node until `stop` is set (by [`crate::stop_on_signals`] on SIGINT or SIGTERM):
/// loads the network, joins the DDS domain, answers frames, and on stop finishes the frame
/// in the network, then leaves the domain (the participant's disposal is announced).
pub fn run(cfg: NodeConfig, stop: Arc<AtomicBool>) -> Result<(), Ros2Error> {
    let params = Arc::new(cfg.params.clone());
    let target = Arc::new(Mutex::new(params.target.clone()));
    let slot = Arc::new(Slot::default());
    // The network first: a bad weights file stops the node before it joins the domain.
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<ModelConfig, String>>();
    let (outlets_tx, outlets_rx) = std::sync::mpsc::channel::<Outlets>();
    let worker = {
        let (slot, params, target) = (slot.clone(), params.clone(), target.clone());
        let cfg = cfg.clone();
        std::thread::Builder::new()
            .name("mtgrasp-network".into())
            .spawn(move || {
                let loaded = mtgrasp_model::device_from_name(&cfg.device)
                    .map_err(|e| e.to_string())
                    .and_then(|d| {
                        Predictor::load(&cfg.weights, d, cfg.postprocess.clone())
                            .map_err(|e| e.to_string())
                    })
                    .and_then(|(p, _)| p.with_backend(cfg.backend).map_err(|e| e.to_string()));
                let predictor = match loaded {
                    Ok(p) => {
                        let _ = ready_tx.send(Ok(p.config().clone()));
                        p
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return;
                    }
                };
                let Ok(outlets) = outlets_rx.recv() else {
                    return;
                };
                network_loop(&predictor, &slot, &params, &target, &outlets);
            })
            .map_err(|e| Ros2Error::Io(format!("cannot start the network thread: {e}")))?
    };
    let model = match ready_rx.recv() {
        Ok(Ok(c)) => c,
        Ok(Err(e)) => {
            let _ = worker.join();
            return Err(Ros2Error::Load(e));
        }
        Err(_) => {
            let _ = worker.join();
            return Err(Ros2Error::Load(
                "the network thread stopped while loading".into(),
            ));
        }
    };
    if let Some(t) = params.target.as_ref() {
        check_target_class(Some(t), &model.classes)
            .map_err(|e| Ros2Error::Config(format!("target: {}", e.message)))?;
    }
    let result = join_and_serve(&cfg, &params, &model, &target, &slot, outlets_tx, &stop);
    slot.close();
    let _ = worker.join();
    result
}

/// Joins the domain, hands the publishers to the network thread, and pairs frames until
/// `stop`; the participant is dropped (leaving the domain) when this returns.
fn join_and_serve(
    cfg: &NodeConfig,
    params: &Params,
    model: &ModelConfig,
    target: &Mutex<Option<Target>>,
    slot: &Slot,
    outlets_tx: std::sync::mpsc::Sender<Outlets>,
    stop: &AtomicBool,
) -> Result<(), Ros2Error> {
    let mut b = DomainParticipantBuilder::new(cfg.domain_id);
    if !cfg.interfaces.is_empty() {
        b = b.with_only_networks(cfg.interfaces.iter().copied());
    }
    let participant = b
        .build()
        .map_err(|e| Ros2Error::Dds(format!("cannot join DDS domain {}: {e:?}", cfg.domain_id)))?;
    let context = Context::from_domain_participant(participant).map_err(dds("context"))?;
    let node_name = NodeName::new("/", &cfg.node_name)
        .map_err(|e| Ros2Error::Config(format!("node name {:?}: {e:?}", cfg.node_name)))?;
    let mut node = context
        .new_node(node_name, NodeOptions::new().enable_rosout(false))
        .map_err(dds("node"))?;
    let t = &params.topics;
    let (sensor, command, result) = (sensor_qos(), command_qos(), result_qos());
    let colour_topic = topic(&node, &t.color, "sensor_msgs", "Image", &sensor)?;
    let mut colour_sub: Subscription<Image> = node
        .create_subscription(&colour_topic, None)
        .map_err(dds("colour subscription"))?;
    let mut depth_sub: Option<Subscription<Image>> = if t.depth.is_empty() {
        None
    } else {
        let d = topic(&node, &t.depth, "sensor_msgs", "Image", &sensor)?;
        Some(
            node.create_subscription(&d, None)
                .map_err(dds("depth subscription"))?,
        )
    };
    let info_topic = topic(&node, &t.camera_info, "sensor_msgs", "CameraInfo", &sensor)?;
    let mut info_sub: Subscription<CameraInfo> = node
        .create_subscription(&info_topic, None)
        .map_err(dds("camera_info subscription"))?;
    let target_topic = topic(&node, &t.target, "std_msgs", "String", &command)?;
    let mut target_sub: Subscription<StringMsg> = node
        .create_subscription(&target_topic, None)
        .map_err(dds("target subscription"))?;
    let outlets = outlets(&mut node, t, &result)?;
    let _ = outlets_tx.send(outlets);
    let mut poll = Poll::new().map_err(|e| Ros2Error::Io(e.to_string()))?;
    let reg = |s: &mut dyn mio1::event::Source, n: usize| {
        poll.registry()
            .register(s, Token(n), Interest::READABLE)
            .map_err(|e| Ros2Error::Io(format!("poll: {e}")))
    };
    reg(&mut colour_sub, 0)?;
    if let Some(d) = depth_sub.as_mut() {
        reg(d, 1)?;
    }
    reg(&mut info_sub, 2)?;
    reg(&mut target_sub, 3)?;
    log(&startup_line(cfg, t));
    let mut pairer = Pairer::new(params.sync_slop_s, params.sync_queue);
    let mut info: Option<CameraInfo> = None;
    let mut events = Events::with_capacity(16);
    while !stop.load(Ordering::Acquire) {
        if let Err(e) = poll.poll(&mut events, Some(Duration::from_millis(100)))
            && e.kind() != std::io::ErrorKind::Interrupted
        {
            return Err(Ros2Error::Io(format!("poll: {e}")));
        }
        // Edge-triggered: everything waiting is taken, from every subscription.
        while let Some(m) = take(&info_sub, "camera_info") {
            info = Some(m);
        }
        while let Some(m) = take(&target_sub, "target") {
            set_target(&m.data, model, target);
        }
        match depth_sub.as_ref() {
            None => {
                while let Some(c) = take(&colour_sub, "colour") {
                    slot.put(Frame {
                        colour: c,
                        depth: None,
                        info: info.clone(),
                    });
                }
            }
            Some(depth_sub) => {
                while let Some(c) = take(&colour_sub, "colour") {
                    if let Some((colour, depth)) = pairer.push_colour(c) {
                        slot.put(Frame {
                            colour,
                            depth: Some(depth),
                            info: info.clone(),
                        });
                    }
                }
                while let Some(d) = take(depth_sub, "depth") {
                    if let Some((colour, depth)) = pairer.push_depth(d) {
                        slot.put(Frame {
                            colour,
                            depth: Some(depth),
                            info: info.clone(),
                        });
                    }
                }
            }
        }
    }
    log("stopping: leaving the DDS domain");
    Ok(())
}

/// The three result publishers (reliable QoS).
fn outlets(node: &mut Node, t: &Topics, result: &QosProfile) -> Result<Outlets, Ros2Error> {
    Ok(Outlets {
        grasps: node
            .create_publisher(
                &topic(node, &t.grasps, "geometry_msgs", "PoseArray", result)?,
                None,
            )
            .map_err(dds("grasps publisher"))?,
        next_pick: node
            .create_publisher(
                &topic(node, &t.next_pick, "geometry_msgs", "PoseStamped", result)?,
                None,
            )
            .map_err(dds("next_pick publisher"))?,
        detections: node
            .create_publisher(
                &topic(node, &t.detections, "std_msgs", "String", result)?,
                None,
            )
            .map_err(dds("detections publisher"))?,
    })
}

/// The line the node logs when it has joined: domain, interfaces and topics.
fn startup_line(cfg: &NodeConfig, t: &Topics) -> String {
    format!(
        "node /{} in DDS domain {} ({}): {} + {} + {} -> {}, {}, {}",
        cfg.node_name,
        cfg.domain_id,
        if cfg.interfaces.is_empty() {
            "every interface".to_string()
        } else {
            format!(
                "interfaces {}",
                cfg.interfaces
                    .iter()
                    .map(|i| i.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        },
        t.color,
        if t.depth.is_empty() {
            "(no depth)"
        } else {
            &t.depth
        },
        t.camera_info,
        t.grasps,
        t.next_pick,
        t.detections
    )
}

/// The next message of a subscription; a message that does not deserialise is logged and
/// skipped.
fn take<M: 'static + serde::de::DeserializeOwned>(s: &Subscription<M>, what: &str) -> Option<M> {
    loop {
        match s.take() {
            Ok(Some((m, _))) => return Some(m),
            Ok(None) => return None,
            Err(e) => log(&format!(
                "dropped a {what} message that does not deserialise: {e:?}"
            )),
        }
    }
}

/// A target from the target topic: a class of the network, an object index, or empty
/// (no target). A bad one is logged and the target kept.
fn set_target(text: &str, model: &ModelConfig, target: &Mutex<Option<Target>>) {
    let new = if text.trim().is_empty() {
        None
    } else {
        match text.parse::<Target>() {
            Ok(t) => Some(t),
            Err(e) => {
                log(&format!(
                    "target {}: {e}; kept",
                    mtgrasp_api::error::quote(text)
                ));
                return;
            }
        }
    };
    if let Err(e) = check_target_class(new.as_ref(), &model.classes) {
        log(&format!("target: {}; kept", e.message));
        return;
    }
    log(&format!(
        "target set to {}",
        new.as_ref().map_or("none".into(), |t| format!("{t:?}"))
    ));
    *target.lock().unwrap_or_else(|p| p.into_inner()) = new;
}

fn network_loop(
    predictor: &Predictor,
    slot: &Slot,
    params: &Params,
    target: &Mutex<Option<Target>>,
    out: &Outlets,
) {
    while let Some((frame, queued, replaced)) = slot.take() {
        let id = process::image_id(&frame.colour.header);
        let started = Instant::now();
        let queue = started - queued;
        let current = target.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let outputs = answer_frame(predictor, &frame, params, current.as_ref()).map(|mut o| {
            o.answer.timings_ms.queue = ms(queue);
            o.answer.timings_ms.total = ms(queued.elapsed());
            o
        });
        let busy = if replaced > 0 {
            format!(" ({replaced} newer frames replaced waiting ones while the network was busy)")
        } else {
            String::new()
        };
        match outputs {
            Ok(o) => {
                publish(out, &o);
                log(&format!(
                    "frame {id}: {} objects, {} poses, next pick {}, {:.0} ms{busy}",
                    o.answer.objects.len(),
                    o.grasps.poses.len(),
                    if o.next_pick.is_some() {
                        "published"
                    } else {
                        "none"
                    },
                    o.answer.timings_ms.total
                ));
            }
            Err(e) => log(&format!(
                "frame {id} dropped: {}{}{busy}",
                e.field.as_ref().map_or(String::new(), |f| format!("{f}: ")),
                e.message
            )),
        }
    }
}

/// A frame through the network: the outputs with their timings (`queue` and `total` left
/// to the caller).
fn answer_frame(
    predictor: &Predictor,
    frame: &Frame,
    params: &Params,
    target: Option<&Target>,
) -> Result<Outputs, ApiError> {
    let t0 = Instant::now();
    let mut prepared = process::prepare(frame, params, target, predictor.config())?;
    let preprocess = t0.elapsed();
    let inputs = [std::mem::take(&mut prepared.input)];
    let transforms = [prepared.transform];
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        predictor.run_prepared(&inputs, &transforms)
    }));
    let (scenes, network, postprocess) = match run {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => return Err(internal(format!("the network failed: {e}"))),
        Err(_) => return Err(internal("the network panicked".into())),
    };
    let scene = scenes
        .into_iter()
        .next()
        .ok_or_else(|| internal("the network answered no scene".into()))?;
    let t_post = Instant::now();
    let mut o = process::finish(&prepared, &scene, &params.frame_id, predictor.gates())?;
    o.answer.timings_ms = TimingsMs {
        queue: 0.0,
        preprocess: ms(preprocess),
        network: ms(network),
        postprocess: ms(postprocess + t_post.elapsed()),
        total: 0.0,
    };
    Ok(o)
}

fn internal(message: String) -> ApiError {
    ApiError::new(
        mtgrasp_api::error::StatusCode::INTERNAL_SERVER_ERROR,
        None,
        message,
    )
}

/// Publishes a frame's outputs: the poses first (what a robot waits for), then the JSON.
fn publish(out: &Outlets, o: &Outputs) {
    if let Err(e) = out.grasps.publish(o.grasps.clone()) {
        log(&format!("cannot publish the grasps: {e:?}"));
    }
    if let Some(p) = &o.next_pick
        && let Err(e) = out.next_pick.publish(p.clone())
    {
        log(&format!("cannot publish the next pick: {e:?}"));
    }
    match serde_json::to_string(&o.answer) {
        Ok(data) => {
            if let Err(e) = out.detections.publish(StringMsg { data }) {
                log(&format!("cannot publish the detections: {e:?}"));
            }
        }
        Err(e) => log(&format!("cannot write the answer as JSON: {e}")),
    }
}
