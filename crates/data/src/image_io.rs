//! Reading and writing colour and depth images, and the depth clean-up that RG-D and
//! RGB-D inputs need.
//!
//! - [`load_rgb`]: PNG, JPEG or TIFF (grey or with alpha are converted) to an 8-bit
//!   [`RgbImage`].
//! - [`load_depth`]: a depth image in **metres** from
//!   - a float32 (or float64) one-channel TIFF in metres, as the GG-CNN preprocessing writes
//!     Cornell's `pcdNNNNd.tiff` (a 16-bit integer TIFF is read as millimetres);
//!   - a 16-bit grey PNG in **millimetres** (VMRD-format `Depth/NNNNN.png`), `0` meaning
//!     "no reading";
//!   - a Cornell point cloud `pcdNNNN.txt` / `.pcd` ([`crate::cornell::read_pcd_depth`]).
//! - [`save_depth_png_mm`], [`save_depth_tiff`], [`save_rgb`]: atomic writers.
//!
//! A missing, corrupt or truncated file is a [`DataError`] naming the file: images are
//! decoded to their end ([`check_complete`]), so a JPEG cut short or whose header claims
//! more pixels than its data holds is refused rather than filled with grey.

use crate::DataError;
use crate::atomic::write_atomic_bytes;
use image::{ImageBuffer, ImageFormat, Luma};
use std::io::Cursor;
use std::path::Path;

pub use image::RgbImage;

/// A depth image in metres, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width * height` values in metres, row-major; NaN or 0 where the sensor saw nothing.
    pub data: Vec<f32>,
}

impl DepthImage {
    /// A depth image from its size and row-major values in metres; `None` when
    /// `data.len() != width * height`.
    pub fn from_vec(width: u32, height: u32, data: Vec<f32>) -> Option<Self> {
        let img = Self {
            width,
            height,
            data,
        };
        img.check_shape().is_ok().then_some(img)
    }

    /// A `width x height` image with every pixel `value` metres.
    pub fn filled(width: u32, height: u32, value: f32) -> Self {
        Self {
            width,
            height,
            data: vec![value; width as usize * height as usize],
        }
    }

    /// Checks that `data` holds exactly `width * height` values (the fields are public, so
    /// a hand-built image may not).
    pub fn check_shape(&self) -> Result<(), String> {
        let want = self.width as usize * self.height as usize;
        if self.data.len() == want {
            Ok(())
        } else {
            Err(format!(
                "depth image {}x{} holds {} values, expected {want}",
                self.width,
                self.height,
                self.data.len()
            ))
        }
    }

    /// Whether a depth value is a reading: finite and positive (NaN, infinities, zero and
    /// negative values are holes).
    pub fn is_reading(v: f32) -> bool {
        v.is_finite() && v > 0.0
    }

    /// The value at column `x`, row `y` in metres; `None` outside the image.
    pub fn get(&self, x: u32, y: u32) -> Option<f32> {
        if x >= self.width || y >= self.height {
            return None;
        }
        self.data
            .get(y as usize * self.width as usize + x as usize)
            .copied()
    }

    /// Number of pixels without a reading ([`DepthImage::is_reading`] false).
    pub fn hole_count(&self) -> usize {
        self.data.iter().filter(|v| !Self::is_reading(**v)).count()
    }

    /// Smallest and largest reading in metres; `None` when there is none.
    pub fn reading_range(&self) -> Option<(f32, f32)> {
        let mut it = self.data.iter().copied().filter(|v| Self::is_reading(*v));
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), v| (lo.min(v), hi.max(v))))
    }

    /// Mean of the readings in metres; `None` when there is none.
    pub fn reading_mean(&self) -> Option<f32> {
        let (sum, n) = self
            .data
            .iter()
            .filter(|v| Self::is_reading(**v))
            .fold((0.0f64, 0usize), |(s, n), v| (s + f64::from(*v), n + 1));
        (n > 0).then(|| (sum / n as f64) as f32)
    }

    /// Median of the readings in metres (the lower middle value for an even count);
    /// `None` when there is none.
    pub fn reading_median(&self) -> Option<f32> {
        let mut v: Vec<f32> = self
            .data
            .iter()
            .copied()
            .filter(|v| Self::is_reading(*v))
            .collect();
        if v.is_empty() {
            return None;
        }
        let mid = (v.len() - 1) / 2;
        let (_, m, _) = v.select_nth_unstable_by(mid, f32::total_cmp);
        Some(*m)
    }

    /// The image with every hole (NaN, zero, negative, infinite) filled from its
    /// neighbours, the counterpart of GG-CNN's `DepthImage.inpaint` (which calls OpenCV's
    /// Navier-Stokes inpainting on the zero pixels).
    ///
    /// This is a simpler diffusion fill, not OpenCV's algorithm: in each pass, every hole
    /// with at least one filled 8-neighbour takes the mean of those neighbours; passes
    /// repeat until no hole is left, so holes fill from their rims inwards. An image with
    /// no reading at all is returned unchanged. Errors only on a bad shape.
    pub fn inpainted(&self) -> Result<Self, String> {
        self.check_shape()?;
        let (w, h) = (self.width as usize, self.height as usize);
        let mut out = self.data.clone();
        let mut known: Vec<bool> = out.iter().map(|v| Self::is_reading(*v)).collect();
        if !known.iter().any(|k| *k) {
            return Ok(self.clone());
        }
        let mut holes: Vec<usize> = (0..w * h).filter(|i| !known[*i]).collect();
        let mut fills: Vec<(usize, f32)> = Vec::new();
        while !holes.is_empty() {
            fills.clear();
            for &i in &holes {
                let (x, y) = (i % w, i / w);
                let (mut sum, mut n) = (0.0f64, 0u32);
                for ny in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                    for nx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                        let j = ny * w + nx;
                        if known[j] {
                            sum += f64::from(out[j]);
                            n += 1;
                        }
                    }
                }
                if n > 0 {
                    fills.push((i, (sum / f64::from(n)) as f32));
                }
            }
            if fills.is_empty() {
                break; // cannot happen with at least one reading, kept as a guard
            }
            for &(i, v) in &fills {
                out[i] = v;
                known[i] = true;
            }
            holes.retain(|i| !known[*i]);
        }
        Ok(Self {
            width: self.width,
            height: self.height,
            data: out,
        })
    }

    /// GG-CNN's depth normalisation: subtract the mean of the readings, clip to
    /// `[-1, 1]` (metres); holes become 0 (the mean). Inpaint first to keep holes out of
    /// the input. An image with no reading gives all zeros.
    pub fn normalised(&self) -> Self {
        let mean = self.reading_mean().unwrap_or(0.0);
        let data = self
            .data
            .iter()
            .map(|v| {
                if Self::is_reading(*v) {
                    (v - mean).clamp(-1.0, 1.0)
                } else {
                    0.0
                }
            })
            .collect();
        Self {
            width: self.width,
            height: self.height,
            data,
        }
    }

    /// The depth as 16-bit millimetres (rounded), holes as 0: the encoding of
    /// [`save_depth_png_mm`]. Errors on a bad shape or a reading over 65.535 m.
    pub fn to_millimetres(&self) -> Result<Vec<u16>, String> {
        self.check_shape()?;
        self.data
            .iter()
            .enumerate()
            .map(|(i, v)| {
                if !Self::is_reading(*v) {
                    return Ok(0);
                }
                let mm = (f64::from(*v) * 1000.0).round();
                if mm > f64::from(u16::MAX) {
                    let w = self.width.max(1) as usize;
                    Err(format!(
                        "depth {v} m at pixel ({}, {}) does not fit 16-bit millimetres",
                        i % w,
                        i / w
                    ))
                } else {
                    Ok(mm as u16)
                }
            })
            .collect()
    }

    /// A depth image from 16-bit millimetres (0 = no reading, kept as 0).
    pub fn from_millimetres(width: u32, height: u32, mm: &[u16]) -> Option<Self> {
        Self::from_vec(
            width,
            height,
            mm.iter().map(|v| f32::from(*v) / 1000.0).collect(),
        )
    }
}

