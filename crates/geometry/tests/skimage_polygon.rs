//! [`raster_polygon_pixels`] against `skimage.draw.polygon` itself: the pixel counts of
//! 400 random quadrilaterals (convex, concave, self-intersecting, degenerate, partly at
//! negative rows and columns) as scikit-image 0.26 fills them, in
//! `fixtures/skimage_polygon.tsv` (its header says how they were drawn).

use mtgrasp_geometry::{Point, RasterCanvas, raster_polygon_counts, raster_polygon_pixels};

const FIXTURE: &str = include_str!("fixtures/skimage_polygon.tsv");

fn cases() -> Vec<([Point; 4], u64)> {
    FIXTURE
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let f: Vec<f64> = l.split('\t').map(|v| v.parse().unwrap()).collect();
            assert_eq!(f.len(), 9, "{l}");
            let q = [0, 2, 4, 6].map(|i| Point::new(f[i], f[i + 1]));
            (q, f[8] as u64)
        })
        .collect()
}

#[test]
fn pixel_counts_match_skimage() {
    let cases = cases();
    assert_eq!(cases.len(), 400);
    for (k, (q, n)) in cases.iter().enumerate() {
        assert_eq!(
            raster_polygon_pixels(q, RasterCanvas::default()),
            *n,
            "case {k}: {q:?}"
        );
    }
    // the union of a polygon with itself is its pixel count
    for (q, n) in cases.iter().take(50) {
        assert_eq!(
            raster_polygon_counts(q, q, RasterCanvas::default()),
            (*n, *n)
        );
    }
}
