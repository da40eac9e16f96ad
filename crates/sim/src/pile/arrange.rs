//! Where a pile's objects start: one function per kind of pile ([`arrange`] picks it),
//! drawing the objects and their drop poses, and the placement helpers they share.

use super::generate::{ResolvedKind, STREAM_OBJECT};
use super::{COVER_CLASSES, HIDEABLE_CLASSES, PileConfig, classes_in_pool};
use crate::SimError;
use crate::camera::Camera;
use crate::library::{ObjectModel, generate};
use crate::rng::pile_rng;
use crate::shapes::mapped_aabb;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rapier3d::glamx::Quat;
use rapier3d::math::{Pose3, Vec3};

/// The objects of one try before physics.
pub(super) struct Arrangement {
    /// Object models, in pile order.
    pub(super) models: Vec<ObjectModel>,
    /// Poses they are dropped from (object to world).
    pub(super) poses: Vec<Pose3>,
    /// For invisible piles, the object to hide (index into `models`).
    pub(super) target: Option<usize>,
    /// The physical object shown, for object-wise splits (single-object piles).
    pub(super) object_key: Option<String>,
}

/// Draws the objects of a try at a pile of kind `kind` and where to drop them: spread over
/// what `camera` sees of the table (single-object piles: one object under the camera).
pub(super) fn arrange(
    cfg: &PileConfig,
    kind: ResolvedKind,
    camera: &Camera,
    seed: u64,
    index: u64,
    rng: &mut ChaCha8Rng,
) -> Result<Arrangement, SimError> {
    let view = camera.centre().z
        * (camera.intrinsics.width as f32 / (2.0 * camera.intrinsics.fx()))
            .min(camera.intrinsics.height as f32 / (2.0 * camera.intrinsics.fy()));
    let spread = 0.8 * view;
    let pool = cfg.class_pool();
    match kind {
        ResolvedKind::Single => single(cfg, seed, index, rng),
        ResolvedKind::Cluttered => {
            let n = object_count(cfg, kind, rng);
            cluttered(rng, &pool, n, spread)
        }
        ResolvedKind::Stacking => {
            let n = object_count(cfg, kind, rng);
            stacking(rng, &pool, n, spread)
        }
        ResolvedKind::Invisible => {
            let n = object_count(cfg, kind, rng);
            invisible(rng, &pool, n, spread)
        }
    }
}

/// How many objects a pile of several has: drawn from [`PileConfig::objects`], at least 2
/// for an invisible pile (a target and its cover).
fn object_count(cfg: &PileConfig, kind: ResolvedKind, rng: &mut ChaCha8Rng) -> usize {
    let (lo, hi) = cfg.objects;
    let lo = if kind == ResolvedKind::Invisible {
        lo.max(2)
    } else {
        lo
    };
    rng.random_range(lo..=hi.max(lo)) as usize
}

/// One object that fits the gripper, near the middle of the view. The object is drawn from
/// its own stream (by `index / images_per_object`), so consecutive piles show the same
/// physical object; its pose from the try's `rng`.
fn single(
    cfg: &PileConfig,
    seed: u64,
    index: u64,
    rng: &mut ChaCha8Rng,
) -> Result<Arrangement, SimError> {
    let object = index / cfg.images_per_object as u64;
    let mut orng = pile_rng(seed, object, 0, STREAM_OBJECT);
    // Cornell shows graspable objects: redraw an object whose footprint is wider
    // than the gripper in both directions (a sheet of paper, a big towel).
    let fits = cfg.grasps.gripper.max_opening - 2.0 * cfg.grasps.gripper.clearance;
    let pool = cfg.class_pool();
    let mut model = generate(pool[orng.random_range(0..pool.len())], &mut orng)?;
    for _ in 0..32 {
        let (lo, hi) = model.local_aabb();
        if (hi.x - lo.x).min(hi.y - lo.y) <= fits {
            break;
        }
        model = generate(pool[orng.random_range(0..pool.len())], &mut orng)?;
    }
    let object_key = Some(format!("synth-{seed}-{object}"));
    let rot = rest_rotation(rng, 0.1);
    let j = 0.03;
    let xy = Vec3::new(rng.random_range(-j..j), rng.random_range(-j..j), 0.0);
    let pose = drop_pose(&model, rot, xy, 0.0);
    Ok(Arrangement {
        models: vec![model],
        poses: vec![pose],
        target: None,
        object_key,
    })
}

/// `n` objects spread out over the view with little overlap.
fn cluttered(
    rng: &mut ChaCha8Rng,
    pool: &[usize],
    n: usize,
    spread: f32,
) -> Result<Arrangement, SimError> {
    let models = random_models(rng, pool, n)?;
    let poses = scatter(rng, &models, spread, 0.0, &mut Vec::new(), 0.25);
    Ok(Arrangement {
        models,
        poses,
        target: None,
        object_key: None,
    })
}