/// Largest image side any image file may have, pixels (checked from the header, before
/// decoding).
pub const MAX_IMAGE_SIDE: u32 = 16384;
/// Largest image area any image file may have, pixels (32 Mi: a 7680 x 4320 frame fits),
/// checked from the header before decoding: a small file that claims a huge image (a
/// "decompression bomb") is refused at once instead of taking seconds and gigabytes.
pub const MAX_IMAGE_PIXELS: u64 = 32 << 20;

/// Checks an image size from a header against [`MAX_IMAGE_SIDE`] and [`MAX_IMAGE_PIXELS`].
fn check_image_size(path: &Path, w: u32, h: u32) -> Result<(), DataError> {
    if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE || u64::from(w) * u64::from(h) > MAX_IMAGE_PIXELS {
        return Err(DataError::file(
            path,
            format!(
                "the image is {w}x{h}; at most {MAX_IMAGE_SIDE} pixels a side and {MAX_IMAGE_PIXELS} pixels are read"
            ),
        ));
    }
    Ok(())
}

/// Decodes an image file's bytes (format guessed from the content, `format` when given):
/// the size is read from the header and checked first, then the pixels are decoded under
/// the `image` crate's allocation limits. `path` names the source in errors.
fn decode_image(
    bytes: &[u8],
    path: &Path,
    format: Option<ImageFormat>,
) -> Result<image::DynamicImage, DataError> {
    let reader = |what: &str| -> Result<image::ImageReader<Cursor<&[u8]>>, DataError> {
        let r = image::ImageReader::new(Cursor::new(bytes));
        match format {
            Some(f) => Ok(image::ImageReader::with_format(r.into_inner(), f)),
            None => r
                .with_guessed_format()
                .map_err(|e| DataError::file(path, format!("cannot {what} image: {e}"))),
        }
    };
    let (w, h) = reader("read the")?
        .into_dimensions()
        .map_err(|e| DataError::file(path, format!("cannot read image header: {e}")))?;
    check_image_size(path, w, h)?;
    check_complete(bytes).map_err(|m| DataError::file(path, m))?;
    reader("decode the")?
        .decode()
        .map_err(|e| DataError::file(path, format!("cannot decode image: {e}")))
}

/// Checks that an image file's data reaches as far as its header claims, so that a cut
/// file or a header claiming more pixels than the data holds is an error, not an image
/// whose rest the decoder fills with grey (the `image` crate's JPEG decoder, zune-jpeg,
/// does so silently). A JPEG must end with its end-of-image marker, and each scan of a
/// baseline (Huffman, sequential) JPEG must hold every block its header's size needs
/// (the entropy-coded data is walked symbol by symbol, without decoding pixels);
/// progressive and arithmetic-coded JPEGs are checked for the marker only. PNG and TIFF
/// decoders already fail on missing data. The message says what is missing.
pub fn check_complete(bytes: &[u8]) -> Result<(), String> {
    if bytes.starts_with(&[0xFF, 0xD8]) {
        jpeg_scan::check(bytes)
    } else {
        Ok(())
    }
}

/// The walk of a JPEG's markers and baseline scans behind [`check_complete`].
mod jpeg_scan {
    /// A canonical Huffman table (JPEG F.2.2.3): per code length (1 to 16 bits), the
    /// length's smallest and largest code (none: `max < 0`) and where its symbols start.
    struct Huffman {
        lengths: [Length; 16],
        values: Vec<u8>,
    }

