//! The trained-table file (`rlfc mdp train --out`, `rlfc mdp sim --agent`).
//!
//! Layout (little endian):
//!
//! | bytes | what |
//! |---|---|
//! | 4 | magic `RLFQ` |
//! | 2 | format version ([`AGENT_FILE_VERSION`]) |
//! | 4 | payload length n |
//! | n | payload: [`AgentFile`] in postcard |
//! | 4 | CRC-32 (ISO-HDLC) of the payload |
//!
//! Loading checks each in turn, then the table's dimensions against its names, and (for `sim`)
//! the names against the spec, so a file from another MDP is refused with a clear message.

use std::path::{Path, PathBuf};

use rlfc_core::tabular::{AgentOptions, Method, QTable, UpdateRule};
use serde::{Deserialize, Serialize};

use rlfc_core::policy::crc32;

use super::{HOST_MAX_ACTIONS, HOST_MAX_STATES, HostMdp};

/// The first four bytes of an agent file.
pub const AGENT_FILE_MAGIC: [u8; 4] = *b"RLFQ";
/// The format version written and accepted.
pub const AGENT_FILE_VERSION: u16 = 1;

/// Why an agent file was refused.
#[derive(Debug, thiserror::Error)]
pub enum AgentFileError {
    /// Not an rlfc agent file.
    #[error("not an rlfc agent file (bad magic)")]
    BadMagic,
    /// Written by another format version.
    #[error("agent file version {found}, this rlfc reads version {AGENT_FILE_VERSION}")]
    Version {
        /// The file's version.
        found: u16,
    },
    /// Shorter than its header says.
    #[error("agent file is truncated")]
    Truncated,
    /// The payload does not match its checksum.
    #[error("agent file is corrupt (CRC mismatch)")]
    Crc,
    /// The payload does not decode.
    #[error("agent file payload does not decode: {0}")]
    Decode(String),
    /// The table's size disagrees with the names, or exceeds the capacity.
    #[error("agent file dimensions are inconsistent: {0}")]
    Dims(String),
    /// The table belongs to another MDP.
    #[error("agent does not match the spec: {0}")]
    Mismatch(String),
    /// The file could not be read.
    #[error("cannot read {}: {error}", .path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The file at `path` was refused.
    #[error("{}: {reason}", .path.display())]
    In {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: Box<AgentFileError>,
    },
    /// The file could not be written.
    #[error(transparent)]
    File(#[from] crate::io::FileError),
}

/// The saved agent options (the core enums as strings, so the file reads on its own).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SavedOptions {
    /// `"q"` or `"sarsa"`.
    pub method: String,
    /// `"sgdm"` or `"textbook"`.
    pub rule: String,
    /// DiscountFactor.
    pub discount: f32,
    /// Epsilon.
    pub epsilon: f32,
    /// EpsilonMin.
    pub epsilon_min: f32,
    /// EpsilonDecay.
    pub epsilon_decay: f32,
    /// LearnRate.
    pub learn_rate: f32,
    /// Momentum.
    pub momentum: f32,
    /// L2RegularizationFactor.
    pub l2: f32,
    /// Initial Q.
    pub initial_q: f32,
}

impl From<&AgentOptions> for SavedOptions {
    fn from(o: &AgentOptions) -> Self {
        Self {
            method: match o.method {
                Method::QLearning => "q",
                Method::Sarsa => "sarsa",
            }
            .into(),
            rule: match o.rule {
                UpdateRule::Sgdm => "sgdm",
                UpdateRule::Textbook => "textbook",
            }
            .into(),
            discount: o.discount,
            epsilon: o.epsilon,
            epsilon_min: o.epsilon_min,
            epsilon_decay: o.epsilon_decay,
            learn_rate: o.learn_rate,
            momentum: o.momentum,
            l2: o.l2,
            initial_q: o.initial_q,
        }
    }
}

/// The payload of an agent file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentFile {
    /// State names, in table order.
    pub states: Vec<String>,
    /// Action names, in table order.
    pub actions: Vec<String>,
    /// `Q(s, a)` row-major (`states.len() * actions.len()` values).
    pub q: Vec<f32>,
    /// Whether the table was trained in Q16.16 (values are exact in f32 below 256).
    pub fixed_point: bool,
    /// The options it was trained with.
    pub options: SavedOptions,
}

