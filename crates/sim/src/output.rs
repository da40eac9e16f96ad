//! Writing many piles as a data set (VMRD or Cornell layout) through `mtgrasp-data`.
//!
//! Piles are generated and written in parallel (rayon, one pile per task); each pile's
//! files depend only on `(seed, pile index)`, so the output is byte-identical for any
//! thread count. Layout, with `ID` = `NNNNN` (VMRD) or `pcdNNNN` (Cornell), numbered from 1:
//!
//! - VMRD: `JPEGImages/ID.jpg`, `Depth/ID.png` (16-bit millimetres, 0 = no reading),
//!   `Annotations/ID.xml`, `Grasps/ID.txt`, `ImageSets/Main/{trainval,test}.txt`;
//! - Cornell: `IDr.png`, `IDd.tiff` (float32 metres, Euclidean distance from the camera
//!   centre as in the GG-CNN preprocessing of Cornell; 0 = no reading), `IDcpos.txt`,
//!   `IDcneg.txt`, `objects.tsv`;
//! - both: `World/ID.json`, the full [`PileState`] (written last: its presence marks a
//!   finished pile, which `resume` skips), and `synth.json` with the run's settings and
//!   summary.
//!
//! Every file is written atomically (`mtgrasp_data::atomic`).

use crate::SimError;
use crate::pile::{GeneratedPile, PileConfig, PileKind, PileState, generate_pile};
use mtgrasp_data::image_io::RgbImage;
use mtgrasp_data::vmrd::{self, ImageSet};
use mtgrasp_data::{
    DatasetFormat, DepthImage, GraspAnn, ObjectAnn, Sample, VMRD_CLASSES, atomic, cornell,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What to write.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthOptions {
    /// Output layout.
    pub format: DatasetFormat,
    /// Number of piles (stored as `scenes`, like [`SynthOptions::pile`], so that the
    /// `synth.json` of earlier data sets still reads).
    #[serde(rename = "scenes")]
    pub piles: u64,
    /// Run seed.
    pub seed: u64,
    /// How piles are made (stored as `scene`).
    #[serde(rename = "scene")]
    pub pile: PileConfig,
    /// Share of piles in the `test` image set (VMRD), decided per pile by a hash.
    pub test_fraction: f32,
    /// Skip piles whose `World/ID.json` already exists.
    pub resume: bool,
}

impl SynthOptions {
    /// Checks the options (and that the format suits the pile kind).
    pub fn validate(&self) -> Result<(), SimError> {
        self.pile.validate()?;
        if self.piles == 0 {
            return Err(SimError::invalid("nothing to do: 0 piles"));
        }
        if self.piles > 9_999_999 {
            return Err(SimError::invalid("at most 9,999,999 piles per run"));
        }
        if !(0.0..=1.0).contains(&self.test_fraction) {
            return Err(SimError::invalid("test fraction must be within 0..1"));
        }
        if self.format == DatasetFormat::Vmrd && self.splits_both_ways() && self.piles < 2 {
            return Err(SimError::invalid(format!(
                "one pile cannot fill both a trainval and a test set (test fraction {}): \
                 make at least 2 piles, or use a test fraction of 0 (all trainval) or 1 (all test)",
                self.test_fraction
            )));
        }
        if self.format == DatasetFormat::Cornell && self.pile.kind != PileKind::Single {
            return Err(SimError::invalid(format!(
                "the Cornell layout holds single-object piles (no object ids on grasps); \
                 use --kind single, or write {} piles as vmrd",
                self.pile.kind
            )));
        }
        Ok(())
    }
}

impl SynthOptions {
    /// Whether the test fraction asks for both a trainval and a test set (0 < f < 1).
    fn splits_both_ways(&self) -> bool {
        self.test_fraction > 0.0 && self.test_fraction < 1.0
    }
}

/// Makes sure a split asked to have both sets has both: the per-pile hash ([`is_test`])
/// may put no pile, or every pile, in `test` when there are few piles. Then the last
/// pile goes to `test`, or the first stays in `trainval`. So the split never leaves a
/// set empty, by construction (with at least 2 piles, which [`SynthOptions::validate`]
/// requires); a split the hash already fills both ways is left as it is. `reports` are
/// in pile order.
fn fill_both_sets(opts: &SynthOptions, reports: &mut [PileReport]) {
    if opts.format != DatasetFormat::Vmrd || !opts.splits_both_ways() || reports.len() < 2 {
        return;
    }
    if !reports.iter().any(|r| r.test) {
        if let Some(r) = reports.last_mut() {
            r.test = true;
        }
    } else if reports.iter().all(|r| r.test) {
        reports[0].test = false;
    }
}

/// The sample id of pile `index` (0-based) in a layout.
pub fn sample_id(format: DatasetFormat, index: u64) -> String {
    match format {
        DatasetFormat::Vmrd => format!("{:05}", index + 1),
        DatasetFormat::Cornell => format!("pcd{:04}", index + 1),
    }
}

/// `World/ID.json`.
pub fn world_path(root: &Path, id: &str) -> PathBuf {
    root.join("World").join(format!("{id}.json"))
}

/// What happened to one pile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PileReport {
    /// Pile index (0-based).
    pub index: u64,
    /// Sample id.
    pub id: String,
    /// The pile's kind.
    pub kind: PileKind,
    /// Whether it was found already written (resume) rather than made now.
    pub skipped: bool,
    /// Whether physics came to rest.
    pub settled: bool,
    /// Whether it meets its kind.
    pub kind_satisfied: bool,
    /// Tries it took.
    pub attempts: u32,
    /// Objects in the world.
    pub objects: u32,
    /// Objects annotated (visible).
    pub annotated: u32,
    /// Annotated objects flagged as mostly hidden.
    pub difficult: u32,
    /// Positive grasps written.
    pub grasps: u32,
    /// Negative grasps written (Cornell).
    pub negatives: u32,
    /// Relations written (between annotated objects).
    pub relations: u32,
    /// Whether the pile is in the test set.
    pub test: bool,
    /// The physical object (single-object piles).
    pub object_key: Option<String>,
    /// Class of the first object (single-object piles: the object shown).
    pub first_class: String,
}

