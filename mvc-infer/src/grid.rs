//! The voxel grid and its trilinear sampling, with zero padding outside.
//!
//! # Layout and coordinates
//!
//! A grid of `G` cells a side covers the shape-frame cube [-1, 1]^3. Its values are stored in
//! one slice of `G^3` numbers in C order with shape `(G, G, G)` indexed `[z][y][x]` (x varies
//! fastest): cell `(i, j, k)` (x, y, z indices) is at `(k * G + j) * G + i`. This is the layout
//! of a PyTorch `(D, H, W)` volume sampled by `grid_sample` with `(x, y, z)` coordinates.
//!
//! Sampling follows `grid_sample(..., align_corners=True, padding_mode="zeros")`: coordinate
//! -1 is the centre of the first cell and +1 the centre of the last, so a shape-frame coordinate
//! `c` has the continuous index `g = (c + 1) (G - 1) / 2`, and cell `i` is centred at
//! `c = -1 + 2 i / (G - 1)`.
//!
//! ```text
//!   c:   -1                                   +1
//!         |-------|-------|-- ... --|-------|
//!   g:    0       1       2        G-2     G-1     cell centres; corners beyond read 0
//! ```
//!
//! A sample reads the 8 cells around it with weights `(1 - f) or f` per axis (`f` the fractional
//! part of `g`); a corner outside the grid contributes 0 (zero padding). The interpolant is
//! continuous and piecewise trilinear: its spatial gradient jumps where a sample crosses a cell
//! face (integer `g`), and is zero where all 8 corners are outside.

use crate::error::{Error, Input, check_finite, check_len};
use crate::geometry::Vec3;

/// The occupancy (in `[0, 1]`) of an occupancy byte (`255` = 1, the int8 shape network's
/// output): `byte * (1 / 255)`, the one conversion of [`u8`] grids and
/// [`crate::shape::occupancy_to_f32`].
#[inline(always)]
pub fn byte_occupancy(byte: u8) -> f32 {
    f32::from(byte) * (1.0 / 255.0)
}

/// What a grid may hold: `f32` values, or occupancy bytes read through [`byte_occupancy`]
/// (so a device can run the f32 consistency loss and refinement on the int8 shape network's
/// output without a `4 G^3`-byte float copy of it).
pub trait Voxel: Copy + sealed::Sealed {
    /// The value as f32.
    fn value(self) -> f32;
    /// Checks a grid's values.
    ///
    /// # Errors
    /// [`Error::NonFinite`] for a NaN or infinite f32.
    fn check(values: &[Self]) -> Result<(), Error>;
}

impl Voxel for f32 {
    #[inline(always)]
    fn value(self) -> f32 {
        self
    }
    fn check(values: &[f32]) -> Result<(), Error> {
        check_finite(values, Input::Grid)
    }
}

impl Voxel for u8 {
    #[inline(always)]
    fn value(self) -> f32 {
        byte_occupancy(self)
    }
    fn check(_: &[u8]) -> Result<(), Error> {
        Ok(())
    }
}

mod sealed {
    /// Only `f32` and `u8` grids.
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for u8 {}
}

/// A validated, read-only view of a cubic grid of finite values (see the module docs): `f32`
/// values, or occupancy bytes ([`Voxel`]).
#[derive(Clone, Copy, Debug)]
pub struct Grid<'a, V: Voxel = f32> {
    values: &'a [V],
    size: usize,
    /// `(G - 1) / 2`: continuous index per shape-frame unit.
    scale: f32,
}

/// Where a sample falls: the lower corner's integer index per axis and the fractional offsets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Cell {
    /// Lower corner, x, y, z indices (may be -1 or G - 1 at the border).
    pub(crate) base: [i32; 3],
    /// Fractional offsets in [0, 1) per axis.
    pub(crate) frac: [f32; 3],
}

/// One trilinear sample: the value, its spatial gradient, and the 8 corners that made it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// The interpolated value.
    pub value: f32,
    /// The gradient of the value with respect to the shape-frame position (per shape-frame
    /// unit, not per cell).
    pub gradient: Vec3,
    /// The corners: for corner `c = dx + 2 dy + 4 dz` (`dx, dy, dz` in {0, 1}), its flat index
    /// in the grid (`None` outside, where it reads 0) and its weight.
    pub corners: [(Option<usize>, f32); 8],
}

