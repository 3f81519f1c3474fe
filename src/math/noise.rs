//! Seeded noise: independent pseudo-random streams keyed by (scene seed, stream name,
//! index), Gaussian samples, and a first-order Gauss-Markov process for drifting biases.
//!
//! The generator is xoshiro256++ seeded through SplitMix64 from an FNV-1a hash of the key,
//! so a stream depends only on its own key: adding or changing one sensor never changes
//! another sensor's noise, and the numbers are the same on every platform.

/// A seeded pseudo-random stream (xoshiro256++).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "sim",
    derive(bevy::reflect::Reflect),
    reflect(opaque, Clone, Debug, PartialEq)
)]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct NoiseStream {
    state: [u64; 4],
    spare_normal: Option<f64>,
}

fn splitmix64(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn fnv1a(bytes: &[u8], mut hash: u64) -> u64 {
    for b in bytes {
        hash ^= u64::from(*b);
        hash = hash.wrapping_mul(0x0000_0100_0000_01B3);
    }
    hash
}

impl NoiseStream {
    /// The stream for `name` (for example `"sonar/robot1"`) and `index` under `seed`.
    pub fn new(seed: u64, name: &str, index: u64) -> Self {
        let mut key = fnv1a(name.as_bytes(), 0xCBF2_9CE4_8422_2325);
        key = fnv1a(&seed.to_le_bytes(), key);
        key = fnv1a(&index.to_le_bytes(), key);
        let mut sm = key;
        let state = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
        ];
        Self {
            state,
            spare_normal: None,
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.state;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1), with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [low, high).
    pub fn uniform_in(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.uniform()
    }

    /// True with probability `p` (p <= 0: never, p >= 1: always).
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }

    /// A standard normal sample (Marsaglia's polar method).
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        loop {
            let u = 2.0 * self.uniform() - 1.0;
            let v = 2.0 * self.uniform() - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let factor = (-2.0 * s.ln() / s).sqrt();
                self.spare_normal = Some(v * factor);
                return u * factor;
            }
        }
    }

    /// A normal sample with standard deviation `sigma` and zero mean.
    pub fn normal(&mut self, sigma: f64) -> f64 {
        sigma * self.standard_normal()
    }
}

/// A first-order Gauss-Markov process: exponentially correlated noise with stationary
/// standard deviation `sigma` and correlation time `correlation_time_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "sim", derive(bevy::reflect::Reflect))]
#[cfg_attr(feature = "sim", derive(serde::Serialize, serde::Deserialize))]
pub struct GaussMarkov {
    /// Stationary standard deviation (same unit as the value).
    pub sigma: f64,
    /// Correlation time, s.
    pub correlation_time_s: f64,
    /// Current value.
    pub value: f64,
}

impl GaussMarkov {
    /// A process started from a draw of its stationary distribution.
    pub fn new(sigma: f64, correlation_time_s: f64, stream: &mut NoiseStream) -> Self {
        Self {
            sigma,
            correlation_time_s,
            value: stream.normal(sigma),
        }
    }

    /// Advances the process by `dt_s`, exactly: `x <- a x + sqrt(1 - a²) sigma w` with
    /// `a = exp(-dt / tau)`.
    pub fn step(&mut self, dt_s: f64, stream: &mut NoiseStream) -> f64 {
        let a = (-dt_s / self.correlation_time_s).exp();
        self.value = a * self.value + (1.0 - a * a).sqrt() * stream.normal(self.sigma);
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mean_and_sigma(samples: &[f64]) -> (f64, f64) {
        let n = samples.len() as f64;
        let mean = samples.iter().sum::<f64>() / n;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, var.sqrt())
    }

    #[test]
    fn streams_depend_only_on_their_key() {
        let mut a = NoiseStream::new(7, "gps/robot1", 0);
        let mut b = NoiseStream::new(7, "gps/robot1", 0);
        let mut other_name = NoiseStream::new(7, "gps/robot2", 0);
        let mut other_seed = NoiseStream::new(8, "gps/robot1", 0);
        let first = a.next_u64();
        assert_eq!(first, b.next_u64());
        assert_ne!(first, other_name.next_u64());
        assert_ne!(first, other_seed.next_u64());
    }

    #[test]
    fn uniform_and_normal_have_the_right_moments() {
        let mut s = NoiseStream::new(1, "test", 0);
        let u: Vec<f64> = (0..100_000).map(|_| s.uniform()).collect();
        assert!(u.iter().all(|x| (0.0..1.0).contains(x)));
        let (mean, sigma) = mean_and_sigma(&u);
        assert!((mean - 0.5).abs() < 0.005 && (sigma - (1.0f64 / 12.0).sqrt()).abs() < 0.005);
        let z: Vec<f64> = (0..100_000).map(|_| s.normal(2.0)).collect();
        let (mean, sigma) = mean_and_sigma(&z);
        assert!(mean.abs() < 0.02, "mean {mean}");
        assert!((sigma / 2.0 - 1.0).abs() < 0.01, "sigma {sigma}");
    }

    #[test]
    fn gauss_markov_is_stationary_and_correlated() {
        let (sigma, tau, dt) = (1.5, 10.0, 1.0);
        let mut runs = Vec::new();
        let mut lag_products = 0.0;
        for run in 0..2000 {
            let mut s_run = NoiseStream::new(3, "bias", run);
            let mut p = GaussMarkov::new(sigma, tau, &mut s_run);
            let start = p.value;
            for _ in 0..10 {
                p.step(dt, &mut s_run);
            }
            lag_products += start * p.value;
            runs.push(p.value);
        }
        let (_, measured) = mean_and_sigma(&runs);
        assert!(
            (measured / sigma - 1.0).abs() < 0.05,
            "stationary sigma {measured}"
        );
        let correlation = lag_products / 2000.0 / (sigma * sigma);
        let expected = (-10.0 * dt / tau).exp();
        assert!(
            (correlation - expected).abs() < 0.06,
            "correlation {correlation} vs {expected}"
        );
    }
}
