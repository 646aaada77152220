//! TD3 (Fujimoto et al. 2018), and DDPG as its configuration (one critic, no smoothing, delay 1).
//!
//! [`Td3::update`] is one gradient step and reads like sfujim's `TD3.train`. Everything it
//! touches is preallocated in [`Td3::new`]: an update does not allocate. With two threads
//! ([`Td3::set_threads`]) the twin critics' target evaluation and regression steps run side by
//! side; each critic's arithmetic is unchanged, so the result is the same bytes as with one.

use rand_core::Rng;
use serde::{Deserialize, Serialize};

use super::options::{ActorObjective, CriticLoss, CriticTopology, Td3Options};
use crate::nn::gemm::Precision;
use crate::nn::{Activation, Adam, Mlp, MlpSpec, SideSpec, Tape};
use crate::noise::smoothing;
use crate::replay::{Batch, ReplayBuffer};

/// One critic with its target and optimizer (the part of a checkpoint).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CriticState {
    /// The critic Q_k(s, a).
    pub net: Mlp,
    /// Its target Q'_k.
    pub target: Mlp,
    /// Its optimizer state.
    pub adam: Adam,
}

/// Everything an agent learns: networks, targets, optimizer moments, update count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Td3State {
    /// The actor pi(s), tanh output in `[-1, 1]`.
    pub actor: Mlp,
    /// Its target pi'.
    pub actor_target: Mlp,
    /// The actor's optimizer state.
    pub actor_adam: Adam,
    /// One or two critics.
    pub critics: Vec<CriticState>,
    /// Critic updates done (`total_it` in sfujim).
    pub updates: u64,
}

/// What one update measured (for logs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateInfo {
    /// Mean critic loss over the critics (before the step).
    pub critic_loss: f32,
    /// Actor loss `-mean Q`, when the actor was updated.
    pub actor_loss: Option<f32>,
}

/// Per-critic buffers.
#[derive(Clone, Debug)]
struct CriticWork {
    tape: Tape,
    target_tape: Tape,
    one: Tape,
    grads: Vec<f32>,
    q_next: Vec<f32>,
    dq: Vec<f32>,
    loss: f32,
}

/// Buffers shared by the update.
#[derive(Clone, Debug)]
struct Work {
    batch: Batch,
    actor_tape: Tape,
    actor_target_tape: Tape,
    actor_one: Tape,
    actor_grads: Vec<f32>,
    next_action: Vec<f32>,
    target_q: Vec<f32>,
    action_grad: ActionGrad,
    critics: Vec<CriticWork>,
}

/// Buffers of the actor's gradient through the critics ([`ActionGrad::through_min_critic`]).
#[derive(Clone, Debug)]
struct ActionGrad {
    /// Per sample, the smallest Q over the critics used, and which critic gave it.
    q_min: Vec<f32>,
    which: Vec<usize>,
    /// The output gradient fed to one critic's backward pass.
    dq: Vec<f32>,
    /// `dL/da`, summed over the critics, and one critic's share.
    d_action: Vec<f32>,
    d_action_k: Vec<f32>,
}

impl ActionGrad {
    fn new(batch: usize, act_dim: usize) -> Self {
        Self {
            q_min: vec![0.0; batch],
            which: vec![0; batch],
            dq: vec![0.0; batch],
            d_action: vec![0.0; batch * act_dim],
            d_action_k: vec![0.0; batch * act_dim],
        }
    }

    /// The actor loss `-mean_i min_k Q_k(s_i, pi(s_i))` over the first `n_used` critics, and
    /// its gradient with respect to the actions into `self.d_action`: each sample's gradient
    /// goes through the critic that gave its minimum (ties: the first). The critics' own
    /// parameter gradients are not computed (the actor step does not need them).
    fn through_min_critic(
        &mut self,
        critics: &[CriticState],
        work: &mut [CriticWork],
        obs: &[f32],
        a_pi: &[f32],
        n_used: usize,
    ) -> f32 {
        let n = self.q_min.len();
        for (k, (c, w)) in critics.iter().zip(work.iter_mut()).take(n_used).enumerate() {
            let q = c.net.forward(obs, a_pi, n, &mut w.tape);
            if k == 0 {
                self.q_min.copy_from_slice(q);
                self.which.fill(0);
            } else {
                let mins = self.q_min.iter_mut().zip(self.which.iter_mut());
                for (&q, (min, which)) in q.iter().zip(mins) {
                    if q < *min {
                        *min = q;
                        *which = k;
                    }
                }
            }
        }
        let loss = -self.q_min.iter().sum::<f32>() / n as f32;
        // dL/da = -(1/n) dQ_k/da through the critic k that gave the minimum.
        self.d_action.fill(0.0);
        for (k, (c, w)) in critics.iter().zip(work.iter_mut()).take(n_used).enumerate() {
            let mut any = false;
            for (d, &j) in self.dq.iter_mut().zip(self.which.iter()) {
                *d = if j == k { -1.0 / n as f32 } else { 0.0 };
                any |= j == k;
            }
            if !any {
                continue;
            }
            c.net
                .backward(&mut w.tape, &self.dq, None, Some(&mut self.d_action_k));
            self.d_action
                .iter_mut()
                .zip(self.d_action_k.iter())
                .for_each(|(d, g)| *d += g);
        }
        loss
    }
}

