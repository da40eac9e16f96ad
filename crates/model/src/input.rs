//! From an image (and depth map) of any size to the network's input tensor, and back from
//! network pixels to image pixels.
//!
//! Normalisation (documented once, here):
//! - colour: `value / 255`, in `[0, 1]`; padding is grey (0.5);
//! - depth (RGB-D's 4th channel, RG-D's 3rd): metres minus the median of the valid depths
//!   (finite, > 0) in the part of the image the network sees, divided by
//!   [`crate::InputConfig::depth_clip_m`] (default 1 m) and clipped to `[-1, 1]` — with
//!   the default exactly GG-CNN's `clip(depth - mean, -1, 1)`, the median making it robust
//!   to holes and outliers. Invalid depth (NaN, 0, negative: the sensor saw nothing) and
//!   padding are 0, the median level.
//!
//! Geometry: an [`InputTransform`] is a uniform scale plus an offset, `net = image * scale +
//! offset` in continuous pixel coordinates (pixel `i` covers `[i, i + 1)`). Resampling is
//! bilinear at pixel centres with exactly that map, so labels mapped with the transform and
//! predictions mapped back with its inverse line up with the pixels.

use crate::ModelError;
use crate::config::{InputMode, ModelConfig, ResizeMode};
use burn::prelude::*;
use image::{DynamicImage, RgbImage};
use mtgrasp_data::DepthImage;
use mtgrasp_detections::{GraspDet, ObjectDet};
use mtgrasp_geometry::{BBox, GraspRect, Point};

/// Grey used for padding, `[0, 1]` scale.
pub const PAD_COLOUR: f32 = 0.5;

/// The map from an original image to the network input: `net = image * scale + offset`
/// (pixels, continuous coordinates). Angles are unchanged (uniform scale, no rotation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputTransform {
    /// Network pixels per image pixel.
    pub scale: f64,
    /// Network x of image x = 0.
    pub offset_x: f64,
    /// Network y of image y = 0.
    pub offset_y: f64,
    /// Original image width, pixels.
    pub image_width: u32,
    /// Original image height, pixels.
    pub image_height: u32,
    /// Side of the square network input, pixels.
    pub input_size: usize,
}

impl InputTransform {
    /// Letterbox: the whole `width x height` image scaled to fit `input_size` keeping its
    /// aspect ratio (`scale = input_size / max(width, height)`), centred, padded.
    pub fn letterbox(width: u32, height: u32, input_size: usize) -> Self {
        let s = input_size as f64 / width.max(height).max(1) as f64;
        Self {
            scale: s,
            offset_x: (input_size as f64 - width as f64 * s) / 2.0,
            offset_y: (input_size as f64 - height as f64 * s) / 2.0,
            image_width: width,
            image_height: height,
            input_size,
        }
    }

    /// A `crop_size` square with top-left corner `(x0, y0)` (image pixels; it may stick out
    /// of the image, the outside is padding) scaled to `input_size`.
    pub fn crop(
        width: u32,
        height: u32,
        x0: f64,
        y0: f64,
        crop_size: u32,
        input_size: usize,
    ) -> Self {
        let s = input_size as f64 / crop_size.max(1) as f64;
        Self {
            scale: s,
            offset_x: -x0 * s,
            offset_y: -y0 * s,
            image_width: width,
            image_height: height,
            input_size,
        }
    }

    /// The Cornell protocol's crop: a `crop_size` square centred on the centre of the
    /// bounding box of the given grasp rectangles (the labelled positives during training;
    /// the image centre when there are none, as at prediction time), moved inside the
    /// image where the image is large enough, then scaled to `input_size`.
    pub fn cornell_crop(
        width: u32,
        height: u32,
        crop_size: u32,
        input_size: usize,
        grasps: &[GraspRect],
    ) -> Self {
        let pts: Vec<Point> = grasps
            .iter()
            .filter(|g| g.is_valid())
            .map(|g| Point::new(g.cx, g.cy))
            .collect();
        let (cx, cy) = if pts.is_empty() {
            (width as f64 / 2.0, height as f64 / 2.0)
        } else {
            let b = BBox::enclosing(&pts);
            let c = b.centre();
            (c.x, c.y)
        };
        Self::crop_around(width, height, (cx, cy), crop_size, input_size)
    }

