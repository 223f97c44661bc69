//! The F/T sensor's reading: true wrench + bias + seeded Gaussian noise, quantised to counts.

use nalgebra::Vector3;
use peghole_spatial::Wrench;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::config::SensorConfig;

/// Bias, noise and resolution of an ATI-like transducer.
#[derive(Debug, Clone)]
pub(crate) struct SensorModel {
    bias: Wrench,
    force_noise: Option<Normal<f64>>,
    torque_noise: Option<Normal<f64>>,
    counts_per_force: f64,
    counts_per_torque: f64,
    rng: ChaCha8Rng,
}

impl SensorModel {
    /// `config` must have passed [`crate::SimConfig::validate`].
    pub(crate) fn new(config: &SensorConfig, seed: u64) -> Self {
        let normal = |std: f64| {
            (std > 0.0)
                .then(|| Normal::new(0.0, std).expect("invariant: validated std is finite and > 0"))
        };
        Self {
            bias: Wrench::new(
                Vector3::from(config.bias_force_n),
                Vector3::from(config.bias_torque_n_m),
            ),
            force_noise: normal(config.noise_force_std_n),
            torque_noise: normal(config.noise_torque_std_n_m),
            counts_per_force: config.counts_per_force,
            counts_per_torque: config.counts_per_torque,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    pub(crate) fn bias(&self) -> Wrench {
        self.bias
    }

    /// The reported reading for a true wrench on the sensor (in {S}, about its origin).
    pub(crate) fn read(&mut self, true_wrench_in_sensor: &Wrench) -> Wrench {
        let mut w = *true_wrench_in_sensor + self.bias;
        let rng = &mut self.rng;
        if let Some(n) = &self.force_noise {
            w.force.iter_mut().for_each(|f| *f += n.sample(rng));
        }
        if let Some(n) = &self.torque_noise {
            w.torque.iter_mut().for_each(|t| *t += n.sample(rng));
        }
        // The transducer reports integer counts (ATI Net F/T: value = counts / cpf).
        let cpf = self.counts_per_force;
        let cpt = self.counts_per_torque;
        w.force
            .iter_mut()
            .for_each(|f| *f = (*f * cpf).round() / cpf);
        w.torque
            .iter_mut()
            .for_each(|t| *t = (*t * cpt).round() / cpt);
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantises_to_counts_and_adds_bias() {
        let config = SensorConfig {
            noise_force_std_n: 0.0,
            noise_torque_std_n_m: 0.0,
            counts_per_force: 16.0,
            counts_per_torque: 1000.0,
            bias_force_n: [1.0, 0.0, 0.0],
            bias_torque_n_m: [0.0; 3],
            ..SensorConfig::default()
        };
        let mut s = SensorModel::new(&config, 1);
        let r = s.read(&Wrench::from_array([0.03, 0.04, -0.02, 0.0012, 0.0, 0.0]));
        assert_eq!(r.force.x, 1.0);
        assert_eq!(r.force.y, 0.0625);
        assert_eq!(r.force.z, 0.0);
        assert_eq!(r.torque.x, 0.001);
    }

    #[test]
    fn noise_has_the_configured_spread() {
        let config = SensorConfig {
            bias_force_n: [0.0; 3],
            bias_torque_n_m: [0.0; 3],
            ..SensorConfig::default()
        };
        let mut s = SensorModel::new(&config, 7);
        let n = 20_000;
        let var = (0..n)
            .map(|_| s.read(&Wrench::zero()).force.x.powi(2))
            .sum::<f64>()
            / n as f64;
        // The sample standard deviation of n Gaussian draws has relative standard error
        // 1/√(2n) (0.5 % here); allow 5 of them.
        let rel = (var.sqrt() / config.noise_force_std_n - 1.0).abs();
        assert!(rel < 5.0 / (2.0 * n as f64).sqrt(), "std off by {rel}");
    }
}
