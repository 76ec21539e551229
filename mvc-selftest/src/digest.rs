//! The digest of each stage's outputs: the CRC-32 of `mvc-infer` ([`crc32`], the one of the
//! blob format) over a fixed little-endian serialisation of the values, floats by their bits.
//! Two targets agree on a stage when they agree on every bit of its outputs.

use mvc_infer::model::{crc32, crc32_update};
use mvc_infer::pose::PoseFixed;
use mvc_infer::refine::Refined;

/// A running CRC-32 over little-endian values.
struct Crc(u32);

impl Crc {
    fn new() -> Crc {
        Crc(0xFFFF_FFFF)
    }
    fn bytes(mut self, b: &[u8]) -> Crc {
        self.0 = crc32_update(self.0, b);
        self
    }
    fn u16(self, v: u16) -> Crc {
        self.bytes(&v.to_le_bytes())
    }
    fn u32(self, v: u32) -> Crc {
        self.bytes(&v.to_le_bytes())
    }
    fn f32(self, v: f32) -> Crc {
        self.u32(v.to_bits())
    }
    fn finish(self) -> u32 {
        !self.0
    }
}

/// The occupancy grid's bytes (`[z][y][x]`, `255` = 1).
pub fn occupancy(occupancy: &[u8]) -> u32 {
    crc32(occupancy)
}

/// The int8 pose: per hypothesis azimuth, elevation and probability (`u16` each), then a
/// `0` byte, or `1` and the three translation values.
pub fn pose(p: &PoseFixed) -> u32 {
    let mut c = Crc::new();
    for h in &p.hypotheses {
        c = c.u16(h.azimuth).u16(h.elevation).u16(h.probability);
    }
    match p.translation {
        Some(t) => t.iter().fold(c.bytes(&[1]), |c, &v| c.u16(v)),
        None => c.bytes(&[0]),
    }
    .finish()
}

/// The fixed-point consistency loss (Q16).
pub fn consistency(loss_q16: u32) -> u32 {
    Crc::new().u32(loss_q16).finish()
}

/// The refined pose (quaternion `w, x, y, z`, translation), the initial and final loss, and
/// the number of accepted steps.
pub fn refined(r: &Refined) -> u32 {
    let c = r
        .pose
        .rotation
        .to_array()
        .iter()
        .chain(r.pose.translation.to_array().iter())
        .chain([r.initial_loss, r.loss].iter())
        .fold(Crc::new(), |c, &v| c.f32(v));
    c.u32(r.accepted as u32).finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mvc_infer::geometry::{Pose, Quat, Vec3};
    use mvc_infer::pose::HypothesisFixed;

    #[test]
    fn digests_see_every_field() {
        assert_eq!(occupancy(b"123456789"), 0xCBF4_3926);
        let mut p = PoseFixed {
            hypotheses: heapless::Vec::new(),
            translation: None,
        };
        let h = HypothesisFixed {
            azimuth: 1,
            elevation: 2,
            probability: 3,
        };
        p.hypotheses.push(h).unwrap();
        let base = pose(&p);
        p.hypotheses[0].probability = 4;
        assert_ne!(pose(&p), base);
        p.hypotheses[0].probability = 3;
        p.translation = Some([0, 0, 0]);
        assert_ne!(pose(&p), base);
        assert_ne!(consistency(1), consistency(2));
        let r = Refined {
            pose: Pose {
                rotation: Quat::IDENTITY,
                translation: Vec3::new(0.0, 0.0, 4.0),
            },
            initial_loss: 0.5,
            loss: 0.25,
            accepted: 3,
        };
        let d = refined(&r);
        assert_ne!(refined(&Refined { accepted: 2, ..r }), d);
        assert_ne!(
            refined(&Refined {
                loss: 0.2500001,
                ..r
            }),
            d
        );
    }
}