/// A stack of 2-5 objects (largest footprints at the bottom), the rest scattered around.
fn stacking(
    rng: &mut ChaCha8Rng,
    pool: &[usize],
    n: usize,
    spread: f32,
) -> Result<Arrangement, SimError> {
    let mut models = random_models(rng, pool, n)?;
    let levels = rng.random_range(2..=n.clamp(2, 5)).min(n);
    // The largest footprints at the bottom of the stack.
    models[..levels].sort_by(|a, b| footprint(b).total_cmp(&footprint(a)));
    let mut poses = Vec::with_capacity(n);
    let mut occupied = Vec::new();
    let mut xy = Vec3::new(
        rng.random_range(-0.02..0.02),
        rng.random_range(-0.02..0.02),
        0.0,
    );
    let mut top = 0.0f32;
    for m in &models[..levels] {
        let rot = rest_rotation(rng, 0.0);
        let pose = drop_pose(m, rot, xy, top + 0.004);
        let (lo, hi) = rotated_extent(m, rot);
        top = pose.translation.z + hi.z;
        let shift = 0.25 * (hi - lo).truncate().min_element() * 0.5;
        occupied.push((xy, 0.5 * (hi - lo).truncate().length()));
        poses.push(pose);
        xy += Vec3::new(
            rng.random_range(-shift..=shift),
            rng.random_range(-shift..=shift),
            0.0,
        );
    }
    poses.extend(scatter(
        rng,
        &models[levels..],
        spread,
        0.0,
        &mut occupied,
        0.2,
    ));
    Ok(Arrangement {
        models,
        poses,
        target: None,
        object_key: None,
    })
}

/// A small target (object 0) under a cover (object 1), the other objects scattered around.
fn invisible(
    rng: &mut ChaCha8Rng,
    pool: &[usize],
    n: usize,
    spread: f32,
) -> Result<Arrangement, SimError> {
    let (cover, hidden) = cover_and_target(rng, pool)?;
    let yaw = rng.random_range(0.0..std::f32::consts::TAU);
    let xy = Vec3::new(
        rng.random_range(-0.02..0.02),
        rng.random_range(-0.02..0.02),
        0.0,
    );
    let rot_t = Quat::from_rotation_z(yaw) * hidden.1;
    let pose_t = drop_pose(&hidden.0, rot_t, xy, 0.0);
    let (_, hi_t) = rotated_extent(&hidden.0, rot_t);
    let rot_c = Quat::from_rotation_z(yaw);
    let pose_c = drop_pose(&cover, rot_c, xy, pose_t.translation.z + hi_t.z + 0.003);
    let (lo_c, hi_c) = rotated_extent(&cover, rot_c);
    let mut occupied = vec![(xy, 0.5 * (hi_c - lo_c).truncate().length())];
    let mut models = vec![hidden.0, cover];
    let mut poses = vec![pose_t, pose_c];
    let others = random_models(rng, pool, n - 2)?;
    poses.extend(scatter(rng, &others, spread, 0.0, &mut occupied, 0.2));
    models.extend(others);
    Ok(Arrangement {
        models,
        poses,
        target: Some(0),
        object_key: None,
    })
}

/// `n` models of random classes from `pool`, distinct while the pool lasts.
fn random_models(
    rng: &mut ChaCha8Rng,
    pool: &[usize],
    n: usize,
) -> Result<Vec<ObjectModel>, SimError> {
    let mut classes = pool.to_vec();
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let c = if k < classes.len() {
            let j = rng.random_range(k..classes.len());
            classes.swap(k, j);
            classes[k]
        } else {
            pool[rng.random_range(0..pool.len())]
        };
        out.push(generate(c, rng)?);
    }
    Ok(out)
}

/// A cover object and a target (with its rest rotation) that fits under it with margin,
/// both of classes in `pool`.
fn cover_and_target(
    rng: &mut ChaCha8Rng,
    pool: &[usize],
) -> Result<(ObjectModel, (ObjectModel, Quat)), SimError> {
    let (covers, hideable) = (
        classes_in_pool(&COVER_CLASSES, pool),
        classes_in_pool(&HIDEABLE_CLASSES, pool),
    );
    if covers.is_empty() || hideable.is_empty() {
        return Err(SimError::invalid(
            "invisible piles need a cover class and a hideable class in the class list",
        ));
    }
    let margin = 0.02;
    let mut best = None;
    for _ in 0..40 {
        let cover = generate(covers[rng.random_range(0..covers.len())], rng)?;
        let target = generate(hideable[rng.random_range(0..hideable.len())], rng)?;
        let (clo, chi) = cover.local_aabb();
        let (tlo, thi) = target.local_aabb();
        let (cs, ts) = (chi - clo, thi - tlo);
        // Aligned or turned by 90 degrees about z.
        let straight = ts.x + 2.0 * margin <= cs.x && ts.y + 2.0 * margin <= cs.y;
        let turned = ts.y + 2.0 * margin <= cs.x && ts.x + 2.0 * margin <= cs.y;
        if straight || turned {
            let rot = if straight {
                Quat::IDENTITY
            } else {
                Quat::from_rotation_z(std::f32::consts::FRAC_PI_2)
            };
            return Ok((cover, (target, rot)));
        }
        best.get_or_insert((cover, (target, Quat::IDENTITY)));
    }
    best.ok_or_else(|| SimError::invalid("no cover found"))
}