    /// A `crop_size` square centred on `centre` (image pixels), moved inside the image
    /// where the image is large enough, then scaled to `input_size`.
    pub fn crop_around(
        width: u32,
        height: u32,
        centre: (f64, f64),
        crop_size: u32,
        input_size: usize,
    ) -> Self {
        let (cx, cy) = centre;
        let place = |c: f64, extent: u32| {
            let half = crop_size as f64 / 2.0;
            let x0 = (c - half).round();
            if extent >= crop_size {
                x0.clamp(0.0, (extent - crop_size) as f64)
            } else {
                // image smaller than the crop: centre the image in it
                -(((crop_size - extent) / 2) as f64)
            }
        };
        Self::crop(
            width,
            height,
            place(cx, width),
            place(cy, height),
            crop_size,
            input_size,
        )
    }

    /// The transform `cfg.input.resize` prescribes for an image at prediction time
    /// (letterbox, or a centred crop).
    pub fn for_image(width: u32, height: u32, cfg: &ModelConfig) -> Self {
        match cfg.input.resize {
            ResizeMode::Letterbox => Self::letterbox(width, height, cfg.input.size),
            ResizeMode::Crop { crop_size } => {
                Self::cornell_crop(width, height, crop_size, cfg.input.size, &[])
            }
        }
    }

    /// [`InputTransform::for_image`] for a frame (`rgb`, with its depth image if there is
    /// one): a Cornell crop is centred on the object found on the table
    /// ([`crate::foreground::find_foreground`]), as training centres it on the labelled
    /// grasps; without depth, or when nothing is found, on the image centre.
    pub fn for_frame(rgb: &RgbImage, depth: Option<&DepthImage>, cfg: &ModelConfig) -> Self {
        let (width, height) = rgb.dimensions();
        match (cfg.input.resize, depth) {
            (ResizeMode::Crop { crop_size }, Some(d)) => {
                match crate::foreground::find_foreground(rgb, d) {
                    Some(f) => {
                        Self::crop_around(width, height, f.centre(), crop_size, cfg.input.size)
                    }
                    None => Self::for_image(width, height, cfg),
                }
            }
            _ => Self::for_image(width, height, cfg),
        }
    }

    /// The transform `cfg.input.resize` prescribes for a labelled sample during training
    /// (letterbox, or the crop around the given positive grasps).
    pub fn for_labelled_image(
        width: u32,
        height: u32,
        positives: &[GraspRect],
        cfg: &ModelConfig,
    ) -> Self {
        match cfg.input.resize {
            ResizeMode::Letterbox => Self::letterbox(width, height, cfg.input.size),
            ResizeMode::Crop { crop_size } => {
                Self::cornell_crop(width, height, crop_size, cfg.input.size, positives)
            }
        }
    }

    /// Image point to network point.
    pub fn to_net(&self, p: Point) -> Point {
        Point::new(
            p.x * self.scale + self.offset_x,
            p.y * self.scale + self.offset_y,
        )
    }

    /// Network point to image point.
    pub fn to_image(&self, p: Point) -> Point {
        Point::new(
            (p.x - self.offset_x) / self.scale,
            (p.y - self.offset_y) / self.scale,
        )
    }

    /// Image box to network box.
    pub fn bbox_to_net(&self, b: &BBox) -> BBox {
        let a = self.to_net(Point::new(b.xmin, b.ymin));
        let c = self.to_net(Point::new(b.xmax, b.ymax));
        BBox::new(a.x, a.y, c.x, c.y)
    }

    /// Network box to image box (not clipped).
    pub fn bbox_to_image(&self, b: &BBox) -> BBox {
        let a = self.to_image(Point::new(b.xmin, b.ymin));
        let c = self.to_image(Point::new(b.xmax, b.ymax));
        BBox::new(a.x, a.y, c.x, c.y)
    }

