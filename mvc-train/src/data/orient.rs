//! Turning a mesh source into the shape frame (y up, the front facing +z), and checking that a
//! converted collection looks upright.
//!
//! A source's orientation is given by its up and front axes, each a signed axis (`+x` .. `-z`;
//! `y` means `+y`), or by an explicit rotation (`x-90,y180`: turns about the named axes by the
//! signed degrees, the first applied first), then optionally turned about the up axis by a yaw.
//! Without `--front`, the front is `+z`, except for z-up sources (`-y`, the CAD convention,
//! which `--up z` always meant) and `-z`-up ones (`+y`): the smallest turn that puts up on `+y`.
//!
//! [`check_upright`] looks at the voxels of a converted object for signs that the orientation
//! is wrong, per category: objects that stand on the ground (chairs, cars) are wider at the
//! bottom than at the top (a chair's legs span its seat, its back is thin; a car's body is
//! longer than its cabin), a car is longer (along z) than it is tall
//! or wide, an airplane is flattest along y.

use std::fmt;
use std::str::FromStr;

use anyhow::{Result, bail};
use mvc_infer::geometry::{Mat3, Vec3};

/// A signed coordinate axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Axis {
    /// 0 x, 1 y, 2 z.
    pub index: usize,
    /// The positive direction.
    pub positive: bool,
}

impl Axis {
    /// `+x`.
    pub const X: Axis = Axis {
        index: 0,
        positive: true,
    };
    /// `+y`.
    pub const Y: Axis = Axis {
        index: 1,
        positive: true,
    };
    /// `+z`.
    pub const Z: Axis = Axis {
        index: 2,
        positive: true,
    };

    /// The opposite direction.
    pub fn flip(self) -> Axis {
        Axis {
            positive: !self.positive,
            ..self
        }
    }

    /// The unit vector.
    pub fn vec(self) -> Vec3 {
        let s = if self.positive { 1.0 } else { -1.0 };
        match self.index {
            0 => Vec3::new(s, 0.0, 0.0),
            1 => Vec3::new(0.0, s, 0.0),
            _ => Vec3::new(0.0, 0.0, s),
        }
    }

    /// All six signed axes.
    pub fn all() -> [Axis; 6] {
        [
            Axis::X,
            Axis::X.flip(),
            Axis::Y,
            Axis::Y.flip(),
            Axis::Z,
            Axis::Z.flip(),
        ]
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sign = if self.positive { '+' } else { '-' };
        write!(f, "{sign}{}", ['x', 'y', 'z'][self.index])
    }
}

impl FromStr for Axis {
    type Err = String;

    fn from_str(s: &str) -> Result<Axis, String> {
        let t = s.trim().to_ascii_lowercase();
        let (positive, name) = match t.strip_prefix('-') {
            Some(rest) => (false, rest),
            None => (true, t.strip_prefix('+').unwrap_or(&t)),
        };
        let index = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => {
                return Err(format!(
                    "`{s}` is not an axis: use +x, -x, +y, -y, +z or -z"
                ));
            }
        };
        Ok(Axis { index, positive })
    }
}

/// The rotation by `deg` degrees about `axis` (0 x, 1 y, 2 z), right-handed.
pub fn axis_rotation(axis: usize, deg: f32) -> Mat3 {
    // Exact for multiples of 90 degrees, so that turned grids stay on the grid.
    let (s, c) = match deg.rem_euclid(360.0) {
        0.0 => (0.0, 1.0),
        90.0 => (1.0, 0.0),
        180.0 => (0.0, -1.0),
        270.0 => (-1.0, 0.0),
        d => d.to_radians().sin_cos(),
    };
    match axis {
        0 => Mat3([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]),
        1 => Mat3([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]),
        _ => Mat3([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]),
    }
}