/// Totals of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SynthSummary {
    /// Piles in the data set (stored as `scenes`).
    #[serde(rename = "scenes")]
    pub piles: u64,
    /// Piles made now.
    pub written: u64,
    /// Piles found already written.
    pub skipped: u64,
    /// Piles that needed more than one try.
    pub retried: u64,
    /// Piles that did not settle even on their last try (flagged in their JSON).
    pub unsettled: u64,
    /// Piles that do not meet their kind even on their last try (flagged).
    pub kind_missed: u64,
    /// Objects in all worlds.
    pub objects: u64,
    /// Objects annotated.
    pub annotated: u64,
    /// Objects annotated as difficult.
    pub difficult: u64,
    /// Positive grasps.
    pub grasps: u64,
    /// Negative grasps.
    pub negatives: u64,
    /// Relations.
    pub relations: u64,
    /// Piles per kind.
    pub kinds: BTreeMap<String, u64>,
    /// Piles in the test set.
    pub test: u64,
}

impl SynthSummary {
    fn add(&mut self, r: &PileReport) {
        self.piles += 1;
        if r.skipped {
            self.skipped += 1;
        } else {
            self.written += 1;
        }
        self.retried += (r.attempts > 1) as u64;
        self.unsettled += (!r.settled) as u64;
        self.kind_missed += (!r.kind_satisfied) as u64;
        self.objects += r.objects as u64;
        self.annotated += r.annotated as u64;
        self.difficult += r.difficult as u64;
        self.grasps += r.grasps as u64;
        self.negatives += r.negatives as u64;
        self.relations += r.relations as u64;
        self.test += r.test as u64;
        *self.kinds.entry(r.kind.name().to_string()).or_default() += 1;
    }
}