    /// Image grasp rectangle to network rectangle.
    pub fn rect_to_net(&self, r: &GraspRect) -> GraspRect {
        let c = self.to_net(Point::new(r.cx, r.cy));
        GraspRect::new(
            c.x,
            c.y,
            r.width * self.scale,
            r.height * self.scale,
            r.angle,
        )
    }

    /// Network grasp rectangle to image rectangle.
    pub fn rect_to_image(&self, r: &GraspRect) -> GraspRect {
        let c = self.to_image(Point::new(r.cx, r.cy));
        GraspRect::new(
            c.x,
            c.y,
            r.width / self.scale,
            r.height / self.scale,
            r.angle,
        )
    }

    /// A decoded object detection moved to image pixels.
    pub fn object_to_image(&self, d: &ObjectDet) -> ObjectDet {
        ObjectDet {
            bbox: self.bbox_to_image(&d.bbox),
            ..d.clone()
        }
    }

    /// A decoded grasp detection moved to image pixels.
    pub fn grasp_to_image(&self, d: &GraspDet) -> GraspDet {
        GraspDet {
            rect: self.rect_to_image(&d.rect),
            ..d.clone()
        }
    }

    /// The part of the image the network sees, as `[x0, x1) x [y0, y1)` pixel index
    /// ranges (clipped to the image).
    fn visible_pixels(&self) -> (usize, usize, usize, usize) {
        let a = self.to_image(Point::new(0.0, 0.0));
        let b = self.to_image(Point::new(self.input_size as f64, self.input_size as f64));
        let clip = |v: f64, n: u32| v.clamp(0.0, n as f64) as usize;
        (
            clip(a.x.floor(), self.image_width),
            clip(b.x.ceil(), self.image_width),
            clip(a.y.floor(), self.image_height),
            clip(b.y.ceil(), self.image_height),
        )
    }
}

/// Accepts a decoded image with 3 or 4 colour channels (alpha is dropped; 16-bit and float
/// images are converted to 8 bits) and refuses grey or grey-alpha images with a clear
/// error: the network takes colour.
pub fn colour_image(img: &DynamicImage) -> Result<RgbImage, ModelError> {
    mtgrasp_data::image_io::colour_for_network(img).map_err(ModelError::Input)
}

/// The normalised input of one image, channel-major `[channels, size, size]` (see the
/// module doc for the normalisation), resampled through `transform`.
///
/// Errors when the input mode needs depth and none is given, when the depth map's size
/// differs from the image's, or when the transform was made for another image size.
pub fn prepare_chw(
    rgb: &RgbImage,
    depth: Option<&DepthImage>,
    transform: &InputTransform,
    cfg: &ModelConfig,
) -> Result<Vec<f32>, ModelError> {
    let (w, h) = rgb.dimensions();
    if w == 0 || h == 0 {
        return Err(ModelError::Input("image is empty (0 pixels)".into()));
    }
    if (transform.image_width, transform.image_height) != (w, h) {
        return Err(ModelError::Input(format!(
            "transform made for a {}x{} image, image is {w}x{h}",
            transform.image_width, transform.image_height
        )));
    }
    let mode = cfg.input.mode;
    let depth = match (mode.needs_depth(), depth) {
        (true, None) => {
            return Err(ModelError::Input(format!(
                "the model takes {mode:?} input and needs a depth image; none given"
            )));
        }
        (true, Some(d)) => {
            if (d.width, d.height) != (w, h) || d.data.len() != w as usize * h as usize {
                return Err(ModelError::Input(format!(
                    "depth image is {}x{} ({} values), colour image is {w}x{h}",
                    d.width,
                    d.height,
                    d.data.len()
                )));
            }
            Some(d)
        }
        (false, _) => None,
    };
    let s = transform.input_size;
    let plane = s * s;
    let mut out = vec![0.0f32; mode.channels() * plane];
    let sampler = Sampler::new(transform, w, h);
    let raw = rgb.as_raw();
    let colour_planes = match mode {
        InputMode::Rgb | InputMode::Rgbd => 3,
        InputMode::Rgd => 2,
    };
    for y in 0..s {
        for x in 0..s {
            let i = y * s + x;
            match sampler.taps(x, y) {
                None => {
                    for c in 0..colour_planes {
                        out[c * plane + i] = PAD_COLOUR;
                    }
                }
                Some(taps) => {
                    for c in 0..colour_planes {
                        let v: f32 = taps
                            .iter()
                            .map(|&(idx, wt)| raw[idx * 3 + c] as f32 * wt)
                            .sum();
                        out[c * plane + i] = v / 255.0;
                    }
                }
            }
        }
    }
    if let Some(d) = depth {
        let median = visible_median(d, transform);
        let clip = cfg.input.depth_clip_m as f32;
        let base = colour_planes * plane;
        for y in 0..s {
            for x in 0..s {
                let v = sampler.taps(x, y).and_then(|taps| {
                    let (mut acc, mut wsum) = (0.0f32, 0.0f32);
                    for (idx, wt) in taps {
                        let z = d.data[idx];
                        if valid_depth(z) && wt > 0.0 {
                            acc += z * wt;
                            wsum += wt;
                        }
                    }
                    (wsum > 0.0).then(|| acc / wsum)
                });
                out[base + y * s + x] = match (v, median) {
                    (Some(z), Some(m)) => ((z - m) / clip).clamp(-1.0, 1.0),
                    _ => 0.0,
                };
            }
        }
    }
    Ok(out)
}

