//! `mtgrasp plan` and `mtgrasp draw`: the pick sequence for a target, and annotated
//! pictures of a predictions file. The logic is in `mtgrasp_scene`.

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use mtgrasp_data::image_io::load_rgb;
use mtgrasp_geometry::BBox;
use mtgrasp_infer::files::{find_image, picture_file_name, save_png};
use mtgrasp_scene::draw::{DrawStyle, draw_scene};
use mtgrasp_scene::{ConfidentView, PickPlan, PredictionRecord, Scene, Target, read_predictions};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `mtgrasp plan`.
#[derive(Args)]
pub struct PlanArgs {
    /// Predictions file (JSON Lines, one record per image).
    #[arg(long, value_name = "FILE")]
    pub pred: PathBuf,
    /// Image id of the record to plan for; may be left out when the file has one record.
    #[arg(long, value_name = "ID")]
    pub image: Option<String>,
    /// The object to reach: a class name ("cup") or an index into the record's objects.
    #[arg(long, value_name = "CLASS_OR_INDEX")]
    pub target: Target,
    /// Where the target was last seen, `xmin,ymin,xmax,ymax` in pixels: used to choose
    /// what to remove first when the target is not visible.
    #[arg(long, value_name = "XMIN,YMIN,XMAX,YMAX", value_parser = parse_bbox)]
    pub last_seen: Option<BBox>,
    /// Plan with the objects and grasps scoring above this only (a predictions file keeps
    /// everything above 0.01 for evaluation); 0 uses every object of the record. Object
    /// indices in the plan are the record's either way.
    #[arg(value_parser = crate::cmd::number_f32, long, default_value_t = crate::cmd::DEFAULT_MIN_SCORE)]
    pub min_score: f32,
    /// Print the plan as one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `mtgrasp draw`.
#[derive(Args)]
pub struct DrawArgs {
    /// Predictions file (JSON Lines, one record per image).
    #[arg(long, value_name = "FILE")]
    pub pred: PathBuf,
    /// Folder of the images: a data set root (Cornell folder, VMRD root with JPEGImages/)
    /// or the image folder itself; `<id>.png`, `<id>.jpg` and `<id>r.png` are found.
    #[arg(long, value_name = "DIR")]
    pub images: PathBuf,
    /// Output folder; one `<id>.png` per record. Pictures an earlier `draw` wrote there
    /// are replaced; any other file is refused without --force, and an input always.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Replace files in --out that `draw` did not write (never an input).
    #[arg(long)]
    pub force: bool,
    /// Also number the pick order for this target (class name or object index).
    #[arg(long, value_name = "CLASS_OR_INDEX")]
    pub target: Option<Target>,
    /// Draw (and plan with) the objects and grasps scoring above this only; 0 draws every
    /// detection of the file.
    #[arg(value_parser = crate::cmd::number_f32, long, default_value_t = crate::cmd::DEFAULT_MIN_SCORE)]
    pub min_score: f32,
}

fn parse_bbox(s: &str) -> Result<BBox, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("expected four numbers xmin,ymin,xmax,ymax: {e}"))?;
    let [a, b, c, d] = v[..] else {
        return Err(format!(
            "expected four numbers xmin,ymin,xmax,ymax, got {}",
            v.len()
        ));
    };
    let bbox = BBox::new(a, b, c, d);
    bbox.validate().map_err(|e| e.to_string())?;
    Ok(bbox)
}

/// A few ids of `records` for error messages.
fn some_ids(records: &[PredictionRecord]) -> String {
    let mut ids: Vec<&str> = records.iter().take(5).map(|r| r.image.as_str()).collect();
    if records.len() > 5 {
        ids.push("...");
    }
    ids.join(", ")
}

/// The record to plan for.
fn pick_record<'a>(
    records: &'a [PredictionRecord],
    image: Option<&str>,
    path: &Path,
) -> anyhow::Result<&'a PredictionRecord> {
    match (image, records) {
        (_, []) => bail!("{}: no records (empty predictions file)", path.display()),
        (Some(id), _) => records.iter().find(|r| r.image == id).with_context(|| {
            format!(
                "{}: no record for image \"{id}\" ({} records: {})",
                path.display(),
                records.len(),
                some_ids(records)
            )
        }),
        (None, [only]) => Ok(only),
        (None, _) => bail!(
            "{} has {} records: pass --image ID (e.g. {})",
            path.display(),
            records.len(),
            some_ids(records)
        ),
    }
}

