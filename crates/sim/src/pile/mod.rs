//! One simulated pile from start to end: choose objects, drop them, settle, render, label;
//! and the stored world state that lets the pile be rendered or simulated again.
//!
//! A *pile* is what the simulator makes: objects lying on a table, their world state and
//! their exact labels. (The word *scene* is kept for `mtgrasp_scene::Scene`, what the
//! post-processing makes of a network's predictions.)
//!
//! - `config.rs`: the kind of pile ([`PileKind`]), the settings ([`PileConfig`]) and the
//!   class lists ([`class_indices`], [`COVER_CLASSES`], [`HIDEABLE_CLASSES`]);
//! - `generate.rs`: [`generate_pile`] and the steps of one try at a pile;
//! - `arrange.rs`: where the objects start, one function per kind of pile;
//! - `state.rs`: the stored world state ([`PileState`]) and what generating gives
//!   ([`GeneratedPile`]).

mod arrange;
mod config;
mod generate;
mod state;

pub use config::{COVER_CLASSES, HIDEABLE_CLASSES, PileConfig, PileKind, class_indices};
pub use generate::generate_pile;
pub use state::{GeneratedPile, ObjectState, PILE_FORMAT_VERSION, PileState};

use config::classes_in_pool;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraModel;
    use crate::grasp::Verdict;
    use crate::labels::is_acyclic;
    use crate::placed::PlacedPile;
    use mtgrasp_data::VMRD_CLASSES;

    fn small_config(kind: PileKind) -> PileConfig {
        let mut cfg = PileConfig {
            kind,
            ..PileConfig::default()
        };
        cfg.camera.intrinsics = CameraModel::realsense_d435(160, 120);
        cfg.labels.min_visible_pixels = 8;
        cfg
    }

    #[test]
    fn pile_kinds_parse() {
        assert_eq!("Stacking".parse::<PileKind>().unwrap(), PileKind::Stacking);
        assert!("heap".parse::<PileKind>().is_err());
        for k in PileKind::ALL {
            assert_eq!(k.name().parse::<PileKind>().unwrap(), k);
        }
    }

    #[test]
    fn piles_are_deterministic_and_rerender_from_their_state() {
        let cfg = small_config(PileKind::Mixed);
        for i in 0..3 {
            let a = generate_pile(&cfg, 42, i).unwrap();
            let b = generate_pile(&cfg, 42, i).unwrap();
            assert_eq!(a.state, b.state);
            assert_eq!(a.frame, b.frame);
            let json = serde_json::to_string(&a.state).unwrap();
            // The on-disk key of `pile_index` is that of the data sets written so far.
            assert!(json.contains("\"scene_index\":"), "{json}");
            let back: PileState = serde_json::from_str(&json).unwrap();
            assert_eq!(back, a.state);
            assert_eq!(
                back.render().unwrap(),
                a.frame,
                "re-render from the JSON state"
            );
            assert_eq!(
                back.resimulate().unwrap(),
                a.state.poses().unwrap(),
                "re-simulate"
            );
        }
    }

    #[test]
    fn labels_are_consistent() {
        let (mut grasps, mut relations, mut hidden) = (0, 0, 0);
        for kind in [
            PileKind::Cluttered,
            PileKind::Stacking,
            PileKind::Invisible,
            PileKind::Single,
        ] {
            let cfg = small_config(kind);
            for i in 0..3 {
                let g = generate_pile(&cfg, 7, i).unwrap();
                let s = &g.state;
                assert_eq!(s.kind, kind);
                let n = s.objects.len();
                assert!(is_acyclic(n, &s.relations));
                let models = s.models();
                let placed = PlacedPile::new(&models, &s.poses().unwrap()).unwrap();
                for r in &s.relations {
                    assert!(placed.object_centre(r.child).z > placed.object_centre(r.parent).z);
                }
                for o in &s.objects {
                    if let Some(b) = o.visibility.bbox {
                        assert!(b.xmin >= 0.0 && b.ymin >= 0.0);
                        assert!(b.xmax <= 159.0 && b.ymax <= 119.0);
                        assert!(b.xmin <= b.xmax && b.ymin <= b.ymax);
                    }
                    assert!(o.visibility.visible_pixels <= o.visibility.footprint_pixels);
                }
                for gr in s.positive_grasps() {
                    assert!(gr.opening <= cfg.grasps.gripper.max_opening + 1e-6);
                    // A pinch's opening holds its bite and the gap beyond the edge instead.
                    assert!(
                        gr.kind == crate::grasp::GraspKind::Pinch
                            || gr.width + 2.0 * cfg.grasps.gripper.clearance <= gr.opening + 1e-5
                    );
                    assert_eq!(
                        crate::grasp::verify(&placed, gr, &cfg.grasps.gripper),
                        Verdict::Ok,
                        "{gr:?}"
                    );
                    assert!(s.objects[gr.object].visibility.annotated);
                }
                if kind == PileKind::Invisible && s.kind_satisfied {
                    assert_eq!(s.objects[0].visibility.visible_pixels, 0);
                    assert!(!s.objects[0].visibility.annotated);
                    hidden += 1;
                }
                grasps += s.positive_grasps().count();
                relations += s.relations.len();
            }
        }
        // The checks above ran on real labels.
        assert!(
            grasps > 20 && relations > 3 && hidden > 0,
            "{grasps} {relations} {hidden}"
        );
    }

    #[test]
    fn bad_configs_are_rejected() {
        let cfg = PileConfig {
            objects: (3, 2),
            ..PileConfig::default()
        };
        assert!(generate_pile(&cfg, 1, 0).is_err());
        let mut cfg = PileConfig::default();
        cfg.grasps.gripper.max_opening = f32::NAN;
        assert!(cfg.validate().is_err());
    }

    #[test]
    fn class_names_are_validated() {
        assert_eq!(
            class_indices(&["box", " Cup ", "mobile phone"]).unwrap(),
            [0, 17, 7]
        );
        let e = class_indices(&["box", "spoon"]).unwrap_err().to_string();
        assert!(
            e.contains("\"spoon\"") && e.contains("wrist developer"),
            "{e}"
        );
        let e = class_indices(&["cup", "CUP"]).unwrap_err().to_string();
        assert!(e.contains("twice"), "{e}");
        assert!(class_indices::<&str>(&[]).is_err());
        let with = |kind, classes: Vec<usize>| PileConfig {
            kind,
            classes: Some(classes),
            ..PileConfig::default()
        };
        assert!(with(PileKind::Cluttered, vec![]).validate().is_err());
        assert!(with(PileKind::Cluttered, vec![31]).validate().is_err());
        assert!(with(PileKind::Cluttered, vec![3, 3]).validate().is_err());
        // Without a cover (towel, paper, notebook, box) nothing can be hidden.
        let no_cover = class_indices(&["apple", "cup", "banana"]).unwrap();
        assert!(
            with(PileKind::Cluttered, no_cover.clone())
                .validate()
                .is_ok()
        );
        assert!(
            with(PileKind::Stacking, no_cover.clone())
                .validate()
                .is_ok()
        );
        for kind in [PileKind::Invisible, PileKind::Mixed] {
            let e = with(kind, no_cover.clone())
                .validate()
                .unwrap_err()
                .to_string();
            assert!(e.contains("cover") && e.contains("towel"), "{e}");
        }
        let mut mixed = with(PileKind::Mixed, no_cover);
        mixed.mixed_weights = [1.0, 1.0, 0.0];
        assert!(mixed.validate().is_ok(), "no invisible piles drawn");
        // The subset travels through synth.json; a config without it still reads.
        let json = serde_json::to_string(&PileConfig::default()).unwrap();
        assert!(!json.contains("classes"));
        let back: PileConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(back, PileConfig::default());
    }

    #[test]
    fn piles_draw_only_the_listed_classes() {
        let names = ["box", "apple", "cup", "banana", "tape"];
        let allowed = class_indices(&names).unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for kind in [
            PileKind::Mixed,
            PileKind::Invisible,
            PileKind::Stacking,
            PileKind::Single,
        ] {
            let mut cfg = small_config(kind);
            cfg.classes = Some(allowed.clone());
            for i in 0..4 {
                let g = generate_pile(&cfg, 3, i).unwrap();
                for o in &g.state.objects {
                    assert!(names.contains(&o.class_name.as_str()), "{}", o.class_name);
                    assert!(allowed.contains(&o.model.class));
                    seen.insert(o.model.class);
                }
                // Piles do not repeat a class while the list has unused ones (an
                // invisible pile draws its cover and hidden object apart).
                if g.state.kind != PileKind::Invisible {
                    let mut classes: Vec<usize> =
                        g.state.objects.iter().map(|o| o.model.class).collect();
                    classes.sort_unstable();
                    classes.dedup();
                    assert_eq!(classes.len(), g.state.objects.len().min(names.len()));
                }
            }
        }
        assert!(seen.len() >= 4, "{seen:?}");
        // More objects than classes: classes repeat, still from the list.
        let mut cfg = small_config(PileKind::Cluttered);
        cfg.classes = Some(class_indices(&["apple", "cup"]).unwrap());
        cfg.objects = (4, 4);
        let g = generate_pile(&cfg, 3, 0).unwrap();
        assert_eq!(g.state.objects.len(), 4);
        assert!(
            g.state
                .objects
                .iter()
                .all(|o| allowed.contains(&o.model.class))
        );
    }

    #[test]
    fn listing_every_class_in_order_is_the_default() {
        let mut all = small_config(PileKind::Mixed);
        all.classes = Some((0..VMRD_CLASSES.len()).collect());
        let default = small_config(PileKind::Mixed);
        for i in 0..3 {
            let a = generate_pile(&all, 11, i).unwrap();
            let b = generate_pile(&default, 11, i).unwrap();
            assert_eq!(a.state, b.state);
        }
        let mut single = small_config(PileKind::Single);
        let b = generate_pile(&single, 11, 5).unwrap();
        single.classes = Some((0..VMRD_CLASSES.len()).collect());
        assert_eq!(generate_pile(&single, 11, 5).unwrap().state, b.state);
    }
}
