//! Decoding a request's images, with the sizes checked from the headers first so that a
//! decompression bomb is refused before any pixel is allocated; [`check_limits`] is the
//! one size rule of both front doors (the ROS 2 node checks a message's width and height
//! with it before anything is allocated), and [`prepare_input`] the network input.

use crate::error::{ApiError, StatusCode};
use crate::request::Parsed;
use mtgrasp_data::DepthImage;
use mtgrasp_data::image_io::{RgbImage, decode_depth_png_mm, decode_depth_tiff};
use mtgrasp_model::{InputTransform, ModelConfig, prepare_chw};
use std::io::Cursor;
use std::path::Path;

/// The largest image a front door takes: sides and area, read before any pixel is
/// allocated (`--max-image-side`, `--max-pixels`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageLimits {
    /// Largest image side, pixels. Default 4096.
    pub max_image_side: u32,
    /// Largest image area, pixels. Default 16 Mi.
    pub max_pixels: u64,
}

impl Default for ImageLimits {
    fn default() -> Self {
        Self {
            max_image_side: 4096,
            max_pixels: 16 << 20,
        }
    }
}

/// The file kinds a request may carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// PNG.
    Png,
    /// JPEG.
    Jpeg,
    /// TIFF.
    Tiff,
}

/// The file kind from the first bytes.
pub fn sniff(b: &[u8]) -> Option<Kind> {
    if b.starts_with(b"\x89PNG\r\n\x1a\n") {
        Some(Kind::Png)
    } else if b.starts_with(&[0xFF, 0xD8, 0xFF]) {
        Some(Kind::Jpeg)
    } else if b.starts_with(b"II*\0") || b.starts_with(b"MM\0*") {
        Some(Kind::Tiff)
    } else {
        None
    }
}

fn format_of(k: Kind) -> image::ImageFormat {
    match k {
        Kind::Png => image::ImageFormat::Png,
        Kind::Jpeg => image::ImageFormat::Jpeg,
        Kind::Tiff => image::ImageFormat::Tiff,
    }
}

/// The size from the header, checked against `max_side` and `max_pixels`.
fn checked_size(
    field: &str,
    bytes: &[u8],
    kind: Kind,
    max_side: u32,
    max_pixels: u64,
) -> Result<(u32, u32), ApiError> {
    let (w, h) = image::ImageReader::with_format(Cursor::new(bytes), format_of(kind))
        .into_dimensions()
        .map_err(|e| ApiError::field(field, format!("cannot read the image header: {e}")))?;
    check_limits(field, w, h, max_side, max_pixels)?;
    Ok((w, h))
}

/// A `w x h` image of `field` against the limits: 400 for an empty one, 413 beyond them.
pub fn check_limits(
    field: &str,
    w: u32,
    h: u32,
    max_side: u32,
    max_pixels: u64,
) -> Result<(), ApiError> {
    if w == 0 || h == 0 {
        return Err(ApiError::field(field, "the image has no pixels"));
    }
    if w > max_side || h > max_side || u64::from(w) * u64::from(h) > max_pixels {
        return Err(ApiError::new(
            StatusCode::PAYLOAD_TOO_LARGE,
            Some(field),
            format!(
                "the image is {w}x{h}; at most {max_side} pixels a side and {max_pixels} pixels are accepted (--max-image-side, --max-pixels)"
            ),
        ));
    }
    Ok(())
}

/// The colour image (PNG or JPEG): RGB, and a note when an alpha channel was dropped.
pub fn colour(
    bytes: &[u8],
    max_side: u32,
    max_pixels: u64,
) -> Result<(RgbImage, Option<String>), ApiError> {
    let kind = match sniff(bytes) {
        Some(k @ (Kind::Png | Kind::Jpeg)) => k,
        _ => {
            return Err(ApiError::field(
                "image",
                "must be a PNG or JPEG file (its first bytes are neither)",
            ));
        }
    };
    let (w, h) = checked_size("image", bytes, kind, max_side, max_pixels)?;
    let mut reader = image::ImageReader::with_format(Cursor::new(bytes), format_of(kind));
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(w);
    limits.max_image_height = Some(h);
    limits.max_alloc = Some(u64::from(w) * u64::from(h) * 16 + (64 << 20));
    reader.limits(limits);
    let img = reader
        .decode()
        .map_err(|e| ApiError::field("image", format!("cannot decode the image: {e}")))?;
    let note = img
        .color()
        .has_alpha()
        .then(|| "alpha channel dropped (the network takes RGB)".to_string());
    let rgb =
        mtgrasp_model::colour_image(&img).map_err(|e| ApiError::field("image", e.to_string()))?;
    Ok((rgb, note))
}