/// [`prepare_chw`] for one image with the transform `cfg.input.resize` prescribes at
/// prediction time ([`InputTransform::for_image`]), as a `[1, channels, size, size]`
/// tensor on `device`, with the transform to map the outputs back.
pub fn prepare_input(
    rgb: &RgbImage,
    depth: Option<&DepthImage>,
    cfg: &ModelConfig,
    device: &Device,
) -> Result<(Tensor<4>, InputTransform), ModelError> {
    let (w, h) = rgb.dimensions();
    let t = InputTransform::for_image(w, h, cfg);
    let chw = prepare_chw(rgb, depth, &t, cfg)?;
    Ok((stack_inputs(&[chw], cfg, device)?, t))
}

/// Stacks [`prepare_chw`] buffers into a `[batch, channels, size, size]` tensor.
pub fn stack_inputs(
    images: &[Vec<f32>],
    cfg: &ModelConfig,
    device: &Device,
) -> Result<Tensor<4>, ModelError> {
    let c = cfg.input.mode.channels();
    let s = cfg.input.size;
    let per = c * s * s;
    if images.is_empty() {
        return Err(ModelError::Input("empty batch".into()));
    }
    let mut data = Vec::with_capacity(per * images.len());
    for (i, im) in images.iter().enumerate() {
        if im.len() != per {
            return Err(ModelError::Input(format!(
                "batch image {i} has {} values, the network takes {c}x{s}x{s} = {per}",
                im.len()
            )));
        }
        data.extend_from_slice(im);
    }
    Ok(Tensor::from_data(
        TensorData::new(data, [images.len(), c, s, s]),
        device,
    ))
}

fn valid_depth(z: f32) -> bool {
    z.is_finite() && z > 0.0
}

/// Median of the valid depths in the part of the image the network sees.
fn visible_median(d: &DepthImage, t: &InputTransform) -> Option<f32> {
    let (x0, x1, y0, y1) = t.visible_pixels();
    let w = d.width as usize;
    let mut v: Vec<f32> = (y0..y1)
        .flat_map(|y| d.data[y * w + x0..y * w + x1].iter().copied())
        .filter(|&z| valid_depth(z))
        .collect();
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*m)
}

/// Bilinear sampling positions of the network pixels in the image.
struct Sampler {
    inv_scale: f64,
    off_x: f64,
    off_y: f64,
    width: usize,
    height: usize,
}

impl Sampler {
    fn new(t: &InputTransform, width: u32, height: u32) -> Self {
        Self {
            inv_scale: 1.0 / t.scale,
            off_x: t.offset_x,
            off_y: t.offset_y,
            width: width as usize,
            height: height as usize,
        }
    }

