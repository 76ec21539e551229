//! Property: a mutated `.mvc` blob (truncated, bit-flipped, a size or offset field set huge,
//! with or without its CRC fixed up) parses to a typed error or to a valid model, and a model
//! that parses runs shape and pose inference to a result or a typed error: never a panic.

use std::sync::OnceLock;

use mvc_infer::model::format::{CRC_LEN, ENTRY_LEN, HEADER_LEN, TABLE_OFFSET};
use mvc_infer::model::{Model, ModelConfig, Net, Precision, crc32};
use mvc_infer::{pose, shape};
use mvc_train::export::{self, Format};
use proptest::prelude::*;

fn blobs() -> &'static [Vec<u8>; 2] {
    static BLOBS: OnceLock<[Vec<u8>; 2]> = OnceLock::new();
    BLOBS.get_or_init(|| {
        let config = ModelConfig::new(mvc_infer::arch::NetConfig {
            predict_translation: true,
            ..mvc_infer::arch::NetConfig::TINY
        });
        let s = export::random_net(&config, Net::Shape, 1);
        let p = export::random_net(&config, Net::Pose, 1);
        let images = export::synthetic_images(32, 2, 1);
        let int8 = export::write_model(&config, &s, &p, Format::Int8, &images, 0.5)
            .unwrap()
            .0;
        let f32b = export::write_model(&config, &s, &p, Format::F32, &images, 0.5)
            .unwrap()
            .0;
        [int8, f32b]
    })
}

fn fix_crc(b: &mut [u8]) {
    if b.len() >= CRC_LEN {
        let n = b.len() - CRC_LEN;
        let c = crc32(&b[..n]);
        b[n..].copy_from_slice(&c.to_le_bytes());
    }
}

/// Parses, and runs both networks if it parses.
fn check(bytes: &[u8]) -> Result<(), mvc_infer::Error> {
    let m = Model::parse(bytes)?;
    let g = m.config().net.grid_size();
    let image = vec![128u8; m.config().net.image_size.pow(2) * 3];
    match m.precision() {
        Precision::Int8 => {
            let mut arena = vec![0i16; m.arena_len()];
            let mut occ = vec![0u8; g * g * g];
            shape::predict_int8(&m, &image, &mut arena, &mut occ)?;
            pose::predict_int8(&m, &image, &mut arena)?;
        }
        Precision::F32 => {
            let mut arena = vec![0.0f32; m.arena_len()];
            let mut occ = vec![0.0f32; g * g * g];
            shape::predict_f32(&m, &image, &mut arena, &mut occ)?;
            pose::predict_f32(&m, &image, &mut arena)?;
        }
    }
    Ok(())
}

#[derive(Clone, Debug)]
enum Mutation {
    Truncate(usize),
    FlipBit(usize),
    /// A little-endian u32 field (header, or an entry's dims/offset) set to a value.
    Field(usize, u32),
    Byte(usize, u8),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let huge = prop_oneof![
        Just(u32::MAX),
        Just(0x8000_0000u32),
        Just(0x7FFF_FFF0u32),
        Just(1u32 << 20),
        any::<u32>()
    ];
    let field = prop_oneof![
        (0usize..HEADER_LEN / 4).prop_map(|w| 4 * w),
        (0usize..64, 1usize..4).prop_map(|(e, f)| TABLE_OFFSET + e * ENTRY_LEN + 4 * f),
        (0usize..34).prop_map(|w| HEADER_LEN + 4 * w),
    ];
    prop_oneof![
        any::<usize>().prop_map(Mutation::Truncate),
        any::<usize>().prop_map(Mutation::FlipBit),
        (field, huge).prop_map(|(at, v)| Mutation::Field(at, v)),
        (any::<usize>(), any::<u8>()).prop_map(|(at, v)| Mutation::Byte(at, v)),
    ]
}

fn apply(blob: &[u8], m: &Mutation) -> Vec<u8> {
    let mut b = blob.to_vec();
    let n = b.len();
    if n == 0 {
        // An earlier truncation left nothing to mutate.
        return b;
    }
    match *m {
        Mutation::Truncate(k) => b.truncate(k % n),
        Mutation::FlipBit(k) => b[(k / 8) % n] ^= 1 << (k % 8),
        Mutation::Field(at, v) => {
            if at + 4 <= n {
                b[at..at + 4].copy_from_slice(&v.to_le_bytes());
            }
        }
        Mutation::Byte(at, v) => b[at % n] = v,
    }
    b
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 192, ..ProptestConfig::default() })]

    #[test]
    fn mutated_blobs_give_typed_errors_or_valid_models(which in 0usize..2, ms in proptest::collection::vec(mutation(), 1..4), fix in any::<bool>()) {
        let blob = &blobs()[which];
        let mut b = blob.clone();
        for m in &ms {
            b = apply(&b, m);
        }
        if fix {
            fix_crc(&mut b);
        }
        let r = check(&b);
        if b.len() < blob.len() && !fix {
            prop_assert!(r.is_err(), "a truncated blob parsed");
        }
        if !fix && b != *blob {
            // Without the CRC fixed, any change of content is caught.
            prop_assert!(Model::parse(&b).is_err());
        }
    }
}

#[test]
fn the_unmutated_blobs_run() {
    for b in blobs() {
        check(b).unwrap();
    }
}

/// The fuzz targets embed `fuzz/seeds/tiny-*.mvc`: they must parse with this crate's parser,
/// and `mvc export` must still make them byte for byte (so they can be regenerated when the
/// format changes: the commands are in `docs/INFERENCE.md`).
#[test]
fn committed_fuzz_seed_blobs_parse_and_are_reproducible() {
    use mvc_train::commands::export::{self as cmd, FormatArg, SizeArg};
    let seeds = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/seeds");
    let dir = std::env::temp_dir().join(format!("mvc-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, seed, format, translation) in [
        ("tiny-int8.mvc", 1, FormatArg::Int8, false),
        ("tiny-f32.mvc", 2, FormatArg::F32, true),
    ] {
        let committed = std::fs::read(seeds.join(name)).unwrap();
        Model::parse(&committed).unwrap();
        let out = dir.join(name);
        cmd::run(&cmd::Args {
            run: None,
            random_init: Some(seed),
            size: SizeArg::Tiny,
            predict_translation: translation,
            format,
            out: out.clone(),
            calibration: None,
            calibration_count: 4,
        })
        .unwrap();
        assert!(
            std::fs::read(&out).unwrap() == committed,
            "{name} differs from what mvc export makes"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A truncation to nothing followed by more mutations (CI found a divide by zero here in the
/// harness itself): the empty blob stays empty and is a typed error.
#[test]
fn mutations_after_truncation_to_nothing() {
    let blob = &blobs()[1];
    let mut b = apply(blob, &Mutation::Truncate(blob.len()));
    assert!(b.is_empty());
    for m in [
        Mutation::Byte(0, 0),
        Mutation::FlipBit(3),
        Mutation::Truncate(7),
    ] {
        b = apply(&b, &m);
    }
    assert!(b.is_empty());
    assert!(check(&b).is_err());
}
