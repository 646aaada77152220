//! A model's nonzero transitions listed per row, for dynamic programming on the host.
//!
//! The core stores `T` and `R` dense (`n_states^2 * n_actions`, the device's layout), and a
//! sweep over dense rows reads every zero: on 1024 states x 16 actions with 8 successors per
//! row, 99 % of what it reads. [`SparseMdp`] lists each row's entries `T > 0` once, in
//! increasing next state, and implements the core's [`DpModel`] on them: the same terms in the
//! same order, so value and policy iteration return the same solution bit for bit.

use rlfc_core::tabular::{DpModel, Mdp, MdpError};

/// One stored transition of a row: `T(s, next, a) > 0` and its reward.
#[derive(Clone, Copy, Debug)]
struct Entry {
    next: u32,
    p: f32,
    r: f32,
}

/// An [`Mdp`] with its nonzero `T(s,:,a)` entries listed row by row (compressed rows: row
/// `s * n_actions + a` holds `entries[starts[row]..starts[row + 1]]`). One array of 12-byte
/// entries keeps a sweep's reads in one stream; 32-bit offsets suffice, since the caps (1024
/// states x 16 actions x 1024 successors) stay below 2^24 entries.
#[derive(Clone, Debug)]
pub struct SparseMdp<'a, const MAX_STATES: usize, const MAX_ACTIONS: usize, M> {
    mdp: &'a Mdp<MAX_STATES, MAX_ACTIONS, M>,
    starts: Vec<u32>,
    entries: Vec<Entry>,
}

impl<'a, const MAX_STATES: usize, const MAX_ACTIONS: usize, M>
    SparseMdp<'a, MAX_STATES, MAX_ACTIONS, M>
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    /// Lists the rows of `mdp` (one pass over the dense `T`).
    pub fn new(mdp: &'a Mdp<MAX_STATES, MAX_ACTIONS, M>) -> Result<Self, MdpError> {
        let rows = mdp.n_states() * mdp.n_actions();
        let mut starts = Vec::with_capacity(rows + 1);
        let mut entries = Vec::new();
        starts.push(0);
        for s in 0..mdp.n_states() {
            for a in 0..mdp.n_actions() {
                mdp.for_each_successor(s, a, |next, p, r| {
                    // `next < n_states <= MAX_STATES`, far below u32::MAX.
                    let next = u32::try_from(next).unwrap_or(u32::MAX);
                    entries.push(Entry { next, p, r });
                })?;
                // At most n_states^2 * n_actions entries: within u32 for any model the
                // host builds (checked, not assumed).
                let len = u32::try_from(entries.len()).map_err(|_| MdpError::StateOutOfRange {
                    state: s,
                    n_states: mdp.n_states(),
                })?;
                starts.push(len);
            }
        }
        Ok(Self {
            mdp,
            starts,
            entries,
        })
    }

    /// Stored entries (nonzero `T`).
    pub fn entries(&self) -> usize {
        self.entries.len()
    }

    /// The entries of row `(s, a)`.
    fn row(&self, s: usize, a: usize) -> Result<&[Entry], MdpError> {
        let n_states = self.mdp.n_states();
        if s >= n_states {
            return Err(MdpError::StateOutOfRange { state: s, n_states });
        }
        let n_actions = self.mdp.n_actions();
        if a >= n_actions {
            return Err(MdpError::ActionOutOfRange {
                action: a,
                n_actions,
            });
        }
        let row = s * n_actions + a;
        let range = match (self.starts.get(row), self.starts.get(row + 1)) {
            (Some(&begin), Some(&end)) => begin as usize..end as usize,
            _ => return Err(MdpError::StateOutOfRange { state: s, n_states }),
        };
        self.entries
            .get(range)
            .ok_or(MdpError::StateOutOfRange { state: s, n_states })
    }
}

impl<const MAX_STATES: usize, const MAX_ACTIONS: usize, M> DpModel<MAX_STATES, MAX_ACTIONS>
    for SparseMdp<'_, MAX_STATES, MAX_ACTIONS, M>
where
    M: AsRef<[f32]> + AsMut<[f32]>,
{
    fn n_states(&self) -> usize {
        self.mdp.n_states()
    }
    fn n_actions(&self) -> usize {
        self.mdp.n_actions()
    }
    fn is_terminal(&self, s: usize) -> bool {
        self.mdp.is_terminal(s)
    }
    fn is_start_state(&self, s: usize) -> bool {
        self.mdp.is_start_state(s)
    }
    fn is_valid_action(&self, s: usize, a: usize) -> bool {
        self.row(s, a).is_ok_and(|row| !row.is_empty())
    }
    fn validate(&self) -> Result<(), MdpError> {
        self.mdp.validate()
    }
    fn for_each_successor(
        &self,
        s: usize,
        a: usize,
        mut f: impl FnMut(usize, f32, f32),
    ) -> Result<(), MdpError> {
        for e in self.row(s, a)? {
            f(e.next as usize, e.p, e.r);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tabular::spec::{SpecFormat, parse_spec};
    use rlfc_core::tabular::{DpOptions, policy_iteration, value_iteration};

    #[test]
    fn sparse_rows_give_the_dense_solution_bit_for_bit() -> Result<(), Box<dyn std::error::Error>> {
        let text = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/examples/slippery.json"),
        )?;
        let loaded = parse_spec(&text, SpecFormat::Json, "slippery.json")?;
        let sparse = SparseMdp::new(&loaded.mdp)?;
        assert!(sparse.entries() < loaded.mdp.n_states().pow(2) * loaded.mdp.n_actions());
        for discount in [0.5, 0.9, 0.99] {
            let options = DpOptions::new(discount);
            assert_eq!(
                value_iteration(&sparse, &options)?,
                value_iteration(&loaded.mdp, &options)?
            );
            assert_eq!(
                policy_iteration(&sparse, &options)?,
                policy_iteration(&loaded.mdp, &options)?
            );
        }
        Ok(())
    }
}
