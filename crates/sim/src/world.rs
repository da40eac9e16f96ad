//! The physics: objects dropped on a table with rapier3d and stepped until at rest.
//!
//! World frame: `z` up, gravity `-9.81 m/s^2` along `z`, the table top at `z = 0` (a fixed
//! 2 m x 2 m slab, so nothing falls off). Each object is one dynamic rigid body with one
//! collider per convex part. Stepping is single-threaded and, with rapier's
//! `enhanced-determinism` feature, bit-reproducible.

use crate::SimError;
use crate::library::ObjectModel;
use rapier3d::math::{Pose3, Vec3};
use rapier3d::prelude::{
    ColliderBuilder, IntegrationParameters, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle,
};
use serde::{Deserialize, Serialize};

/// Physics settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhysicsConfig {
    /// Time step, seconds.
    pub dt: f32,
    /// Most steps before a pile counts as "did not settle".
    pub max_steps: u32,
    /// A body is at rest below this speed, m/s.
    pub rest_linear_speed: f32,
    /// ... and below this angular speed, rad/s.
    pub rest_angular_speed: f32,
    /// Consecutive steps every body must be at rest for the pile to count as settled.
    pub rest_steps: u32,
    /// Velocity solver iterations per step.
    pub solver_iterations: usize,
    /// Friction of the table top.
    pub table_friction: f32,
    /// Restitution of every surface.
    pub restitution: f32,
    /// Linear damping of the objects (air drag), 1/s.
    pub linear_damping: f32,
    /// Angular damping (air drag on rotation), 1/s.
    pub angular_damping: f32,
    /// Rolling resistance, rad/s^2: a body touching anything loses this much angular speed
    /// about the horizontal axes per second, which rapier does not model (round parts,
    /// such as a screwdriver's grip, rolled off the table at any angular damping).
    #[serde(default = "default_rolling_resistance")]
    pub rolling_resistance: f32,
}

fn default_rolling_resistance() -> f32 {
    PhysicsConfig::default().rolling_resistance
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            dt: 1.0 / 60.0,
            max_steps: 600,
            rest_linear_speed: 0.015,
            rest_angular_speed: 0.4,
            rest_steps: 12,
            solver_iterations: 4,
            table_friction: 0.6,
            restitution: 0.05,
            linear_damping: 0.5,
            angular_damping: 4.0,
            rolling_resistance: 20.0,
        }
    }
}