/// Parses a rotation `x-90,y180,...`: turns about the named axes by the signed degrees, the
/// first applied first.
///
/// # Errors
/// A message quoting the bad part.
pub fn parse_rotation(s: &str) -> Result<Mat3, String> {
    let mut r = Mat3::IDENTITY;
    let mut any = false;
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let mut chars = part.chars();
        let axis = match chars.next().map(|c| c.to_ascii_lowercase()) {
            Some('x') => 0,
            Some('y') => 1,
            Some('z') => 2,
            _ => {
                return Err(format!(
                    "`{part}` of `{s}`: a turn is an axis and degrees, e.g. x-90"
                ));
            }
        };
        let deg: f32 = chars
            .as_str()
            .trim_start_matches(':')
            .parse()
            .map_err(|_| format!("`{part}` of `{s}`: a turn is an axis and degrees, e.g. x-90"))?;
        if !deg.is_finite() {
            return Err(format!("`{part}` of `{s}`: the degrees must be finite"));
        }
        r = axis_rotation(axis, deg).mul_mat(&r);
        any = true;
    }
    if !any {
        return Err(format!("`{s}`: no turn given (e.g. x-90,y180)"));
    }
    Ok(r)
}

/// The front a source with this up axis has when `--front` is not given: the one the
/// smallest turn putting `up` on `+y` brings to `+z`.
pub fn default_front(up: Axis) -> Axis {
    match (up.index, up.positive) {
        (2, true) => Axis::Y.flip(),
        (2, false) => Axis::Y,
        _ => Axis::Z,
    }
}

/// How one source is turned into the shape frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Orient {
    /// The source's up axis (default `+y`).
    pub up: Option<Axis>,
    /// The source's front axis (default [`default_front`] of the up axis).
    pub front: Option<Axis>,
    /// An explicit rotation instead of up and front.
    pub rotate: Option<Mat3>,
    /// Turn about the (new) up axis afterwards, degrees (`R_y`, +x toward -z).
    pub yaw_deg: f32,
}

/// ShapeNet's frame: y up, the front facing -z.
pub const SHAPENET: (Axis, Axis) = (
    Axis::Y,
    Axis {
        index: 2,
        positive: false,
    },
);

impl Orient {
    /// Up and front given (no rotation, no yaw).
    pub fn axes(up: Axis, front: Axis) -> Orient {
        Orient {
            up: Some(up),
            front: Some(front),
            ..Orient::default()
        }
    }

    /// Whether nothing was set (the source's own default frame applies).
    pub fn is_default(&self) -> bool {
        self.up.is_none() && self.front.is_none() && self.rotate.is_none()
    }

    /// The rotation taking the source into the shape frame; `frame` is the (up, front) the
    /// source has when nothing was set (`+y`, `+z` for plain files, [`SHAPENET`] for ShapeNet).
    ///
    /// # Errors
    /// Up and front along one line, or a rotation together with up or front.
    pub fn matrix(&self, frame: (Axis, Axis)) -> Result<Mat3> {
        let base = match (self.rotate, self.up, self.front) {
            (Some(_), Some(_), _) | (Some(_), _, Some(_)) => {
                bail!("--rotate replaces --up and --front; give one or the others")
            }
            (Some(r), None, None) => r,
            (None, None, None) => frame_matrix(frame.0, frame.1)?,
            (None, up, front) => {
                let up = up.unwrap_or(Axis::Y);
                frame_matrix(up, front.unwrap_or_else(|| default_front(up)))?
            }
        };
        Ok(if self.yaw_deg == 0.0 {
            base
        } else {
            axis_rotation(1, self.yaw_deg).mul_mat(&base)
        })
    }

    /// The orientation as recorded in `dataset.json`: `up=+z front=-y yaw=0` or
    /// `rotate=[[..]] yaw=0`, after the defaults of `frame`.
    pub fn describe(&self, frame: (Axis, Axis)) -> String {
        let yaw = if self.yaw_deg != 0.0 {
            format!(" yaw={}", self.yaw_deg)
        } else {
            String::new()
        };
        match self.rotate {
            Some(r) => format!("rotate={:?}{yaw}", r.0),
            None if self.is_default() => format!("up={} front={}{yaw}", frame.0, frame.1),
            None => {
                let up = self.up.unwrap_or(Axis::Y);
                let front = self.front.unwrap_or_else(|| default_front(up));
                format!("up={up} front={front}{yaw}")
            }
        }
    }
}

/// The rotation taking `up` to `+y` and `front` to `+z` (rows `up x front`, `up`, `front`).
///
/// # Errors
/// When `up` and `front` lie along one axis.
pub fn frame_matrix(up: Axis, front: Axis) -> Result<Mat3> {
    if up.index == front.index {
        bail!(
            "--up {up} and --front {front} lie along one axis; the front must be perpendicular to the up axis"
        );
    }
    let (u, f) = (up.vec(), front.vec());
    let s = u.cross(f);
    Ok(Mat3([[s.x, s.y, s.z], [u.x, u.y, u.z], [f.x, f.y, f.z]]))
}