/// A DDPG/TD3 agent.
pub struct Td3 {
    options: Td3Options,
    obs_dim: usize,
    act_dim: usize,
    state: Td3State,
    work: Work,
    pool: Option<rayon::ThreadPool>,
}

/// The actor's shape: obs -> hidden (ReLU) -> act (tanh).
pub fn actor_spec(options: &Td3Options, obs_dim: usize, act_dim: usize) -> MlpSpec {
    MlpSpec {
        inputs: obs_dim,
        hidden: options.actor_hidden.clone(),
        outputs: act_dim,
        hidden_activation: Activation::Relu,
        output_activation: Activation::Tanh,
        side: None,
    }
}

/// The critic's shape: obs (+ act, where the topology puts it) -> hidden (ReLU) -> 1.
pub fn critic_spec(options: &Td3Options, obs_dim: usize, act_dim: usize) -> MlpSpec {
    let side = match options.critic_topology {
        CriticTopology::Concat => SideSpec {
            inputs: act_dim,
            at_layer: 0,
            bias: false,
        },
        CriticTopology::Matlab => SideSpec {
            inputs: act_dim,
            at_layer: options.critic_hidden.len() - 1,
            bias: true,
        },
    };
    // MATLAB's observation path has no activation between FC h2 and the sum; the ReLU comes
    // after the sum, which is this layer's activation.
    MlpSpec {
        inputs: obs_dim,
        hidden: options.critic_hidden.clone(),
        outputs: 1,
        hidden_activation: Activation::Relu,
        output_activation: Activation::Identity,
        side: Some(side),
    }
}

impl CriticWork {
    fn new(net: &Mlp, batch: usize, precision: Precision) -> Self {
        Self {
            tape: net.tape(batch).with_precision(precision),
            target_tape: net.tape(batch).with_precision(precision),
            one: net.tape(1),
            grads: vec![0.0; net.params.len()],
            q_next: vec![0.0; batch],
            dq: vec![0.0; batch],
            loss: 0.0,
        }
    }
}

impl Td3 {
    /// A fresh agent for a plant with `obs_dim` observations and `act_dim` actions; networks
    /// drawn from `rng` (actor, then each critic; targets start as copies).
    pub fn new(options: Td3Options, obs_dim: usize, act_dim: usize, rng: &mut impl Rng) -> Self {
        let actor = Mlp::new(&actor_spec(&options, obs_dim, act_dim), options.init, rng);
        let critics = (0..options.num_critics)
            .map(|_| {
                let net = Mlp::new(&critic_spec(&options, obs_dim, act_dim), options.init, rng);
                CriticState {
                    target: net.clone(),
                    adam: Adam::new(options.critic_optimizer, net.params.len()),
                    net,
                }
            })
            .collect();
        let state = Td3State {
            actor_target: actor.clone(),
            actor_adam: Adam::new(options.actor_optimizer, actor.params.len()),
            actor,
            critics,
            updates: 0,
        };
        Self::from_state(options, obs_dim, act_dim, state)
    }

    /// An agent continuing from a saved state (buffers are rebuilt).
    pub fn from_state(
        options: Td3Options,
        obs_dim: usize,
        act_dim: usize,
        state: Td3State,
    ) -> Self {
        let b = options.mini_batch_size;
        let p = options.precision;
        let work = Work {
            batch: Batch::new(b, obs_dim, act_dim),
            actor_tape: state.actor.tape(b).with_precision(p),
            actor_target_tape: state.actor.tape(b).with_precision(p),
            actor_one: state.actor.tape(1),
            actor_grads: vec![0.0; state.actor.params.len()],
            next_action: vec![0.0; b * act_dim],
            target_q: vec![0.0; b],
            action_grad: ActionGrad::new(b, act_dim),
            critics: state
                .critics
                .iter()
                .map(|c| CriticWork::new(&c.net, b, p))
                .collect(),
        };
        Self {
            options,
            obs_dim,
            act_dim,
            state,
            work,
            pool: None,
        }
    }

