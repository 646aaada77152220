#!/usr/bin/env python3
"""SB3 TD3 on Pendulum-v1, single-threaded CPU training throughput: the peer baseline of
docs/performance.md, run in the same session as `rlfc bench`.

setup:  python3 -m venv /tmp/sb3 && /tmp/sb3/bin/pip install stable-baselines3==2.9.2 gymnasium
run:    taskset -c 0 /tmp/sb3/bin/python scripts/peers/sb3_td3_speed.py

usage: sb3_td3_speed.py [--config a|b|all] [--reps R] [--seed S]
  a: net_arch [400, 300], batch 256, timed N=2000 steps
  b: net_arch [64, 64],   batch 128, timed N=5000 steps
Each rep builds a fresh model, runs learn(500) as warm-up (past
learning_starts=100), then times learn(N, reset_num_timesteps=False).
"""
import os
os.environ["OMP_NUM_THREADS"] = "1"
os.environ["MKL_NUM_THREADS"] = "1"
os.environ.setdefault("CUDA_VISIBLE_DEVICES", "")

import argparse, statistics, sys, time
import numpy as np
import torch
torch.set_num_threads(1)
try:
    torch.set_num_interop_threads(1)
except RuntimeError:
    pass
import gymnasium as gym
import stable_baselines3
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise

CONFIGS = {
    "a": dict(net_arch=[400, 300], batch_size=256, n=2000),
    "b": dict(net_arch=[64, 64], batch_size=128, n=5000),
}
WARMUP = 500


def run_once(cfg, seed):
    env = gym.make("Pendulum-v1")
    n_act = env.action_space.shape[-1]
    noise = NormalActionNoise(mean=np.zeros(n_act), sigma=0.1 * np.ones(n_act))
    model = TD3(
        "MlpPolicy", env,
        policy_kwargs=dict(net_arch=cfg["net_arch"]),
        batch_size=cfg["batch_size"],
        buffer_size=1_000_000, learning_starts=100, train_freq=1,
        gradient_steps=1, policy_delay=2, action_noise=noise,
        device="cpu", verbose=0, seed=seed,
    )
    model.learn(total_timesteps=WARMUP)
    t0 = time.perf_counter()
    model.learn(total_timesteps=cfg["n"], reset_num_timesteps=False)
    dt = time.perf_counter() - t0
    env.close()
    return cfg["n"] / dt


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="all", choices=["a", "b", "all"])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"# sb3 {stable_baselines3.__version__} torch {torch.__version__} "
          f"gymnasium {gym.__version__} numpy {np.__version__} "
          f"torch_threads {torch.get_num_threads()}", flush=True)
    names = ["a", "b"] if args.config == "all" else [args.config]
    for name in names:
        cfg = CONFIGS[name]
        vals = [run_once(cfg, args.seed + r) for r in range(args.reps)]
        med = statistics.median(vals)
        arch = "-".join(map(str, cfg["net_arch"]))
        print(f"sb3_td3 config={name} net={arch} batch={cfg['batch_size']} "
              f"N={cfg['n']} median_steps_per_s={med:.1f} "
              f"median_ms_per_step={1000/med:.2f} "
              f"runs=[{', '.join(f'{v:.1f}' for v in vals)}]", flush=True)


if __name__ == "__main__":
    main()
