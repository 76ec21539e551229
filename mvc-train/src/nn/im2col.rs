//! im2col and col2im for the 3x3 (2-D) and 3x3x3 (3-D) convolutions with padding 1, over a
//! range of output planes so that a 3-D convolution can work slab by slab in cache.
//!
//! A volume is `(channels, depth, side, side)`, C order; a 2-D image is a volume of depth 1
//! with a kernel of depth 1. For output planes `z0..z1` the column matrix has one row per
//! `(channel, kz, ky, kx)` (that order, matching a PyTorch weight `(cout, cin, [kd,] 3, 3)`
//! read as `(cout, cin kd 9)`) and one column per output position `(z, y, x)` of the slab:
//! `cols[r][(z - z0) side^2 + y side + x] = input[ci][z + kz - pad][y + ky - 1][x + kx - 1]`,
//! 0 outside (`pad` = 1 for a depth-3 kernel, 0 for depth 1).

/// The geometry of one im2col: the input volume, the kernel depth and the output planes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Patches {
    /// Input channels.
    pub channels: usize,
    /// Input depth (1 for 2-D).
    pub depth: usize,
    /// Input height and width.
    pub side: usize,
    /// Kernel depth: 1 (2-D) or 3 (3-D).
    pub kernel_depth: usize,
    /// First output plane.
    pub z0: usize,
    /// One past the last output plane.
    pub z1: usize,
}

impl Patches {
    /// Rows of the column matrix: `channels * kernel_depth * 9`.
    pub fn rows(&self) -> usize {
        self.channels * self.kernel_depth * 9
    }

    /// Columns of the column matrix: the slab's output positions.
    pub fn cols(&self) -> usize {
        (self.z1 - self.z0) * self.side * self.side
    }

    /// The source plane for output plane `z` and kernel offset `kz`, if inside the volume.
    fn source_plane(&self, z: usize, kz: usize) -> Option<usize> {
        let pad = self.kernel_depth / 2;
        (z + kz).checked_sub(pad).filter(|&s| s < self.depth)
    }
}

/// Copies `src` shifted by `kx - 1` into `dst` (`dst[x] = src[x + kx - 1]`, 0 outside).
fn shifted_copy(dst: &mut [f32], src: &[f32], kx: usize) {
    let n = dst.len();
    match kx {
        0 => {
            dst[0] = 0.0;
            dst[1..].copy_from_slice(&src[..n - 1]);
        }
        1 => dst.copy_from_slice(src),
        _ => {
            dst[..n - 1].copy_from_slice(&src[1..]);
            dst[n - 1] = 0.0;
        }
    }
}

/// Adds `src` into `dst` shifted back: `dst[x + kx - 1] += src[x]` where inside.
fn shifted_add(dst: &mut [f32], src: &[f32], kx: usize) {
    let n = dst.len();
    let (d, s) = match kx {
        0 => (&mut dst[..n - 1], &src[1..]),
        1 => (&mut dst[..], src),
        _ => (&mut dst[1..], &src[..n - 1]),
    };
    d.iter_mut().zip(s).for_each(|(d, s)| *d += s);
}

/// Fills `cols` (`rows x cols` of [`Patches`], row-major) from `input`.
///
/// # Panics
/// If a slice is shorter than its shape.
pub fn im2col(cols: &mut [f32], input: &[f32], p: Patches) {
    let n = p.side;
    let (plane, vol, width) = (n * n, p.depth * n * n, p.cols());
    for ci in 0..p.channels {
        for kz in 0..p.kernel_depth {
            for ky in 0..3 {
                for kx in 0..3 {
                    let r = ((ci * p.kernel_depth + kz) * 3 + ky) * 3 + kx;
                    let row = &mut cols[r * width..(r + 1) * width];
                    for z in p.z0..p.z1 {
                        let dst = &mut row[(z - p.z0) * plane..(z - p.z0 + 1) * plane];
                        let Some(sz) = p.source_plane(z, kz) else {
                            dst.fill(0.0);
                            continue;
                        };
                        let src = &input[ci * vol + sz * plane..ci * vol + (sz + 1) * plane];
                        for y in 0..n {
                            let d = &mut dst[y * n..(y + 1) * n];
                            match (y + ky).checked_sub(1).filter(|&sy| sy < n) {
                                Some(sy) => shifted_copy(d, &src[sy * n..(sy + 1) * n], kx),
                                None => d.fill(0.0),
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The adjoint of [`im2col`]: adds every column entry back into the input position it was
/// read from (`d_input += col2im(cols)`).
///
/// # Panics
/// If a slice is shorter than its shape.
pub fn col2im_add(d_input: &mut [f32], cols: &[f32], p: Patches) {
    let n = p.side;
    let (plane, vol, width) = (n * n, p.depth * n * n, p.cols());
    for ci in 0..p.channels {
        for kz in 0..p.kernel_depth {
            for ky in 0..3 {
                for kx in 0..3 {
                    let r = ((ci * p.kernel_depth + kz) * 3 + ky) * 3 + kx;
                    let row = &cols[r * width..(r + 1) * width];
                    for z in p.z0..p.z1 {
                        let Some(sz) = p.source_plane(z, kz) else {
                            continue;
                        };
                        let src = &row[(z - p.z0) * plane..(z - p.z0 + 1) * plane];
                        let dst = &mut d_input[ci * vol + sz * plane..ci * vol + (sz + 1) * plane];
                        for y in 0..n {
                            if let Some(sy) = (y + ky).checked_sub(1).filter(|&sy| sy < n) {
                                shifted_add(
                                    &mut dst[sy * n..(sy + 1) * n],
                                    &src[y * n..(y + 1) * n],
                                    kx,
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `<im2col(x), c> = <x, col2im(c)>`: the two are adjoint (checked exactly on integers).
    #[test]
    fn col2im_is_the_adjoint_of_im2col() {
        for &(channels, depth, side, kd, z0, z1) in
            &[(2, 1, 4, 1, 0, 1), (2, 4, 3, 3, 1, 3), (1, 3, 1, 3, 0, 3)]
        {
            let p = Patches {
                channels,
                depth,
                side,
                kernel_depth: kd,
                z0,
                z1,
            };
            let x: Vec<f32> = (0..channels * depth * side * side)
                .map(|i| (i % 7) as f32 - 3.0)
                .collect();
            let c: Vec<f32> = (0..p.rows() * p.cols())
                .map(|i| (i % 5) as f32 - 2.0)
                .collect();
            let mut cols = vec![f32::NAN; c.len()];
            im2col(&mut cols, &x, p);
            let mut back = vec![0.0; x.len()];
            col2im_add(&mut back, &c, p);
            let lhs: f32 = cols.iter().zip(&c).map(|(a, b)| a * b).sum();
            let rhs: f32 = x.iter().zip(&back).map(|(a, b)| a * b).sum();
            assert_eq!(lhs, rhs);
        }
    }

    #[test]
    fn centre_tap_is_the_input() {
        let p = Patches {
            channels: 1,
            depth: 1,
            side: 3,
            kernel_depth: 1,
            z0: 0,
            z1: 1,
        };
        let x: Vec<f32> = (1..=9).map(|v| v as f32).collect();
        let mut cols = vec![0.0; 81];
        im2col(&mut cols, &x, p);
        assert_eq!(&cols[4 * 9..5 * 9], &x[..]);
        // Tap (ky, kx) = (0, 0) reads the up-left neighbour.
        assert_eq!(&cols[..9], &[0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 0.0, 4.0, 5.0]);
    }
}