impl<'a, V: Voxel> Grid<'a, V> {
    /// A grid of `size` cells a side over `values` (`size^3` of them, see the module docs).
    ///
    /// # Errors
    /// [`Error::GridTooSmall`] for `size < 2`, [`Error::BufferSize`] for a wrong length,
    /// [`Error::NonFinite`] for a NaN or infinite value.
    pub fn new(values: &'a [V], size: usize) -> Result<Grid<'a, V>, Error> {
        if size < 2 {
            return Err(Error::GridTooSmall { size });
        }
        let cells = size
            .checked_mul(size)
            .and_then(|s| s.checked_mul(size))
            .ok_or(Error::BufferSize {
                input: Input::Grid,
                expected: usize::MAX,
                actual: values.len(),
            })?;
        check_len(values.len(), cells, Input::Grid)?;
        V::check(values)?;
        Ok(Grid {
            values,
            size,
            scale: (size - 1) as f32 * 0.5,
        })
    }

    /// The number of cells a side, `G`.
    pub fn size(&self) -> usize {
        self.size
    }

    /// The values, `G^3` of them.
    pub fn values(&self) -> &'a [V] {
        self.values
    }

    /// Continuous index per shape-frame unit, `(G - 1) / 2`.
    pub(crate) fn scale(&self) -> f32 {
        self.scale
    }

    /// The cell a shape-frame point falls in, or `None` if all 8 of its corners are outside
    /// (the sample reads 0 and has zero gradient).
    #[inline(always)]
    pub(crate) fn locate(&self, p: Vec3) -> Option<Cell> {
        locate(self.scale, self.size, p)
    }

    /// Whether a cell's 8 corners are all inside the grid (so no padding check is needed).
    #[inline(always)]
    pub(crate) fn interior(&self, c: &Cell) -> bool {
        let last = self.size as i32 - 2;
        c.base.iter().all(|&b| (0..=last).contains(&b))
    }

    /// Flat index of the lower corner of an interior cell.
    #[inline(always)]
    pub(crate) fn flat(&self, c: &Cell) -> usize {
        let g = self.size;
        (c.base[2] as usize * g + c.base[1] as usize) * g + c.base[0] as usize
    }

    /// The 8 corner values of a cell (0 outside), in corner order `dx + 2 dy + 4 dz`.
    #[inline(always)]
    pub(crate) fn corner_values(&self, c: &Cell) -> [f32; 8] {
        let g = self.size;
        if self.interior(c) {
            let b = self.flat(c);
            let (sy, sz) = (g, g * g);
            // In range: interior() bounds every corner index by G^3 - 1 (`get`, so that the
            // compiler, which cannot see it, links no panic path).
            let at = |i: usize| self.values.get(i).map_or(0.0, |x| x.value());
            debug_assert!(
                b + sz + sy + 1 < self.values.len(),
                "interior cell in the grid"
            );
            return [
                at(b),
                at(b + 1),
                at(b + sy),
                at(b + sy + 1),
                at(b + sz),
                at(b + sz + 1),
                at(b + sz + sy),
                at(b + sz + sy + 1),
            ];
        }
        let mut out = [0.0; 8];
        for (corner, o) in out.iter_mut().enumerate() {
            if let Some(x) = self
                .corner_index(c, corner)
                .and_then(|i| self.values.get(i))
            {
                *o = x.value();
            }
        }
        out
    }

    /// Flat index of corner `corner` (`dx + 2 dy + 4 dz`) of a cell, or `None` outside.
    #[inline(always)]
    pub(crate) fn corner_index(&self, c: &Cell, corner: usize) -> Option<usize> {
        let g = self.size as i32;
        let i = c.base[0] + (corner & 1) as i32;
        let j = c.base[1] + ((corner >> 1) & 1) as i32;
        let k = c.base[2] + ((corner >> 2) & 1) as i32;
        let inside = |v: i32| (0..g).contains(&v);
        (inside(i) && inside(j) && inside(k))
            .then(|| ((k as usize * self.size + j as usize) * self.size) + i as usize)
    }

    /// The trilinear sample at shape-frame point `p`: value, spatial gradient and corners.
    pub fn sample(&self, p: Vec3) -> Sample {
        let Some(cell) = self.locate(p) else {
            return Sample {
                value: 0.0,
                gradient: Vec3::ZERO,
                corners: [(None, 0.0); 8],
            };
        };
        let v = self.corner_values(&cell);
        let w = corner_weights(cell.frac);
        let mut corners = [(None, 0.0); 8];
        for (c, slot) in corners.iter_mut().enumerate() {
            *slot = (self.corner_index(&cell, c), w[c]);
        }
        let (value, dg) = interpolate(&v, cell.frac);
        Sample {
            value,
            gradient: dg * self.scale,
            corners,
        }
    }
}