/// Whether pile `index` belongs to the test set (a hash, so that resuming or extending a
/// run keeps every pile's set).
pub fn is_test(seed: u64, index: u64, fraction: f32) -> bool {
    let h = crate::rng::hash_words(&[seed, index, 0x7E57]);
    ((h >> 40) as f32 / (1u64 << 24) as f32) < fraction
}

/// The labelled sample of a pile in a layout (paths as written under `root`).
pub fn to_sample(
    g: &GeneratedPile,
    format: DatasetFormat,
    root: &Path,
    id: &str,
    jaw_size: f32,
) -> Result<Sample, SimError> {
    let s = &g.state;
    let cam = s.camera()?;
    let corners = |gr: &crate::grasp::Grasp3d| {
        gr.image_corners(&cam, jaw_size)
            .ok_or_else(|| SimError::invalid("grasp behind the camera"))
    };
    let mut grasps = Vec::new();
    let mut objects = Vec::new();
    match format {
        DatasetFormat::Vmrd => {
            let annotated = |o: usize| s.objects[o].visibility.annotated;
            for (o, obj) in s.objects.iter().enumerate() {
                let (true, Some(bbox)) = (obj.visibility.annotated, obj.visibility.bbox) else {
                    continue;
                };
                let (parents, children) =
                    crate::labels::parents_and_children(&s.relations, o, annotated, |k| {
                        s.objects[k].index
                    });
                objects.push(ObjectAnn {
                    index: obj.index,
                    class: obj.model.class,
                    bbox,
                    difficult: obj.visibility.difficult,
                    parents,
                    children,
                });
            }
            for gr in s.positive_grasps() {
                if annotated(gr.object) {
                    grasps.push(GraspAnn {
                        corners: corners(gr)?,
                        object: Some(s.objects[gr.object].index),
                        positive: true,
                    });
                }
            }
        }
        DatasetFormat::Cornell => {
            for gr in &s.grasps {
                grasps.push(GraspAnn {
                    corners: corners(gr)?,
                    object: None,
                    positive: gr.verdict == crate::grasp::Verdict::Ok,
                });
            }
        }
    }
    let (image_path, depth_path) = match format {
        DatasetFormat::Vmrd => (
            root.join(vmrd::IMAGES_DIR).join(format!("{id}.jpg")),
            vmrd::depth_path(root, id),
        ),
        DatasetFormat::Cornell => (
            root.join(format!("{id}r.png")),
            root.join(format!("{id}d.tiff")),
        ),
    };
    Ok(Sample {
        id: id.to_string(),
        image_path,
        depth_path: Some(depth_path),
        size: Some((g.frame.width, g.frame.height)),
        objects,
        grasps,
        object_key: s.object_key.clone(),
    })
}

/// The sensor depth as the layout stores it: z-depth (VMRD) or Euclidean distance from
/// the camera centre (Cornell), metres, 0 where there is no reading.
fn layout_depth(g: &GeneratedPile, format: DatasetFormat) -> Result<DepthImage, SimError> {
    let f = &g.frame;
    let mut data = f.sensor_depth.clone();
    if format == DatasetFormat::Cornell {
        let cam = g.state.camera()?;
        let k = cam.intrinsics;
        let w = f.width as usize;
        for (i, v) in data.iter_mut().enumerate() {
            if *v > 0.0 {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                let (u, t) = ((x - k.cx()) / k.fx(), (y - k.cy()) / k.fy());
                *v *= (1.0 + u * u + t * t).sqrt();
            }
        }
    }
    DepthImage::from_vec(f.width, f.height, data)
        .ok_or_else(|| SimError::invalid("depth image has the wrong size"))
}

