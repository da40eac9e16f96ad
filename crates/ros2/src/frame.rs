//! A camera driver's messages to the pixels, depth and intrinsics of one frame, every
//! size from the wire checked before it sizes anything: the width and height against the
//! limits ([`mtgrasp_api::decode::check_limits`], the rule of `serve`), then `step` and the
//! data's length against them, then the pixels are copied. A message that fails is an
//! [`ApiError`] naming the problem (`image`, `depth`, `fx` ...), which the node logs
//! before it drops the frame.

use crate::msg::{CameraInfo, Image};
use mtgrasp_api::decode::check_limits;
use mtgrasp_api::{ApiError, ImageLimits};
use mtgrasp_data::{DepthImage, RgbImage};
use mtgrasp_geometry::camera::Intrinsics;

/// The colour encodings the node takes.
pub const COLOUR_ENCODINGS: [&str; 2] = ["rgb8", "bgr8"];
/// The depth encodings the node takes: millimetres in 16 bits, metres in 32-bit floats.
pub const DEPTH_ENCODINGS: [&str; 2] = ["16UC1", "32FC1"];

/// Checks `step` and the data's length of a `width x height` image of `bpp` bytes a pixel
/// (the width and height already within the limits): `step >= width * bpp` and
/// `data.len() == step * height`.
fn check_layout(field: &str, msg: &Image, bpp: u64) -> Result<(), ApiError> {
    let (w, h) = (u64::from(msg.width), u64::from(msg.height));
    let row = w * bpp;
    let step = u64::from(msg.step);
    if step < row {
        return Err(ApiError::field(
            field,
            format!(
                "step {step} is less than width {w} x {bpp} bytes a pixel = {row} ({})",
                msg.encoding
            ),
        ));
    }
    let want = step * h;
    if msg.data.len() as u64 != want {
        return Err(ApiError::field(
            field,
            format!(
                "{w}x{h} {} with step {step} needs {want} bytes of data (step x height), the message has {}",
                msg.encoding,
                msg.data.len()
            ),
        ));
    }
    Ok(())
}

fn wrong_encoding(field: &str, got: &str, known: &[&str]) -> ApiError {
    ApiError::field(
        field,
        format!(
            "encoding {} is not taken here; give {}",
            mtgrasp_api::error::quote(got),
            known.join(" or ")
        ),
    )
}

/// The colour image of an `rgb8` or `bgr8` message.
pub fn colour(msg: &Image, limits: &ImageLimits) -> Result<RgbImage, ApiError> {
    let bgr = match msg.encoding.as_str() {
        "rgb8" => false,
        "bgr8" => true,
        other => return Err(wrong_encoding("image", other, &COLOUR_ENCODINGS)),
    };
    check_limits(
        "image",
        msg.width,
        msg.height,
        limits.max_image_side,
        limits.max_pixels,
    )?;
    check_layout("image", msg, 3)?;
    let (w, h) = (msg.width as usize, msg.height as usize);
    let mut px = Vec::with_capacity(w * h * 3);
    for row in msg.data.chunks_exact(msg.step as usize) {
        let row = &row[..w * 3];
        if bgr {
            for p in row.chunks_exact(3) {
                px.extend_from_slice(&[p[2], p[1], p[0]]);
            }
        } else {
            px.extend_from_slice(row);
        }
    }
    RgbImage::from_raw(msg.width, msg.height, px)
        .ok_or_else(|| ApiError::field("image", "the pixels do not fill the image"))
}

/// The depth image, in metres, of a `16UC1` (millimetres) or `32FC1` (metres) message.
pub fn depth(msg: &Image, limits: &ImageLimits) -> Result<DepthImage, ApiError> {
    let sixteen = match msg.encoding.as_str() {
        "16UC1" => true,
        "32FC1" => false,
        other => return Err(wrong_encoding("depth", other, &DEPTH_ENCODINGS)),
    };
    check_limits(
        "depth",
        msg.width,
        msg.height,
        limits.max_image_side,
        limits.max_pixels,
    )?;
    let bpp = if sixteen { 2 } else { 4 };
    check_layout("depth", msg, bpp)?;
    let (w, h) = (msg.width as usize, msg.height as usize);
    let big = msg.is_bigendian != 0;
    let rows = msg.data.chunks_exact(msg.step as usize);
    let bad = || ApiError::field("depth", "the values do not fill the image");
    if sixteen {
        let mut mm = Vec::with_capacity(w * h);
        for row in rows {
            mm.extend(row[..w * 2].chunks_exact(2).map(|b| {
                let b = [b[0], b[1]];
                if big {
                    u16::from_be_bytes(b)
                } else {
                    u16::from_le_bytes(b)
                }
            }));
        }
        DepthImage::from_millimetres(msg.width, msg.height, &mm).ok_or_else(bad)
    } else {
        let mut m = Vec::with_capacity(w * h);
        for row in rows {
            m.extend(row[..w * 4].chunks_exact(4).map(|b| {
                let b = [b[0], b[1], b[2], b[3]];
                if big {
                    f32::from_be_bytes(b)
                } else {
                    f32::from_le_bytes(b)
                }
            }));
        }
        DepthImage::from_vec(msg.width, msg.height, m).ok_or_else(bad)
    }
}