    #[derive(Clone, Copy)]
    struct Length {
        min: i32,
        max: i32,
        first: i32,
    }

    impl Huffman {
        fn new(counts: &[u8; 16], values: Vec<u8>) -> Self {
            let mut lengths = [Length {
                min: 0,
                max: -1,
                first: 0,
            }; 16];
            let (mut code, mut k) = (0i32, 0i32);
            for (l, &n) in lengths.iter_mut().zip(counts) {
                let n = i32::from(n);
                if n > 0 {
                    *l = Length {
                        min: code,
                        max: code + n - 1,
                        first: k,
                    };
                    code += n;
                    k += n;
                }
                code <<= 1;
            }
            Self { lengths, values }
        }
    }

    /// Why a scan stopped.
    enum Stop {
        /// The entropy-coded data ended (a marker or the end of the file).
        OutOfData,
        /// A code no table holds.
        Corrupt(&'static str),
    }

    /// Bits of the entropy-coded data, `FF 00` unstuffed; a marker ends the data.
    struct Bits<'a> {
        data: &'a [u8],
        pos: usize,
        byte: u8,
        left: u8,
    }

    impl Bits<'_> {
        fn bit(&mut self) -> Result<u8, Stop> {
            if self.left == 0 {
                let b = *self.data.get(self.pos).ok_or(Stop::OutOfData)?;
                if b == 0xFF {
                    match self.data.get(self.pos + 1) {
                        Some(0x00) => self.pos += 2,
                        _ => return Err(Stop::OutOfData),
                    }
                } else {
                    self.pos += 1;
                }
                self.byte = b;
                self.left = 8;
            }
            self.left -= 1;
            Ok((self.byte >> self.left) & 1)
        }

        fn skip(&mut self, n: u8) -> Result<(), Stop> {
            for _ in 0..n {
                self.bit()?;
            }
            Ok(())
        }

        fn decode(&mut self, t: &Huffman) -> Result<u8, Stop> {
            let mut code = 0i32;
            for l in &t.lengths {
                code = (code << 1) | i32::from(self.bit()?);
                if code <= l.max {
                    let i = l.first + code - l.min;
                    return t
                        .values
                        .get(i as usize)
                        .copied()
                        .ok_or(Stop::Corrupt("a Huffman code beyond its table"));
                }
            }
            Err(Stop::Corrupt("a Huffman code no table holds"))
        }

