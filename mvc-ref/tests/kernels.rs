//! The kernels against naive references: the blocked dot products at sizes around SIMD edges, the
//! requantization against exact rational rounding, the output tables' interpolation, and
//! each convolution's runs and weight layout against a direct PyTorch-layout convolution.

use mvc_infer::arch::{Activation, Layer, Op};
use mvc_infer::kernels::dot::{block_f32, block_i16, block_i16_portable, dot_i16};
use mvc_infer::kernels::f32::F32Layer;
use mvc_infer::kernels::int8::requantize;
use mvc_infer::kernels::{self, Run, lut};
use mvc_infer::model::layout::{f32_weight_index, padded};
use mvc_infer::model::{DType, LayerLayout, Tensor};
use proptest::prelude::*;

proptest! {
    #[test]
    fn blocked_dots_match_naive(n in prop_oneof![0usize..40, 126usize..131], stride in 0usize..20, seed in any::<u64>()) {
        let mut s = seed;
        let mut next = || { s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407); (s >> 33) as i64 };
        let one = |len: usize| [Run { plane: 0, input: 1, weight: 0, len }];
        let a: Vec<f32> = (0..n + 4 * stride + 1).map(|_| (next() % 2001 - 1000) as f32 / 250.0).collect();
        let w: Vec<Vec<f32>> = (0..2).map(|_| (0..n).map(|_| (next() % 2001 - 1000) as f32 / 300.0).collect()).collect();
        let wb: Vec<Vec<u8>> = w.iter().map(|r| r.iter().flat_map(|v| v.to_le_bytes()).collect()).collect();
        let planes = [&a[..], &[][..], &[][..]];
        let b = block_f32::<4, 2>(&planes, &one(n), stride, [&wb[0], &wb[1]]);
        for p in 0..4 {
            let x = &a[1 + p * stride..1 + p * stride + n];
            for c in 0..2 {
                let naive: f64 = x.iter().zip(&w[c]).map(|(&x, &y)| f64::from(x) * f64::from(y)).sum();
                let tol = 1e-5 * (1.0 + x.iter().map(|v| f64::from(v.abs())).sum::<f64>());
                prop_assert!((f64::from(b[p][c]) - naive).abs() < tol);
                // The same bits computed alone.
                let alone = block_f32::<1, 1>(&planes, &[Run { input: 1 + p * stride, ..one(n)[0] }], 0, [&wb[c]]);
                prop_assert_eq!(b[p][c].to_bits(), alone[0][0].to_bits());
            }
        }
        let ai: Vec<i16> = (0..n + 4 * stride + 1).map(|_| (next() % 511 - 255) as i16).collect();
        let wi: Vec<Vec<i16>> = (0..2).map(|_| (0..n).map(|_| (next() % 255 - 127) as i16).collect()).collect();
        let planes = [&ai[..], &[][..], &[][..]];
        let b = block_i16::<4, 2>(&planes, &one(n), stride, [&wi[0], &wi[1]]);
        prop_assert_eq!(b, block_i16_portable::<4, 2>(&planes, &one(n), stride, [&wi[0], &wi[1]]));
        for p in 0..4 {
            let x = &ai[1 + p * stride..1 + p * stride + n];
            for c in 0..2 {
                let exact: i32 = x.iter().zip(&wi[c]).map(|(&x, &y)| i32::from(x) * i32::from(y)).sum();
                prop_assert_eq!(b[p][c], exact);
                prop_assert_eq!(dot_i16(x, &wi[c]), exact);
            }
        }
    }

    #[test]
    fn requantize_rounds_once_half_up(x in any::<i32>(), m in 0i32..i32::MAX, n in 1u32..=62) {
        let p = i128::from(x) * i128::from(m);
        let d = 1i128 << n;
        // floor((p + d/2) / d), exactly.
        let want = (p + d / 2).div_euclid(d);
        prop_assert_eq!(i128::from(requantize(x, m, n)), want);
    }

    #[test]
    fn table_lookup_interpolates(u in any::<u16>()) {
        let table: Vec<u16> = (0..257u32).map(|i| ((i * i * 65535) / (256 * 256)) as u16).collect();
        let bytes: Vec<u8> = table.iter().flat_map(|v| v.to_le_bytes()).collect();
        let t = Tensor { dtype: DType::U16, rows: 257, cols: 1, bytes: &bytes };
        let (i, f) = (usize::from(u >> 8), f64::from(u & 0xFF) / 256.0);
        let want = f64::from(table[i]) * (1.0 - f) + f64::from(table[i + 1]) * f;
        prop_assert!((f64::from(lut::lookup(&t, u)) - want).abs() <= 0.5 + 1e-9);
    }
}

