//! Exact labels from the settled world and the rendered frame: visible boxes, visibility,
//! and the "lies on" relations of the contact graph.

use crate::SimError;
use crate::placed::PlacedPile;
use crate::render::{Frame, TABLE};
use mtgrasp_geometry::BBox;
use rapier3d::parry::query;
use serde::{Deserialize, Serialize};

/// Label settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LabelConfig {
    /// An object seen on fewer pixels than this is not annotated (it is not in the image).
    pub min_visible_pixels: u32,
    /// An object with less than this fraction of its footprint visible is flagged
    /// (VOC `difficult`).
    pub min_visible_fraction: f32,
    /// Two parts closer than this touch, metres.
    pub touch_distance: f32,
    /// A contact supports "B lies on A" when its normal is within this angle of vertical,
    /// degrees.
    pub max_support_angle_deg: f32,
}

impl Default for LabelConfig {
    fn default() -> Self {
        Self {
            min_visible_pixels: 30,
            min_visible_fraction: 0.15,
            touch_distance: 0.003,
            max_support_angle_deg: 45.0,
        }
    }
}

impl LabelConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(0.0..=1.0).contains(&self.min_visible_fraction) {
            return Err(SimError::invalid(
                "min visible fraction must be within 0..1",
            ));
        }
        if !(self.touch_distance.is_finite()
            && self.touch_distance >= 0.0
            && self.touch_distance < 0.05)
        {
            return Err(SimError::invalid("touch distance must be within 0..0.05 m"));
        }
        if !(0.0..90.0).contains(&self.max_support_angle_deg) {
            return Err(SimError::invalid(
                "support angle must be within 0..90 degrees",
            ));
        }
        Ok(())
    }
}

/// What the camera sees of one object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Visibility {
    /// Pixels where the object is the nearest surface.
    pub visible_pixels: u32,
    /// Pixels it would cover with nothing in front of it.
    pub footprint_pixels: u32,
    /// `visible_pixels / footprint_pixels` (0 when it projects to nothing).
    pub visible_fraction: f32,
    /// Box of the visible pixels: inclusive 0-based pixel indices (VOC meaning).
    pub bbox: Option<BBox>,
    /// Whether the object is annotated (seen on enough pixels).
    pub annotated: bool,
    /// Whether it is flagged as mostly hidden.
    pub difficult: bool,
}

/// Visibility and visible-part boxes of every object, from the instance mask.
pub fn visibility(frame: &Frame, cfg: &LabelConfig) -> Vec<Visibility> {
    let n = frame.visible_pixels.len();
    let mut boxes = vec![(u32::MAX, u32::MAX, 0u32, 0u32); n];
    let w = frame.width as usize;
    for (i, &id) in frame.instance.iter().enumerate() {
        if id == TABLE {
            continue;
        }
        let o = id as usize - 1;
        let (x, y) = ((i % w) as u32, (i / w) as u32);
        let b = &mut boxes[o];
        b.0 = b.0.min(x);
        b.1 = b.1.min(y);
        b.2 = b.2.max(x);
        b.3 = b.3.max(y);
    }
    (0..n)
        .map(|o| {
            let vis = frame.visible_pixels[o];
            let frac = frame.visible_fraction(o);
            let b = boxes[o];
            let bbox = (vis > 0).then(|| BBox::new(b.0 as f64, b.1 as f64, b.2 as f64, b.3 as f64));
            let annotated = vis >= cfg.min_visible_pixels.max(1) && b.2 > b.0 && b.3 > b.1;
            Visibility {
                visible_pixels: vis,
                footprint_pixels: frame.footprint_pixels[o],
                visible_fraction: frac,
                bbox,
                annotated,
                difficult: annotated && frac < cfg.min_visible_fraction,
            }
        })
        .collect()
}

/// A ground-truth relation label: "`child` lies on `parent`" (VMRD: `parent` is a father
/// of `child`), read off the settled contact graph by [`relations`].
///
/// Named apart from `mtgrasp_scene::Relation`, the pile graph's relation, which is a
/// predicted edge with a score; this one is exact and has none.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct LiesOn {
    /// The object underneath (pile object index).
    pub parent: usize,
    /// The object on top (pile object index).
    pub child: usize,
}

