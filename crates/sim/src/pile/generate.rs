//! One pile from start to end ([`generate_pile`]): each try draws the kind, camera, light
//! and table, arranges the objects ([`super::arrange`]), drops and settles them, checks the
//! kind, renders and labels; a try that fails is redrawn.

use super::arrange::{Arrangement, arrange};
use super::{GeneratedPile, ObjectState, PILE_FORMAT_VERSION, PileConfig, PileKind, PileState};
use crate::SimError;
use crate::camera::Camera;
use crate::grasp::sample_grasps;
use crate::labels::{LiesOn, Visibility, relations, visibility};
use crate::placed::PlacedPile;
use crate::render::{Frame, Lighting, visible_pixel_count};
use crate::rng::pile_rng;
use crate::shapes::PoseRecord;
use crate::texture::TableLook;
use crate::world::{PhysicsConfig, PileWorld};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::math::Pose3;

/// Random streams of one try (the `purpose` of [`pile_rng`]).
pub(super) const STREAM_PILE: u64 = 0;
const STREAM_GRASPS: u64 = 1;
/// The stream of a single-object pile's object, seeded by the object, not the try.
pub(super) const STREAM_OBJECT: u64 = 2;

/// The kind one try builds: a [`PileKind`] with `mixed` resolved, so it cannot be mixed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum ResolvedKind {
    /// [`PileKind::Cluttered`].
    Cluttered,
    /// [`PileKind::Stacking`].
    Stacking,
    /// [`PileKind::Invisible`].
    Invisible,
    /// [`PileKind::Single`].
    Single,
}

impl ResolvedKind {
    /// The kind of a try at a pile of `cfg`: its kind, or for mixed piles one of
    /// cluttered / stacking / invisible drawn with [`PileConfig::mixed_weights`] (one draw
    /// from `rng`, only for mixed piles).
    fn draw(cfg: &PileConfig, rng: &mut ChaCha8Rng) -> Self {
        match cfg.kind {
            PileKind::Cluttered => Self::Cluttered,
            PileKind::Stacking => Self::Stacking,
            PileKind::Invisible => Self::Invisible,
            PileKind::Single => Self::Single,
            PileKind::Mixed => {
                let w = cfg.mixed_weights;
                let r = rng.random_range(0.0..w.iter().sum::<f32>());
                if r < w[0] {
                    Self::Cluttered
                } else if r < w[0] + w[1] {
                    Self::Stacking
                } else {
                    Self::Invisible
                }
            }
        }
    }
}

impl From<ResolvedKind> for PileKind {
    fn from(k: ResolvedKind) -> Self {
        match k {
            ResolvedKind::Cluttered => PileKind::Cluttered,
            ResolvedKind::Stacking => PileKind::Stacking,
            ResolvedKind::Invisible => PileKind::Invisible,
            ResolvedKind::Single => PileKind::Single,
        }
    }
}

/// Generates pile `index` of a run with seed `seed`. Deterministic: depends on nothing
/// but the arguments.
pub fn generate_pile(cfg: &PileConfig, seed: u64, index: u64) -> Result<GeneratedPile, SimError> {
    cfg.validate()?;
    for attempt in 0..cfg.max_attempts {
        let last = attempt + 1 == cfg.max_attempts;
        if let Some(g) = attempt_pile(cfg, seed, index, attempt, last)? {
            return Ok(g);
        }
    }
    Err(SimError::invalid("no attempt was made"))
}

/// One try at a pile, in the steps of the crate's pipeline: draw the kind, camera, light
/// and table; arrange the objects ([`arrange`]); drop and settle them ([`settle`]); find
/// the "lies on" relations and check the kind ([`meets_kind`]); render; label
/// ([`label`]). Unless it is the `last` try, a pile that does not settle or does not meet
/// its kind is abandoned (`None`) as soon as that is known, before rendering.
fn attempt_pile(
    cfg: &PileConfig,
    seed: u64,
    index: u64,
    attempt: u32,
    last: bool,
) -> Result<Option<GeneratedPile>, SimError> {
    let mut rng = pile_rng(seed, index, attempt, STREAM_PILE);
    let kind = ResolvedKind::draw(cfg, &mut rng);
    let camera = cfg.camera.sample(&mut rng, kind == ResolvedKind::Single);
    let lighting = Lighting::sample(&mut rng);
    let table = table_material(&mut rng);
    let start = arrange(cfg, kind, &camera, seed, index, &mut rng)?;

    let rest = settle(&start, &cfg.physics)?;
    if !rest.settled && !last {
        return Ok(None);
    }
    let placed = PlacedPile::new(&start.models, &rest.poses)?;
    let rels = relations(&placed, &cfg.labels);
    let kind_satisfied = meets_kind(kind, start.target, &rels, &placed, &camera);
    if !kind_satisfied && !last {
        return Ok(None);
    }

    let mut state = PileState {
        format_version: PILE_FORMAT_VERSION,
        seed,
        pile_index: index,
        attempt,
        kind: kind.into(),
        settled: rest.settled,
        settle_steps: rest.steps,
        kind_satisfied,
        target: start.target,
        object_key: start.object_key.clone(),
        camera: camera.record(),
        lighting,
        table,
        physics: cfg.physics.clone(),
        sensor: cfg.sensor.clone(),
        objects: object_states(&start, &rest.poses),
        relations: rels,
        grasps: Vec::new(),
    };
    let frame = state.render_placed(&placed, &camera)?;
    if !label(&mut state, &frame, &placed, &camera, cfg, last) {
        return Ok(None);
    }
    Ok(Some(GeneratedPile { state, frame }))
}