/// The pinhole intrinsics of a `CameraInfo` (`K`), checked against the bounds of a real
/// camera for a `width x height` image ([`Intrinsics::check_for_image`]: NaN, a focal
/// length out of range or a principal point far off the image name their field). A
/// calibration of another size than the image (when it gives one) is refused too.
pub fn intrinsics(info: &CameraInfo, width: u32, height: u32) -> Result<Intrinsics, ApiError> {
    if (info.width, info.height) != (0, 0) && (info.width, info.height) != (width, height) {
        return Err(ApiError::field(
            "camera_info",
            format!(
                "the calibration is for {}x{} images, the colour image is {width}x{height}",
                info.width, info.height
            ),
        ));
    }
    let k = Intrinsics {
        fx: info.k[0],
        fy: info.k[4],
        cx: info.k[2],
        cy: info.k[5],
    };
    k.check_for_image(width as usize, height as usize)
        .map_err(|e| ApiError::field(e.field, format!("camera_info K: {}", e.message)))?;
    Ok(k)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(encoding: &str, w: u32, h: u32, step: u32, data: Vec<u8>) -> Image {
        Image {
            width: w,
            height: h,
            step,
            encoding: encoding.into(),
            data,
            ..Image::default()
        }
    }

    #[test]
    fn colour_takes_rgb_and_bgr_with_padded_rows() {
        let lim = ImageLimits::default();
        // 2x1, rows padded to 8 bytes
        let rgb = image("rgb8", 2, 1, 8, vec![1, 2, 3, 4, 5, 6, 0, 0]);
        assert_eq!(colour(&rgb, &lim).unwrap().as_raw(), &[1, 2, 3, 4, 5, 6]);
        let bgr = image("bgr8", 2, 1, 6, vec![1, 2, 3, 4, 5, 6]);
        assert_eq!(colour(&bgr, &lim).unwrap().as_raw(), &[3, 2, 1, 6, 5, 4]);
    }

    #[test]
    fn bad_colour_messages_name_the_problem() {
        let lim = ImageLimits::default();
        let e = colour(&image("yuv422", 2, 1, 4, vec![0; 4]), &lim).unwrap_err();
        assert!(e.message.contains("\"yuv422\""), "{e}");
        let e = colour(&image("rgb8", 2, 2, 6, vec![0; 6]), &lim).unwrap_err();
        assert!(e.message.contains("needs 12 bytes"), "{e}");
        let e = colour(&image("rgb8", 2, 2, 5, vec![0; 10]), &lim).unwrap_err();
        assert!(e.message.contains("step 5"), "{e}");
        // sizes over the limits are refused before the data is looked at
        let e = colour(&image("rgb8", 100_000, 100_000, 300_000, vec![]), &lim).unwrap_err();
        assert_eq!(e.status.as_u16(), 413, "{e}");
        let e = colour(&image("rgb8", 0, 0, 0, vec![]), &lim).unwrap_err();
        assert!(e.message.contains("no pixels"), "{e}");
        // step * height overflowing 32 bits is counted in 64
        let small = ImageLimits {
            max_image_side: u32::MAX,
            max_pixels: u64::MAX,
        };
        let e = colour(&image("rgb8", 1, u32::MAX, u32::MAX, vec![0; 3]), &small).unwrap_err();
        assert!(e.message.contains("needs"), "{e}");
    }

    #[test]
    fn depth_in_millimetres_and_metres() {
        let lim = ImageLimits::default();
        let mm = image(
            "16UC1",
            2,
            1,
            4,
            [500u16, 1250]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect(),
        );
        let d = depth(&mm, &lim).unwrap();
        assert!((d.data[0] - 0.5).abs() < 1e-6 && (d.data[1] - 1.25).abs() < 1e-6);
        let mut be = image("16UC1", 1, 1, 2, 500u16.to_be_bytes().to_vec());
        be.is_bigendian = 1;
        assert!((depth(&be, &lim).unwrap().data[0] - 0.5).abs() < 1e-6);
        let m = image("32FC1", 1, 1, 4, 0.75f32.to_le_bytes().to_vec());
        assert_eq!(depth(&m, &lim).unwrap().data, [0.75]);
        let e = depth(&image("8UC1", 1, 1, 1, vec![0]), &lim).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("depth"));
        let e = depth(&image("32FC1", 2, 1, 8, vec![0; 4]), &lim).unwrap_err();
        assert!(e.message.contains("needs 8 bytes"), "{e}");
    }

    #[test]
    fn intrinsics_are_bounded() {
        let mut info = CameraInfo {
            k: [615.0, 0.0, 319.5, 0.0, 615.0, 239.5, 0.0, 0.0, 1.0],
            ..CameraInfo::default()
        };
        assert_eq!(intrinsics(&info, 640, 480).unwrap().cx, 319.5);
        info.k[0] = f64::NAN;
        let e = intrinsics(&info, 640, 480).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("fx"));
        info.k[0] = 615.0;
        info.k[5] = 1e9;
        assert_eq!(
            intrinsics(&info, 640, 480).unwrap_err().field.as_deref(),
            Some("cy")
        );
        info.k[5] = 239.5;
        (info.width, info.height) = (1280, 720);
        let e = intrinsics(&info, 640, 480).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("camera_info"));
    }
}