/// An f32 layer of packed weights and biases, no activation (its pre-activation out).
fn identity_layer<'a>(l: &LayerLayout, weight: &'a [u8], bias: &'a [u8]) -> F32Layer<'a> {
    F32Layer {
        weight: Tensor {
            dtype: DType::F32,
            rows: l.rows,
            cols: l.reduction,
            bytes: weight,
        },
        bias: Tensor {
            dtype: DType::F32,
            rows: l.rows,
            cols: 1,
            bytes: bias,
        },
        activation: Activation::Identity,
        final_layer: true,
        rgb_input: false,
    }
}

/// Packs PyTorch-layout weights into the kernel layout of `layout`.
fn pack(layout: &LayerLayout, torch: &[f32]) -> Vec<u8> {
    let (rows, red) = (layout.rows, layout.reduction);
    let mut w = vec![0.0f32; rows * red];
    for r in 0..rows {
        for c in 0..red {
            w[f32_weight_index(rows, red, r, c)] =
                layout.weight_source(r, c).map_or(0.0, |i| torch[i]);
        }
    }
    w.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) % 2001) as f32 / 1000.0 - 1.0
        })
        .collect()
}

/// A layer over `planes` (the kernel's input planes) at one position with runs `runs`.
fn at(layer: &F32Layer<'_>, planes: [&[f32]; 3], runs: &kernels::Runs, cout: usize) -> Vec<f32> {
    let cp = padded(cout);
    let mut out = vec![0.0f32; cp];
    let work = kernels::Work {
        planes: &planes,
        runs,
        stride: 0,
        n: 1,
    };
    let place = kernels::Place {
        o0: 0,
        ostride: 0,
        cp,
    };
    layer.positions(work, &mut out, place);
    out.truncate(cout);
    out
}

