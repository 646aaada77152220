//! Experience replay: a ring buffer of transitions, struct-of-arrays, sampled uniformly.
//!
//! Each transition stores `terminated` only: a terminal state (a fall) is not bootstrapped, while
//! a time limit (truncation) is, so a truncated transition is stored as an ordinary one whose
//! `next_obs` is the real last observation (SB3 `handle_timeout_termination`, sfujim's
//! `done_bool`, CleanRL's `final_observation`).

use rand::RngExt;
use rand_core::Rng;
use serde::{Deserialize, Serialize};

/// A ring buffer of up to `capacity` transitions (MATLAB `ExperienceBufferLength`, SB3
/// `buffer_size`). The oldest transition is overwritten first.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    /// 1 where the transition continues (bootstrap), 0 where it ended in a terminal state.
    not_terminal: Vec<f32>,
}

/// A sampled minibatch, `[batch][dim]` row-major. Reused between samples: no allocation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Samples in the batch.
    pub size: usize,
    /// Observations.
    pub obs: Vec<f32>,
    /// Actions, in `[-1, 1]`.
    pub act: Vec<f32>,
    /// Rewards.
    pub reward: Vec<f32>,
    /// Next observations.
    pub next_obs: Vec<f32>,
    /// 1 to bootstrap from `next_obs`, 0 after a terminal state.
    pub not_terminal: Vec<f32>,
}

impl Batch {
    /// Buffers for `size` samples of the given dimensions.
    pub fn new(size: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            size,
            obs: vec![0.0; size * obs_dim],
            act: vec![0.0; size * act_dim],
            reward: vec![0.0; size],
            next_obs: vec![0.0; size * obs_dim],
            not_terminal: vec![0.0; size],
        }
    }
}

impl ReplayBuffer {
    /// An empty buffer. Memory grows with use up to `capacity` transitions of
    /// `2 obs_dim + act_dim + 2` floats each.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Self {
        assert!(capacity > 0, "replay capacity must be positive");
        Self {
            obs_dim,
            act_dim,
            capacity,
            len: 0,
            next: 0,
            obs: Vec::new(),
            act: Vec::new(),
            reward: Vec::new(),
            next_obs: Vec::new(),
            not_terminal: Vec::new(),
        }
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Maximum stored transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Stores one transition. `terminated` = the episode ended in a terminal state; a time
    /// limit is not terminal.
    pub fn push(
        &mut self,
        obs: &[f32],
        act: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
    ) {
        assert_eq!(obs.len(), self.obs_dim, "observation length");
        assert_eq!(act.len(), self.act_dim, "action length");
        assert_eq!(next_obs.len(), self.obs_dim, "next observation length");
        let flag = if terminated { 0.0 } else { 1.0 };
        if self.len < self.capacity {
            self.obs.extend_from_slice(obs);
            self.act.extend_from_slice(act);
            self.reward.push(reward);
            self.next_obs.extend_from_slice(next_obs);
            self.not_terminal.push(flag);
            self.len += 1;
        } else {
            let i = self.next;
            let (o, a) = (self.obs_dim, self.act_dim);
            self.obs[i * o..(i + 1) * o].copy_from_slice(obs);
            self.act[i * a..(i + 1) * a].copy_from_slice(act);
            self.reward[i] = reward;
            self.next_obs[i * o..(i + 1) * o].copy_from_slice(next_obs);
            self.not_terminal[i] = flag;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// Fills `batch` with `batch.size` transitions drawn uniformly with replacement (SB3,
    /// sfujim: `randint(0, size)`). Panics on an empty buffer.
    pub fn sample(&self, rng: &mut impl Rng, batch: &mut Batch) {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let (o, a) = (self.obs_dim, self.act_dim);
        for k in 0..batch.size {
            let i = rng.random_range(0..self.len);
            batch.obs[k * o..(k + 1) * o].copy_from_slice(&self.obs[i * o..(i + 1) * o]);
            batch.act[k * a..(k + 1) * a].copy_from_slice(&self.act[i * a..(i + 1) * a]);
            batch.reward[k] = self.reward[i];
            batch.next_obs[k * o..(k + 1) * o].copy_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            batch.not_terminal[k] = self.not_terminal[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    #[test]
    fn a_full_ring_overwrites_the_oldest_transition() {
        let mut buf = ReplayBuffer::new(3, 1, 1);
        for i in 0..5 {
            let x = i as f32;
            buf.push(&[x], &[x], x, &[x + 1.0], false);
        }
        assert_eq!(buf.len(), 3);
        let mut rewards = buf.reward.clone();
        rewards.sort_by(f32::total_cmp);
        assert_eq!(rewards, vec![2.0, 3.0, 4.0]);
    }

    #[test]
    fn samples_are_whole_transitions() {
        let mut buf = ReplayBuffer::new(10, 2, 1);
        for i in 0..10 {
            let x = i as f32;
            buf.push(
                &[x, -x],
                &[x / 10.0],
                100.0 + x,
                &[x + 1.0, -x - 1.0],
                i == 9,
            );
        }
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(0);
        let mut batch = Batch::new(64, 2, 1);
        buf.sample(&mut rng, &mut batch);
        for k in 0..64 {
            let x = batch.obs[2 * k];
            assert_eq!(batch.obs[2 * k + 1], -x);
            assert_eq!(batch.act[k], x / 10.0);
            assert_eq!(batch.reward[k], 100.0 + x);
            assert_eq!(batch.next_obs[2 * k], x + 1.0);
            assert_eq!(batch.not_terminal[k], if x == 9.0 { 0.0 } else { 1.0 });
        }
    }
}