        /// Drops the bits left in the current byte and, at a restart, the `RSTn` marker.
        fn restart(&mut self) -> Result<(), Stop> {
            self.left = 0;
            match (self.data.get(self.pos), self.data.get(self.pos + 1)) {
                (Some(0xFF), Some(0xD0..=0xD7)) => {
                    self.pos += 2;
                    Ok(())
                }
                _ => Err(Stop::OutOfData),
            }
        }
    }

    /// A frame component: id, sampling factors.
    #[derive(Clone, Copy)]
    struct Component {
        id: u8,
        h: usize,
        v: usize,
    }

    fn u16_at(b: &[u8], i: usize) -> Option<usize> {
        Some(usize::from(u16::from_be_bytes([
            *b.get(i)?,
            *b.get(i + 1)?,
        ])))
    }

    pub(super) fn check(b: &[u8]) -> Result<(), String> {
        let truncated = |what: &str| format!("truncated JPEG: {what}");
        let mut dc: [Option<Huffman>; 4] = Default::default();
        let mut ac: [Option<Huffman>; 4] = Default::default();
        let mut frame: Option<(usize, usize, Vec<Component>, bool)> = None;
        let mut restart_interval = 0usize;
        let mut i = 2;
        loop {
            // The next marker (fill bytes FF FF allowed).
            if i >= b.len() {
                return Err(truncated(
                    "the file ends before its end-of-image marker (FF D9)",
                ));
            }
            if b[i] != 0xFF {
                return Err(format!("corrupt JPEG: no marker at byte {i}"));
            }
            while b.get(i + 1) == Some(&0xFF) {
                i += 1;
            }
            let Some(&m) = b.get(i + 1) else {
                return Err(truncated(
                    "the file ends before its end-of-image marker (FF D9)",
                ));
            };
            i += 2;
            match m {
                0xD9 => return Ok(()),
                0xD0..=0xD7 | 0x01 => continue,
                _ => {}
            }
            let len = u16_at(b, i).ok_or_else(|| truncated("a marker segment is cut"))?;
            let seg = b
                .get(i + 2..i + len.max(2))
                .ok_or_else(|| truncated("a marker segment is cut"))?;
            i += len.max(2);
            match m {
                0xC4 => {
                    let mut s = seg;
                    while s.len() >= 17 {
                        let (class, id) = (s[0] >> 4, usize::from(s[0] & 15) % 4);
                        let counts: [u8; 16] = s[1..17].try_into().unwrap_or([0; 16]);
                        let n: usize = counts.iter().map(|&c| usize::from(c)).sum();
                        let values = s
                            .get(17..17 + n)
                            .ok_or("corrupt JPEG: a cut Huffman table")?;
                        let t = Huffman::new(&counts, values.to_vec());
                        if class == 0 {
                            dc[id] = Some(t);
                        } else {
                            ac[id] = Some(t);
                        }
                        s = &s[17 + n..];
                    }
                }
                0xDD => restart_interval = u16_at(seg, 0).unwrap_or(0),
                0xC0..=0xCF if !matches!(m, 0xC4 | 0xC8 | 0xCC) => {
                    let height = u16_at(seg, 1).ok_or("corrupt JPEG: a cut frame header")?;
                    let width = u16_at(seg, 3).ok_or("corrupt JPEG: a cut frame header")?;
                    let n = usize::from(*seg.get(5).ok_or("corrupt JPEG: a cut frame header")?);
                    let comps = (0..n)
                        .map(|c| {
                            let at = 6 + 3 * c;
                            let hv = *seg.get(at + 1)?;
                            Some(Component {
                                id: *seg.get(at)?,
                                h: usize::from(hv >> 4).max(1),
                                v: usize::from(hv & 15).max(1),
                            })
                        })
                        .collect::<Option<Vec<_>>>()
                        .ok_or("corrupt JPEG: a cut frame header")?;
                    // Only baseline and extended sequential Huffman frames are walked.
                    frame = Some((width, height, comps, matches!(m, 0xC0 | 0xC1)));
                }
                0xDA => {
                    let end = match &frame {
                        Some((w, h, comps, true)) if *w > 0 && *h > 0 => {
                            scan(b, i, seg, *w, *h, comps, &dc, &ac, restart_interval)?
                        }
                        // Progressive or arithmetic: skip to the next marker.
                        _ => skip_entropy(b, i),
                    };
                    i = end;
                }
                _ => {}
            }
        }
    }

    /// The first byte after the entropy-coded data starting at `i`: the next marker that
    /// is not a restart (or the end of the file).
    fn skip_entropy(b: &[u8], mut i: usize) -> usize {
        while i + 1 < b.len() {
            if b[i] == 0xFF && !matches!(b[i + 1], 0x00 | 0xD0..=0xD7) {
                return i;
            }
            i += 1;
        }
        b.len()
    }

    /// Walks the scan whose header is `seg` and whose data starts at `start`: every block
    /// of every MCU the frame's size needs must be there. Returns where the data ends.
    #[allow(clippy::too_many_arguments)]
    fn scan(
        b: &[u8],
        start: usize,
        seg: &[u8],
        width: usize,
        height: usize,
        comps: &[Component],
        dc: &[Option<Huffman>; 4],
        ac: &[Option<Huffman>; 4],
        restart_interval: usize,
    ) -> Result<usize, String> {
        let corrupt = |what: &str| format!("corrupt JPEG: {what}");
        let ns = usize::from(*seg.first().ok_or_else(|| corrupt("a cut scan header"))?);
        let hmax = comps.iter().map(|c| c.h).max().unwrap_or(1);
        let vmax = comps.iter().map(|c| c.v).max().unwrap_or(1);
        // (blocks of this component in one MCU, dc table, ac table)
        let mut parts = Vec::new();
        let mut single = None;
        for k in 0..ns {
            let id = *seg
                .get(1 + 2 * k)
                .ok_or_else(|| corrupt("a cut scan header"))?;
            let t = *seg
                .get(2 + 2 * k)
                .ok_or_else(|| corrupt("a cut scan header"))?;
            let c = comps
                .iter()
                .find(|c| c.id == id)
                .ok_or_else(|| corrupt("a scan names a component the frame lacks"))?;
            let d = dc[usize::from(t >> 4) % 4]
                .as_ref()
                .ok_or_else(|| corrupt("a scan uses a DC table that was never defined"))?;
            let a = ac[usize::from(t & 15) % 4]
                .as_ref()
                .ok_or_else(|| corrupt("a scan uses an AC table that was never defined"))?;
            let blocks = if ns == 1 { 1 } else { c.h * c.v };
            parts.push((blocks, d, a));
            single = Some(*c);
        }
        let mcus = match (ns, single) {
            (1, Some(c)) => {
                let cw = (width * c.h).div_ceil(hmax);
                let ch = (height * c.v).div_ceil(vmax);
                cw.div_ceil(8) * ch.div_ceil(8)
            }
            _ => width.div_ceil(8 * hmax) * height.div_ceil(8 * vmax),
        };
        let mut bits = Bits {
            data: b,
            pos: start,
            byte: 0,
            left: 0,
        };
        for n in 0..mcus {
            if restart_interval > 0 && n > 0 && n % restart_interval == 0 {
                bits.restart()
                    .map_err(|_| missing(n, mcus, width, height))?;
            }
            for (blocks, d, a) in &parts {
                for _ in 0..*blocks {
                    block(&mut bits, d, a).map_err(|e| match e {
                        Stop::OutOfData => missing(n, mcus, width, height),
                        Stop::Corrupt(what) => corrupt(what),
                    })?;
                }
            }
        }
        Ok(skip_entropy(b, bits.pos))
    }

    fn block(bits: &mut Bits<'_>, dc: &Huffman, ac: &Huffman) -> Result<(), Stop> {
        let s = bits.decode(dc)?;
        bits.skip(s.min(16))?;
        let mut k = 1;
        while k < 64 {
            let rs = bits.decode(ac)?;
            let (r, s) = (rs >> 4, rs & 15);
            if s == 0 {
                if r != 15 {
                    break;
                }
                k += 16;
                continue;
            }
            k += usize::from(r);
            bits.skip(s)?;
            k += 1;
        }
        Ok(())
    }

    fn missing(n: usize, mcus: usize, width: usize, height: usize) -> String {
        format!(
            "truncated JPEG: the header claims {width}x{height} pixels, but the data ends \
             after {n} of its {mcus} blocks of pixels ({:.0} %)",
            100.0 * n as f64 / mcus.max(1) as f64
        )
    }
}

/// Reads the size `(width, height)` of an image from its header, without decoding it.
pub fn image_dimensions(path: &Path) -> Result<(u32, u32), DataError> {
    image::ImageReader::open(path)
        .map_err(|e| DataError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| DataError::io(path, e))?
        .into_dimensions()
        .map_err(|e| DataError::file(path, format!("cannot read image header: {e}")))
}