impl AgentFile {
    /// The file for a trained table of `mdp`.
    pub fn new(
        mdp: &HostMdp,
        q: &QTable<HOST_MAX_STATES, HOST_MAX_ACTIONS, f32>,
        fixed_point: bool,
        options: &AgentOptions,
    ) -> Self {
        let mut values = Vec::with_capacity(q.n_states() * q.n_actions());
        q.for_each(|_, _, v| values.push(v));
        Self {
            states: (0..mdp.n_states())
                .map(|s| mdp.state_name(s).to_string())
                .collect(),
            actions: (0..mdp.n_actions())
                .map(|a| mdp.action_name(a).to_string())
                .collect(),
            q: values,
            fixed_point,
            options: options.into(),
        }
    }

    /// Encodes magic, version, length, payload, CRC.
    pub fn to_bytes(&self) -> Result<Vec<u8>, AgentFileError> {
        let payload =
            postcard::to_stdvec(self).map_err(|e| AgentFileError::Decode(e.to_string()))?;
        let len = u32::try_from(payload.len())
            .map_err(|_| AgentFileError::Dims("table too large".into()))?;
        let mut out = Vec::with_capacity(payload.len() + 14);
        out.extend_from_slice(&AGENT_FILE_MAGIC);
        out.extend_from_slice(&AGENT_FILE_VERSION.to_le_bytes());
        out.extend_from_slice(&len.to_le_bytes());
        out.extend_from_slice(&payload);
        out.extend_from_slice(&crc32(&payload).to_le_bytes());
        Ok(out)
    }