/// Where the objects came to rest.
struct Rest {
    /// Settled poses (object to world), in pile order.
    poses: Vec<Pose3>,
    /// Whether physics came to rest within its step budget with every object still on the
    /// table top.
    settled: bool,
    /// Physics steps taken.
    steps: u32,
}

/// Drops the arranged objects and steps the world until they are at rest (bounded).
fn settle(start: &Arrangement, physics: &PhysicsConfig) -> Result<Rest, SimError> {
    let mut world = PileWorld::new(&start.models, &start.poses, physics)?;
    let report = world.settle();
    let poses = world.poses();
    // Something that left the table top did not settle in a useful place.
    let on_table = poses
        .iter()
        .all(|p| p.translation.z > -0.01 && p.translation.is_finite());
    Ok(Rest {
        settled: report.settled && on_table,
        steps: report.steps,
        poses,
    })
}

/// Whether the settled pile meets its kind, as far as that is known before rendering:
/// stacking piles need some object lying on another, invisible ones their `target` fully
/// hidden from the camera (single piles are checked once their grasps are, by [`label`]).
fn meets_kind(
    kind: ResolvedKind,
    target: Option<usize>,
    rels: &[LiesOn],
    placed: &PlacedPile,
    camera: &Camera,
) -> bool {
    match (kind, target) {
        (ResolvedKind::Stacking, _) => !rels.is_empty(),
        (ResolvedKind::Invisible, Some(t)) => visible_pixel_count(placed, camera, t) == 0,
        _ => true,
    }
}

/// The objects of a state before labelling: models, drop and rest poses, nothing seen yet.
fn object_states(start: &Arrangement, rest: &[Pose3]) -> Vec<ObjectState> {
    start
        .models
        .iter()
        .zip(&start.poses)
        .zip(rest)
        .enumerate()
        .map(|(i, ((m, p0), p))| ObjectState {
            index: i as u32 + 1,
            class_name: m.class_name().to_string(),
            model: m.clone(),
            initial_pose: PoseRecord::from_pose(p0),
            pose: PoseRecord::from_pose(p),
            visibility: Visibility {
                visible_pixels: 0,
                footprint_pixels: 0,
                visible_fraction: 0.0,
                bbox: None,
                annotated: false,
                difficult: false,
            },
        })
        .collect()
}

/// Labels a rendered pile: what the camera sees of each object and the grasps on the
/// annotated ones. `false` when a single-object pile has no kept grasp and this is not
/// the `last` try (on the last try the pile is kept and flagged as missing its kind).
fn label(
    state: &mut PileState,
    frame: &Frame,
    placed: &PlacedPile,
    camera: &Camera,
    cfg: &PileConfig,
    last: bool,
) -> bool {
    let vis = visibility(frame, &cfg.labels);
    let annotated: Vec<bool> = vis.iter().map(|v| v.annotated).collect();
    let mut grng = pile_rng(state.seed, state.pile_index, state.attempt, STREAM_GRASPS);
    state.grasps = sample_grasps(placed, frame, camera, &annotated, &cfg.grasps, &mut grng);
    if state.kind == PileKind::Single && state.positive_grasps().next().is_none() {
        // A single-object (Cornell) image is only useful with a graspable view.
        if !last {
            return false;
        }
        state.kind_satisfied = false;
    }
    for (o, v) in state.objects.iter_mut().zip(vis) {
        o.visibility = v;
    }
    true
}

/// A random table top: wood, light laminate (Cornell-like), a dark mat or cloth.
fn table_material(rng: &mut ChaCha8Rng) -> TableLook {
    let key: u64 = rng.random();
    match rng.random_range(0..4u32) {
        0 => {
            let base = [
                rng.random_range(0.55..0.7),
                rng.random_range(0.38..0.48),
                rng.random_range(0.22..0.3),
            ];
            TableLook::Wood {
                base,
                ring: [base[0] * 0.6, base[1] * 0.55, base[2] * 0.5],
                frequency: rng.random_range(60.0..140.0),
                key,
            }
        }
        1 => {
            let g = rng.random_range(0.75..0.92);
            TableLook::Laminate {
                base: [g, g, g * 0.98],
                key,
            }
        }
        2 => {
            let g = rng.random_range(0.15..0.3);
            TableLook::Mat {
                base: [g, g * 1.05, g * 1.1],
                blotch: [g * 0.7; 3],
                key,
            }
        }
        _ => {
            let c = [
                rng.random_range(0.3..0.6),
                rng.random_range(0.35..0.6),
                rng.random_range(0.3..0.6),
            ];
            TableLook::Cloth {
                base: c,
                thread: [c[0] * 0.8, c[1] * 0.8, c[2] * 0.8],
                period: 0.0015,
                key,
            }
        }
    }
}