/// Writes one generated pile's files (world JSON last) and reports it.
pub fn write_pile(
    g: &GeneratedPile,
    opts: &SynthOptions,
    root: &Path,
) -> Result<PileReport, SimError> {
    let s = &g.state;
    let id = sample_id(opts.format, s.pile_index);
    let sample = to_sample(g, opts.format, root, &id, opts.pile.grasps.gripper.jaw_size)?;
    let rgb = RgbImage::from_raw(g.frame.width, g.frame.height, g.frame.rgb.clone())
        .ok_or_else(|| SimError::invalid("colour image has the wrong size"))?;
    let depth = layout_depth(g, opts.format)?;
    match opts.format {
        DatasetFormat::Vmrd => {
            let classes: Vec<String> = VMRD_CLASSES.iter().map(|c| c.to_string()).collect();
            vmrd::write_images(root, &id, &rgb, Some(&depth))?;
            vmrd::write_sample(root, &sample, &classes)?;
        }
        DatasetFormat::Cornell => cornell::write_sample(root, &sample, Some(&rgb), Some(&depth))?,
    }
    let json = serde_json::to_vec(s).map_err(|e| SimError::invalid(format!("pile JSON: {e}")))?;
    atomic::write_atomic_bytes(&world_path(root, &id), &json)?;
    Ok(report_of(s, &sample, &id, opts, false))
}

fn report_of(
    s: &PileState,
    sample: &Sample,
    id: &str,
    opts: &SynthOptions,
    skipped: bool,
) -> PileReport {
    let relations = sample.objects.iter().map(|o| o.children.len() as u32).sum();
    PileReport {
        index: s.pile_index,
        id: id.to_string(),
        kind: s.kind,
        skipped,
        settled: s.settled,
        kind_satisfied: s.kind_satisfied,
        attempts: s.attempt + 1,
        objects: s.objects.len() as u32,
        annotated: s.objects.iter().filter(|o| o.visibility.annotated).count() as u32,
        difficult: s.objects.iter().filter(|o| o.visibility.difficult).count() as u32,
        grasps: sample.positive_grasps().count() as u32,
        negatives: sample.grasps.iter().filter(|g| !g.positive).count() as u32,
        relations,
        test: is_test(opts.seed, s.pile_index, opts.test_fraction),
        object_key: s.object_key.clone(),
        first_class: s
            .objects
            .first()
            .map(|o| o.class_name.clone())
            .unwrap_or_default(),
    }
}

/// Reads back a finished pile for `resume`: its world state and the sample it wrote.
fn read_finished(
    opts: &SynthOptions,
    root: &Path,
    index: u64,
) -> Result<Option<PileReport>, SimError> {
    let id = sample_id(opts.format, index);
    let path = world_path(root, &id);
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read(&path).map_err(|e| SimError::StoredFile {
        path: path.clone(),
        message: e.to_string(),
    })?;
    let state: PileState = serde_json::from_slice(&text).map_err(|e| SimError::StoredFile {
        path: path.clone(),
        message: format!("not the world file of a pile: {e}"),
    })?;
    if state.seed != opts.seed || state.pile_index != index {
        return Err(SimError::StoredFile {
            path,
            message: format!(
                "written by another run (seed {}, pile {}); resume needs the same seed",
                state.seed, state.pile_index
            ),
        });
    }
    // Rebuild the labels exactly as written, without rendering: the sample only needs the
    // state (boxes, relations and grasps are stored in it).
    let frame_size = (
        state.camera.intrinsics.width,
        state.camera.intrinsics.height,
    );
    let g = GeneratedPile {
        frame: crate::render::Frame {
            width: frame_size.0,
            height: frame_size.1,
            rgb: Vec::new(),
            depth: Vec::new(),
            sensor_depth: Vec::new(),
            instance: Vec::new(),
            normals: Vec::new(),
            visible_pixels: Vec::new(),
            footprint_pixels: Vec::new(),
        },
        state,
    };
    let sample = to_sample(
        &g,
        opts.format,
        root,
        &id,
        opts.pile.grasps.gripper.jaw_size,
    )?;
    Ok(Some(report_of(&g.state, &sample, &id, opts, true)))
}

