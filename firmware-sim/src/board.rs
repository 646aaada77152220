//! The simulated board's physics: sensor front end, actuator driver and timing.
//!
//! The board sits between the plant and the link. Each period it measures the plant's
//! observation through its sensors (noise, clipping, quantization), sends it to the
//! controller, and drives the plant with the controller's command through its actuators
//! (saturation, PWM resolution), delayed by the compute time, the clock jitter and optionally
//! one whole sample.
//!
//! Timing model: the plant steps on a fixed grid of period Ts and samples at the grid points.
//! The step of period `k` starts `j_k` after its grid point (`j_k` uniform in
//! `[0, jitter * Ts]`), computes for `compute * Ts`, and its command lands
//! `d_k = j_k + compute * Ts` after the grid point, plus one whole period with
//! `compute_delay`. Over the period in which a command lands, the plant (which holds its input
//! for a whole step) sees the time-weighted mean of the old and the new command:
//! `u = (d_k / Ts) * u_old + (1 - d_k / Ts) * u_new`. With no jitter, no compute time and no
//! delay this is exactly `u_new`.

use rand_core::Rng;
use serde::Serialize;

use crate::plant::Channel;

/// Everything about the simulated board. `Copy`, with [`Default`] = a plausible small motor
/// controller board; every field documents its unit.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct BoardConfig {
    /// Sensor front end.
    pub sensors: SensorConfig,
    /// Actuator driver.
    pub actuators: ActuatorConfig,
    /// Compute delay and clock jitter.
    pub timing: TimingConfig,
}

/// The sensor front end.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SensorConfig {
    /// ADC resolution, bits, over each [`Channel::Adc`]'s `[-full_scale, full_scale]`;
    /// 0 = ideal (no quantization, no clipping). Default 12.
    pub adc_bits: u8,
    /// Encoder counts per revolution (2 pi rad) of every [`Channel::Encoder`]; 0 = ideal.
    /// Default 4096 (a 1024-line encoder with quadrature decoding).
    pub encoder_counts_per_rev: u32,
    /// Standard deviation of the white Gaussian noise added to every measured channel before
    /// quantization, in the channel's units. Default 0.
    pub noise_std: f32,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            adc_bits: 12,
            encoder_counts_per_rev: 4096,
            noise_std: 0.0,
        }
    }
}

/// The actuator driver (an H-bridge driven by PWM).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ActuatorConfig {
    /// PWM duty resolution, bits: the command is rounded to a multiple of `1 / (2^bits - 1)`
    /// (the duty register's step, sign kept: an H-bridge) and capped at the largest step
    /// within `saturation`; 0 = ideal. Default 10.
    pub pwm_bits: u8,
    /// Largest command magnitude the driver delivers, as a fraction of full scale, in
    /// `(0, 1]`. Default 1 (the controller's own saturation at 1 is the only one).
    pub saturation: f32,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        Self {
            pwm_bits: 10,
            saturation: 1.0,
        }
    }
}

/// When commands take effect (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TimingConfig {
    /// The command computed from sample `k` lands one whole period later (a one-sample
    /// compute delay, as in a loop that writes its output at the next timer interrupt).
    /// Default false.
    pub compute_delay: bool,
    /// Largest delay of a step's start after its sample instant, fraction of Ts, in `[0, 1)`;
    /// each step draws uniformly in `[0, jitter]`. Default 0.
    pub jitter: f32,
    /// Compute time of one control step, fraction of Ts, in `[0, 1)`; `jitter + compute`
    /// must stay below 1. It also advances the simulated board's clock, so a value above the
    /// device's deadline shows as overruns. Default 0.
    pub compute: f32,
}

/// A board option is out of range.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("board option {name}: {reason}")]
pub struct BoardConfigError {
    /// The option's name.
    pub name: &'static str,
    /// Why it was refused.
    pub reason: String,
}

