//! Seeded measurement noise, added between the simulation and the observer.

/// Seeded Gaussian measurement noise, added on the supervisor side between the simulation
/// and the observer: `y[i] += std[i] * N(0, 1)`. The same seed gives the same sequence, bit
/// for bit, on every machine (xoshiro256++ and rand_distr's ziggurat normal sampler).
#[derive(Debug, Clone)]
pub struct Noise {
    std: Vec<f64>,
    rng: rand_xoshiro::Xoshiro256PlusPlus,
}

impl Noise {
    /// Noise with one standard deviation per output (0 = none on that output).
    pub fn new(seed: u64, std: Vec<f64>) -> Self {
        use rand_xoshiro::rand_core::SeedableRng;
        Noise {
            std,
            rng: rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed),
        }
    }

    /// Adds the noise to `y`.
    ///
    /// # Real-time
    /// Arithmetic on the preallocated vector and the RNG state; no allocation, lock or I/O.
    #[inline]
    pub fn apply(&mut self, y: &mut [f64]) {
        use rand_distr::Distribution;
        for (v, &s) in y.iter_mut().zip(&self.std) {
            if s > 0.0 {
                let n: f64 = rand_distr::StandardNormal.sample(&mut self.rng);
                *v += s * n;
            }
        }
    }
}