impl PhysicsConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.dt.is_finite() && self.dt > 1e-4 && self.dt <= 0.05) {
            return Err(SimError::invalid(
                "physics time step must be within 0.0001..0.05 s",
            ));
        }
        if self.max_steps == 0 || self.rest_steps == 0 || self.solver_iterations == 0 {
            return Err(SimError::invalid(
                "max steps, rest steps and solver iterations must be positive",
            ));
        }
        for (name, v) in [
            ("rest linear speed", self.rest_linear_speed),
            ("rest angular speed", self.rest_angular_speed),
            ("table friction", self.table_friction),
            ("restitution", self.restitution),
            ("linear damping", self.linear_damping),
            ("angular damping", self.angular_damping),
            ("rolling resistance", self.rolling_resistance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::invalid(format!("{name} must be >= 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// How settling ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SettleReport {
    /// Whether every body came to rest within the step budget.
    pub settled: bool,
    /// Steps taken.
    pub steps: u32,
    /// Largest body speed at the end, m/s.
    pub final_speed: f32,
}

/// A table with objects on it, in rapier.
pub struct PileWorld {
    world: PhysicsWorld,
    bodies: Vec<RigidBodyHandle>,
    config: PhysicsConfig,
}

impl PileWorld {
    /// Builds the world: the table and one body per model at its initial pose.
    pub fn new(
        models: &[ObjectModel],
        poses: &[Pose3],
        config: &PhysicsConfig,
    ) -> Result<Self, SimError> {
        config.validate()?;
        if models.len() != poses.len() {
            return Err(SimError::invalid("one initial pose per object is needed"));
        }
        let mut world = PhysicsWorld::new();
        world.gravity = Vec3::new(0.0, 0.0, -9.81);
        world.integration_parameters = IntegrationParameters {
            dt: config.dt,
            num_solver_iterations: config.solver_iterations,
            // Objects are centimetres across: scale the solver's length tolerances.
            length_unit: 0.1,
            ..IntegrationParameters::default()
        };
        let table = world.insert_body(RigidBodyBuilder::fixed());
        world.insert_collider(
            ColliderBuilder::cuboid(1.0, 1.0, 0.05)
                .position(Pose3::from_translation(Vec3::new(0.0, 0.0, -0.05)))
                .friction(config.table_friction)
                .restitution(config.restitution),
            Some(table),
        );
        let mut bodies = Vec::with_capacity(models.len());
        for (i, (model, pose)) in models.iter().zip(poses).enumerate() {
            model.validate()?;
            if !pose.is_finite() {
                return Err(SimError::invalid(format!("object {i}: non-finite pose")));
            }
            let body = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(*pose)
                    .linear_damping(config.linear_damping)
                    .angular_damping(config.angular_damping)
                    .ccd_enabled(true)
                    .user_data(i as u128),
            );
            for part in &model.parts {
                world.insert_collider(
                    ColliderBuilder::new(part.primitive.shared_shape()?)
                        .position(part.pose.to_pose()?)
                        .density(model.density)
                        .friction(model.friction)
                        .restitution(config.restitution),
                    Some(body),
                );
            }
            bodies.push(body);
        }
        Ok(Self {
            world,
            bodies,
            config: config.clone(),
        })
    }

    /// Steps until every body is at rest for `rest_steps` consecutive steps, or the
    /// budget runs out.
    pub fn settle(&mut self) -> SettleReport {
        let cfg = self.config.clone();
        let mut calm = 0u32;
        let mut speed = 0.0f32;
        for step in 1..=cfg.max_steps {
            self.step();
            let mut all_rest = true;
            speed = 0.0;
            for h in &self.bodies {
                let Some(b) = self.world.bodies.get(*h) else {
                    continue;
                };
                let v = b.linvel().length();
                let w = b.angvel().length();
                speed = speed.max(v);
                if !b.is_sleeping() && (v > cfg.rest_linear_speed || w > cfg.rest_angular_speed) {
                    all_rest = false;
                }
            }
            calm = if all_rest { calm + 1 } else { 0 };
            if calm >= cfg.rest_steps {
                return SettleReport {
                    settled: true,
                    steps: step,
                    final_speed: speed,
                };
            }
        }
        SettleReport {
            settled: false,
            steps: cfg.max_steps,
            final_speed: speed,
        }
    }

    /// One physics step, then rolling resistance, which rapier does not model: round parts
    /// (capsule grips, cylinders on their side) keep rolling on a flat top at any angular
    /// damping (at a 1/60 s step the solver even speeds them up: a screwdriver spun at
    /// 1 rad/s rolled 12 cm in 10 s and was still rolling), so a screwdriver freed from
    /// under a towel rolled out of view. After the step, every object touching something
    /// loses `rolling_resistance * dt` of its angular speed about the horizontal axes (to
    /// zero, never past it); spin about the vertical and free flight are left alone. For a
    /// 12 mm grip, 20 rad/s^2 is a rolling resistance coefficient of about 0.01 (rubber on
    /// wood), and a toppling 10 cm block (angular acceleration above 100 rad/s^2) hardly
    /// feels it.
    pub fn step(&mut self) {
        self.world.step();
        let loss = self.config.rolling_resistance * self.config.dt;
        if loss <= 0.0 {
            return;
        }
        let w = &mut self.world;
        let mut touching = Vec::new();
        for pair in w.narrow_phase.contact_pairs() {
            if !pair.has_any_active_contact() {
                continue;
            }
            for c in [pair.collider1, pair.collider2] {
                if let Some(b) = w.colliders.get(c).and_then(|c| c.parent()) {
                    touching.push(b);
                }
            }
        }
        touching.sort_unstable_by_key(|h| h.into_raw_parts());
        touching.dedup();
        for h in touching {
            let Some(b) = w.bodies.get_mut(h) else {
                continue;
            };
            if !b.is_dynamic() || b.is_sleeping() {
                continue;
            }
            let av = b.angvel();
            let horizontal = Vec3::new(av.x, av.y, 0.0);
            let speed = horizontal.length();
            if speed > 0.0 {
                let kept = (speed - loss).max(0.0) / speed;
                b.set_angvel(Vec3::new(av.x * kept, av.y * kept, av.z), false);
            }
        }
    }

    /// The rapier world (for the robot of `mtgrasp-closed-loop`: its fingers are bodies in
    /// it).
    pub fn physics_mut(&mut self) -> &mut PhysicsWorld {
        &mut self.world
    }

    /// The rapier world.
    pub fn physics(&self) -> &PhysicsWorld {
        &self.world
    }

    /// The body of object `i`.
    pub fn body(&self, i: usize) -> RigidBodyHandle {
        self.bodies[i]
    }

    /// Number of objects given to [`PileWorld::new`] (removed ones included).
    pub fn len(&self) -> usize {
        self.bodies.len()
    }

    /// Whether the world was made with no objects.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    /// Removes object `i` and its colliders from the world (a picked object); its pose
    /// reads as the identity afterwards.
    pub fn remove_object(&mut self, i: usize) {
        self.world.remove_body(self.bodies[i]);
    }

    /// Current pose of every object, in the order given to [`PileWorld::new`].
    pub fn poses(&self) -> Vec<Pose3> {
        self.bodies
            .iter()
            .map(|h| {
                self.world
                    .bodies
                    .get(*h)
                    .map(|b| *b.position())
                    .unwrap_or(Pose3::IDENTITY)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::library::generate;
    use crate::rng::pile_rng;

    #[test]
    fn a_dropped_box_comes_to_rest_on_the_table() {
        let model = generate(0, &mut pile_rng(1, 0, 0, 0)).unwrap();
        let (lo, _) = model.local_aabb();
        let start = Pose3::from_translation(Vec3::new(0.0, 0.0, -lo.z + 0.03));
        let mut w = PileWorld::new(
            std::slice::from_ref(&model),
            &[start],
            &PhysicsConfig::default(),
        )
        .unwrap();
        let r = w.settle();
        assert!(r.settled, "{r:?}");
        let p = w.poses()[0];
        assert!(
            (p.translation.z - (-lo.z)).abs() < 0.003,
            "rests on the table: {p:?}"
        );
    }

    #[test]
    fn a_spun_screwdriver_stops_rolling() {
        // Its grip is a capsule: without rolling resistance it rolled 12-15 cm in 600
        // steps from a 1 rad/s spin and was still rolling (rapier's solver even sped it
        // up), whatever the angular damping.
        let c = mtgrasp_data::class_index(&mtgrasp_data::VMRD_CLASSES, "screwdriver").unwrap();
        for seed in 0..4 {
            let model = generate(c, &mut pile_rng(seed, 0, 0, 0)).unwrap();
            let (lo, _) = model.local_aabb();
            let start = Pose3::from_translation(Vec3::new(0.0, 0.0, -lo.z + 0.001));
            let mut w = PileWorld::new(
                std::slice::from_ref(&model),
                &[start],
                &PhysicsConfig::default(),
            )
            .unwrap();
            let b = w.bodies[0];
            if let Some(body) = w.world.bodies.get_mut(b) {
                body.set_angvel(Vec3::new(1.0, 0.0, 0.0), true);
            }
            let r = w.settle();
            assert!(r.settled, "{seed}: {r:?}");
            let moved = (w.poses()[0].translation - start.translation)
                .with_z(0.0)
                .length();
            assert!(moved < 0.01, "{seed}: rolled {moved} m");
        }
    }

    #[test]
    fn settling_is_deterministic() {
        let models: Vec<_> = (0..4)
            .map(|i| generate(i * 7 % 31, &mut pile_rng(2, i as u64, 0, 0)).unwrap())
            .collect();
        let poses: Vec<_> = (0..4)
            .map(|i| {
                Pose3::from_parts(
                    Vec3::new(0.01 * i as f32, 0.0, 0.05 + 0.08 * i as f32),
                    rapier3d::glamx::Quat::from_rotation_x(0.3 * i as f32),
                )
            })
            .collect();
        let run = || {
            let mut w = PileWorld::new(&models, &poses, &PhysicsConfig::default()).unwrap();
            let r = w.settle();
            (r, w.poses())
        };
        let (a, pa) = run();
        let (b, pb) = run();
        assert_eq!(a, b);
        assert_eq!(pa, pb);
    }

    #[test]
    fn bad_settings_are_rejected() {
        let cfg = PhysicsConfig {
            dt: 0.0,
            ..PhysicsConfig::default()
        };
        assert!(PileWorld::new(&[], &[], &cfg).is_err());
    }
}