#[test]
fn convolutions_through_runs_match_direct_convolutions() {
    for (cin, cout, size) in [
        (1usize, 2usize, 3usize),
        (3, 5, 4),
        (2, 1, 5),
        (3, 8, 4),
        (2, 20, 3),
    ] {
        let cp = padded(cin);
        // Channels-last, padded input.
        let chw = values(cin * size * size * size, (cin * 31 + size) as u64);
        let hwc3 =
            |z: usize, y: usize, x: usize, c: usize| chw[((c * size + z) * size + y) * size + x];
        let slice = |z: usize| -> Vec<f32> {
            let mut v = vec![0.0; size * size * cp];
            for y in 0..size {
                for x in 0..size {
                    for c in 0..cin {
                        v[(y * size + x) * cp + c] = hwc3(z, y, x, c);
                    }
                }
            }
            v
        };
        let slices: Vec<Vec<f32>> = (0..size).map(slice).collect();
        let bias = values(cout, 5);
        let bias_b: Vec<u8> = bias.iter().flat_map(|v| v.to_le_bytes()).collect();
        let make = |op: Op, torch: &[f32], packed: &mut Vec<u8>| {
            let l = Layer::new(op, false, Activation::Identity);
            let lay = LayerLayout::of(&[l, l], 0).unwrap();
            *packed = pack(&lay, torch);
            lay
        };

        // 3x3 conv on slice 0 (a 2-D map).
        let w2 = values(cout * cin * 9, 7);
        let mut p2 = Vec::new();
        let l2 = make(Op::Conv2d { cin, cout, size }, &w2, &mut p2);
        let t2 = identity_layer(&l2, &p2, &bias_b);
        for y in 0..size {
            for x in 0..size {
                let planes = [&slices[0][..], &[][..], &[][..]];
                let runs = kernels::conv2d_runs(y, x, size, cp);
                let got = at(&t2, planes, &runs, cout);
                for co in 0..cout {
                    let mut want = f64::from(bias[co]);
                    for ci in 0..cin {
                        for k in 0..9 {
                            let (iy, ix) = (y as isize + k / 3 - 1, x as isize + k % 3 - 1);
                            if iy >= 0 && ix >= 0 && iy < size as isize && ix < size as isize {
                                want += f64::from(w2[(co * cin + ci) * 9 + k as usize])
                                    * f64::from(hwc3(0, iy as usize, ix as usize, ci));
                            }
                        }
                    }
                    assert!(
                        (f64::from(got[co]) - want).abs() < 1e-5,
                        "conv2d {cin} {cout} {size} at {y} {x}"
                    );
                }
            }
        }

        // Transposed 3-D conv, kernel 4 stride 2 pad 1.
        let wt = values(cin * cout * 64, 9);
        let mut pt = Vec::new();
        let lt = make(Op::ConvTranspose3d { cin, cout, size }, &wt, &mut pt);
        let tt = identity_layer(&lt, &pt, &bias_b);
        let so = 2 * size;
        for oz in 0..so {
            let idx = kernels::transposed_planes(oz, size);
            let planes = idx.map(|i| i.map_or(&[][..], |i| &slices[i][..]));
            for oy in 0..so {
                for ox in 0..so {
                    let runs = kernels::transposed_runs(
                        oz % 2,
                        oy,
                        ox,
                        size,
                        cp,
                        idx.map(|i| i.is_some()),
                    );
                    let got = at(&tt, [planes[0], planes[1], &[]], &runs, cout);
                    for co in 0..cout {
                        let mut want = f64::from(bias[co]);
                        for ci in 0..cin {
                            for iz in 0..size {
                                for iy in 0..size {
                                    for ix in 0..size {
                                        let k =
                                            |o: usize, i: usize| o as isize + 1 - 2 * i as isize;
                                        let (kz, ky, kx) = (k(oz, iz), k(oy, iy), k(ox, ix));
                                        if [kz, ky, kx].iter().all(|&v| (0..4).contains(&v)) {
                                            let wi = ((ci * cout + co) * 4 + kz as usize) * 16
                                                + ky as usize * 4
                                                + kx as usize;
                                            want +=
                                                f64::from(wt[wi]) * f64::from(hwc3(iz, iy, ix, ci));
                                        }
                                    }
                                }
                            }
                        }
                        assert!(
                            (f64::from(got[co]) - want).abs() < 1e-5,
                            "transposed {cin} {cout} {size} at {oz} {oy} {ox}: {} vs {want}",
                            got[co]
                        );
                    }
                }
            }
        }

        // 3x3x3 conv.
        let w3 = values(cout * cin * 27, 11);
        let mut p3 = Vec::new();
        let l3 = make(Op::Conv3d { cin, cout, size }, &w3, &mut p3);
        let t3 = identity_layer(&l3, &p3, &bias_b);
        for z in 0..size {
            let get = |iz: isize| {
                if iz < 0 || iz >= size as isize {
                    &[][..]
                } else {
                    &slices[iz as usize][..]
                }
            };
            let planes = [get(z as isize - 1), get(z as isize), get(z as isize + 1)];
            for y in 0..size {
                for x in 0..size {
                    let runs = kernels::conv3d_runs(y, x, size, cp, planes.map(|p| !p.is_empty()));
                    let got = at(&t3, planes, &runs, cout);
                    for co in 0..cout {
                        let mut want = f64::from(bias[co]);
                        for ci in 0..cin {
                            for k in 0..27isize {
                                let (iz, iy, ix) = (
                                    z as isize + k / 9 - 1,
                                    y as isize + (k / 3) % 3 - 1,
                                    x as isize + k % 3 - 1,
                                );
                                if [iz, iy, ix].iter().all(|&v| v >= 0 && v < size as isize) {
                                    want += f64::from(w3[(co * cin + ci) * 27 + k as usize])
                                        * f64::from(hwc3(
                                            iz as usize,
                                            iy as usize,
                                            ix as usize,
                                            ci,
                                        ));
                                }
                            }
                        }
                        assert!(
                            (f64::from(got[co]) - want).abs() < 1e-5,
                            "conv3d {cin} {cout} {size}"
                        );
                    }
                }
            }
        }
    }
}
