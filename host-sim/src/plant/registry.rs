//! The plant registry: one match arm per plant, so `rlfc train --env`, `eval`, `render`, `hil
//! --plant` and `robustness` reach every plant the same way. A new plant is its file plus one
//! [`PlantKind`] variant and its arms here.

use rlfc_firmware_sim::Plant;
use rlfc_firmware_sim::plants::{Cart, NoisePlant};
use serde::{Deserialize, Serialize};

use super::biped::{Biped, BipedOptions};
use super::bridge::{BoardPlant, EnvPlant};
use super::pendulum::Pendulum;
use super::{Env, EnvError};

/// The plants rlfc knows. Run files store the variant's index (postcard) or its kebab-case
/// name (JSON): new variants go at the end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum PlantKind {
    /// Gymnasium's Pendulum-v1 (the validation plant; 3 observations, 1 action).
    Pendulum,
    /// The rapier2d walking biped (25 observations, 6 actions, Ts 25 ms, 400 steps), MATLAB's
    /// robot unless the plant flags say otherwise.
    Biped,
    /// The damped cart (2 observations, 1 action, Ts 20 ms, 200 steps).
    Cart,
    /// Seeded noise observations of the policy's size, reward 0: times a policy on `rlfc hil`;
    /// nothing to learn.
    Noise,
}

impl PlantKind {
    /// The name used on the command line and in run files.
    pub fn name(self) -> &'static str {
        match self {
            PlantKind::Pendulum => "pendulum",
            PlantKind::Biped => "biped",
            PlantKind::Cart => "cart",
            PlantKind::Noise => "noise",
        }
    }

    /// Whether the plant moves forward, so that the distance it covers is a figure (the
    /// pendulum's is always 0, the cart's is its travel along the rail).
    pub fn travels(self) -> bool {
        self == PlantKind::Biped
    }
}

/// A plant could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MakeError {
    /// The plant refused its options.
    #[error("building the {0} plant: {1}")]
    Options(&'static str, EnvError),
    /// Plant flags (`--friction`, `--push`, ...) given for a plant other than the biped.
    #[error("the plant flags (--friction, --push, ...) are the biped's; this is the {0} plant")]
    NotBiped(&'static str),
    /// The noise plant asked for as a learning environment.
    #[error("the noise plant has nothing to learn: it times a policy (`rlfc hil --plant noise`)")]
    NothingToLearn,
}

/// Refuses plant flags (non-default biped options) for a plant other than the biped.
fn only_the_biped_takes_flags(kind: PlantKind, biped: &BipedOptions) -> Result<(), MakeError> {
    if kind != PlantKind::Biped && *biped != BipedOptions::default() {
        return Err(MakeError::NotBiped(kind.name()));
    }
    Ok(())
}

/// Builds a plant with its default options, ready for `reset`. Every run gets its own instance,
/// so runs can live on separate threads.
pub fn make(kind: PlantKind) -> Result<Box<dyn Env + Send>, MakeError> {
    make_with(kind, &BipedOptions::default())
}

/// Builds a plant; `biped` are the biped's options (the plant flags), which the other plants
/// take only at their defaults.
pub fn make_with(kind: PlantKind, biped: &BipedOptions) -> Result<Box<dyn Env + Send>, MakeError> {
    only_the_biped_takes_flags(kind, biped)?;
    match kind {
        PlantKind::Pendulum => Ok(Box::new(Pendulum::new())),
        PlantKind::Biped => Biped::new(*biped)
            .map(|b| Box::new(b) as Box<dyn Env + Send>)
            .map_err(|e| MakeError::Options("biped", e)),
        PlantKind::Cart => Ok(Box::new(BoardPlant::new(
            Cart::default(),
            &["x (m)", "x' (m/s)"],
            &["force"],
        ))),
        PlantKind::Noise => Err(MakeError::NothingToLearn),
    }
}

/// Builds a plant for the host side of a HIL link, for a policy of `obs -> act` (the noise
/// plant takes that size and truncates after `noise_steps`).
pub fn make_hil(
    kind: PlantKind,
    biped: &BipedOptions,
    obs: usize,
    act: usize,
    noise_steps: usize,
) -> Result<Box<dyn Plant>, MakeError> {
    only_the_biped_takes_flags(kind, biped)?;
    match kind {
        // The cart is rlfc-firmware-sim's own plant, with its encoder channel.
        PlantKind::Cart => Ok(Box::new(Cart::default())),
        PlantKind::Noise => Ok(Box::new(NoisePlant::new(obs, act, noise_steps))),
        PlantKind::Pendulum => Ok(Box::new(EnvPlant::new(Pendulum::new()))),
        PlantKind::Biped => Biped::new(*biped)
            .map(|b| Box::new(EnvPlant::new(b)) as Box<dyn Plant>)
            .map_err(|e| MakeError::Options("biped", e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_plant_is_built_with_its_dimensions() {
        let env = make(PlantKind::Pendulum).unwrap();
        assert_eq!((env.spec().obs_dim(), env.spec().act_dim()), (3, 1));
        let env = make(PlantKind::Biped).unwrap();
        assert_eq!(env.spec().act_dim(), 6);
        assert!(env.spec().obs_dim() >= 25, "{:?}", env.spec().observations);
        let env = make(PlantKind::Cart).unwrap();
        assert_eq!((env.spec().obs_dim(), env.spec().act_dim()), (2, 1));
        assert_eq!(
            make(PlantKind::Noise).err(),
            Some(MakeError::NothingToLearn)
        );
    }

    #[test]
    fn the_cart_steps_alike_as_an_env_and_as_a_hil_plant() {
        let mut env = make(PlantKind::Cart).unwrap();
        let mut hil = make_hil(PlantKind::Cart, &BipedOptions::default(), 2, 1, 0).unwrap();
        let (mut a, mut b) = ([0.0f32; 2], [0.0f32; 2]);
        env.reset(7, &mut a).unwrap();
        hil.reset(7, &mut b).unwrap();
        for k in 0..250 {
            let u = [((k as f32) * 0.1).sin()];
            let s = env.step(&u, &mut a).unwrap();
            let t = hil.step(&u, &mut b).unwrap();
            assert_eq!(a, b);
            assert_eq!(
                (s.reward, s.terminated, s.truncated),
                (t.reward, t.terminated, t.truncated)
            );
            if s.done() {
                assert!(
                    env.step(&u, &mut a).is_err(),
                    "a step after the end is refused"
                );
                return;
            }
        }
        panic!("the cart truncates after 200 steps");
    }

    #[test]
    fn plant_flags_belong_to_the_biped() {
        let pushed = BipedOptions {
            final_time: 5.0,
            ..BipedOptions::default()
        };
        for kind in [PlantKind::Pendulum, PlantKind::Cart, PlantKind::Noise] {
            assert_eq!(
                make_with(kind, &pushed).err(),
                Some(MakeError::NotBiped(kind.name()))
            );
            assert!(make_hil(kind, &pushed, 2, 1, 10).is_err());
        }
        assert!(make_with(PlantKind::Biped, &pushed).is_ok());
    }
}
