//! The paper's measures (SPEC section 7): voxel IoU at a binarisation threshold, and the
//! geodesic rotation error with its summaries Acc_pi/6 and the median.

use mvc_infer::geometry::Quat;

/// Intersection over union of `pred >= threshold` against `truth >= 0.5` (1 when both are
/// empty).
pub fn iou(pred: &[f32], truth: &[f32], threshold: f32) -> f32 {
    iou_at(pred, threshold, truth, 0.5)
}

/// Intersection over union of `a >= ta` against `b >= tb` (1 when both are empty).
pub fn iou_at(a: &[f32], ta: f32, b: &[f32], tb: f32) -> f32 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (&p, &t) in a.iter().zip(b) {
        let (p, t) = (p >= ta, t >= tb);
        inter += usize::from(p && t);
        union += usize::from(p || t);
    }
    if union == 0 {
        1.0
    } else {
        inter as f32 / union as f32
    }
}

/// The geodesic angle between two rotations, degrees.
pub fn rotation_error_deg(a: Quat, b: Quat) -> f32 {
    a.angle_to(b).to_degrees()
}

/// Fraction of errors (degrees) below 30 degrees: the paper's Acc_pi/6.
pub fn accuracy_pi_6(errors_deg: &[f32]) -> f32 {
    if errors_deg.is_empty() {
        return f32::NAN;
    }
    errors_deg.iter().filter(|&&e| e < 30.0).count() as f32 / errors_deg.len() as f32
}

/// The median of a list (the mean of the middle two for an even count; NaN when empty).
pub fn median(values: &[f32]) -> f32 {
    let mut v: Vec<f32> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measures() {
        assert_eq!(
            iou(&[0.9, 0.2, 0.7, 0.0], &[1.0, 1.0, 0.0, 0.0], 0.5),
            1.0 / 3.0
        );
        assert_eq!(iou(&[0.0; 4], &[0.0; 4], 0.5), 1.0);
        let q = Quat::from_azimuth_elevation(0.3, 0.1);
        let r = Quat::from_azimuth_elevation(0.3 + 40f32.to_radians(), 0.1);
        assert!((rotation_error_deg(q, r) - 40.0).abs() < 0.01);
        assert_eq!(accuracy_pi_6(&[10.0, 29.0, 31.0, 90.0]), 0.5);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
