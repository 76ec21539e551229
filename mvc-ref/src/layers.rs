//! Naive `f64` references of the trainer's layers (`mvc_train::nn`), written as directly from
//! the definitions as possible (direct convolution loops, no im2col, no GEMM), for the
//! property suites to check the fast `f32` layers' forwards against and to take finite
//! differences of. Layouts are the trainer's (PyTorch's); see `mvc_train::nn`.

/// Direct 3x3 (`kernel_depth = 1`, `depth = 1`) or 3x3x3 (`kernel_depth = 3`) convolution,
/// stride 1, padding 1, on one image `(cin, depth, side, side)`; weight `(cout, cin, kd, 3, 3)`.
#[allow(clippy::too_many_arguments)]
pub fn conv(
    input: &[f64],
    weight: &[f64],
    bias: &[f64],
    cin: usize,
    cout: usize,
    depth: usize,
    side: usize,
    kd: usize,
) -> Vec<f64> {
    let (pad_z, vol) = (kd / 2, depth * side * side);
    let mut out = vec![0.0; cout * vol];
    for co in 0..cout {
        for z in 0..depth {
            for y in 0..side {
                for x in 0..side {
                    let mut acc = bias[co];
                    for ci in 0..cin {
                        for kz in 0..kd {
                            for ky in 0..3 {
                                for kx in 0..3 {
                                    let (sz, sy, sx) = (z + kz, y + ky, x + kx);
                                    if sz < pad_z
                                        || sz - pad_z >= depth
                                        || sy < 1
                                        || sy > side
                                        || sx < 1
                                        || sx > side
                                    {
                                        continue;
                                    }
                                    let w = weight[(((co * cin + ci) * kd + kz) * 3 + ky) * 3 + kx];
                                    acc += w * input
                                        [ci * vol + ((sz - pad_z) * side + sy - 1) * side + sx - 1];
                                }
                            }
                        }
                    }
                    out[co * vol + (z * side + y) * side + x] = acc;
                }
            }
        }
    }
    out
}

/// Direct 3-D transposed convolution, kernel 4, stride 2, padding 1, on one image
/// `(cin, n, n, n)` to `(cout, 2n, 2n, 2n)`; weight `(cin, cout, 4, 4, 4)`: every input voxel
/// `i` adds `w * x` to output `2 i - 1 + k` for each tap `k` that lands inside.
pub fn conv_transpose(
    input: &[f64],
    weight: &[f64],
    bias: &[f64],
    cin: usize,
    cout: usize,
    n: usize,
) -> Vec<f64> {
    let m = 2 * n;
    let mut out = vec![0.0; cout * m * m * m];
    for co in 0..cout {
        out[co * m * m * m..(co + 1) * m * m * m].fill(bias[co]);
    }
    let target = |i: usize, k: usize| (2 * i + k).checked_sub(1).filter(|&o| o < m);
    for ci in 0..cin {
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let v = input[((ci * n + z) * n + y) * n + x];
                    for co in 0..cout {
                        for kz in 0..4 {
                            for ky in 0..4 {
                                for kx in 0..4 {
                                    let (Some(oz), Some(oy), Some(ox)) =
                                        (target(z, kz), target(y, ky), target(x, kx))
                                    else {
                                        continue;
                                    };
                                    let w = weight[(((ci * cout + co) * 4 + kz) * 4 + ky) * 4 + kx];
                                    out[((co * m + oz) * m + oy) * m + ox] += w * v;
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// `y = x W^T + b` for `(batch, inputs)` rows; weight `(outputs, inputs)`.
pub fn linear(x: &[f64], weight: &[f64], bias: &[f64], inputs: usize, outputs: usize) -> Vec<f64> {
    x.chunks(inputs)
        .flat_map(|row| {
            (0..outputs).map(move |o| {
                bias[o]
                    + (0..inputs)
                        .map(|i| weight[o * inputs + i] * row[i])
                        .sum::<f64>()
            })
        })
        .collect()
}

/// 2x2 max pooling, stride 2, of `planes` planes of side `side`.
pub fn maxpool2(input: &[f64], planes: usize, side: usize) -> Vec<f64> {
    let h = side / 2;
    let mut out = vec![0.0; planes * h * h];
    for p in 0..planes {
        for y in 0..h {
            for x in 0..h {
                let at = |dy: usize, dx: usize| input[(p * side + 2 * y + dy) * side + 2 * x + dx];
                out[(p * h + y) * h + x] = at(0, 0).max(at(0, 1)).max(at(1, 0)).max(at(1, 1));
            }
        }
    }
    out
}

/// Batch normalisation of `(batch, channels, spatial)`: with `running = None` batch
/// statistics (biased variance), else the given `(mean, var)` per channel; `eps` added.
#[allow(clippy::too_many_arguments)]
pub fn batchnorm(
    x: &[f64],
    gamma: &[f64],
    beta: &[f64],
    channels: usize,
    spatial: usize,
    running: Option<(&[f64], &[f64])>,
    eps: f64,
) -> Vec<f64> {
    let batch = x.len() / (channels * spatial);
    let idx = |b: usize, c: usize, s: usize| (b * channels + c) * spatial + s;
    let mut out = vec![0.0; x.len()];
    for c in 0..channels {
        let (mean, var) = match running {
            Some((m, v)) => (m[c], v[c]),
            None => batch_stats(x, c, channels, spatial),
        };
        for b in 0..batch {
            for s in 0..spatial {
                out[idx(b, c, s)] =
                    gamma[c] * (x[idx(b, c, s)] - mean) / (var + eps).sqrt() + beta[c];
            }
        }
    }

    out
}

/// Mean and biased variance of channel `c` of `(batch, channels, spatial)`.
pub fn batch_stats(x: &[f64], c: usize, channels: usize, spatial: usize) -> (f64, f64) {
    let vals: Vec<f64> = x
        .chunks(channels * spatial)
        .flat_map(|img| img[c * spatial..(c + 1) * spatial].iter().copied())
        .collect();
    let n = vals.len() as f64;
    let mean = vals.iter().sum::<f64>() / n;
    (
        mean,
        vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n,
    )
}

/// Softmax of each row of `k` values.
pub fn softmax(z: &[f64], k: usize) -> Vec<f64> {
    z.chunks(k)
        .flat_map(|row| {
            let max = row.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let e: Vec<f64> = row.iter().map(|v| (v - max).exp()).collect();
            let s: f64 = e.iter().sum();
            e.into_iter().map(move |v| v / s)
        })
        .collect()
}