    /// Runs the twin critics on `threads` threads (1 or 2). The numbers do not change.
    pub fn set_threads(&mut self, threads: usize) -> Result<(), rayon::ThreadPoolBuildError> {
        self.pool = if threads > 1 && self.state.critics.len() > 1 {
            Some(rayon::ThreadPoolBuilder::new().num_threads(2).build()?)
        } else {
            None
        };
        Ok(())
    }

    /// The options.
    pub fn options(&self) -> &Td3Options {
        &self.options
    }

    /// The learned state (for checkpoints).
    pub fn state(&self) -> &Td3State {
        &self.state
    }

    /// The actor.
    pub fn actor(&self) -> &Mlp {
        &self.state.actor
    }

    /// Greedy action `pi(obs)` for one observation, computed as the exported policy file
    /// computes it on the device, bit for bit ([`Mlp::forward_sample`]).
    pub fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        let a = self
            .state
            .actor
            .forward_sample(obs, &mut self.work.actor_one);
        action.copy_from_slice(a);
    }

    /// The critics' estimate at `obs` with the actor's action, `min_k Q_k(obs, pi(obs))`: MATLAB's
    /// EpisodeQ0 when `obs` is an episode's first observation.
    pub fn q0(&mut self, obs: &[f32]) -> f32 {
        let a = self
            .state
            .actor
            .forward_sample(obs, &mut self.work.actor_one);
        let mut q = f32::INFINITY;
        for (c, w) in self.state.critics.iter().zip(&mut self.work.critics) {
            q = q.min(c.net.forward(obs, a, 1, &mut w.one)[0]);
        }
        q
    }

    /// One gradient step on a minibatch from `replay`; `rng` draws the minibatch and the
    /// smoothing noise. Panics on an empty buffer.
    pub fn update(&mut self, replay: &ReplayBuffer, rng: &mut impl Rng) -> UpdateInfo {
        let o = &self.options;
        let Work {
            batch,
            actor_tape,
            actor_target_tape,
            actor_grads,
            next_action,
            target_q,
            action_grad,
            critics: work_critics,
            ..
        } = &mut self.work;
        let st = &mut self.state;
        let n = o.mini_batch_size;
        st.updates += 1;

        // Sample a minibatch of transitions (s, a, r, s', not_terminal).
        replay.sample(rng, batch);

        // Select the next action with the target actor and add clipped noise (target policy
        // smoothing): a' = clip(pi'(s') + clip(sigma N(0, 1), -c, c), -1, 1).
        let a_next = st
            .actor_target
            .forward(&batch.next_obs, &[], n, actor_target_tape);
        next_action.copy_from_slice(a_next);
        if o.target_policy_noise > 0.0 {
            for a in next_action.iter_mut() {
                *a = (*a + smoothing(rng, o.target_policy_noise, o.target_noise_clip))
                    .clamp(-1.0, 1.0);
            }
        }

        // Evaluate every target critic at (s', a').
        let (next_obs, next_action_ref) = (&batch.next_obs, &*next_action);
        for_each_critic(self.pool.as_ref(), &mut st.critics, work_critics, |c, w| {
            let q = c
                .target
                .forward(next_obs, next_action_ref, n, &mut w.target_tape);
            w.q_next.copy_from_slice(q);
        });

        // Clipped double-Q target: y = r + gamma * not_terminal * min_k Q'_k(s', a').
        for (i, y) in target_q.iter_mut().enumerate() {
            let q_next = work_critics
                .iter()
                .map(|w| w.q_next[i])
                .fold(f32::INFINITY, f32::min);
            *y = batch.reward[i] + o.discount_factor * batch.not_terminal[i] * q_next;
        }

        // Regress every critic on y: loss_k = scale * mean (Q_k(s, a) - y)^2, one Adam step each.
        let scale = match o.critic_loss {
            CriticLoss::Mse => 1.0,
            CriticLoss::HalfMse => 0.5,
        };
        let (obs, act, y) = (&batch.obs, &batch.act, &*target_q);
        for_each_critic(self.pool.as_ref(), &mut st.critics, work_critics, |c, w| {
            let q = c.net.forward(obs, act, n, &mut w.tape);
            let mut loss = 0.0;
            for ((d, &q), &y) in w.dq.iter_mut().zip(q).zip(y) {
                let e = q - y;
                loss += e * e;
                *d = scale * 2.0 * e / n as f32;
            }
            w.loss = scale * loss / n as f32;
            c.net.backward(&mut w.tape, &w.dq, Some(&mut w.grads), None);
            c.adam.step(&mut c.net.params, &mut w.grads, &c.net.tensors);
        });
        let mut info = UpdateInfo {
            critic_loss: work_critics.iter().map(|w| w.loss).sum::<f32>()
                / work_critics.len() as f32,
            actor_loss: None,
        };

        // Delayed policy update: every `policy_update_frequency` critic updates, ascend
        // Q(s, pi(s)): actor loss = -mean Q_1(s, pi(s)) (or -mean min_k Q_k).
        if st.updates.is_multiple_of(o.policy_update_frequency as u64) {
            let a_pi = st.actor.forward(&batch.obs, &[], n, actor_tape);
            let n_used = match o.actor_objective {
                ActorObjective::FirstCritic => 1,
                ActorObjective::MinCritic => st.critics.len(),
            };
            let loss =
                action_grad.through_min_critic(&st.critics, work_critics, &batch.obs, a_pi, n_used);
            info.actor_loss = Some(loss);
            // Backpropagate through the actor and take one Adam step.
            st.actor
                .backward(actor_tape, &action_grad.d_action, Some(actor_grads), None);
            st.actor_adam
                .step(&mut st.actor.params, actor_grads, &st.actor.tensors);
        }

        // Delayed target update: every `target_update_frequency` critic updates, Polyak-average
        // every target toward its network.
        if st.updates.is_multiple_of(o.target_update_frequency as u64) {
            let tau = o.target_smooth_factor;
            st.actor_target.polyak_from(&st.actor, tau);
            for c in st.critics.iter_mut() {
                c.target.polyak_from(&c.net, tau);
            }
        }
        info
    }

    /// Multiply-accumulates of one update, averaged over the policy delay: the figure behind
    /// the GFLOP/s in `rlfc bench` (1 MAC = 2 FLOP).
    pub fn macs_per_update(&self) -> f64 {
        let b = self.options.mini_batch_size as f64;
        let actor = &self.state.actor;
        let critic = &self.state.critics[0].net;
        let fwd = |m: &Mlp| m.macs_per_sample() as f64;
        let first = |m: &Mlp| (m.layers[0].inputs * m.layers[0].outputs) as f64;
        // Full backward: dW for every layer and side path, dX for every layer but the first.
        let bwd_full = |m: &Mlp| fwd(m) + fwd(m) - first(m);
        // Input-only backward down to the side path (dQ/da): dX of layers above it and dS.
        let bwd_side = |m: &Mlp| match &m.side {
            Some(s) => {
                let above: usize = m.layers[s.at_layer + 1..]
                    .iter()
                    .map(|l| l.inputs * l.outputs)
                    .sum();
                (above + s.inputs * m.layers[s.at_layer].outputs) as f64
            }
            None => 0.0,
        };
        let k = self.state.critics.len() as f64;
        let used = match self.options.actor_objective {
            ActorObjective::FirstCritic => 1.0,
            ActorObjective::MinCritic => k,
        };
        let critic_step = fwd(actor) + k * (fwd(critic) + fwd(critic) + bwd_full(critic));
        let actor_step = fwd(actor) + used * (fwd(critic) + bwd_side(critic)) + bwd_full(actor);
        b * (critic_step + actor_step / self.options.policy_update_frequency as f64)
    }

    /// Observation and action dimensions.
    pub fn dims(&self) -> (usize, usize) {
        (self.obs_dim, self.act_dim)
    }
}

/// Runs `f` on every critic with its buffers: on two threads when a pool is given and there
/// are two critics, else one after the other.
fn for_each_critic<F>(
    pool: Option<&rayon::ThreadPool>,
    critics: &mut [CriticState],
    work: &mut [CriticWork],
    f: F,
) where
    F: Fn(&mut CriticState, &mut CriticWork) + Sync,
{
    match (pool, critics, work) {
        (Some(pool), [c0, c1], [w0, w1]) => {
            pool.join(|| f(c0, w0), || f(c1, w1));
        }
        (_, critics, work) => {
            for (c, w) in critics.iter_mut().zip(work.iter_mut()) {
                f(c, w);
            }
        }
    }
}