/// What the voxels of a converted object suggest about its orientation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shape {
    /// Extent of the occupied cells along x, y, z, in cells.
    pub extent: [f32; 3],
    /// Height of the centre of mass above the bounding box's centre, as a fraction of half
    /// the box's height (-1 all at the bottom, 1 all at the top).
    pub mass_height: f32,
    /// The horizontal (x-z) bounding-box area of the bottom third of the occupied cells over
    /// that of the top third: above 1 for what stands on a wide base under a narrower top
    /// (a chair's legs and seat under its back, a car's body under its cabin).
    pub base_ratio: f32,
}

/// The extents and mass height of a `[z][y][x]` grid of side `g`; `None` when it is empty.
pub fn shape_of(voxels: &[f32], g: usize) -> Option<Shape> {
    let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
    let (mut n, mut sum_y) = (0usize, 0f64);
    for (i, &v) in voxels.iter().enumerate() {
        if v < 0.5 {
            continue;
        }
        let c = [i % g, (i / g) % g, i / (g * g)];
        for k in 0..3 {
            lo[k] = lo[k].min(c[k]);
            hi[k] = hi[k].max(c[k]);
        }
        n += 1;
        sum_y += c[1] as f64;
    }
    if n == 0 {
        return None;
    }
    let extent = [0, 1, 2].map(|k| (hi[k] - lo[k] + 1) as f32);
    // Horizontal bounding boxes of the bottom and top thirds of the height.
    let third = (hi[1] - lo[1] + 1).div_ceil(3);
    let area = |ys: std::ops::Range<usize>| {
        let (mut a, mut b) = ([usize::MAX; 2], [0usize; 2]);
        for (i, &v) in voxels.iter().enumerate() {
            let (x, y, z) = (i % g, (i / g) % g, i / (g * g));
            if v >= 0.5 && ys.contains(&y) {
                a = [a[0].min(x), a[1].min(z)];
                b = [b[0].max(x), b[1].max(z)];
            }
        }
        if a[0] == usize::MAX {
            0.0
        } else {
            ((b[0] - a[0] + 1) * (b[1] - a[1] + 1)) as f32
        }
    };
    let (bottom, top) = (
        area(lo[1]..lo[1] + third),
        area(hi[1] + 1 - third..hi[1] + 1),
    );
    let centre = (lo[1] + hi[1]) as f64 / 2.0;
    let half = ((hi[1] - lo[1]) as f64 / 2.0).max(0.5);
    Some(Shape {
        extent,
        mass_height: ((sum_y / n as f64 - centre) / half) as f32,
        base_ratio: bottom / top.max(1.0),
    })
}

/// The doubts about one object's orientation, for its category (`chair`, `car`, `airplane`;
/// other categories are not checked): each a short reason.
pub fn check_upright(category: &str, s: &Shape) -> Vec<String> {
    let [ex, ey, ez] = s.extent;
    let mut doubts = Vec::new();
    let standing = matches!(category, "chair" | "car");
    if standing && s.base_ratio < BASE_RATIO_LIMIT {
        doubts.push(format!(
            "its top third is wider than its bottom third ({:.2} times the area): upside down?",
            1.0 / s.base_ratio.max(1e-3)
        ));
    }
    match category {
        "car" => {
            if ey > ex.max(ez) {
                doubts.push(format!(
                    "it is taller ({ey:.0} cells) than long ({:.0}): lying on its back or nose?",
                    ex.max(ez)
                ));
            } else if ex > 1.1 * ez {
                doubts.push(format!(
                    "it is wider along x ({ex:.0} cells) than long along z ({ez:.0}): its front is not along z?"
                ));
            }
        }
        "chair" if ey < ex.min(ez) => {
            doubts.push(format!(
                "it is flatter along y ({ey:.0} cells) than across (x {ex:.0}, z {ez:.0}): lying down?"
            ));
        }
        "airplane" if ey > ex.min(ez) => {
            doubts.push(format!(
                "it is not flattest along y (x {ex:.0}, y {ey:.0}, z {ez:.0} cells): up axis wrong?"
            ));
        }
        _ => {}
    }
    doubts
}

