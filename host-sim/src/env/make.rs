//! The plant factory: one match arm per plant, so `--env NAME` reaches every plant the same way.

use serde::{Deserialize, Serialize};

use super::Env;
use super::pendulum::Pendulum;

/// The plants `rlfc train --env` knows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum EnvKind {
    /// Gymnasium's Pendulum-v1 (the validation plant).
    Pendulum,
    /// The planar walking biped of MATLAB's example (issue #5).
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
    /// The plant exists by name but is not in this build yet.
    #[error("the {0} plant is not built yet (issue #5); available: pendulum")]
    NotBuilt(&'static str),
}

/// Builds a plant, ready for `reset`. Every run gets its own instance, so runs can live on
/// separate threads.
pub fn make(kind: EnvKind) -> Result<Box<dyn Env + Send>, MakeError> {
    match kind {
        EnvKind::Pendulum => Ok(Box::new(Pendulum::new())),
        EnvKind::Biped => Err(MakeError::NotBuilt("biped")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pendulum_is_built_and_biped_says_why_not() {
        let env = make(EnvKind::Pendulum).unwrap();
        assert_eq!(env.spec().obs_dim(), 3);
        let err = make(EnvKind::Biped).err().unwrap();
        assert!(err.to_string().contains("not built yet"));
    }
}
