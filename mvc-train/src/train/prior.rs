//! The pose prior's samples: "real" rotations drawn from the prior distribution (azimuth
//! uniform in [0, 360), elevation uniform in a configurable range) and the random sign flips
//! that teach the discriminator that `q` and `-q` are one rotation.

use anyhow::{Context, Result};
use mvc_infer::geometry::{Quat, azimuth_elevation_quaternion_jacobian};
use rand::{Rng, RngExt};

use crate::nets::{Discriminator, softplus};
use crate::optim::Adam;

/// A rotation from the prior: azimuth uniform in `[0, 2 pi)`, elevation uniform in
/// `[el_min, el_max]` (degrees), as the camera quaternion `[w, x, y, z]`.
pub fn sample_prior(elevation_deg: (f32, f32), rng: &mut impl Rng) -> [f32; 4] {
    let a = rng.random::<f32>() * std::f32::consts::TAU;
    let (lo, hi) = elevation_deg;
    let e = (lo + (hi - lo) * rng.random::<f32>()).to_radians();
    Quat::from_azimuth_elevation(a, e).to_array()
}

/// `q` or `-q`, with equal probability; returns the sign used (so gradients can be flipped
/// back).
pub fn random_sign(q: &mut [f32; 4], rng: &mut impl Rng) -> f32 {
    let s = if rng.random::<bool>() { 1.0 } else { -1.0 };
    q.iter_mut().for_each(|v| *v *= s);
    s
}

/// The logistic function.
pub fn sigmoid(z: f32) -> f32 {
    1.0 / (1.0 + (-z).exp())
}

/// One discriminator update: as many prior samples (each with a random sign) as there are
/// `fakes` (`(n, 4)` quaternions, signs already randomised), the loss
/// `mean softplus(-z_real) + mean softplus(z_fake)` (binary cross-entropy, real = 1), one Adam
/// step. Returns the loss before the step (`2 ln 2` for a discriminator that cannot tell).
///
/// # Errors
/// If `fakes` is not whole quaternions or the update fails (a non-finite gradient).
pub fn discriminator_step(
    disc: &mut Discriminator,
    opt: &mut Adam,
    fakes: &[f32],
    elevation_deg: (f32, f32),
    rng: &mut impl Rng,
) -> Result<f32> {
    let n = fakes.len() / 4;
    disc.weights_mut().zero_grad();
    let mut both = Vec::with_capacity(8 * n);
    for _ in 0..n {
        let mut q = sample_prior(elevation_deg, rng);
        random_sign(&mut q, rng);
        both.extend_from_slice(&q);
    }
    both.extend_from_slice(fakes);
    let z = disc.forward(&both)?.to_vec();
    let inv = 1.0 / n.max(1) as f32;
    let mut loss = 0.0;
    let dz: Vec<f32> = z
        .iter()
        .enumerate()
        .map(|(i, &z)| {
            if i < n {
                loss += softplus(-z) * inv;
                (sigmoid(z) - 1.0) * inv
            } else {
                loss += softplus(z) * inv;
                sigmoid(z) * inv
            }
        })
        .collect();
    disc.backward(&dz)?;
    let (p, g) = disc.weights_mut().params_and_grads();
    opt.step(p, g).context("discriminator update")?;
    disc.weights_mut().zero_grad();
    Ok(loss)
}

/// The adversarial prior's part of one training step: the discriminator, its optimiser,
/// the training RNG (the sign flips and the prior samples draw from it) and the prior's
/// elevation range (degrees).
pub struct Adversary<'a, R: Rng> {
    /// The discriminator.
    pub disc: &'a mut Discriminator,
    /// Its optimiser.
    pub disc_opt: &'a mut Adam,
    /// The training RNG.
    pub rng: &'a mut R,
    /// The prior's elevation range, degrees.
    pub elevation_deg: (f32, f32),
}