/// The base ratio ([`Shape::base_ratio`]) below which a standing object looks upside down.
pub const BASE_RATIO_LIMIT: f32 = 0.9;

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Mat3, b: &Mat3) -> bool {
        a.0.iter()
            .flatten()
            .zip(b.0.iter().flatten())
            .all(|(x, y)| (x - y).abs() < 1e-5)
    }

    #[test]
    fn axes_parse_and_print() {
        assert_eq!("+x".parse::<Axis>().unwrap(), Axis::X);
        assert_eq!("y".parse::<Axis>().unwrap(), Axis::Y);
        assert_eq!("-Z".parse::<Axis>().unwrap(), Axis::Z.flip());
        assert_eq!(Axis::Z.flip().to_string(), "-z");
        let e = "w".parse::<Axis>().unwrap_err();
        assert!(e.contains("`w`") && e.contains("+x"), "{e}");
    }

    #[test]
    fn every_frame_maps_its_up_to_y_and_its_front_to_z() {
        let mut n = 0;
        for up in Axis::all() {
            for front in Axis::all() {
                let Ok(r) = frame_matrix(up, front) else {
                    assert_eq!(up.index, front.index);
                    continue;
                };
                let (a, b) = (r.mul_vec(up.vec()), r.mul_vec(front.vec()));
                assert!((a - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-6, "{up} {front}");
                assert!((b - Vec3::new(0.0, 0.0, 1.0)).norm() < 1e-6, "{up} {front}");
                // A rotation, not a reflection.
                let m = r.0;
                let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                    - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                    + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
                assert!((det - 1.0).abs() < 1e-6);
                n += 1;
            }
        }
        assert_eq!(n, 24);
        let e = frame_matrix(Axis::Y, Axis::Y.flip())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--up +y") && e.contains("--front -y"), "{e}");
    }

    #[test]
    fn the_old_up_z_is_the_default_front_of_z_up() {
        // `--up z` mapped (x, y, z) -> (x, z, -y).
        let r = Orient {
            up: Some(Axis::Z),
            ..Orient::default()
        }
        .matrix((Axis::Y, Axis::Z))
        .unwrap();
        assert!(close(
            &r,
            &Mat3([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
        ));
        // ShapeNet's frame is a half turn about y; so is a yaw of 180 in the plain frame.
        let shapenet = Orient::default().matrix(SHAPENET).unwrap();
        let yawed = Orient {
            yaw_deg: 180.0,
            ..Orient::default()
        }
        .matrix((Axis::Y, Axis::Z))
        .unwrap();
        assert!(close(&shapenet, &yawed));
        assert!(close(&shapenet, &parse_rotation("y180").unwrap()));
    }

    #[test]
    fn rotations_parse_in_order() {
        // x-90 then y90: +z goes to +y (first turn), then stays.
        let r = parse_rotation("x-90, y90").unwrap();
        assert!((r.mul_vec(Vec3::new(0.0, 0.0, 1.0)) - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-6);
        // +y goes to -z (first turn), then to -x.
        assert!((r.mul_vec(Vec3::new(0.0, 1.0, 0.0)) - Vec3::new(-1.0, 0.0, 0.0)).norm() < 1e-6);
        for bad in ["", "q90", "x", "xabc", "x90,y"] {
            assert!(parse_rotation(bad).is_err(), "{bad}");
        }
        let both = Orient {
            up: Some(Axis::Z),
            rotate: Some(Mat3::IDENTITY),
            ..Orient::default()
        };
        assert!(both.matrix((Axis::Y, Axis::Z)).is_err());
    }

    #[test]
    fn doubts_follow_the_category() {
        let upright_car = Shape {
            extent: [14.0, 10.0, 30.0],
            mass_height: -0.2,
            base_ratio: 1.6,
        };
        assert!(check_upright("car", &upright_car).is_empty());
        let flipped = Shape {
            mass_height: 0.2,
            base_ratio: 0.6,
            ..upright_car
        };
        assert!(check_upright("car", &flipped)[0].contains("upside down"));
        let tall = Shape {
            extent: [14.0, 30.0, 10.0],
            mass_height: 0.0,
            base_ratio: 1.0,
        };
        assert!(check_upright("car", &tall)[0].contains("taller"));
        assert!(check_upright("teapot", &flipped).is_empty());
        let plane = Shape {
            extent: [30.0, 20.0, 10.0],
            mass_height: 0.0,
            base_ratio: 1.0,
        };
        assert!(!check_upright("airplane", &plane).is_empty());
    }
}
