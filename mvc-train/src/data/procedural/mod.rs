//! Procedural objects of the paper's three ShapeNet categories (chair, car, airplane), built
//! from closed primitives with per-part colours, deterministic from a seed.
//!
//! Each generator draws a style and its proportions (so one category spans a wide range of
//! shapes), builds the parts in its own units, and normalises the result ShapeNet-style
//! ([`Mesh::normalize`]): bounding-box centre at the origin, diagonal 2. The canonical frame is
//! the one of [`mvc_infer::geometry`]: y up, the object's front facing +z (a chair's seat edge,
//! a car's and an airplane's nose), so the camera at azimuth 0 sees the front.

mod airfoil;
pub mod airplane;
pub mod car;
pub mod chair;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::mesh::Mesh;
use super::rng::{self, Rng};

/// An object category of the built-in benchmark.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Category {
    /// Chairs: seat, back, legs or base, optional arms.
    Chair,
    /// Cars: body, cabin, wheels, lights.
    Car,
    /// Airplanes: fuselage, wings, tail fin and stabilisers, optional engines.
    Airplane,
}

impl Category {
    /// All categories.
    pub const ALL: [Category; 3] = [Category::Chair, Category::Car, Category::Airplane];

    /// The lowercase name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Category::Chair => "chair",
            Category::Car => "car",
            Category::Airplane => "airplane",
        }
    }

    /// A new object of this category drawn from `rng`, normalised.
    ///
    /// # Errors
    /// Only if a generator produced a degenerate mesh (a bug; the tests draw many).
    pub fn generate(self, rng: &mut Rng) -> Result<Mesh> {
        let mut mesh = match self {
            Category::Chair => chair::build(rng),
            Category::Car => car::build(rng),
            Category::Airplane => airplane::build(rng),
        };
        mesh.normalize()?;
        Ok(mesh)
    }
}

/// `base` with each channel moved by up to `jitter`, kept in [0, 1].
pub(crate) fn jittered(rng: &mut Rng, base: [f32; 3], jitter: f32) -> [f32; 3] {
    base.map(|c| (c + rng::uniform(rng, -jitter, jitter)).clamp(0.02, 0.98))
}

/// One of `palette`'s colours, jittered.
pub(crate) fn pick_colour(rng: &mut Rng, palette: &[[f32; 3]], jitter: f32) -> [f32; 3] {
    let base = palette[rng::index(rng, palette.len())];
    jittered(rng, base, jitter)
}

/// A saturated colour of random hue (paint).
pub(crate) fn paint(rng: &mut Rng) -> [f32; 3] {
    let h = rng::uniform(rng, 0.0, 6.0);
    let s = rng::uniform(rng, 0.45, 0.9);
    let v = rng::uniform(rng, 0.45, 0.95);
    let x = 1.0 - ((h % 2.0) - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [r, g, b].map(|c| v * (1.0 - s + s * c))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::rng::{Purpose, stream};

    #[test]
    fn every_category_makes_valid_varied_normalised_objects() {
        for cat in Category::ALL {
            let mut volumes = Vec::new();
            for i in 0..40 {
                let m = cat.generate(&mut stream(11, Purpose::Shape, i)).unwrap();
                m.validate().unwrap();
                let (lo, hi) = m.bounds().unwrap();
                assert!(((hi - lo).norm() - 2.0).abs() < 1e-4);
                assert!(lo.x >= -1.0 && hi.x <= 1.0 && lo.y >= -1.0 && hi.z <= 1.0);
                let v = m.signed_volume();
                assert!(v > 0.0, "{cat:?} {i}: volume {v}");
                assert!(
                    m.triangles.len() < 20_000,
                    "{cat:?} {i}: {} triangles",
                    m.triangles.len()
                );
                volumes.push(v);
            }
            let (mn, mx) = volumes
                .iter()
                .fold((f32::MAX, 0.0f32), |(a, b), &v| (a.min(v), b.max(v)));
            assert!(mx > 1.5 * mn, "{cat:?}: volumes {mn}..{mx} vary too little");
            // Same seed, same object.
            let a = cat.generate(&mut stream(5, Purpose::Shape, 2)).unwrap();
            let b = cat.generate(&mut stream(5, Purpose::Shape, 2)).unwrap();
            assert_eq!(a, b);
        }
    }
}