impl<R: Rng> Adversary<'_, R> {
    /// The adversarial prior: the generator loss `-log D(q)` of each chosen rotation (its
    /// gradient added to `d_az`, `d_el`), then one discriminator step; returns the per-image
    /// generator losses (unweighted) and the discriminator's loss.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        self,
        fakes: &[[f32; 4]],
        az: &[f32],
        el: &[f32],
        chosen: &[usize],
        k: usize,
        scale: f32,
        w: f32,
        d_az: &mut [f32],
        d_el: &mut [f32],
    ) -> Result<(Vec<f32>, f32)> {
        let n = fakes.len();
        let mut flipped = Vec::with_capacity(4 * n);
        let mut signs = Vec::with_capacity(n);
        for q in fakes {
            let mut q = *q;
            signs.push(random_sign(&mut q, self.rng));
            flipped.extend_from_slice(&q);
        }
        // Generator: -log sigmoid(z) = softplus(-z); d/dz = sigmoid(z) - 1.
        let z = self.disc.forward(&flipped)?.to_vec();
        let generator: Vec<f32> = z.iter().map(|&z| softplus(-z)).collect();
        let dz: Vec<f32> = z.iter().map(|&z| w * (sigmoid(z) - 1.0) * scale).collect();
        let dq = self.disc.backward(&dz)?;
        for j in 0..n {
            let i = j * k + chosen[j];
            let (ja, je) = azimuth_elevation_quaternion_jacobian(az[i], el[i]);
            for c in 0..4 {
                let g = signs[j] * dq[4 * j + c];
                d_az[i] += g * ja[c];
                d_el[i] += g * je[c];
            }
        }
        // Discriminator: real prior samples against the (fixed) chosen rotations.
        let loss = discriminator_step(
            self.disc,
            self.disc_opt,
            &flipped,
            self.elevation_deg,
            self.rng,
        )?;
        Ok((generator, loss))
    }
}

/// The generator cost `-log D(q)` of every hypothesis (`(images, K)`, as `az` and `el`),
/// averaged over `q` and `-q` (the discriminator is trained on random signs).
pub fn generator_costs(disc: &mut Discriminator, az: &[f32], el: &[f32]) -> Result<Vec<f32>> {
    let mut qs = Vec::with_capacity(8 * az.len());
    for (&a, &e) in az.iter().zip(el) {
        let q = Quat::from_azimuth_elevation(a, e).to_array();
        qs.extend_from_slice(&q);
        qs.extend(q.iter().map(|v| -v));
    }
    let z = disc.forward(&qs)?;
    Ok(z.chunks_exact(2)
        .map(|p| 0.5 * (softplus(-p[0]) + softplus(-p[1])))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prior_samples_cover_the_range() {
        let mut rng = crate::train::rng::seeded(1);
        let (mut lo, mut hi, mut az_hi) = (f32::MAX, f32::MIN, 0.0f32);
        for _ in 0..5000 {
            let q = sample_prior((-20.0, 40.0), &mut rng);
            let (a, e) = Quat::new(q[0], q[1], q[2], q[3])
                .unwrap()
                .azimuth_elevation();
            lo = lo.min(e.to_degrees());
            hi = hi.max(e.to_degrees());
            az_hi = az_hi.max(a.to_degrees());
        }
        assert!(
            lo > -20.01 && lo < -19.5 && hi < 40.01 && hi > 39.5,
            "{lo} {hi}"
        );
        assert!(az_hi > 359.0);
    }

    /// The discriminator alone must tell a collapsed pose distribution (four narrow azimuth
    /// bands, one elevation) from the prior: its loss has to fall well below `2 ln 2`.
    #[test]
    fn discriminator_separates_a_banded_distribution_from_the_prior() {
        let mut rng = crate::train::rng::seeded(1);
        let mut d = Discriminator::new(3);
        let mut opt = Adam::with_lr(d.weights().len(), 1e-3);
        let mut last = Vec::new();
        for it in 0..3000 {
            let mut fakes = Vec::new();
            for _ in 0..24 {
                let band = (rng.random::<f32>() * 4.0).floor() * 90.0 + 20.0;
                let a = (band + 10.0 * (rng.random::<f32>() - 0.5)).to_radians();
                let mut q = Quat::from_azimuth_elevation(a, 10f32.to_radians()).to_array();
                random_sign(&mut q, &mut rng);
                fakes.extend_from_slice(&q);
            }
            let loss =
                discriminator_step(&mut d, &mut opt, &fakes, (-20.0, 40.0), &mut rng).unwrap();
            if it >= 2500 {
                last.push(loss);
            }
        }
        let mean = last.iter().sum::<f32>() / last.len() as f32;
        assert!(mean < 0.7, "discriminator loss {mean} (2 ln 2 = 1.386)");
    }
}
