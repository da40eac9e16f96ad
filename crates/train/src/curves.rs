//! `curves.png`: every loss term and the validation metric over the epochs, drawn with
//! plotters' bitmap backend and the DejaVu Sans font embedded by the `dejavu` crate (no
//! system fonts are looked up).

use crate::history::{EpochRecord, column_names};
use mtgrasp_data::DataError;
use mtgrasp_data::image_io::{RgbImage, save_rgb};
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::OnceLock;

/// Size of the picture, pixels.
const SIZE: (u32, u32) = (960, 720);
/// The font family name the plots ask for.
const FAMILY: &str = "sans-serif";

/// Registers DejaVu Sans with plotters once per process.
fn register_font() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| "the embedded DejaVu Sans font cannot be parsed".to_string())
    })
    .clone()
}

/// A plotting failure as a message.
fn err(e: impl std::fmt::Display) -> String {
    format!("cannot draw the curves: {e}")
}

/// Draws the curves of `rows` into an RGB picture: top, each loss term (log scale) per
/// epoch; bottom, the validation metrics per validated epoch (0 to 1) and the learning
/// rate relative to its first value.
pub fn render_curves(rows: &[EpochRecord]) -> Result<RgbImage, String> {
    register_font()?;
    let (w, h) = SIZE;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let areas = root.split_evenly((2, 1));
        draw_losses(&areas[0], rows)?;
        draw_validation(&areas[1], rows)?;
        root.present().map_err(err)?;
    }
    RgbImage::from_raw(w, h, buf).ok_or_else(|| err("buffer size"))
}

/// Renders and writes `curves.png` atomically.
pub fn write_curves(path: &Path, rows: &[EpochRecord]) -> Result<(), DataError> {
    let img = render_curves(rows).map_err(|m| DataError::file(path, m))?;
    save_rgb(path, &img)
}

/// Line colours, cycled: 12 distinct ones, as many as a multi-task run's loss terms
/// (total + 11), so that no two curves of one chart share a colour; [`LR_COLOUR`] is
/// apart from them.
fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 12] = [
        RGBColor(0, 0, 0),
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(255, 152, 150),
        RGBColor(188, 189, 34),
        RGBColor(0, 0, 128),
        RGBColor(0, 128, 128),
    ];
    C[i % C.len()]
}

/// The learning-rate curve's colour (cyan, in no chart's palette).
const LR_COLOUR: RGBColor = RGBColor(23, 190, 207);

/// The epoch axis range: `1..=last` (at least two ticks wide).
fn epoch_range(rows: &[EpochRecord]) -> std::ops::Range<f64> {
    let first = rows.first().map_or(1, |r| r.epoch) as f64;
    let last = rows.last().map_or(1, |r| r.epoch) as f64;
    first..last.max(first + 1.0)
}

/// Labels on the epoch axis: one an epoch up to 10 epochs, so that short runs show whole
/// epochs (plotters would otherwise place fractional ticks that print as "1 1 1 2 2").
fn epoch_labels(rows: &[EpochRecord]) -> usize {
    let r = epoch_range(rows);
    ((r.end - r.start) as usize + 1).clamp(2, 10)
}

/// One named series: a line of `stroke` pixels with a dot of `radius` at every point, and
/// its legend entry.
fn draw_named_series<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    name: &str,
    pts: Vec<(f64, f64)>,
    c: RGBColor,
    stroke: u32,
    radius: i32,
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    CT: CoordTranslate<From = (f64, f64)>,
{
    chart
        .draw_series(LineSeries::new(pts.clone(), c.stroke_width(stroke)))
        .map_err(err)?
        .label(name)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    chart
        .draw_series(pts.into_iter().map(|p| Circle::new(p, radius, c.filled())))
        .map_err(err)?;
    Ok(())
}

/// The legend box, at `position`.
fn draw_legend<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 13))
        .position(position)
        .draw()
        .map_err(err)
}