/// Loads an 8-bit RGB image (PNG, JPEG or TIFF; grey, alpha and 16-bit images are
/// converted). A missing, corrupt or truncated file is an error naming it.
pub fn load_rgb(path: &Path) -> Result<RgbImage, DataError> {
    Ok(load_image(path)?.into_rgb8())
}

/// An image as the network takes it, the one policy of training and inference: colour
/// (RGB, 8 bits); an alpha channel is dropped and 16-bit colour scaled to 8 bits, but an
/// image with fewer than three channels (grey) is refused: the networks learn from colour,
/// and a grey image copied into three channels is not what they saw. The error says so.
pub fn colour_for_network(img: &image::DynamicImage) -> Result<RgbImage, String> {
    let ch = img.color().channel_count();
    if ch < 3 {
        return Err(format!(
            "image has {ch} channel(s) ({:?}); the network takes a colour (RGB) image",
            img.color()
        ));
    }
    Ok(img.to_rgb8())
}

/// Loads a colour image for the network (training, validation): [`load_rgb`] with the
/// policy of [`colour_for_network`] (a grey image is an error naming the file).
pub fn load_network_rgb(path: &Path) -> Result<RgbImage, DataError> {
    colour_for_network(&load_image(path)?).map_err(|m| DataError::file(path, m))
}

/// Loads an image file as it is (any channels), bounded like every reader here: the file
/// size ([`crate::bounded::MAX_IMAGE_FILE_BYTES`]) and the image size from its header
/// ([`MAX_IMAGE_SIDE`], [`MAX_IMAGE_PIXELS`]) are checked before anything is decoded.
pub fn load_image(path: &Path) -> Result<image::DynamicImage, DataError> {
    let bytes = crate::bounded::read_limited(path, crate::bounded::MAX_IMAGE_FILE_BYTES)?;
    decode_image(&bytes, path, None)
}

/// Decodes an RGB image from bytes (PNG, JPEG or TIFF); `path` only names the source in
/// errors.
pub fn decode_rgb(bytes: &[u8], path: &Path) -> Result<RgbImage, DataError> {
    Ok(decode_image(bytes, path, None)?.into_rgb8())
}

/// Loads a depth image in metres, by extension: `.tif`/`.tiff` (float metres, or 16-bit
/// integer millimetres), `.png` (16-bit grey millimetres), `.txt`/`.pcd` (a Cornell point
/// cloud, 640x480). See the module doc.
pub fn load_depth(path: &Path) -> Result<DepthImage, DataError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "tif" | "tiff" => {
            let bytes = crate::bounded::read_limited(path, crate::bounded::MAX_IMAGE_FILE_BYTES)?;
            decode_depth_tiff(&bytes, path)
        }
        "png" => {
            let bytes = crate::bounded::read_limited(path, crate::bounded::MAX_IMAGE_FILE_BYTES)?;
            decode_depth_png_mm(&bytes, path)
        }
        "txt" | "pcd" => crate::cornell::read_pcd_depth(
            path,
            crate::cornell::IMAGE_WIDTH,
            crate::cornell::IMAGE_HEIGHT,
        ),
        _ => Err(DataError::file(
            path,
            "unknown depth file type: expected .tiff (metres), .png (16-bit millimetres) or a Cornell .txt point cloud",
        )),
    }
}

/// Decodes a one-channel TIFF depth image: float32/float64 values are metres, 16-bit
/// unsigned values millimetres. `path` only names the source in errors.
pub fn decode_depth_tiff(bytes: &[u8], path: &Path) -> Result<DepthImage, DataError> {
    use tiff::ColorType;
    use tiff::decoder::{Decoder, DecodingResult};
    let bad = |e: tiff::TiffError| DataError::file(path, format!("cannot decode TIFF: {e}"));
    let mut dec = Decoder::new(Cursor::new(bytes)).map_err(bad)?;
    let (width, height) = dec.dimensions().map_err(bad)?;
    check_image_size(path, width, height)?;
    match dec.colortype().map_err(bad)? {
        ColorType::Gray(_) => {}
        other => {
            return Err(DataError::file(
                path,
                format!("depth TIFF must have one channel, found {other:?}"),
            ));
        }
    }
    let data: Vec<f32> = match dec.read_image().map_err(bad)? {
        DecodingResult::F32(v) => v,
        DecodingResult::F64(v) => v.into_iter().map(|x| x as f32).collect(),
        DecodingResult::U16(v) => v.into_iter().map(|x| f32::from(x) / 1000.0).collect(),
        _ => {
            return Err(DataError::file(
                path,
                "depth TIFF must hold float32/float64 metres or 16-bit millimetres",
            ));
        }
    };
    DepthImage::from_vec(width, height, data).ok_or_else(|| {
        DataError::file(
            path,
            format!("depth TIFF {width}x{height} holds the wrong number of values"),
        )
    })
}

/// Decodes a 16-bit grey PNG in millimetres (0 = no reading) to metres. An 8-bit or colour
/// PNG is refused: its values have no depth unit. `path` only names the source in errors.
pub fn decode_depth_png_mm(bytes: &[u8], path: &Path) -> Result<DepthImage, DataError> {
    let img = decode_image(bytes, path, Some(ImageFormat::Png))?;
    match img {
        image::DynamicImage::ImageLuma16(buf) => {
            let (w, h) = buf.dimensions();
            DepthImage::from_millimetres(w, h, buf.as_raw())
                .ok_or_else(|| DataError::file(path, "PNG holds the wrong number of values"))
        }
        other => Err(DataError::file(
            path,
            format!(
                "depth PNG must be 16-bit grey (millimetres), found {:?}",
                other.color()
            ),
        )),
    }
}