/// Object `o`'s VMRD parents (what it lies on) and children (what lies on it) under
/// `rels`: the objects `keep` accepts, numbered by `id`, each list sorted. The one
/// conversion of the contact graph to annotation ids (synth's samples, the closed loop's
/// exported frames).
pub fn parents_and_children(
    rels: &[LiesOn],
    o: usize,
    keep: impl Fn(usize) -> bool,
    id: impl Fn(usize) -> u32,
) -> (Vec<u32>, Vec<u32>) {
    let ids = |pick: &dyn Fn(&LiesOn) -> Option<usize>| {
        let mut v: Vec<u32> = rels
            .iter()
            .filter_map(pick)
            .filter(|&k| keep(k))
            .map(&id)
            .collect();
        v.sort_unstable();
        v
    };
    (
        ids(&|r| (r.child == o).then_some(r.parent)),
        ids(&|r| (r.parent == o).then_some(r.child)),
    )
}

/// The relations of the settled contact graph: `B` lies on `A` when a part of `B` touches a
/// part of `A` (closer than `touch_distance`), the contact normal from `A` to `B` is within
/// `max_support_angle_deg` of straight up, and `B`'s centre of mass is higher than `A`'s.
///
/// Every edge goes from a lower to a strictly higher centre of mass, so the graph is
/// acyclic. Sorted by `(parent, child)`, no duplicates.
pub fn relations(pile: &PlacedPile, cfg: &LabelConfig) -> Vec<LiesOn> {
    let n = pile.models.len();
    let cos_max = cfg.max_support_angle_deg.to_radians().cos();
    let centres: Vec<_> = (0..n).map(|o| pile.object_centre(o)).collect();
    let mut out = Vec::new();
    for a in 0..n {
        for b in (a + 1)..n {
            let (aa, ab) = (pile.object_aabb(a), pile.object_aabb(b));
            let m = cfg.touch_distance;
            if aa.0.x > ab.1.x + m
                || ab.0.x > aa.1.x + m
                || aa.0.y > ab.1.y + m
                || ab.0.y > aa.1.y + m
                || aa.0.z > ab.1.z + m
                || ab.0.z > aa.1.z + m
            {
                continue;
            }
            // Which of the two is higher decides the direction we test.
            let (lower, upper) = if centres[a].z < centres[b].z {
                (a, b)
            } else {
                (b, a)
            };
            if centres[lower].z == centres[upper].z {
                continue;
            }
            let mut supports = false;
            'parts: for pl in pile.object_parts(lower) {
                for pu in pile.object_parts(upper) {
                    if pl.aabb.0.cmpgt(pu.aabb.1 + m).any() || pu.aabb.0.cmpgt(pl.aabb.1 + m).any()
                    {
                        continue;
                    }
                    if let Ok(Some(c)) =
                        query::contact(&pl.pose, &*pl.shape, &pu.pose, &*pu.shape, m)
                        && c.dist <= m
                        && c.normal1.z >= cos_max
                    {
                        supports = true;
                        break 'parts;
                    }
                }
            }
            if supports {
                out.push(LiesOn {
                    parent: lower,
                    child: upper,
                });
            }
        }
    }
    out.sort();
    out
}

/// Whether a relation list is acyclic (a topological order exists).
pub fn is_acyclic(n: usize, rels: &[LiesOn]) -> bool {
    let mut indeg = vec![0usize; n];
    for r in rels {
        if r.parent >= n || r.child >= n {
            return false;
        }
        indeg[r.child] += 1;
    }
    let mut stack: Vec<usize> = (0..n).filter(|&i| indeg[i] == 0).collect();
    let mut seen = 0;
    while let Some(v) = stack.pop() {
        seen += 1;
        for r in rels.iter().filter(|r| r.parent == v) {
            indeg[r.child] -= 1;
            if indeg[r.child] == 0 {
                stack.push(r.child);
            }
        }
    }
    seen == n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::block;
    use rapier3d::math::{Pose3, Vec3};

    #[test]
    fn stacked_blocks_give_a_chain_and_side_by_side_blocks_nothing() {
        let models = vec![
            block(0.05, 0.05, 0.02),
            block(0.03, 0.03, 0.01),
            block(0.02, 0.02, 0.02),
        ];
        let poses = vec![
            Pose3::from_translation(Vec3::new(0.0, 0.0, 0.02)),
            Pose3::from_translation(Vec3::new(0.0, 0.0, 0.0505)),
            // touching block 0's side, not on top of it
            Pose3::from_translation(Vec3::new(0.0705, 0.0, 0.025)),
        ];
        let pile = PlacedPile::new(&models, &poses).unwrap();
        let rels = relations(&pile, &LabelConfig::default());
        assert_eq!(
            rels,
            vec![LiesOn {
                parent: 0,
                child: 1
            }]
        );
        assert!(is_acyclic(3, &rels));
        assert!(!is_acyclic(
            2,
            &[
                LiesOn {
                    parent: 0,
                    child: 1
                },
                LiesOn {
                    parent: 1,
                    child: 0
                }
            ]
        ));
    }
}
