//! The data and the consistency loss agree: an object's rendered depth (and mask), seen with
//! its ground-truth voxels from its true pose, has a clearly lower `mvc_infer` consistency loss
//! than with the pose turned by 15 degrees (azimuth +-15) or with another object's voxels: on
//! average over 24 views of 6 objects by a factor of at least 1/0.7, and view by view in at
//! least 3 of 4 views (a thin object seen edge-on can be a close call at 32^3).

use mvc_infer::consistency::{self, DepthSamples, Observation, RaySettings, View};
use mvc_infer::geometry::{Pose, Quat, Vec3};
use mvc_infer::grid::Grid;
use mvc_train::data::dataset::{Split, ViewData};
use mvc_train::data::procedural::Category;
use mvc_train::data::synth::{self, DEFAULT_TRANSLATION, SynthConfig};

/// The loss of `voxels` seen from `pose` against the view's depth or mask.
fn loss(voxels: &[f32], view: &ViewData, pose: Pose, depth: bool) -> f32 {
    let grid = Grid::new(voxels, 32).unwrap();
    let mut buf = [0.0f32; 80];
    let settings = RaySettings::with_defaults(DepthSamples::linspace(2.0, 6.0, &mut buf).unwrap());
    let observation = if depth {
        Observation::Depth(view.depth.as_ref().unwrap())
    } else {
        Observation::Mask(&view.mask)
    };
    let v = View {
        intrinsics: view.intrinsics,
        pose,
        observation,
    };
    consistency::loss(&grid, &v, &settings).unwrap()
}

/// The pose turned by `deg` degrees about the camera's vertical axis through the object.
fn turned(pose: Pose, deg: f32) -> Pose {
    // Turning the object about the shape's y axis: R' = R_y(deg) R keeps t.
    let q = Quat::from_axis_angle(Vec3::new(0.0, 1.0, 0.0), deg.to_radians());
    Pose {
        rotation: q * pose.rotation,
        translation: pose.translation,
    }
}

fn check(category: Category, translate: bool) {
    let mut cfg = SynthConfig::new(category, 8, 21);
    cfg.view.views = 4;
    if translate {
        cfg.view.translation_range = DEFAULT_TRANSLATION;
    }
    let items: Vec<_> = (0..6)
        .map(|i| synth::instance(&cfg, i, Split::Train).unwrap())
        .collect();
    for depth in [true, false] {
        let (mut own_sum, mut turn_sum, mut other_sum) = (0.0f32, 0.0f32, 0.0f32);
        let (mut beats_turn, mut beats_other, mut n) = (0, 0, 0);
        for (i, item) in items.iter().enumerate() {
            let vox = item.instance.voxels.as_ref().unwrap();
            let other = items[(i + 1) % items.len()]
                .instance
                .voxels
                .as_ref()
                .unwrap();
            for view in &item.instance.views {
                let pose = view.true_pose.unwrap();
                let own = loss(vox, view, pose, depth);
                let turn = loss(vox, view, turned(pose, 15.0), depth).min(loss(
                    vox,
                    view,
                    turned(pose, -15.0),
                    depth,
                ));
                let wrong = loss(other, view, pose, depth);
                own_sum += own;
                turn_sum += turn;
                other_sum += wrong;
                beats_turn += usize::from(own < turn);
                beats_other += usize::from(own < wrong);
                n += 1;
            }
        }
        println!(
            "{category:?} translate={translate} depth={depth}: mean loss own {:.4}, turned 15 deg {:.4}, other voxels {:.4}; own lower in {beats_turn}/{n} and {beats_other}/{n} views",
            own_sum / n as f32,
            turn_sum / n as f32,
            other_sum / n as f32
        );
        assert!(
            own_sum < 0.7 * turn_sum,
            "{category:?} depth={depth}: own {own_sum} vs turned {turn_sum}"
        );
        assert!(
            own_sum < 0.7 * other_sum,
            "{category:?} depth={depth}: own {own_sum} vs other {other_sum}"
        );
        assert!(
            beats_turn * 4 >= n * 3,
            "{category:?} depth={depth}: own lower than turned in only {beats_turn}/{n} views"
        );
        assert!(
            beats_other * 4 >= n * 3,
            "{category:?} depth={depth}: own lower than other in only {beats_other}/{n} views"
        );
    }
}

#[test]
fn chairs_agree_with_the_loss() {
    check(Category::Chair, false);
}

#[test]
fn cars_agree_with_the_loss() {
    check(Category::Car, false);
}

#[test]
fn airplanes_agree_with_the_loss() {
    check(Category::Airplane, false);
}

#[test]
fn translated_views_agree_with_the_loss() {
    check(Category::Chair, true);
}
