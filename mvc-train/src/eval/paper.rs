//! The paper's Table 1 (ShapeNet, per category), for the reports to print beside our numbers.

use crate::train::config::{ObsKind, Supervision};

/// One cell of the paper's table: IoU, and for pose-predicting settings Acc_pi/6 and the median
/// error (degrees).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PaperCell {
    /// Mean IoU.
    pub iou: f32,
    /// Acc_pi/6 and median rotation error, degrees.
    pub pose: Option<(f32, f32)>,
}

/// The categories of the paper's table.
pub const CATEGORIES: [&str; 4] = ["airplane", "car", "chair", "mean"];

/// The paper's numbers for a category (`airplane`, `car`, `chair` or `mean`), setting and
/// observation; `None` where the paper has no cell (3-D supervision has no mask/depth split;
/// its IoU is given for both).
pub fn cell(category: &str, supervision: Supervision, obs: ObsKind) -> Option<PaperCell> {
    let c = CATEGORIES.iter().position(|&n| n == category)?;
    let d = usize::from(obs == ObsKind::Depth);
    // IoU rows: aero, car, chair, mean; columns: 3D, GT mask, GT depth, NR mask, NR depth,
    // NRT mask, NRT depth.
    const IOU: [[f32; 7]; 4] = [
        [0.57, 0.55, 0.43, 0.52, 0.44, 0.38, 0.37],
        [0.79, 0.75, 0.69, 0.74, 0.71, 0.48, 0.68],
        [0.49, 0.42, 0.45, 0.40, 0.43, 0.35, 0.37],
        [0.62, 0.57, 0.52, 0.55, 0.53, 0.40, 0.47],
    ];
    // Pose rows as above; columns (Acc, Err): GT pose, NR mask, NR depth, NRT mask, NRT depth.
    const POSE: [[(f32, f32); 5]; 4] = [
        [
            (0.79, 10.7),
            (0.69, 14.3),
            (0.60, 21.7),
            (0.53, 26.9),
            (0.63, 12.3),
        ],
        [
            (0.90, 7.4),
            (0.87, 5.2),
            (0.85, 4.9),
            (0.53, 24.8),
            (0.56, 20.6),
        ],
        [
            (0.85, 11.2),
            (0.81, 7.8),
            (0.83, 8.6),
            (0.55, 24.0),
            (0.62, 19.1),
        ],
        [
            (0.85, 10.0),
            (0.79, 9.0),
            (0.76, 11.7),
            (0.54, 25.1),
            (0.61, 17.4),
        ],
    ];
    Some(match supervision {
        Supervision::ThreeD => PaperCell {
            iou: IOU[c][0],
            pose: None,
        },
        Supervision::GtPose => PaperCell {
            iou: IOU[c][1 + d],
            pose: Some(POSE[c][0]),
        },
        Supervision::NoRot => PaperCell {
            iou: IOU[c][3 + d],
            pose: Some(POSE[c][1 + d]),
        },
        Supervision::NoRotTrans => PaperCell {
            iou: IOU[c][5 + d],
            pose: Some(POSE[c][3 + d]),
        },
    })
}