/// Encodes a depth image as a 16-bit grey PNG in millimetres (holes 0).
pub fn encode_depth_png_mm(depth: &DepthImage) -> Result<Vec<u8>, String> {
    let mm = depth.to_millimetres()?;
    let buf: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(depth.width, depth.height, mm)
            .ok_or_else(|| "depth image has the wrong number of values".to_string())?;
    let mut out = Cursor::new(Vec::new());
    buf.write_to(&mut out, ImageFormat::Png)
        .map_err(|e| format!("cannot encode PNG: {e}"))?;
    Ok(out.into_inner())
}

/// Writes a depth image as a 16-bit grey PNG in millimetres (holes 0), atomically. A
/// reading over 65.535 m is an error rather than a silent wrap.
pub fn save_depth_png_mm(path: &Path, depth: &DepthImage) -> Result<(), DataError> {
    let bytes = encode_depth_png_mm(depth).map_err(|m| DataError::file(path, m))?;
    write_atomic_bytes(path, &bytes)
}

/// Encodes a depth image as an uncompressed one-channel float32 TIFF in metres (the
/// layout of Cornell's `pcdNNNNd.tiff`).
pub fn encode_depth_tiff(depth: &DepthImage) -> Result<Vec<u8>, String> {
    depth.check_shape()?;
    let mut out = Cursor::new(Vec::new());
    let mut enc = tiff::encoder::TiffEncoder::new(&mut out).map_err(|e| e.to_string())?;
    enc.write_image::<tiff::encoder::colortype::Gray32Float>(
        depth.width,
        depth.height,
        &depth.data,
    )
    .map_err(|e| format!("cannot encode TIFF: {e}"))?;
    Ok(out.into_inner())
}

/// Writes a depth image as a float32 TIFF in metres, atomically.
pub fn save_depth_tiff(path: &Path, depth: &DepthImage) -> Result<(), DataError> {
    let bytes = encode_depth_tiff(depth).map_err(|m| DataError::file(path, m))?;
    write_atomic_bytes(path, &bytes)
}

/// JPEG quality used by [`save_rgb`] and the VMRD writer.
pub const JPEG_QUALITY: u8 = 95;

/// Encodes an RGB image as PNG, or as JPEG (quality [`JPEG_QUALITY`]) when `jpeg`.
pub fn encode_rgb(img: &RgbImage, jpeg: bool) -> Result<Vec<u8>, String> {
    let mut out = Cursor::new(Vec::new());
    if jpeg {
        let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, JPEG_QUALITY);
        img.write_with_encoder(enc)
    } else {
        img.write_to(&mut out, ImageFormat::Png)
    }
    .map_err(|e| format!("cannot encode image: {e}"))?;
    Ok(out.into_inner())
}