fn draw_losses<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    rows: &[EpochRecord],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let names = column_names(rows, |r| &r.losses);
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let values = rows
        .iter()
        .flat_map(|r| r.losses.iter().map(|(_, v)| *v))
        .filter(|v| positive(*v));
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let (lo, hi) = if lo.is_finite() {
        (lo / 1.5, (hi * 1.5).max(lo * 2.0))
    } else {
        (1e-3, 1.0)
    };
    let mut chart = ChartBuilder::on(area)
        .caption("training loss (mean per batch)", (FAMILY, 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(epoch_range(rows), (lo..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .x_labels(epoch_labels(rows))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_desc("loss")
        .label_style((FAMILY, 13))
        .draw()
        .map_err(err)?;
    for (i, name) in names.iter().enumerate() {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| {
                r.loss(name)
                    .filter(|v| positive(*v))
                    .map(|v| (r.epoch as f64, v))
            })
            .collect();
        let stroke = if i == 0 { 3 } else { 2 };
        draw_named_series(&mut chart, name, pts, colour(i), stroke, 2)?;
    }
    draw_legend(&mut chart, SeriesLabelPosition::UpperRight)
}

fn draw_validation<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    rows: &[EpochRecord],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let names = column_names(rows, |r| &r.validation);
    let mut chart = ChartBuilder::on(area)
        .caption("validation on the test fold", (FAMILY, 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(epoch_range(rows), 0.0..1.05)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .x_labels(epoch_labels(rows))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.1}"))
        .y_desc("metric / relative lr")
        .label_style((FAMILY, 13))
        .draw()
        .map_err(err)?;
    for (i, name) in names.iter().enumerate() {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| r.metric(name).map(|v| (r.epoch as f64, v.clamp(0.0, 1.0))))
            .collect();
        draw_named_series(&mut chart, name, pts, colour(i + 1), 3, 3)?;
    }
    if let Some(lr0) = rows.first().map(|r| r.lr).filter(|v| *v > 0.0) {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| (r.epoch as f64, (r.lr / lr0).clamp(0.0, 1.0)))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, LR_COLOUR.stroke_width(2)))
            .map_err(err)?
            .label("lr / initial lr")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], LR_COLOUR.stroke_width(1))
            });
    }
    draw_legend(&mut chart, SeriesLabelPosition::LowerRight)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(n: u32) -> Vec<EpochRecord> {
        (1..=n)
            .map(|e| EpochRecord {
                epoch: e,
                step: u64::from(e) * 4,
                lr: if e > 2 { 5e-4 } else { 1e-3 },
                images: 8,
                losses: vec![
                    ("total".into(), 10.0 / f64::from(e)),
                    ("theta".into(), 0.0),
                    ("box".into(), 1.0 / f64::from(e)),
                ],
                validation: if e % 2 == 0 {
                    vec![("cornell_accuracy".into(), 0.2 * f64::from(e))]
                } else {
                    vec![]
                },
                seconds: 1.0,
            })
            .collect()
    }

    /// Counts pixels that are neither white nor grey (lines, points, coloured text).
    fn coloured_pixels(img: &RgbImage) -> usize {
        img.pixels()
            .filter(|p| {
                let [r, g, b] = p.0;
                r.max(g).max(b) - r.min(g).min(b) > 40
            })
            .count()
    }

    #[test]
    fn draws_curves_and_writes_a_png() {
        let img = render_curves(&rows(5)).unwrap();
        assert_eq!(img.dimensions(), SIZE);
        assert!(
            coloured_pixels(&img) > 500,
            "curves should put colour on the page"
        );
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("curves.png");
        write_curves(&p, &rows(5)).unwrap();
        assert_eq!(&std::fs::read(&p).unwrap()[1..4], b"PNG");
    }

    #[test]
    fn one_epoch_and_no_rows_still_draw() {
        render_curves(&rows(1)).unwrap();
        render_curves(&[]).unwrap();
    }

    #[test]
    fn short_runs_label_whole_epochs() {
        assert_eq!(epoch_labels(&rows(3)), 3);
        assert_eq!(epoch_labels(&rows(1)), 2);
        assert_eq!(epoch_labels(&rows(60)), 10);
        render_curves(&rows(3)).unwrap();
    }
}