    /// Decodes and checks a file's bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, AgentFileError> {
        if bytes.get(..4) != Some(&AGENT_FILE_MAGIC[..]) {
            return Err(AgentFileError::BadMagic);
        }
        let version = bytes
            .get(4..6)
            .and_then(|b| b.try_into().ok())
            .map(u16::from_le_bytes)
            .ok_or(AgentFileError::Truncated)?;
        if version != AGENT_FILE_VERSION {
            return Err(AgentFileError::Version { found: version });
        }
        let len = bytes
            .get(6..10)
            .and_then(|b| b.try_into().ok())
            .map(u32::from_le_bytes)
            .ok_or(AgentFileError::Truncated)? as usize;
        let payload = bytes.get(10..10 + len).ok_or(AgentFileError::Truncated)?;
        let crc = bytes
            .get(10 + len..14 + len)
            .and_then(|b| b.try_into().ok())
            .map(u32::from_le_bytes)
            .ok_or(AgentFileError::Truncated)?;
        if crc32(payload) != crc {
            return Err(AgentFileError::Crc);
        }
        let file: AgentFile =
            postcard::from_bytes(payload).map_err(|e| AgentFileError::Decode(e.to_string()))?;
        file.check_dims()?;
        Ok(file)
    }

    fn check_dims(&self) -> Result<(), AgentFileError> {
        let (n_states, n_actions) = (self.states.len(), self.actions.len());
        if n_states == 0 || n_actions == 0 {
            return Err(AgentFileError::Dims("no states or no actions".into()));
        }
        if n_states > HOST_MAX_STATES || n_actions > HOST_MAX_ACTIONS {
            return Err(AgentFileError::Dims(format!(
                "{n_states} x {n_actions} is over the capacity {HOST_MAX_STATES} x {HOST_MAX_ACTIONS}"
            )));
        }
        if self.q.len() != n_states * n_actions {
            return Err(AgentFileError::Dims(format!(
                "{} values for {n_states} states x {n_actions} actions",
                self.q.len()
            )));
        }
        if let Some(i) = self.q.iter().position(|v| !v.is_finite()) {
            return Err(AgentFileError::Dims(format!(
                "Q({},{}) is not finite",
                self.states.get(i / n_actions).map_or("?", String::as_str),
                self.actions.get(i % n_actions).map_or("?", String::as_str)
            )));
        }
        Ok(())
    }

    /// Checks that the file's states and actions are the spec's, in the same order.
    pub fn check_matches(&self, mdp: &HostMdp) -> Result<(), AgentFileError> {
        if self.states.len() != mdp.n_states() || self.actions.len() != mdp.n_actions() {
            return Err(AgentFileError::Mismatch(format!(
                "the agent has {} states x {} actions, the spec {} x {}",
                self.states.len(),
                self.actions.len(),
                mdp.n_states(),
                mdp.n_actions()
            )));
        }
        for (i, name) in self.states.iter().enumerate() {
            if mdp.state_name(i) != name {
                return Err(AgentFileError::Mismatch(format!(
                    "state {} is \"{name}\" in the agent, \"{}\" in the spec",
                    i + 1,
                    mdp.state_name(i)
                )));
            }
        }
        for (i, name) in self.actions.iter().enumerate() {
            if mdp.action_name(i) != name {
                return Err(AgentFileError::Mismatch(format!(
                    "action {} is \"{name}\" in the agent, \"{}\" in the spec",
                    i + 1,
                    mdp.action_name(i)
                )));
            }
        }
        Ok(())
    }

    /// The table.
    pub fn table(&self) -> Result<QTable<HOST_MAX_STATES, HOST_MAX_ACTIONS, f32>, AgentFileError> {
        let n_actions = self.actions.len();
        let mut q = QTable::new(self.states.len(), n_actions, 0.0)
            .map_err(|e| AgentFileError::Dims(e.to_string()))?;
        for (i, &v) in self.q.iter().enumerate() {
            q.set(i / n_actions, i % n_actions, v)
                .map_err(|e| AgentFileError::Dims(e.to_string()))?;
        }
        Ok(q)
    }

    /// Writes the file atomically.
    pub fn save(&self, path: &Path) -> Result<(), AgentFileError> {
        crate::io::write_atomic(path, &self.to_bytes()?)?;
        Ok(())
    }

    /// Reads and checks a file.
    pub fn load(path: &Path) -> Result<Self, AgentFileError> {
        let bytes = std::fs::read(path).map_err(|error| AgentFileError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        Self::from_bytes(&bytes).map_err(|reason| AgentFileError::In {
            path: path.to_path_buf(),
            reason: Box::new(reason),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> AgentFile {
        AgentFile {
            states: vec!["s1".into(), "s2".into()],
            actions: vec!["left".into(), "right".into()],
            q: vec![0.0, 1.0, 2.5, -3.0],
            fixed_point: false,
            options: (&AgentOptions::homework()).into(),
        }
    }

    #[test]
    fn round_trips_through_bytes() -> Result<(), AgentFileError> {
        let file = sample();
        let back = AgentFile::from_bytes(&file.to_bytes()?)?;
        assert_eq!(back, file);
        let q = back.table()?;
        assert_eq!(q.get(1, 0).ok(), Some(2.5));
        Ok(())
    }

    #[test]
    fn every_header_fault_is_named() -> Result<(), AgentFileError> {
        let good = sample().to_bytes()?;
        let mut bad_magic = good.clone();
        bad_magic[0] = b'X';
        assert!(matches!(
            AgentFile::from_bytes(&bad_magic),
            Err(AgentFileError::BadMagic)
        ));
        let mut bad_version = good.clone();
        bad_version[4] = 9;
        assert!(matches!(
            AgentFile::from_bytes(&bad_version),
            Err(AgentFileError::Version { found: 9 })
        ));
        assert!(matches!(
            AgentFile::from_bytes(&good[..good.len() - 1]),
            Err(AgentFileError::Truncated)
        ));
        let mut flipped = good.clone();
        flipped[12] ^= 1;
        assert!(matches!(
            AgentFile::from_bytes(&flipped),
            Err(AgentFileError::Crc)
        ));
        let mut wrong_dims = sample();
        wrong_dims.q.pop();
        assert!(matches!(
            AgentFile::from_bytes(&wrong_dims.to_bytes()?),
            Err(AgentFileError::Dims(_))
        ));
        Ok(())
    }
}