/// [`Grid::locate`] for a grid of `size` cells a side and `scale = (size - 1) / 2` (also
/// what `consistency_lanes` reads its padded grid with).
#[inline(always)]
pub(crate) fn locate(scale: f32, size: usize, p: Vec3) -> Option<Cell> {
    let g = [
        (p.x + 1.0) * scale,
        (p.y + 1.0) * scale,
        (p.z + 1.0) * scale,
    ];
    let hi = (size - 1) as f32;
    // Some corner is inside iff -1 < g < G - 1 + 1 on every axis (NaN fails too).
    if !g.iter().all(|&v| v > -1.0 && v < hi + 1.0) {
        return None;
    }
    // Floor by truncation (the values are in (-1, G), so `as i32` is exact and in range).
    let fl = g.map(|v| {
        let t = v as i32;
        t - i32::from(v < t as f32)
    });
    Some(Cell {
        base: fl,
        frac: [
            g[0] - fl[0] as f32,
            g[1] - fl[1] as f32,
            g[2] - fl[2] as f32,
        ],
    })
}

/// The 8 trilinear weights of fractional offsets `f`, in corner order `dx + 2 dy + 4 dz`.
#[inline(always)]
pub(crate) fn corner_weights(f: [f32; 3]) -> [f32; 8] {
    let [fx, fy, fz] = f;
    let (gx, gy, gz) = (1.0 - fx, 1.0 - fy, 1.0 - fz);
    let (a, b, c, d) = (gy * gz, fy * gz, gy * fz, fy * fz);
    [
        gx * a,
        fx * a,
        gx * b,
        fx * b,
        gx * c,
        fx * c,
        gx * d,
        fx * d,
    ]
}

/// The trilinear blend's first two steps: along x the four edges `[e00, e10, e01, e11]`,
/// then along y the two faces `[f0, f1]` ([`interpolate`] and [`interpolate_value`] share
/// them, so their values are the same bits).
#[inline(always)]
fn edges_and_faces(v: &[f32; 8], f: [f32; 3]) -> ([f32; 4], [f32; 2]) {
    let [fx, fy, _] = f;
    let e00 = v[0] + fx * (v[1] - v[0]);
    let e10 = v[2] + fx * (v[3] - v[2]);
    let e01 = v[4] + fx * (v[5] - v[4]);
    let e11 = v[6] + fx * (v[7] - v[6]);
    let f0 = e00 + fy * (e10 - e00);
    let f1 = e01 + fy * (e11 - e01);
    ([e00, e10, e01, e11], [f0, f1])
}

/// Trilinear interpolation of corner values `v` at offsets `f`: the value and its gradient
/// with respect to the continuous index (per cell).
#[inline(always)]
pub(crate) fn interpolate(v: &[f32; 8], f: [f32; 3]) -> (f32, Vec3) {
    let [_, fy, fz] = f;
    // Along x first: four edges; then y: two faces, then z.
    let ([e00, e10, e01, e11], [f0, f1]) = edges_and_faces(v, f);
    let value = f0 + fz * (f1 - f0);
    // d/dz: f1 - f0. d/dy: blend of the y-differences. d/dx: blend of the x-differences.
    let dz = f1 - f0;
    let dy = (e10 - e00) + fz * ((e11 - e01) - (e10 - e00));
    let dx0 = (v[1] - v[0]) + fy * ((v[3] - v[2]) - (v[1] - v[0]));
    let dx1 = (v[5] - v[4]) + fy * ((v[7] - v[6]) - (v[5] - v[4]));
    let dx = dx0 + fz * (dx1 - dx0);
    (value, Vec3::new(dx, dy, dz))
}