    /// The (flat pixel index, weight) pairs for network pixel `(x, y)`, `None` outside the
    /// image (padding).
    fn taps(&self, x: usize, y: usize) -> Option<[(usize, f32); 4]> {
        // centre of the network pixel, in image coordinates, minus half a pixel: the
        // continuous index of the image pixel grid
        let sx = (x as f64 + 0.5 - self.off_x) * self.inv_scale - 0.5;
        let sy = (y as f64 + 0.5 - self.off_y) * self.inv_scale - 0.5;
        if sx < -0.5 || sy < -0.5 || sx > self.width as f64 - 0.5 || sy > self.height as f64 - 0.5 {
            return None;
        }
        let sx = sx.clamp(0.0, (self.width - 1) as f64);
        let sy = sy.clamp(0.0, (self.height - 1) as f64);
        let (x0, y0) = (sx.floor() as usize, sy.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = ((sx - x0 as f64) as f32, (sy - y0 as f64) as f32);
        let idx = |xx: usize, yy: usize| yy * self.width + xx;
        Some([
            (idx(x0, y0), (1.0 - fx) * (1.0 - fy)),
            (idx(x1, y0), fx * (1.0 - fy)),
            (idx(x0, y1), (1.0 - fx) * fy),
            (idx(x1, y1), fx * fy),
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cfg(mode: InputMode, size: usize) -> ModelConfig {
        let mut c = ModelConfig::tiny_cornell(size, mode);
        c.input.depth_clip_m = 0.1;
        c
    }

    #[test]
    fn letterbox_geometry() {
        let t = InputTransform::letterbox(640, 480, 320);
        assert!((t.scale - 0.5).abs() < 1e-12);
        assert!((t.offset_x).abs() < 1e-12 && (t.offset_y - 40.0).abs() < 1e-12);
        let p = t.to_net(Point::new(640.0, 480.0));
        assert!((p.x - 320.0).abs() < 1e-9 && (p.y - 280.0).abs() < 1e-9);
    }

    #[test]
    fn cornell_crop_centres_on_grasps_and_stays_inside() {
        let g = [
            GraspRect::new(300.0, 200.0, 40.0, 20.0, 0.3),
            GraspRect::new(340.0, 260.0, 40.0, 20.0, 0.3),
        ];
        let t = InputTransform::cornell_crop(640, 480, 360, 320, &g);
        let c = t.to_image(Point::new(160.0, 160.0));
        assert!(
            (c.x - 320.0).abs() < 1e-9 && (c.y - 230.0).abs() < 1e-9,
            "{c:?}"
        );
        // near the border, the crop is moved inside the image
        let g = [GraspRect::new(630.0, 10.0, 40.0, 20.0, 0.0)];
        let t = InputTransform::cornell_crop(640, 480, 360, 320, &g);
        let tl = t.to_image(Point::new(0.0, 0.0));
        let br = t.to_image(Point::new(320.0, 320.0));
        assert!((tl.x - 280.0).abs() < 1e-9 && tl.y.abs() < 1e-9);
        assert!((br.x - 640.0).abs() < 1e-9 && (br.y - 360.0).abs() < 1e-9);
    }

    proptest! {
        #[test]
        fn transforms_invert(w in 1u32..2000, h in 1u32..2000, x in -100.0f64..2000.0,
                             y in -100.0f64..2000.0, a in -3.0f64..3.0, crop in 10u32..800) {
            for t in [InputTransform::letterbox(w, h, 608),
                      InputTransform::cornell_crop(w, h, crop, 320, &[])] {
                let r = GraspRect::new(x, y, 30.0, 10.0, a);
                let back = t.rect_to_image(&t.rect_to_net(&r));
                prop_assert!((back.cx - x).abs() < 1e-6 && (back.cy - y).abs() < 1e-6);
                prop_assert!((back.width - 30.0).abs() < 1e-9 && back.angle == a);
                let b = BBox::new(x, y, x + 5.0, y + 7.0);
                let bb = t.bbox_to_image(&t.bbox_to_net(&b));
                prop_assert!((bb.xmax - b.xmax).abs() < 1e-6 && (bb.ymin - b.ymin).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn colour_is_scaled_and_padding_is_grey() {
        // a 4x2 image letterboxed to 32: rows 0..8 and 24..32 are padding.
        let mut img = RgbImage::new(4, 2);
        for p in img.pixels_mut() {
            *p = image::Rgb([255, 0, 51]);
        }
        let c = cfg(InputMode::Rgb, 32);
        let t = InputTransform::letterbox(4, 2, 32);
        let v = prepare_chw(&img, None, &t, &c).unwrap();
        assert_eq!(v.len(), 3 * 32 * 32);
        assert_eq!(v[0], PAD_COLOUR); // (0, 0) is padding
        let at = |ch: usize, x: usize, y: usize| v[ch * 1024 + y * 32 + x];
        assert!((at(0, 16, 16) - 1.0).abs() < 1e-6);
        assert!(at(1, 16, 16).abs() < 1e-6);
        assert!((at(2, 16, 16) - 0.2).abs() < 1e-6);
        assert_eq!(at(0, 16, 31), PAD_COLOUR);
    }

    #[test]
    fn depth_is_median_centred_clipped_and_in_the_right_channel() {
        let (w, h) = (32u32, 32u32);
        let img = RgbImage::from_pixel(w, h, image::Rgb([10, 20, 30]));
        let mut data = vec![0.6f32; (w * h) as usize];
        data[0] = f32::NAN; // invalid
        data[1] = 0.55; // 5 cm above the table
        data[2] = 0.0; // invalid
        data[3] = 2.0; // far: clipped
        let d = DepthImage {
            width: w,
            height: h,
            data,
        };
        let t = InputTransform::letterbox(w, h, 32);
        let rgd = prepare_chw(&img, Some(&d), &t, &cfg(InputMode::Rgd, 32)).unwrap();
        assert_eq!(rgd.len(), 3 * 1024);
        assert!((rgd[1024] - 20.0 / 255.0).abs() < 1e-6); // green stays
        let dep = &rgd[2048..];
        assert_eq!(dep[0], 0.0);
        assert!((dep[1] + 0.5).abs() < 1e-4, "{}", dep[1]);
        assert_eq!(dep[2], 0.0);
        assert_eq!(dep[3], 1.0);
        assert!(dep[100].abs() < 1e-6);
        let rgbd = prepare_chw(&img, Some(&d), &t, &cfg(InputMode::Rgbd, 32)).unwrap();
        assert_eq!(rgbd.len(), 4 * 1024);
        assert!((rgbd[2048] - 30.0 / 255.0).abs() < 1e-6); // blue kept
        assert_eq!(&rgbd[3072..], dep);
    }

    #[test]
    fn bad_inputs_are_clear_errors() {
        let img = RgbImage::new(8, 8);
        let t = InputTransform::letterbox(8, 8, 32);
        let e = prepare_chw(&img, None, &t, &cfg(InputMode::Rgd, 32)).unwrap_err();
        assert!(e.to_string().contains("needs a depth image"), "{e}");
        let d = DepthImage {
            width: 4,
            height: 8,
            data: vec![0.5; 32],
        };
        let e = prepare_chw(&img, Some(&d), &t, &cfg(InputMode::Rgbd, 32)).unwrap_err();
        assert!(e.to_string().contains("depth image is 4x8"), "{e}");
        let t2 = InputTransform::letterbox(9, 8, 32);
        assert!(prepare_chw(&img, None, &t2, &cfg(InputMode::Rgb, 32)).is_err());
        let grey = DynamicImage::ImageLuma8(image::GrayImage::new(4, 4));
        let e = colour_image(&grey).unwrap_err();
        assert!(e.to_string().contains("1 channel"), "{e}");
        let rgba = DynamicImage::ImageRgba8(image::RgbaImage::new(4, 4));
        assert_eq!(colour_image(&rgba).unwrap().dimensions(), (4, 4));
        let dev = Device::flex();
        let e = stack_inputs(&[vec![0.0; 5]], &cfg(InputMode::Rgb, 32), &dev).unwrap_err();
        assert!(e.to_string().contains("batch image 0"), "{e}");
    }
}