/// The depth image in metres: a 16-bit grey PNG, or a one-channel TIFF (float or 16-bit).
/// `depth_scale` is metres per stored unit; without it 16-bit values are millimetres and
/// float values metres.
pub fn depth(
    bytes: &[u8],
    depth_scale: Option<f64>,
    max_side: u32,
    max_pixels: u64,
) -> Result<DepthImage, ApiError> {
    let src = Path::new("depth");
    let bad = |e: mtgrasp_data::DataError| ApiError::field("depth", e.to_string());
    let kind = sniff(bytes);
    let (mut d, default_scale) = match kind {
        Some(Kind::Png) => {
            checked_size("depth", bytes, Kind::Png, max_side, max_pixels)?;
            (decode_depth_png_mm(bytes, src).map_err(bad)?, 0.001)
        }
        Some(Kind::Tiff) => {
            // The image crate reads no float TIFF header: the tiff crate's decoder reads
            // the size and sample type without decoding the pixels.
            let head = |e: tiff::TiffError| {
                ApiError::field("depth", format!("cannot read the TIFF header: {e}"))
            };
            let mut dec = tiff::decoder::Decoder::new(Cursor::new(bytes)).map_err(head)?;
            let (w, h) = dec.dimensions().map_err(head)?;
            check_limits("depth", w, h, max_side, max_pixels)?;
            let sixteen = matches!(dec.colortype().map_err(head)?, tiff::ColorType::Gray(16));
            (
                decode_depth_tiff(bytes, src).map_err(bad)?,
                if sixteen { 0.001 } else { 1.0 },
            )
        }
        _ => {
            return Err(ApiError::field(
                "depth",
                "must be a 16-bit grey PNG (millimetres) or a one-channel TIFF",
            ));
        }
    };
    if let Some(s) = depth_scale {
        let f = (s / default_scale) as f32;
        for v in &mut d.data {
            *v *= f;
        }
    }
    Ok(d)
}

/// A request's images, decoded within the limits: colour, depth in metres, and notes.
#[derive(Debug, Clone)]
pub struct DecodedFrame {
    /// The colour image.
    pub rgb: RgbImage,
    /// The depth image, metres, of the colour image's size.
    pub depth: Option<DepthImage>,
    /// Things worth knowing (alpha dropped, ...).
    pub notes: Vec<String>,
}

/// Decodes a parsed request's image files within `limits`, and checks the intrinsics
/// against the image's size and the depth image's size against the colour image's.
pub fn decode_frame(p: &Parsed, limits: &ImageLimits) -> Result<DecodedFrame, ApiError> {
    let (rgb, note) = colour(&p.image, limits.max_image_side, limits.max_pixels)?;
    // decoded to its end: a cut JPEG, or one whose header claims more than its data holds,
    // is refused (the decoder would fill the rest with grey)
    mtgrasp_data::image_io::check_complete(&p.image).map_err(|e| ApiError::field("image", e))?;
    let mut notes: Vec<String> = note.into_iter().collect();
    let (width, height) = rgb.dimensions();
    p.check_intrinsics_for(width, height)?;
    let depth = match &p.depth {
        None => None,
        Some(b) => {
            let d = depth(b, p.depth_scale, limits.max_image_side, limits.max_pixels)?;
            check_same_size(&d, width, height)?;
            Some(d)
        }
    };
    if p.depth.is_none() && p.depth_scale.is_some() {
        notes.push("depth_scale ignored: no depth image".into());
    }
    Ok(DecodedFrame { rgb, depth, notes })
}

/// The depth image must be of the colour image's size: an error naming `depth` otherwise.
pub fn check_same_size(d: &DepthImage, width: u32, height: u32) -> Result<(), ApiError> {
    if (d.width, d.height) != (width, height) {
        return Err(ApiError::field(
            "depth",
            format!(
                "the depth image is {}x{}, the colour image {width}x{height}: they must match",
                d.width, d.height
            ),
        ));
    }
    Ok(())
}

/// The network's input for a decoded frame: the input transform and the CHW tensor data.
/// An error naming `depth` when the network needs depth and the frame has none.
pub fn prepare_input(
    rgb: &RgbImage,
    depth: Option<&DepthImage>,
    cfg: &ModelConfig,
) -> Result<(Vec<f32>, InputTransform), ApiError> {
    let mode = cfg.input.mode;
    let net_depth = match (depth, mode.needs_depth()) {
        (None, true) => {
            return Err(ApiError::field(
                "depth",
                format!("missing: the network takes {mode:?} input and needs a depth image"),
            ));
        }
        (d, true) => d,
        (_, false) => None,
    };
    let transform = InputTransform::for_frame(rgb, depth, cfg);
    let input = prepare_chw(rgb, net_depth, &transform, cfg)
        .map_err(|e| ApiError::field("image", e.to_string()))?;
    Ok((input, transform))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mtgrasp_data::image_io::{encode_depth_png_mm, encode_depth_tiff, encode_rgb};

    #[test]
    fn bombs_are_refused_from_the_header() {
        // A PNG header claiming 100000 x 100000 pixels, and nothing behind it.
        let img = RgbImage::new(4, 4);
        let png = encode_rgb(&img, false).unwrap();
        let png = mtgrasp_testutil::png_with_size(&png, 100_000, 100_000);
        let e = colour(&png, 4096, 16 << 20).unwrap_err();
        assert_eq!(e.status, StatusCode::PAYLOAD_TOO_LARGE, "{e}");
        assert_eq!(e.field.as_deref(), Some("image"));
    }

    #[test]
    fn depth_scale_applies_to_the_stored_units() {
        let d = DepthImage::filled(3, 2, 0.5);
        let png = encode_depth_png_mm(&d).unwrap();
        assert!((depth(&png, None, 100, 1000).unwrap().data[0] - 0.5).abs() < 1e-6);
        // 500 units at 0.0001 m per unit (a 0.1 mm sensor): 5 cm.
        assert!((depth(&png, Some(1e-4), 100, 1000).unwrap().data[0] - 0.05).abs() < 1e-6);
        let tif = encode_depth_tiff(&d).unwrap();
        assert!((depth(&tif, None, 100, 1000).unwrap().data[0] - 0.5).abs() < 1e-6);
        assert!((depth(&tif, Some(2.0), 100, 1000).unwrap().data[0] - 1.0).abs() < 1e-6);
        assert!(depth(b"nope", None, 100, 1000).is_err());
    }
}