/// The value of [`interpolate`] alone, without the gradient (wasm32's loss pass,
/// `consistency::sweep_body`).
#[cfg(any(target_arch = "wasm32", test))]
#[inline(always)]
pub(crate) fn interpolate_value(v: &[f32; 8], f: [f32; 3]) -> f32 {
    let (_, [f0, f1]) = edges_and_faces(v, f);
    f0 + f[2] * (f1 - f0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_value_alone_is_interpolate_s_value() {
        let mut x = 0x2545_f491_u32;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            (x >> 8) as f32 / (1 << 24) as f32 * 2.0 - 0.5
        };
        for _ in 0..10_000 {
            let v: [f32; 8] = core::array::from_fn(|_| next());
            let f = [next(), next(), next()];
            assert_eq!(
                interpolate_value(&v, f).to_bits(),
                interpolate(&v, f).0.to_bits()
            );
        }
    }

    fn ramp(g: usize) -> [f32; 64] {
        // values[x + 4y + 16z] = x + 10 y + 100 z on a 4^3 grid.
        let mut v = [0.0; 64];
        for (n, val) in v.iter_mut().enumerate() {
            let (i, j, k) = (n % g, (n / g) % g, n / (g * g));
            *val = i as f32 + 10.0 * j as f32 + 100.0 * k as f32;
        }
        v
    }

    #[test]
    fn cell_centres_read_their_values() {
        let v = ramp(4);
        let grid = Grid::new(&v, 4).unwrap();
        // Cell (1, 2, 3) is centred at c = -1 + 2 i / 3.
        let c = |i: f32| -1.0 + 2.0 * i / 3.0;
        let s = grid.sample(Vec3::new(c(1.0), c(2.0), c(3.0)));
        assert!((s.value - 321.0).abs() < 1e-3, "{}", s.value);
        let s = grid.sample(Vec3::new(-1.0, -1.0, -1.0));
        assert!(s.value.abs() < 1e-6);
    }

    #[test]
    fn linear_field_is_reproduced_with_its_gradient() {
        let v = ramp(4);
        let grid = Grid::new(&v, 4).unwrap();
        let p = Vec3::new(0.1, -0.2, 0.3);
        let s = grid.sample(p);
        let g = |c: f32| (c + 1.0) * 1.5;
        let expected = g(0.1) + 10.0 * g(-0.2) + 100.0 * g(0.3);
        assert!((s.value - expected).abs() < 1e-3);
        assert!((s.gradient - Vec3::new(1.5, 15.0, 150.0)).norm() < 1e-3);
        let wsum: f32 = s.corners.iter().map(|c| c.1).sum();
        assert!((wsum - 1.0).abs() < 1e-6);
        let recon: f32 = s
            .corners
            .iter()
            .map(|&(i, w)| i.map_or(0.0, |i| v[i] * w))
            .sum();
        assert!((recon - s.value).abs() < 1e-3);
    }

    #[test]
    fn zero_padding_outside() {
        let v = [1.0f32; 8];
        let grid = Grid::new(&v, 2).unwrap();
        // Half a cell beyond the last centre: halfway between a 1 and a padded 0.
        let s = grid.sample(Vec3::new(2.0, 0.0, 0.0));
        assert!((s.value - 0.5).abs() < 1e-6, "{}", s.value);
        assert!((s.gradient.x + 0.5).abs() < 1e-6);
        let far = grid.sample(Vec3::new(3.5, 0.0, 0.0));
        assert_eq!(far.value, 0.0);
        assert!(grid.sample(Vec3::new(f32::NAN, 0.0, 0.0)).value == 0.0);
        assert!(grid.sample(Vec3::new(1e30, -1e30, 0.0)).value == 0.0);
    }

    #[test]
    fn byte_grids_read_as_their_float_copies() {
        let bytes: std::vec::Vec<u8> = (0..64u32).map(|i| (i * 37 % 256) as u8).collect();
        let floats: std::vec::Vec<f32> = bytes.iter().map(|&b| byte_occupancy(b)).collect();
        let (gb, gf) = (
            Grid::new(&bytes, 4).unwrap(),
            Grid::new(&floats, 4).unwrap(),
        );
        for p in [
            Vec3::new(0.1, -0.2, 0.3),
            Vec3::new(-1.2, 0.9, 1.1),
            Vec3::new(0.99, 0.99, -0.99),
        ] {
            assert_eq!(gb.sample(p), gf.sample(p));
        }
        assert_eq!(byte_occupancy(255), 1.0);
        assert_eq!(byte_occupancy(0), 0.0);
        assert!((byte_occupancy(128) - 128.0 / 255.0).abs() < 1e-7);
    }

    #[test]
    fn bad_grids_are_errors() {
        assert_eq!(
            Grid::new(&[0.0], 1).unwrap_err(),
            Error::GridTooSmall { size: 1 }
        );
        assert!(matches!(
            Grid::new(&[0.0; 7], 2),
            Err(Error::BufferSize { .. })
        ));
        let mut v = [0.0; 8];
        v[3] = f32::NAN;
        assert!(matches!(Grid::new(&v, 2), Err(Error::NonFinite { .. })));
        assert!(Grid::<f32>::new(&[], usize::MAX).is_err());
    }
}
