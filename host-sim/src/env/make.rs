//! The plant factory: one match arm per plant, so `--env NAME` reaches every plant the same way.

use serde::{Deserialize, Serialize};

use super::biped::{Biped, BipedOptions};
use super::pendulum::Pendulum;
use super::{Env, EnvError};

/// The plants `rlfc train --env` knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum EnvKind {
    /// Gymnasium's Pendulum-v1 (the validation plant).
    Pendulum,
    /// The planar walking biped of MATLAB's example (issue #5), default options.
    Biped,
}

impl EnvKind {
    /// The name used on the command line and in run files.
    pub fn name(self) -> &'static str {
        match self {
            EnvKind::Pendulum => "pendulum",
            EnvKind::Biped => "biped",
        }
    }
}

/// A plant could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MakeError {
    /// The plant refused its options.
    #[error("building the {0} plant: {1}")]
    Options(&'static str, EnvError),
}

/// Builds a plant with its default options, ready for `reset`. Every run gets its own instance,
/// so runs can live on separate threads.
pub fn make(kind: EnvKind) -> Result<Box<dyn Env + Send>, MakeError> {
    match kind {
        EnvKind::Pendulum => Ok(Box::new(Pendulum::new())),
        EnvKind::Biped => Biped::new(BipedOptions::default())
            .map(|b| Box::new(b) as Box<dyn Env + Send>)
            .map_err(|e| MakeError::Options("biped", e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_plant_is_built_with_its_dimensions() {
        let env = make(EnvKind::Pendulum).unwrap();
        assert_eq!((env.spec().obs_dim(), env.spec().act_dim()), (3, 1));
        let env = make(EnvKind::Biped).unwrap();
        assert_eq!(env.spec().act_dim(), 6);
        assert!(env.spec().obs_dim() >= 25, "{:?}", env.spec().observations);
    }
}