/// For `resume`: refuses a folder whose `synth.json` (written when a run completes) records
/// another layout or other pile settings than `opts`, since the piles already there would
/// be kept as they are (a folder without `synth.json`, an interrupted first run, is only
/// checked pile by pile for its seed). More piles than before extend the data set; fewer
/// piles or another test fraction are refused, since they would orphan piles or move
/// piles between the image sets.
fn check_resume_settings(opts: &SynthOptions, root: &Path) -> Result<(), SimError> {
    #[derive(Deserialize)]
    struct Stored {
        options: StoredOptions,
    }
    #[derive(Deserialize)]
    struct StoredOptions {
        format: DatasetFormat,
        #[serde(rename = "scenes")]
        piles: u64,
        test_fraction: f32,
        #[serde(rename = "scene")]
        pile: PileConfig,
    }
    let path = root.join("synth.json");
    if !path.is_file() {
        return Ok(());
    }
    let bad = |message: String| SimError::StoredFile {
        path: path.clone(),
        message,
    };
    let text = std::fs::read(&path).map_err(|e| bad(e.to_string()))?;
    let stored: Stored = serde_json::from_slice(&text).map_err(|e| {
        bad(format!(
            "cannot read the settings of the run to resume ({e}); resume needs a folder \
             made by this version with the same settings"
        ))
    })?;
    let (was, now) = (&stored.options.pile, &opts.pile);
    let mut differ = Vec::new();
    if stored.options.format != opts.format {
        differ.push(format!(
            "layout {:?} (now {:?})",
            stored.options.format, opts.format
        ));
    }
    if was.kind != now.kind {
        differ.push(format!("kind {} (now {})", was.kind, now.kind));
    }
    if opts.piles < stored.options.piles {
        differ.push(format!(
            "{} scenes (now {}: the others would be orphaned)",
            stored.options.piles, opts.piles
        ));
    }
    if stored.options.test_fraction != opts.test_fraction {
        differ.push(format!(
            "test fraction {} (now {}: the image sets would change)",
            stored.options.test_fraction, opts.test_fraction
        ));
    }
    if was.objects != now.objects {
        differ.push(format!(
            "objects {}-{} (now {}-{})",
            was.objects.0, was.objects.1, now.objects.0, now.objects.1
        ));
    }
    let size = |c: &PileConfig| (c.camera.intrinsics.width, c.camera.intrinsics.height);
    if size(was) != size(now) {
        differ.push(format!(
            "image size {}x{} (now {}x{})",
            size(was).0,
            size(was).1,
            size(now).0,
            size(now).1
        ));
    }
    if was.classes != now.classes {
        let names = |c: &PileConfig| match &c.classes {
            None => "all".to_string(),
            Some(l) => l
                .iter()
                .map(|&i| VMRD_CLASSES.get(i).copied().unwrap_or("?"))
                .collect::<Vec<_>>()
                .join(","),
        };
        differ.push(format!("classes {} (now {})", names(was), names(now)));
    }
    if differ.is_empty() && was != now {
        differ.push("other pile settings".into());
    }
    if differ.is_empty() {
        return Ok(());
    }
    Err(bad(format!(
        "the piles in this folder were made with {}; resume needs the same settings (or \
         write to another folder)",
        differ.join(", ")
    )))
}

/// Most worker threads a run may ask for.
pub const MAX_THREADS: usize = 256;