fn corners_text(c: &[[f64; 2]; 4]) -> String {
    c.iter()
        .map(|[x, y]| format!("({x:.1}, {y:.1})"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn print_plan(plan: &PickPlan) {
    match plan.target_object {
        Some(t) => println!(
            "image {}: target {} is object {t} ({})",
            plan.image,
            plan.target,
            plan.steps.last().map_or("?", |s| s.class.as_str())
        ),
        None if plan.steps.is_empty() => println!(
            "image {}: target {} not visible, and nothing is detected to remove",
            plan.image, plan.target
        ),
        None => println!(
            "image {}: target {} not visible; remove object {} ({}) first, then detect again",
            plan.image, plan.target, plan.steps[0].object, plan.steps[0].class
        ),
    }
    if !plan.order.is_empty() {
        let order: Vec<String> = plan.order.iter().map(|i| i.to_string()).collect();
        println!("pick order: {}", order.join(" -> "));
    }
    for (n, s) in plan.steps.iter().enumerate() {
        let grasp = match (&s.grasp, s.grasp_score) {
            (Some(c), Some(gs)) => format!("grasp {} (score {gs:.2})", corners_text(c)),
            (Some(c), None) => format!("grasp {}", corners_text(c)),
            _ => "no grasp detected".to_string(),
        };
        println!(
            "  {}. object {} {} (score {:.2}): {}; {grasp}",
            n + 1,
            s.object,
            s.class,
            s.score,
            s.reason.describe()
        );
    }
    for d in &plan.dropped_relations {
        println!(
            "note: dropped relation \"{} on {}\" (score {:.2}) to break the cycle {}",
            d.relation.child,
            d.relation.parent,
            d.relation.score,
            d.cycle_text()
        );
    }
}

/// Checks a `--target` class before any work: it must be a VMRD class or the class of an
/// object in the predictions file (a network trained on other classes writes them there).
fn check_target(target: &Target, records: &[PredictionRecord]) -> anyhow::Result<()> {
    let mut known: Vec<String> = mtgrasp_data::VMRD_CLASSES
        .iter()
        .map(|c| c.to_string())
        .collect();
    for o in records.iter().flat_map(|r| &r.objects) {
        if !known.iter().any(|k| k.eq_ignore_ascii_case(o.class.trim())) {
            known.push(o.class.trim().to_string());
        }
    }
    target
        .check_known(&known)
        .context("--target: not a VMRD class, and no object in the predictions file has it")
}

/// Runs `mtgrasp plan`.
pub fn run_plan(a: PlanArgs) -> anyhow::Result<ExitCode> {
    let records = read_predictions(&a.pred)?;
    check_target(&a.target, &records)?;
    let record = pick_record(&records, a.image.as_deref(), &a.pred)?;
    let scene = Scene::from_record(record)
        .with_context(|| format!("{}: record \"{}\"", a.pred.display(), record.image))?;
    let view = ConfidentView::new(&scene, a.min_score)?;
    let plan = view
        .plan(&record.image, &a.target, a.last_seen.as_ref())?
        .map_objects(&view.original);
    if a.json {
        println!("{}", serde_json::to_string(&plan)?);
    } else {
        print_plan(&plan);
    }
    Ok(ExitCode::SUCCESS)
}

/// Draws one record; returns the file written.
fn draw_record(
    record: &PredictionRecord,
    a: &DrawArgs,
    style: &DrawStyle,
) -> anyhow::Result<PathBuf> {
    let image_path = find_image(&a.images, &record.image)?;
    let mut img = load_rgb(&image_path)?;
    let scene = Scene::from_record(record)?;
    let view = ConfidentView::new(&scene, a.min_score)?;
    let plan = match &a.target {
        Some(t) => Some(view.plan(&record.image, t, None)?),
        None => None,
    };
    draw_scene(&mut img, &view.scene, plan.as_ref(), style);
    let out = a.out.join(picture_file_name(&record.image));
    save_png(&out, &img)?;
    Ok(out)
}

/// Checks the pictures `draw` will write before drawing ([`mtgrasp_data::outputs`]):
/// never into the image folder (nor its data set's `JPEGImages`), never over an image or
/// the predictions file, nor over a file `draw` did not write (without --force); one
/// picture per image id. Then records them as `draw`'s.
fn check_draw_outputs(a: &DrawArgs, records: &[PredictionRecord]) -> anyhow::Result<()> {
    let mut plan = mtgrasp_data::outputs::OutputPlan::new("draw", a.force);
    plan.input("--pred", &a.pred);
    plan.input("image", &a.images);
    plan.input("image", &a.images.join("JPEGImages"));
    let mut first: std::collections::BTreeMap<&str, usize> = std::collections::BTreeMap::new();
    let mut found = Vec::with_capacity(records.len());
    for (i, r) in records.iter().enumerate() {
        if let Some(j) = first.insert(r.image.as_str(), i) {
            bail!(
                "{}: records {} and {} are both of image \"{}\", and their pictures would \
                 replace each other",
                a.pred.display(),
                j + 1,
                i + 1,
                r.image
            );
        }
        found.push(find_image(&a.images, &r.image).ok());
    }
    for image in found.iter().flatten() {
        plan.input("--images", image);
    }
    plan.folder(
        "--out",
        &a.out,
        records
            .iter()
            .zip(&found)
            .map(|(r, f)| (picture_file_name(&r.image), f.as_deref())),
    );
    plan.check()?;
    let _ = plan.claim()?;
    Ok(())
}

/// Runs `mtgrasp draw`.
pub fn run_draw(a: DrawArgs) -> anyhow::Result<ExitCode> {
    if !(0.0..=1.0).contains(&a.min_score) {
        bail!("--min-score must be in [0, 1], got {}", a.min_score);
    }
    let records = read_predictions(&a.pred)?;
    if let Some(t) = &a.target {
        check_target(t, &records)?;
    }
    if !a.images.is_dir() {
        bail!("{}: not a folder (--images)", a.images.display());
    }
    check_draw_outputs(&a, &records)?;
    let style = DrawStyle::default();
    let bar = if records.len() > 1 {
        let bar = ProgressBar::new(records.len() as u64);
        if let Ok(s) = ProgressStyle::with_template("drawing {bar:40} {pos}/{len} {msg}") {
            bar.set_style(s);
        }
        bar
    } else {
        ProgressBar::hidden()
    };
    let mut failed = 0usize;
    for record in &records {
        bar.set_message(record.image.clone());
        if let Err(e) = draw_record(record, &a, &style) {
            failed += 1;
            bar.suspend(|| eprintln!("error: image \"{}\": {e:#}", record.image));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let drawn = records.len() - failed;
    eprintln!(
        "drew {drawn} of {} records into {}",
        records.len(),
        a.out.display()
    );
    if failed > 0 {
        bail!("{failed} of {} records could not be drawn", records.len());
    }
    Ok(ExitCode::SUCCESS)
}