impl BoardConfig {
    /// The ideal board: no quantization, noise, saturation or delay. A controller on it sees
    /// exactly the plant's observation, and the plant exactly the controller's command.
    pub fn ideal() -> Self {
        Self {
            sensors: SensorConfig {
                adc_bits: 0,
                encoder_counts_per_rev: 0,
                noise_std: 0.0,
            },
            actuators: ActuatorConfig {
                pwm_bits: 0,
                saturation: 1.0,
            },
            timing: TimingConfig::default(),
        }
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), BoardConfigError> {
        let err = |name, reason: &str| {
            Err(BoardConfigError {
                name,
                reason: reason.to_string(),
            })
        };
        let s = &self.sensors;
        let a = &self.actuators;
        let t = &self.timing;
        if s.adc_bits > 24 {
            return err("adc_bits", "at most 24 bits");
        }
        if !(s.noise_std.is_finite() && s.noise_std >= 0.0) {
            return err("noise_std", "must be finite and >= 0");
        }
        if a.pwm_bits > 24 {
            return err("pwm_bits", "at most 24 bits");
        }
        if !(a.saturation > 0.0 && a.saturation <= 1.0) {
            return err("saturation", "must be in (0, 1]");
        }
        if !(t.jitter >= 0.0 && t.compute >= 0.0 && t.jitter + t.compute < 1.0) {
            return err(
                "jitter + compute",
                "each >= 0 and together below 1 (a period)",
            );
        }
        Ok(())
    }
}