/// Writes an RGB image atomically, as JPEG when the extension is `.jpg`/`.jpeg`, else PNG
/// (`.png`); other extensions are an error.
pub fn save_rgb(path: &Path, img: &RgbImage) -> Result<(), DataError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let jpeg = match ext.as_str() {
        "jpg" | "jpeg" => true,
        "png" => false,
        _ => {
            return Err(DataError::file(
                path,
                "unknown image type: expected .png, .jpg or .jpeg",
            ));
        }
    };
    let bytes = encode_rgb(img, jpeg).map_err(|m| DataError::file(path, m))?;
    write_atomic_bytes(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn ramp(w: u32, h: u32) -> DepthImage {
        let data = (0..w * h).map(|i| 0.5 + i as f32 * 0.001).collect();
        DepthImage::from_vec(w, h, data).unwrap()
    }

    #[test]
    fn tiff_round_trip_keeps_every_bit() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.tiff");
        let mut d = ramp(7, 5);
        d.data[3] = f32::NAN;
        d.data[4] = 0.0;
        save_depth_tiff(&p, &d).unwrap();
        let back = load_depth(&p).unwrap();
        assert_eq!((back.width, back.height), (7, 5));
        for (a, b) in d.data.iter().zip(&back.data) {
            assert!(a.to_bits() == b.to_bits());
        }
    }

    #[test]
    fn png_round_trip_in_millimetres() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.png");
        let mut d = ramp(6, 4);
        d.data[0] = f32::NAN;
        d.data[1] = -1.0;
        save_depth_png_mm(&p, &d).unwrap();
        let back = load_depth(&p).unwrap();
        assert_eq!(back.data[0], 0.0);
        assert_eq!(back.data[1], 0.0);
        for (a, b) in d.data.iter().zip(&back.data).skip(2) {
            assert!((a - b).abs() <= 0.0005 + 1e-6, "{a} vs {b}");
        }
        let too_far = DepthImage::filled(2, 2, 70.0);
        let e = save_depth_png_mm(&p, &too_far).unwrap_err();
        assert!(e.message.contains("does not fit"));
    }

    #[test]
    fn an_8_bit_png_is_not_depth() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("grey.png");
        save_rgb(&p, &RgbImage::new(3, 3)).unwrap();
        let e = load_depth(&p).unwrap_err();
        assert!(e.message.contains("16-bit grey"), "{e}");
        assert_eq!(e.path, p);
    }

    /// A JPEG header claiming 7680 x 10240 pixels with hardly any data (found by the
    /// `colour_image` fuzz target: it took over 10 s to decode) is refused from its
    /// header, at once.
    #[test]
    fn a_huge_image_claimed_by_a_small_file_is_refused_from_its_header() {
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new(&mut jpeg)
            .encode(&[0u8; 8 * 8 * 3], 8, 8, image::ExtendedColorType::Rgb8)
            .unwrap();
        // Patch the frame header (SOF0: FF C0, length, precision, height, width).
        let sof = jpeg.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
        jpeg[sof + 5..sof + 9].copy_from_slice(&[0x28, 0x00, 0x1E, 0x00]);
        let t = std::time::Instant::now();
        let e = decode_rgb(&jpeg, Path::new("bomb.jpg")).unwrap_err();
        assert!(e.to_string().contains("7680x10240"), "{e}");
        assert!(t.elapsed().as_secs_f64() < 1.0);
    }

    use mtgrasp_testutil::textured_jpeg as jpeg;

    /// `bytes` with its frame header (SOF0) claiming `w x h`.
    fn claiming(mut bytes: Vec<u8>, w: u16, h: u16) -> Vec<u8> {
        let sof = bytes.windows(2).position(|m| m == [0xFF, 0xC0]).unwrap();
        bytes[sof + 5..sof + 7].copy_from_slice(&h.to_be_bytes());
        bytes[sof + 7..sof + 9].copy_from_slice(&w.to_be_bytes());
        bytes
    }

    #[test]
    fn whole_jpegs_pass_the_completeness_check() {
        for (w, h, grey) in [
            (64, 48, false),
            (1, 1, false),
            (33, 17, true),
            (200, 150, false),
        ] {
            let b = jpeg(w, h, grey);
            assert_eq!(check_complete(&b), Ok(()), "{w}x{h} grey {grey}");
            assert_eq!(
                decode_rgb(&b, Path::new("a.jpg")).unwrap().dimensions(),
                (w, h)
            );
        }
        // A flat image (the shortest possible blocks) and bytes after the end marker.
        let mut flat = Vec::new();
        image::codecs::jpeg::JpegEncoder::new(&mut flat)
            .encode(
                &[128u8; 48 * 32 * 3],
                48,
                32,
                image::ExtendedColorType::Rgb8,
            )
            .unwrap();
        assert_eq!(check_complete(&flat), Ok(()));
        flat.extend_from_slice(b"trailing bytes");
        assert_eq!(check_complete(&flat), Ok(()));
        // A header claiming less than the data holds decodes what it claims.
        assert_eq!(
            check_complete(&claiming(jpeg(64, 48, false), 32, 16)),
            Ok(())
        );
        // Not a JPEG: nothing to walk here (PNG and TIFF decoders check their data).
        assert_eq!(check_complete(b"\x89PNG"), Ok(()));
    }

    /// Finding 5 of issue #29: a JPEG cut in half decoded to an image whose rest was grey,
    /// and one whose header claims 4000 x 4000 over 1040 x 780 pixels of data decoded at
    /// 4000 x 4000. Both are errors naming the file and what is missing.
    #[test]
    fn a_cut_jpeg_or_a_header_claiming_more_than_the_data_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let whole = jpeg(1040, 780, false);
        let half = whole[..whole.len() / 2].to_vec();
        let e = check_complete(&half).unwrap_err();
        assert!(e.contains("truncated JPEG"), "{e}");
        let p = dir.path().join("half.jpg");
        std::fs::write(&p, &half).unwrap();
        for e in [load_rgb(&p).unwrap_err(), load_network_rgb(&p).unwrap_err()] {
            assert_eq!(e.path, p);
            assert!(e.message.contains("truncated JPEG"), "{e}");
        }
        let e = decode_rgb(&half, Path::new("frame")).unwrap_err();
        assert!(e.to_string().contains("frame"), "{e}");
        // The header claims more: the data (whose end marker is there) ends early.
        let big = claiming(whole.clone(), 4000, 4000);
        let e = check_complete(&big).unwrap_err();
        assert!(
            e.contains("claims 4000x4000") && e.contains("data ends"),
            "{e}"
        );
        let p = dir.path().join("big.jpg");
        std::fs::write(&p, &big).unwrap();
        let e = load_rgb(&p).unwrap_err();
        assert!(e.message.contains("4000x4000"), "{e}");
        // A grey one and a few bytes short of the end.
        let g = jpeg(64, 64, true);
        let e = check_complete(&claiming(g.clone(), 64, 128)).unwrap_err();
        assert!(e.contains("64x128"), "{e}");
        for cut in [2, 10, 40] {
            assert!(check_complete(&g[..g.len() - cut]).is_err(), "cut {cut}");
        }
    }

    #[test]
    fn a_cut_png_or_tiff_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = RgbImage::new(64, 48);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgb([(x * 4) as u8, (y * 5) as u8, (x ^ y) as u8]);
        }
        let png = encode_rgb(&img, false).unwrap();
        for cut in [png.len() / 2, png.len() - 13] {
            let p = dir.path().join("cut.png");
            std::fs::write(&p, &png[..cut]).unwrap();
            let e = load_rgb(&p).unwrap_err();
            assert_eq!(e.path, p, "{e}");
        }
        // A PNG whose header claims more rows than its data holds.
        let width = u32::from_be_bytes([png[16], png[17], png[18], png[19]]);
        let tall = mtgrasp_testutil::png_with_size(&png, width, 96);
        assert!(decode_rgb(&tall, Path::new("tall.png")).is_err());
        let d = encode_depth_png_mm(&ramp(40, 30)).unwrap();
        assert!(decode_depth_png_mm(&d[..d.len() / 2], Path::new("d.png")).is_err());
        let t = encode_depth_tiff(&ramp(40, 30)).unwrap();
        assert!(decode_depth_tiff(&t[..t.len() / 2], Path::new("d.tiff")).is_err());
    }

    #[test]
    fn the_network_policy_refuses_grey_and_drops_alpha() {
        let dir = tempfile::tempdir().unwrap();
        let grey = dir.path().join("grey.png");
        image::GrayImage::new(4, 3).save(&grey).unwrap();
        assert_eq!(load_rgb(&grey).unwrap().dimensions(), (4, 3));
        let e = load_network_rgb(&grey).unwrap_err();
        assert_eq!(e.path, grey);
        assert!(e.to_string().contains("takes a colour (RGB) image"), "{e}");
        let rgba = dir.path().join("rgba.png");
        image::RgbaImage::new(4, 3).save(&rgba).unwrap();
        assert_eq!(load_network_rgb(&rgba).unwrap().dimensions(), (4, 3));
    }

    #[test]
    fn rgb_round_trip_and_corrupt_files() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = RgbImage::new(5, 4);
        img.put_pixel(1, 2, image::Rgb([10, 200, 30]));
        let png = dir.path().join("a.png");
        save_rgb(&png, &img).unwrap();
        assert_eq!(load_rgb(&png).unwrap(), img);
        assert_eq!(image_dimensions(&png).unwrap(), (5, 4));
        let jpg = dir.path().join("a.jpg");
        save_rgb(&jpg, &img).unwrap();
        assert_eq!(load_rgb(&jpg).unwrap().dimensions(), (5, 4));
        assert!(save_rgb(&dir.path().join("a.bmp"), &img).is_err());

        // truncated PNG
        let bytes = std::fs::read(&png).unwrap();
        let cut = dir.path().join("cut.png");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let e = load_rgb(&cut).unwrap_err();
        assert_eq!(e.path, cut);
        // missing
        let e = load_rgb(&dir.path().join("nope.png")).unwrap_err();
        assert!(e.path.ends_with("nope.png"));
        // truncated TIFF
        let t = dir.path().join("d.tiff");
        save_depth_tiff(&t, &ramp(20, 20)).unwrap();
        let bytes = std::fs::read(&t).unwrap();
        let cut = dir.path().join("cut.tiff");
        std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
        let e = load_depth(&cut).unwrap_err();
        assert_eq!(e.path, cut);
        assert!(load_depth(&dir.path().join("d.exr")).is_err());
    }

    #[test]
    fn holes_stats_and_inpainting() {
        let mut d = DepthImage::filled(9, 7, 1.0);
        for x in 2..7 {
            for y in 2..5 {
                d.data[y * 9 + x] = if x % 2 == 0 { 0.0 } else { f32::NAN };
            }
        }
        d.data[0] = 3.0;
        assert_eq!(d.hole_count(), 15);
        assert_eq!(d.reading_range(), Some((1.0, 3.0)));
        assert_eq!(d.reading_median(), Some(1.0));
        let f = d.inpainted().unwrap();
        assert_eq!(f.hole_count(), 0);
        assert!(f.data.iter().all(|v| (1.0..=3.0).contains(v)));
        // readings untouched
        assert_eq!(f.data[0], 3.0);
        assert_eq!(f.get(8, 6), Some(1.0));
        assert_eq!(f.get(9, 0), None);
        // nothing to fill from
        let empty = DepthImage::filled(3, 3, 0.0);
        assert_eq!(empty.inpainted().unwrap(), empty);
        assert!(empty.normalised().data.iter().all(|v| *v == 0.0));
        let bad = DepthImage {
            width: 3,
            height: 3,
            data: vec![1.0; 4],
        };
        assert!(bad.inpainted().is_err());
        assert!(bad.to_millimetres().is_err());
        assert!(DepthImage::from_vec(3, 3, vec![1.0; 8]).is_none());
    }

    #[test]
    fn normalisation_is_ggcnn_style() {
        let d = DepthImage::from_vec(4, 1, vec![1.0, 3.0, 0.0, 2.0]).unwrap();
        let n = d.normalised();
        assert_eq!(n.data, vec![-1.0, 1.0, 0.0, 0.0]);
    }

    /// The fuzz stage's JPEG seeds, cut at every length and with thousands of single-byte
    /// changes: the JPEG walk and the decoder answer, never panic (what `fuzz/run-all.sh`
    /// checks for longer, in a test that needs no fuzzer).
    #[test]
    fn damaged_seed_jpegs_never_panic_the_walk() {
        let seeds = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/colour_image");
        let p = Path::new("seed");
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as usize
        };
        let mut n_seeds = 0;
        for name in [
            "cornell-crop.jpg",
            "vmrd-photo-small.jpg",
            "regression-jpeg-7680x10240-bomb.jpg",
        ] {
            let bytes = std::fs::read(seeds.join(name)).unwrap();
            n_seeds += 1;
            for cut in 0..=bytes.len() {
                let _ = check_complete(&bytes[..cut]);
                let _ = decode_rgb(&bytes[..cut], p);
            }
            for _ in 0..3000 {
                let mut b = bytes.clone();
                for _ in 0..1 + next() % 3 {
                    let i = next() % b.len();
                    b[i] = next() as u8;
                }
                let _ = check_complete(&b);
                let _ = decode_rgb(&b, p);
            }
        }
        assert_eq!(n_seeds, 3);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn decoders_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
            let p = Path::new("fuzz");
            let _ = decode_depth_tiff(&bytes, p);
            let _ = decode_depth_png_mm(&bytes, p);
            let _ = decode_rgb(&bytes, p);
        }

        #[test]
        fn decoders_survive_damaged_files(cut in 0usize..400, flip in 0usize..400, byte in any::<u8>()) {
            let p = Path::new("fuzz");
            let d = ramp(8, 6);
            for mut bytes in [encode_depth_tiff(&d).unwrap(), encode_depth_png_mm(&d).unwrap()] {
                let n = bytes.len();
                bytes[flip % n] = byte;
                bytes.truncate(cut.min(n));
                let _ = decode_depth_tiff(&bytes, p);
                let _ = decode_depth_png_mm(&bytes, p);
            }
        }
    }
}