/// Generates and writes a whole data set under `root`, calling `progress` after each
/// pile (from worker threads). `threads`: size of the worker pool (`None`: one per CPU).
pub fn synthesize(
    opts: &SynthOptions,
    root: &Path,
    threads: Option<usize>,
    progress: &(dyn Fn(&PileReport) + Sync),
) -> Result<SynthSummary, SimError> {
    opts.validate()?;
    mtgrasp_data::atomic::check_output_folder(root, "the output folder (--out)")?;
    if opts.resume {
        check_resume_settings(opts, root)?;
    }
    std::fs::create_dir_all(root)
        .map_err(|e| SimError::Data(mtgrasp_data::DataError::io(root, e)))?;
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        if t == 0 || t > MAX_THREADS {
            return Err(SimError::invalid(format!(
                "threads must be 1 to {MAX_THREADS}, got {t}"
            )));
        }
        builder = builder.num_threads(t);
    }
    let pool = builder
        .build()
        .map_err(|e| SimError::invalid(format!("cannot start worker threads: {e}")))?;
    let mut reports: Vec<PileReport> = pool.install(|| {
        (0..opts.piles)
            .into_par_iter()
            .map(|index| {
                let r = match opts
                    .resume
                    .then(|| read_finished(opts, root, index))
                    .transpose()?
                {
                    Some(Some(r)) => r,
                    _ => {
                        let g = generate_pile(&opts.pile, opts.seed, index)?;
                        write_pile(&g, opts, root)?
                    }
                };
                progress(&r);
                Ok(r)
            })
            .collect::<Result<Vec<_>, SimError>>()
    })?;
    fill_both_sets(opts, &mut reports);
    let mut summary = SynthSummary::default();
    for r in &reports {
        summary.add(r);
    }
    match opts.format {
        DatasetFormat::Vmrd => {
            let (test, train): (Vec<_>, Vec<_>) = reports.iter().partition(|r| r.test);
            vmrd::write_image_set(
                root,
                &ImageSet::new("trainval", train.iter().map(|r| r.id.clone())),
            )?;
            vmrd::write_image_set(
                root,
                &ImageSet::new("test", test.iter().map(|r| r.id.clone())),
            )?;
        }
        DatasetFormat::Cornell => {
            let rows: Vec<(String, String, String)> = reports
                .iter()
                .map(|r| {
                    (
                        r.id.clone(),
                        r.object_key.clone().unwrap_or_else(|| r.id.clone()),
                        r.first_class.clone(),
                    )
                })
                .collect();
            cornell::write_objects_tsv(root, &rows)?;
        }
    }
    #[derive(Serialize)]
    struct RunFile<'a> {
        generator: &'static str,
        options: &'a SynthOptions,
        summary: &'a SynthSummary,
    }
    let run = RunFile {
        generator: concat!("mtgrasp-sim ", env!("CARGO_PKG_VERSION")),
        options: opts,
        summary: &summary,
    };
    let json = serde_json::to_vec_pretty(&run).map_err(|e| SimError::invalid(e.to_string()))?;
    atomic::write_atomic_bytes(&root.join("synth.json"), &json)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraModel;
    use mtgrasp_data::Dataset;

    fn options(format: DatasetFormat, kind: PileKind, piles: u64) -> SynthOptions {
        let mut pile = PileConfig {
            kind,
            ..PileConfig::default()
        };
        pile.camera.intrinsics = CameraModel::realsense_d435(160, 120);
        pile.labels.min_visible_pixels = 8;
        if format == DatasetFormat::Cornell {
            pile.grasps.negatives_per_object = 3;
        }
        SynthOptions {
            format,
            piles,
            seed: 5,
            pile,
            test_fraction: 0.3,
            resume: false,
        }
    }

    #[test]
    fn vmrd_round_trip_through_the_reader() {
        let dir = tempfile::tempdir().unwrap();
        let opts = options(DatasetFormat::Vmrd, PileKind::Mixed, 6);
        let summary = synthesize(&opts, dir.path(), Some(2), &|_| {}).unwrap();
        assert_eq!(summary.piles, 6);
        let ds = Dataset::load(dir.path()).unwrap();
        assert_eq!(ds.samples.len(), 6);
        let test = vmrd::read_image_set(dir.path(), "test").unwrap();
        let train = vmrd::read_image_set(dir.path(), "trainval").unwrap();
        assert_eq!(test.len() + train.len(), 6);
        assert_eq!(test.len() as u64, summary.test);
        let mut grasps = 0;
        for (i, read) in ds.samples.iter().enumerate() {
            let g = generate_pile(&opts.pile, opts.seed, i as u64).unwrap();
            let id = sample_id(opts.format, i as u64);
            let made = to_sample(
                &g,
                opts.format,
                dir.path(),
                &id,
                opts.pile.grasps.gripper.jaw_size,
            )
            .unwrap();
            assert_eq!(read.id, made.id);
            assert_eq!(read.size, Some((160, 120)));
            assert_eq!(read.objects, made.objects, "{id}");
            assert_eq!(read.grasps.len(), made.grasps.len());
            for (a, b) in read.grasps.iter().zip(&made.grasps) {
                assert_eq!(a.object, b.object);
                for (p, q) in a.corners.iter().zip(&b.corners) {
                    assert!(p.dist(q) < 1e-9);
                }
            }
            grasps += read.grasps.len();
            // Boxes inside the image; relations point at annotated objects.
            for o in &read.objects {
                assert!(o.bbox.xmin >= 0.0 && o.bbox.ymin >= 0.0);
                assert!(o.bbox.xmax <= 159.0 && o.bbox.ymax <= 119.0);
                for p in o.parents.iter().chain(&o.children) {
                    assert!(read.object(*p).is_some());
                }
            }
            let depth =
                mtgrasp_data::image_io::load_depth(read.depth_path.as_ref().unwrap()).unwrap();
            assert_eq!((depth.width, depth.height), (160, 120));
            let rgb = mtgrasp_data::image_io::load_rgb(&read.image_path).unwrap();
            assert_eq!(rgb.dimensions(), (160, 120));
        }
        assert_eq!(grasps as u64, summary.grasps);
        assert!(summary.grasps > 0 && summary.relations > 0);
    }

    #[test]
    fn cornell_round_trip_through_the_reader() {
        let dir = tempfile::tempdir().unwrap();
        let opts = options(DatasetFormat::Cornell, PileKind::Single, 5);
        let summary = synthesize(&opts, dir.path(), Some(1), &|_| {}).unwrap();
        let ds = Dataset::load(dir.path()).unwrap();
        assert_eq!(ds.samples.len(), 5);
        let pos: usize = ds.samples.iter().map(|s| s.positive_grasps().count()).sum();
        let neg: usize = ds.samples.iter().map(|s| s.grasps.len()).sum::<usize>() - pos;
        assert_eq!(pos as u64, summary.grasps);
        assert_eq!(neg as u64, summary.negatives);
        // Images 1-4 show one physical object, image 5 the next.
        let keys: Vec<_> = ds
            .samples
            .iter()
            .map(|s| s.object_key.clone().unwrap())
            .collect();
        assert!(keys[..4].iter().all(|k| *k == keys[0]));
        assert_ne!(keys[4], keys[0]);
        let depth =
            mtgrasp_data::image_io::load_depth(ds.samples[0].depth_path.as_ref().unwrap()).unwrap();
        let (lo, hi) = depth.reading_range().unwrap();
        assert!(
            lo > 0.2 && hi < 0.6,
            "Euclidean distances in metres: {lo}..{hi}"
        );
    }

    #[test]
    fn cornell_needs_single_piles_and_resume_checks_the_seed() {
        let opts = options(DatasetFormat::Cornell, PileKind::Stacking, 2);
        assert!(opts.validate().is_err());
        let dir = tempfile::tempdir().unwrap();
        let opts = options(DatasetFormat::Vmrd, PileKind::Cluttered, 2);
        synthesize(&opts, dir.path(), Some(1), &|_| {}).unwrap();
        let other = SynthOptions {
            seed: 6,
            resume: true,
            ..opts
        };
        let err = synthesize(&other, dir.path(), Some(1), &|_| {}).unwrap_err();
        assert!(err.to_string().contains("same seed"), "{err}");
    }

    #[test]
    fn resume_refuses_other_pile_settings() {
        let dir = tempfile::tempdir().unwrap();
        let opts = options(DatasetFormat::Vmrd, PileKind::Cluttered, 2);
        synthesize(&opts, dir.path(), Some(1), &|_| {}).unwrap();
        // Same settings, more piles: extends the set.
        let more = SynthOptions {
            piles: 3,
            resume: true,
            ..opts.clone()
        };
        let summary = synthesize(&more, dir.path(), Some(1), &|_| {}).unwrap();
        assert_eq!((summary.written, summary.skipped), (1, 2));
        let mut other = more.clone();
        other.pile.classes = Some(crate::class_indices(&["apple", "cup"]).unwrap());
        let err = synthesize(&other, dir.path(), Some(1), &|_| {})
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("synth.json") && err.contains("classes all (now apple,cup)"),
            "{err}"
        );
        let mut other = more.clone();
        other.pile.camera.intrinsics = CameraModel::realsense_d435(320, 240);
        other.pile.objects = (2, 3);
        let err = synthesize(&other, dir.path(), Some(1), &|_| {})
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("image size 160x120 (now 320x240)") && err.contains("objects 2-5"),
            "{err}"
        );
        let mut other = more.clone();
        other.pile.sensor.rgb_noise *= 2.0;
        let err = synthesize(&other, dir.path(), Some(1), &|_| {})
            .unwrap_err()
            .to_string();
        assert!(err.contains("other pile settings"), "{err}");
        // Fewer piles, or another split, would orphan piles or re-split the set.
        let fewer = SynthOptions {
            piles: 2,
            ..more.clone()
        };
        let err = synthesize(&fewer, dir.path(), Some(1), &|_| {})
            .unwrap_err()
            .to_string();
        assert!(err.contains("3 scenes (now 2"), "{err}");
        let resplit = SynthOptions {
            test_fraction: 0.5,
            ..more.clone()
        };
        let err = synthesize(&resplit, dir.path(), Some(1), &|_| {})
            .unwrap_err()
            .to_string();
        assert!(err.contains("test fraction"), "{err}");
        let err = synthesize(&more, dir.path(), Some(100_000), &|_| {})
            .unwrap_err()
            .to_string();
        assert!(err.contains("threads must be 1 to 256"), "{err}");
    }

    #[test]
    fn a_split_asked_for_both_sets_never_leaves_one_empty() {
        for (fraction, want_test) in [(0.001, 1), (0.999, 1)] {
            let dir = tempfile::tempdir().unwrap();
            let opts = SynthOptions {
                test_fraction: fraction,
                ..options(DatasetFormat::Vmrd, PileKind::Cluttered, 2)
            };
            let summary = synthesize(&opts, dir.path(), Some(1), &|_| {}).unwrap();
            assert_eq!(summary.test, want_test, "fraction {fraction}");
            for set in ["trainval", "test"] {
                let ids = mtgrasp_data::vmrd::read_image_set(dir.path(), set).unwrap();
                assert_eq!(ids.len(), 1, "{set} at fraction {fraction}: {ids:?}");
            }
        }
        let one = options(DatasetFormat::Vmrd, PileKind::Cluttered, 1);
        let err = one.validate().unwrap_err().to_string();
        assert!(err.contains("one pile cannot fill both"), "{err}");
        let all_test = SynthOptions {
            test_fraction: 1.0,
            ..one.clone()
        };
        assert!(all_test.validate().is_ok());
    }

    #[test]
    fn test_split_is_a_stable_hash() {
        let n = (0..10_000).filter(|&i| is_test(1, i, 0.1)).count();
        assert!((800..1200).contains(&n), "{n}");
        assert_eq!(is_test(1, 17, 0.1), is_test(1, 17, 0.1));
        assert!(!is_test(1, 17, 0.0));
        assert!(is_test(1, 17, 1.0));
    }
}
