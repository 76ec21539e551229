//! One photo of a photo set ([`crate::data::loaders::photos`]): decoding (PNG or JPEG), its
//! mask (a mask file or the alpha channel), the square crop around the mask, and the
//! resampling of the crop to the dataset's image sizes, composited on white.

use std::path::Path;

use anyhow::{Context, Result, bail};

/// Fraction of the crop's side that the mask's bounding box's longer side fills.
pub const FILL: f32 = 0.55;
/// Samples per output pixel and axis when resampling.
const SAMPLES: usize = 4;

/// A decoded photo as linear-in-bytes floats in [0, 1]: RGB and a mask.
pub(crate) struct Photo {
    pub(crate) width: usize,
    pub(crate) height: usize,
    /// `(H, W, 3)`.
    rgb: Vec<f32>,
    /// `(H, W)`, 1 object.
    mask: Vec<f32>,
}

pub(crate) fn is_image(p: &Path) -> bool {
    p.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .is_some_and(|e| e == "png" || e == "jpg" || e == "jpeg")
}

fn decode(path: &Path) -> Result<image::DynamicImage> {
    image::ImageReader::open(path)
        .with_context(|| format!("{}: cannot open", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("{}: cannot read", path.display()))?
        .decode()
        .with_context(|| format!("{}: truncated or corrupt image", path.display()))
}

/// Reads an image and its mask (a mask file, or the image's alpha channel).
pub(crate) fn read_photo(image_path: &Path) -> Result<Photo> {
    let img = decode(image_path)?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    let has_alpha = img.color().has_alpha();
    let rgba = img.to_rgba8();
    let rgb: Vec<f32> = rgba
        .pixels()
        .flat_map(|p| [p[0], p[1], p[2]].map(|c| f32::from(c) / 255.0))
        .collect();
    let stem = image_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let dir = image_path.parent().unwrap_or(Path::new("."));
    let candidates = [
        dir.join(format!("{stem}_mask.png")),
        dir.join("masks").join(format!("{stem}.png")),
    ];
    let mask = if let Some(mp) = candidates.iter().find(|p| p.exists()) {
        let m = decode(mp)?.to_luma8();
        if (m.width() as usize, m.height() as usize) != (width, height) {
            bail!(
                "{}: mask is {}x{} but its image {} is {width}x{height}",
                mp.display(),
                m.width(),
                m.height(),
                image_path.display()
            );
        }
        m.pixels().map(|p| f32::from(p[0]) / 255.0).collect()
    } else if has_alpha {
        rgba.pixels().map(|p| f32::from(p[3]) / 255.0).collect()
    } else {
        bail!(
            "{}: no mask ({} or masks/{stem}.png) and no alpha channel",
            image_path.display(),
            candidates[0].display()
        );
    };
    Ok(Photo {
        width,
        height,
        rgb,
        mask,
    })
}

impl Photo {
    /// Bilinear sample at continuous pixel coordinates (centres at k + 0.5): RGB and mask,
    /// white and 0 outside the photo.
    fn sample(&self, x: f32, y: f32) -> ([f32; 3], f32) {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let mut rgb = [0.0f32; 3];
        let mut m = 0.0f32;
        for (dy, wy) in [(0, 1.0 - ty), (1, ty)] {
            for (dx, wx) in [(0, 1.0 - tx), (1, tx)] {
                let (px, py) = (x0 as i64 + dx, y0 as i64 + dy);
                let w = wx * wy;
                if px < 0 || py < 0 || px >= self.width as i64 || py >= self.height as i64 {
                    rgb.iter_mut().for_each(|c| *c += w);
                    continue;
                }
                let i = py as usize * self.width + px as usize;
                for (c, v) in rgb.iter_mut().zip(&self.rgb[i * 3..i * 3 + 3]) {
                    *c += w * v;
                }
                m += w * self.mask[i];
            }
        }
        (rgb, m)
    }

    /// The square crop `(x0, y0, side)` around the mask's bounding box.
    pub(crate) fn crop(&self) -> Option<(f32, f32, f32)> {
        let (mut lo, mut hi) = ([usize::MAX; 2], [0usize; 2]);
        for y in 0..self.height {
            for x in 0..self.width {
                if self.mask[y * self.width + x] >= 0.5 {
                    lo = [lo[0].min(x), lo[1].min(y)];
                    hi = [hi[0].max(x + 1), hi[1].max(y + 1)];
                }
            }
        }
        if lo[0] == usize::MAX {
            return None;
        }
        let side = (hi[0] - lo[0]).max(hi[1] - lo[1]) as f32 / FILL;
        let cx = (lo[0] + hi[0]) as f32 * 0.5;
        let cy = (lo[1] + hi[1]) as f32 * 0.5;
        Some((cx - side * 0.5, cy - side * 0.5, side))
    }

    /// Resamples the crop to `size x size`: RGB composited on white, and the mask.
    pub(crate) fn resample(&self, crop: (f32, f32, f32), size: usize) -> (Vec<f32>, Vec<f32>) {
        let (x0, y0, side) = crop;
        let step = side / size as f32;
        let mut rgb = vec![0.0f32; size * size * 3];
        let mut mask = vec![0.0f32; size * size];
        let w = 1.0 / (SAMPLES * SAMPLES) as f32;
        for v in 0..size {
            for u in 0..size {
                let i = v * size + u;
                for sy in 0..SAMPLES {
                    for sx in 0..SAMPLES {
                        let x = x0 + (u as f32 + (sx as f32 + 0.5) / SAMPLES as f32) * step;
                        let y = y0 + (v as f32 + (sy as f32 + 0.5) / SAMPLES as f32) * step;
                        let (c, m) = self.sample(x, y);
                        for ch in 0..3 {
                            rgb[i * 3 + ch] += w * (m * c[ch] + (1.0 - m));
                        }
                        mask[i] += w * m;
                    }
                }
            }
        }
        (rgb, mask)
    }
}