/// Uniform sample in `[0, 1)` from the top 24 bits of a `u32` (exact in f32).
pub(crate) fn uniform01(rng: &mut impl Rng) -> f32 {
    (rng.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Standard normal sample (Box-Muller with the cosine branch; deterministic for a seeded RNG).
pub(crate) fn standard_normal(rng: &mut impl Rng) -> f32 {
    let u1 = 1.0 - uniform01(rng); // (0, 1]: ln is finite
    let u2 = uniform01(rng);
    libm::sqrtf(-2.0 * libm::logf(u1)) * libm::cosf(core::f32::consts::TAU * u2)
}

/// `x` rounded to the nearest multiple of `step` (ties away from zero).
fn quantize(x: f32, step: f32) -> f32 {
    libm::roundf(x / step) * step
}

impl SensorConfig {
    /// Measures the plant's observation `truth` into `out`, channel by channel.
    pub fn measure(
        &self,
        truth: &[f32],
        channels: &[Channel],
        rng: &mut impl Rng,
        out: &mut [f32],
    ) {
        for ((y, &x), &channel) in out.iter_mut().zip(truth).zip(channels) {
            let noisy = if self.noise_std > 0.0 && channel != Channel::Exact {
                x + self.noise_std * standard_normal(rng)
            } else {
                x
            };
            *y = match channel {
                Channel::Exact => x,
                Channel::Adc { full_scale } if self.adc_bits > 0 => {
                    let step = 2.0 * full_scale / ((1u32 << self.adc_bits) - 1) as f32;
                    quantize(noisy.clamp(-full_scale, full_scale), step)
                }
                Channel::Encoder if self.encoder_counts_per_rev > 0 => quantize(
                    noisy,
                    core::f32::consts::TAU / self.encoder_counts_per_rev as f32,
                ),
                Channel::Adc { .. } | Channel::Encoder => noisy,
            };
        }
    }
}

impl ActuatorConfig {
    /// The command the driver delivers for `command` (elements in `[-1, 1]`).
    pub fn drive(&self, command: &[f32], out: &mut [f32]) {
        if self.pwm_bits == 0 {
            for (u, &c) in out.iter_mut().zip(command) {
                *u = c.clamp(-self.saturation, self.saturation);
            }
            return;
        }
        // The largest duty register value within the saturation.
        let levels = ((1u32 << self.pwm_bits) - 1) as f32;
        let max_duty = libm::floorf(self.saturation * levels) / levels;
        for (u, &c) in out.iter_mut().zip(command) {
            *u = quantize(c, 1.0 / levels).clamp(-max_duty, max_duty);
        }
    }
}

impl TimingConfig {
    /// Fraction of the landing period that still sees the old command, given this period's
    /// jitter draw `jitter_fraction` (of Ts).
    pub fn old_fraction(&self, jitter_fraction: f32) -> f32 {
        (jitter_fraction + self.compute).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn default_board_is_valid_and_bad_options_are_named() {
        assert!(BoardConfig::default().validate().is_ok());
        assert!(BoardConfig::ideal().validate().is_ok());
        let mut c = BoardConfig::default();
        c.timing.jitter = 0.6;
        c.timing.compute = 0.5;
        assert_eq!(c.validate().unwrap_err().name, "jitter + compute");
        let mut c = BoardConfig::default();
        c.actuators.saturation = 0.0;
        assert_eq!(c.validate().unwrap_err().name, "saturation");
    }

    #[test]
    fn adc_clips_and_quantizes_and_encoder_counts_angles() {
        let s = SensorConfig {
            adc_bits: 3,
            encoder_counts_per_rev: 8,
            noise_std: 0.0,
        };
        // 3 bits over [-7, 7]: steps of 2.
        let channels = [
            Channel::Adc { full_scale: 7.0 },
            Channel::Adc { full_scale: 7.0 },
            Channel::Encoder,
            Channel::Exact,
        ];
        let mut out = [0.0; 4];
        let mut rng = Pcg64Mcg::seed_from_u64(0);
        s.measure(&[2.9, 100.0, 0.5, 0.123], &channels, &mut rng, &mut out);
        let count = core::f32::consts::TAU / 8.0;
        assert_eq!(out, [2.0, 8.0, count, 0.123]);
    }

    #[test]
    fn ideal_sensors_pass_the_truth_through() {
        let s = BoardConfig::ideal().sensors;
        let truth = [0.1234567, -9.87654, 3.0];
        let mut out = [0.0; 3];
        let channels = [
            Channel::Adc { full_scale: 1.0 },
            Channel::Encoder,
            Channel::Exact,
        ];
        s.measure(&truth, &channels, &mut Pcg64Mcg::seed_from_u64(1), &mut out);
        assert_eq!(out, truth);
    }

    #[test]
    fn noise_has_the_configured_spread() {
        let s = SensorConfig {
            adc_bits: 0,
            encoder_counts_per_rev: 0,
            noise_std: 0.5,
        };
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let n = 20_000;
        let mut sum = 0.0f64;
        let mut sq = 0.0f64;
        for _ in 0..n {
            let mut y = [0.0];
            s.measure(
                &[1.0],
                &[Channel::Adc { full_scale: 1.0 }],
                &mut rng,
                &mut y,
            );
            sum += f64::from(y[0]);
            sq += f64::from(y[0]).powi(2);
        }
        let mean = sum / n as f64;
        let std = (sq / n as f64 - mean * mean).sqrt();
        assert!((mean - 1.0).abs() < 0.02, "mean {mean}");
        assert!((std - 0.5).abs() < 0.02, "std {std}");
    }

    #[test]
    fn pwm_rounds_the_duty_and_the_driver_saturates() {
        let a = ActuatorConfig {
            pwm_bits: 2, // duty steps of 1/3
            saturation: 0.9,
        };
        let mut out = [0.0; 3];
        a.drive(&[0.2, -0.5, 1.0], &mut out);
        assert_eq!(out, [1.0 / 3.0, -2.0 / 3.0, 2.0 / 3.0]);
        let a = ActuatorConfig {
            pwm_bits: 0,
            saturation: 0.9,
        };
        a.drive(&[0.2, -0.95, 1.0], &mut out);
        assert_eq!(out, [0.2, -0.9, 0.9]);
    }
}