/// A resting orientation: the model's natural pose turned about z, slightly tilted; with
/// probability `tumble` a uniformly random orientation instead.
fn rest_rotation(rng: &mut ChaCha8Rng, tumble: f64) -> Quat {
    if tumble > 0.0 && rng.random_bool(tumble) {
        // Shoemake's uniform random rotation.
        let (u1, u2, u3): (f32, f32, f32) = (rng.random(), rng.random(), rng.random());
        let tau = std::f32::consts::TAU;
        let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
        return Quat::from_xyzw(
            a * (tau * u2).sin(),
            a * (tau * u2).cos(),
            b * (tau * u3).sin(),
            b * (tau * u3).cos(),
        )
        .normalize();
    }
    let yaw = rng.random_range(0.0..std::f32::consts::TAU);
    let tilt_axis = rng.random_range(0.0..std::f32::consts::TAU);
    let tilt = rng.random_range(0.0..0.08f32);
    let axis = Vec3::new(tilt_axis.cos(), tilt_axis.sin(), 0.0);
    let flip = if rng.random_bool(0.1) {
        Quat::from_rotation_x(std::f32::consts::PI)
    } else {
        Quat::IDENTITY
    };
    (Quat::from_axis_angle(axis, tilt) * Quat::from_rotation_z(yaw) * flip).normalize()
}

/// The object-frame bounding box turned by `rot`: `(min, max)` offsets from the origin.
fn rotated_extent(m: &ObjectModel, rot: Quat) -> (Vec3, Vec3) {
    mapped_aabb(m.local_aabb(), |c| rot * c)
}

/// The pose that puts a model's lowest point `gap + 3 mm` above `floor` at `xy`.
fn drop_pose(m: &ObjectModel, rot: Quat, xy: Vec3, floor: f32) -> Pose3 {
    let (lo, _) = rotated_extent(m, rot);
    Pose3::from_parts(Vec3::new(xy.x, xy.y, floor - lo.z + 0.003), rot)
}

/// Area of a model's bounding box seen from above, m^2.
fn footprint(m: &ObjectModel) -> f32 {
    let (lo, hi) = m.local_aabb();
    (hi.x - lo.x) * (hi.y - lo.y)
}

/// Scatters models over a disc of radius `spread` with little overlap. `occupied` holds
/// `(centre, radius)` of what is already there and grows. Objects that find no free spot
/// are dropped onto the others (from above the highest so far).
fn scatter(
    rng: &mut ChaCha8Rng,
    models: &[ObjectModel],
    spread: f32,
    floor: f32,
    occupied: &mut Vec<(Vec3, f32)>,
    tumble: f64,
) -> Vec<Pose3> {
    let mut poses = Vec::with_capacity(models.len());
    let mut stack_top = floor + 0.15;
    for m in models {
        let rot = rest_rotation(rng, tumble);
        let (lo, hi) = rotated_extent(m, rot);
        let r = 0.5 * (hi - lo).truncate().length();
        let mut spot = None;
        for _ in 0..60 {
            let a = rng.random_range(0.0..std::f32::consts::TAU);
            let max_rho = (spread - 0.5 * r).max(0.01);
            let rho = max_rho * rng.random_range(0.0f32..1.0).sqrt();
            let p = Vec3::new(rho * a.cos(), rho * a.sin(), 0.0);
            if occupied
                .iter()
                .all(|(c, rc)| (p - *c).length() >= 0.8 * (r + rc))
            {
                spot = Some(p);
                break;
            }
        }
        let pose = match spot {
            Some(p) => drop_pose(m, rot, p, floor),
            None => {
                let a = rng.random_range(0.0..std::f32::consts::TAU);
                let p = Vec3::new(0.05 * a.cos(), 0.05 * a.sin(), 0.0);
                let pose = drop_pose(m, rot, p, stack_top);
                stack_top = pose.translation.z + hi.z + 0.01;
                pose
            }
        };
        occupied.push((pose.translation.with_z(0.0), r));
        poses.push(pose);
    }
    poses
}
