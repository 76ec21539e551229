//! Checks of a converted object's ground-truth voxels against the object itself: a *hollow*
//! voxelization (a polygon soup, double-sided faces or faces wound inconsistently defeat the
//! inside test of [`super::voxelize`], leaving only the surface layer) encloses empty cells
//! that no path of empty cells joins to the grid's border, in the mesh's surface voxelized
//! conservatively (so that no gap lets the outside in, [`enclosed_by_surface`]); voxels *far from the silhouettes* (parts lost or
//! invented) render, from the instance's own cameras, to masks unlike the mesh's.

use mvc_infer::grid::Grid;

use super::dataset::Instance;
use super::mesh::Mesh;
use super::voxelize::voxelize_with;
use crate::render_voxels;

/// What to do with an object whose voxels fail a check (`mvc data meshes --voxel-check`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum VoxelCheck {
    /// Keep it, and list it with the reason in the summary.
    #[default]
    Warn,
    /// Leave it out, with the reason in the summary.
    Skip,
    /// Fill the enclosed empty cells of a hollow voxelization (then check again, and list
    /// what still fails).
    Fill,
    /// No check.
    Off,
}

/// A hollow voxelization: more than this fraction of the enclosed volume is empty.
pub const HOLLOW_LIMIT: f32 = 0.2;
/// Voxels far from the silhouettes: a mean IoU below this between the voxels' masks and the
/// mesh's.
pub const SILHOUETTE_LIMIT: f32 = 0.6;

/// The measures of one object's voxels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quality {
    /// Empty cells enclosed by occupied ones, as a fraction of the enclosed volume (occupied
    /// plus enclosed empty cells).
    pub cavity_fraction: f32,
    /// Mean IoU over the views of the voxels' silhouette and the mesh's mask.
    pub silhouette_iou: f32,
}

impl Quality {
    /// What is wrong, each a short reason (empty when the voxels pass).
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        if self.cavity_fraction > HOLLOW_LIMIT {
            p.push(format!(
                "hollow voxels: {:.0}% of the enclosed volume is empty (a polygon soup or inconsistently wound faces?)",
                100.0 * self.cavity_fraction
            ));
        }
        if self.silhouette_iou < SILHOUETTE_LIMIT {
            p.push(format!(
                "voxels far from the silhouettes: mean IoU {:.2} of their renders with the mesh's masks",
                self.silhouette_iou
            ));
        }
        p
    }
}

/// The empty cells of a `[z][y][x]` grid of side `g` that no 6-connected path of empty cells
/// joins to the border: `true` for each such cell.
pub fn enclosed(voxels: &[f32], g: usize) -> Vec<bool> {
    let idx = |x: usize, y: usize, z: usize| (z * g + y) * g + x;
    let mut outside = vec![false; voxels.len()];
    let mut stack = Vec::new();
    for z in 0..g {
        for y in 0..g {
            for x in 0..g {
                let border = [x, y, z].iter().any(|&c| c == 0 || c == g - 1);
                let i = idx(x, y, z);
                if border && voxels[i] < 0.5 {
                    outside[i] = true;
                    stack.push((x, y, z));
                }
            }
        }
    }
    while let Some((x, y, z)) = stack.pop() {
        let mut visit = |x: usize, y: usize, z: usize| {
            let i = idx(x, y, z);
            if !outside[i] && voxels[i] < 0.5 {
                outside[i] = true;
                stack.push((x, y, z));
            }
        };
        if x > 0 {
            visit(x - 1, y, z);
        }
        if x + 1 < g {
            visit(x + 1, y, z);
        }
        if y > 0 {
            visit(x, y - 1, z);
        }
        if y + 1 < g {
            visit(x, y + 1, z);
        }
        if z > 0 {
            visit(x, y, z - 1);
        }
        if z + 1 < g {
            visit(x, y, z + 1);
        }
    }
    voxels
        .iter()
        .zip(&outside)
        .map(|(&v, &o)| v < 0.5 && !o)
        .collect()
}

/// The cells of `mesh` (normalised) that its surface encloses: empty cells of its surface
/// voxelized conservatively (every cell whose whole cube meets a triangle, which no 6-connected
/// path of empty cells can cross) that no such path joins to the border.
pub fn enclosed_by_surface(mesh: &Mesh, g: usize) -> Vec<bool> {
    enclosed(&voxelize_with(mesh, g, 0.5), g)
}

/// `voxels` with the cells `mesh`'s surface encloses filled ([`enclosed_by_surface`]).
pub fn fill_enclosed(mesh: &Mesh, voxels: &[f32], g: usize) -> Vec<f32> {
    voxels
        .iter()
        .zip(enclosed_by_surface(mesh, g))
        .map(|(&v, e)| if e { 1.0 } else { v })
        .collect()
}

/// The measures of `voxels` (`[z][y][x]`, side `g`) of `mesh` against the mesh's surface and
/// the views of `inst` (their masks and true poses; views without a pose are left out).
pub fn assess(mesh: &Mesh, voxels: &[f32], g: usize, inst: &Instance) -> Quality {
    let inside = enclosed_by_surface(mesh, g);
    let occupied = voxels.iter().filter(|&&v| v >= 0.5).count();
    let cavities = voxels
        .iter()
        .zip(&inside)
        .filter(|(v, e)| **e && **v < 0.5)
        .count();
    let cavity_fraction = cavities as f32 / (cavities + occupied).max(1) as f32;
    let (mut sum, mut n) = (0.0f32, 0usize);
    if let Ok(grid) = Grid::new(voxels, g) {
        for v in &inst.views {
            let Some(pose) = v.true_pose else { continue };
            let img = render_voxels::render(&grid, &v.intrinsics, &pose, 0.5);
            let (mut inter, mut union) = (0usize, 0usize);
            for (px, &m) in img.data.chunks_exact(3).zip(&v.mask) {
                let ours = px != [255, 255, 255];
                let theirs = m >= 0.5;
                inter += usize::from(ours && theirs);
                union += usize::from(ours || theirs);
            }
            sum += if union == 0 {
                1.0
            } else {
                inter as f32 / union as f32
            };
            n += 1;
        }
    }
    Quality {
        cavity_fraction,
        silhouette_iou: if n == 0 { 1.0 } else { sum / n as f32 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cube shell of side `a..=b` (hollow inside) in a grid of side `g`.
    fn shell(g: usize, a: usize, b: usize) -> Vec<f32> {
        let mut v = vec![0.0; g * g * g];
        for z in a..=b {
            for y in a..=b {
                for x in a..=b {
                    if [x, y, z].iter().any(|&c| c == a || c == b) {
                        v[(z * g + y) * g + x] = 1.0;
                    }
                }
            }
        }
        v
    }

    #[test]
    fn a_shell_encloses_its_inside_and_fills_solid() {
        let g = 12;
        let s = shell(g, 2, 9);
        let inside = enclosed(&s, g).iter().filter(|&&e| e).count();
        assert_eq!(inside, 6 * 6 * 6);
        let solid: Vec<f32> = s
            .iter()
            .zip(enclosed(&s, g))
            .map(|(&v, e)| if e { 1.0 } else { v })
            .collect();
        assert_eq!(solid.iter().filter(|&&v| v == 1.0).count(), 8 * 8 * 8);
        assert_eq!(enclosed(&solid, g).iter().filter(|&&e| e).count(), 0);
        // A hole in the shell lets the outside in: nothing is enclosed.
        let mut open = s.clone();
        open[(5 * g + 5) * g + 2] = 0.0;
        assert_eq!(enclosed(&open, g).iter().filter(|&&e| e).count(), 0);
    }
}
