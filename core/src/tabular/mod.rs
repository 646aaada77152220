//! Finite MDPs and tabular reinforcement learning (homework Tasks 1-12).
