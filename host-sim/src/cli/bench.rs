//! `rlfc bench`: speed of the plants, the update and whole training runs, on named
//! configurations, single-threaded and with two threads; the GEMM's peak as the reference for the
//! update's GFLOP/s. Build with `--release`: a debug build measures the debug build.
//!
//! Configurations (all TD3 unless named otherwise):
//! - `sb3-400-300`: SB3 defaults, 400-300 nets, batch 256, on Pendulum (the SB3 figure:
//!   about 80 steps/s);
//! - `sb3-64-64`: 64-64 nets, batch 128 (SB3: about 350 steps/s);
//! - `matlab-biped`: the biped example's agent (MATLAB critic, 400-300, batch 256) on the biped's
//!   dimensions (29 observations, 6 actions), update only;
//! - `rltools`: RLtools' TD3 Pendulum benchmark, a whole 10,000-step run (RLtools here: median
//!   1.52 s) with its final greedy return.

use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};
use rand::RngExt;
use rand_core::SeedableRng;
use serde::Serialize;

use crate::agent::{Algorithm, Preset, Td3, Td3Options};
use crate::bounds::{self, OptionError};
use crate::nn::amx;
use crate::nn::gemm::{Op, Precision, matmul};
use crate::noise::Noise;
use crate::plant::pendulum::Pendulum;
use crate::plant::{Env, PlantKind};
use crate::progress::Progress;
use crate::replay::ReplayBuffer;
use crate::train::{self, RunConfig, RunRng, Start, eval_seeds, evaluate, load_agent};

/// The named configurations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum BenchConfig {
    /// TD3, 400-300, batch 256 (SB3 defaults) on Pendulum.
    Sb3_400_300,
    /// TD3, 64-64, batch 128 on Pendulum.
    Sb3_64_64,
    /// TD3 of MATLAB's biped example on the biped's dimensions (update only).
    MatlabBiped,
    /// RLtools' TD3 Pendulum benchmark: a whole 10,000-step training run.
    Rltools,
}

/// Arguments of `rlfc bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Configurations to measure (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub configs: Vec<BenchConfig>,
    /// Thread counts to measure (1 and/or 2).
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub threads: Vec<usize>,
    /// Seconds per rate measurement.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Arithmetic of the large training products to measure (f32 and/or bf16; bf16 needs AMX).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "f32")]
    pub precision: Vec<Precision>,
    /// Repetitions of the RLtools run (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Also write the results as JSON here.
    #[arg(long)]
    pub json: Option<std::path::PathBuf>,
}

/// What `rlfc bench --json` writes: the machine beside its figures.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    /// Cores and CPU model.
    pub machine: String,
    /// The f32 product kernels that ran.
    pub f32_kernel: &'static str,
    /// The bf16 product kernels, if any.
    pub bf16_kernel: &'static str,
    /// The figures.
    pub measurements: Vec<Measurement>,
}

/// One measured figure.
#[derive(Clone, Debug, Serialize)]
pub struct Measurement {
    /// What was measured.
    pub name: String,
    /// Threads used.
    pub threads: usize,
    /// The figure.
    pub value: f64,
    /// Its unit.
    pub unit: String,
}

fn env_steps_per_sec(seconds: f64) -> anyhow::Result<f64> {
    let mut env = Pendulum::new();
    let mut obs = [0.0f32; 3];
    let mut rng = RunRng::seed_from_u64(0);
    env.reset(0, &mut obs)?;
    let (t0, mut n, mut episode) = (Instant::now(), 0u64, 0u64);
    while t0.elapsed().as_secs_f64() < seconds {
        for _ in 0..1000 {
            let a = [rng.random_range(-1.0f32..1.0)];
            if env.step(&a, &mut obs)?.done() {
                episode += 1;
                env.reset(episode, &mut obs)?;
            }
        }
        n += 1000;
    }
    Ok(n as f64 / t0.elapsed().as_secs_f64())
}

/// A replay buffer of `n` random transitions with the given dimensions.
fn random_replay(options: &Td3Options, obs_dim: usize, act_dim: usize, n: usize) -> ReplayBuffer {
    let mut rng = RunRng::seed_from_u64(1);
    let mut replay = ReplayBuffer::new(options.experience_buffer_length, obs_dim, act_dim);
    let mut o = vec![0.0f32; obs_dim];
    let mut o2 = vec![0.0f32; obs_dim];
    let mut a = vec![0.0f32; act_dim];
    for _ in 0..n {
        o.iter_mut()
            .for_each(|x| *x = rng.random_range(-1.0f32..1.0));
        o2.iter_mut()
            .for_each(|x| *x = rng.random_range(-1.0f32..1.0));
        a.iter_mut()
            .for_each(|x| *x = rng.random_range(-1.0f32..1.0));
        replay.push(&o, &a, rng.random_range(-1.0f32..0.0), &o2, false);
    }
    replay
}

/// Updates per second and achieved GFLOP/s of the update.
fn update_rate(
    options: &Td3Options,
    obs_dim: usize,
    act_dim: usize,
    threads: usize,
    seconds: f64,
) -> anyhow::Result<(f64, f64)> {
    let mut rng = RunRng::seed_from_u64(2);
    let mut agent = Td3::new(options.clone(), obs_dim, act_dim, &mut rng);
    agent.set_threads(threads).map_err(anyhow::Error::msg)?;
    let replay = random_replay(options, obs_dim, act_dim, 10_000);
    for _ in 0..20 {
        agent.update(&replay, &mut rng);
    }
    let (t0, mut n) = (Instant::now(), 0u64);
    while t0.elapsed().as_secs_f64() < seconds {
        for _ in 0..10 {
            agent.update(&replay, &mut rng);
        }
        n += 10;
    }
    let rate = n as f64 / t0.elapsed().as_secs_f64();
    Ok((rate, rate * 2.0 * agent.macs_per_update() / 1e9))
}

/// Steady-state training steps per second on Pendulum: act, explore, step, store, update.
fn training_rate(options: &Td3Options, threads: usize, seconds: f64) -> anyhow::Result<f64> {
    let mut env = Pendulum::new();
    let mut rng = RunRng::seed_from_u64(3);
    let mut agent = Td3::new(options.clone(), 3, 1, &mut rng);
    agent.set_threads(threads).map_err(anyhow::Error::msg)?;
    let mut replay = random_replay(options, 3, 1, options.mini_batch_size.max(1000));
    let mut noise = Noise::new(options.exploration, 1, env.spec().sample_time);
    let (mut obs, mut next, mut action) = ([0.0f32; 3], [0.0f32; 3], [0.0f32; 1]);
    let mut episode = 0u64;
    env.reset(episode, &mut obs)?;
    let (t0, mut n) = (Instant::now(), 0u64);
    while t0.elapsed().as_secs_f64() < seconds {
        for _ in 0..10 {
            agent.act(&obs, &mut action);
            noise.perturb(&mut rng, &mut action);
            let step = env.step(&action, &mut next)?;
            replay.push(&obs, &action, step.reward, &next, step.terminated);
            agent.update(&replay, &mut rng);
            obs = next;
            if step.done() {
                episode += 1;
                env.reset(episode, &mut obs)?;
                noise.reset();
            }
        }
        n += 10;
    }
    Ok(n as f64 / t0.elapsed().as_secs_f64())
}

/// GFLOP/s of one large single-threaded product (`n x n` by `n x n`): the GEMM's peak here
/// (with `Precision::Bf16`: the AMX tile unit's, packing included).
pub fn gemm_peak(n: usize, seconds: f64, precision: Precision) -> f64 {
    let a: Vec<f32> = (0..n * n).map(|i| (i % 7) as f32 * 0.1).collect();
    let b = a.clone();
    let mut c = vec![0.0f32; n * n];
    let product = |c: &mut [f32]| match precision {
        Precision::F32 => matmul(Op::N, Op::N, n, n, n, &a, n, &b, n, c, n, false),
        Precision::Bf16 => amx::matmul_bf16(Op::N, Op::N, n, n, n, &a, n, &b, n, c, n, false),
    };
    product(&mut c);
    let (t0, mut k) = (Instant::now(), 0u64);
    while t0.elapsed().as_secs_f64() < seconds {
        product(&mut c);
        k += 1;
    }
    k as f64 * 2.0 * (n * n * n) as f64 / t0.elapsed().as_secs_f64() / 1e9
}

/// Training wall time (the loop, without the final files), the whole call's wall time and the
/// final greedy return (10 evaluation seeds) of one RLtools benchmark run.
fn rltools_run(seed: u64, threads: usize) -> anyhow::Result<(f64, f64, f64)> {
    let mut config = RunConfig::preset(PlantKind::Pendulum, Algorithm::Td3, Preset::Rltools);
    config.train.seed = seed;
    config.train.resume_every_secs = 0.0;
    let dir = tempfile::tempdir().context("creating a temporary run directory")?;
    let mut env = Pendulum::new();
    let t0 = Instant::now();
    let summary = train::run(
        &config,
        &mut env,
        dir.path(),
        Start::Fresh,
        threads,
        &mut Progress::hidden(),
    )?;
    let wall = t0.elapsed().as_secs_f64();
    let (_, mut agent) = load_agent(&dir.path().join("agent.bin"))?;
    let ret = evaluate(&mut agent, &mut env, &eval_seeds(10), 0)?.mean_return;
    Ok((summary.wall_seconds, wall, ret))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The update configurations: name, options and (observations, actions); `None` for the
/// RLtools run, which is a whole training run.
fn update_config(config: BenchConfig) -> Option<(&'static str, Td3Options, (usize, usize))> {
    Some(match config {
        BenchConfig::Sb3_400_300 => (
            "sb3-400-300",
            Td3Options::preset(Preset::Sb3, Algorithm::Td3),
            (3, 1),
        ),
        BenchConfig::Sb3_64_64 => {
            let mut o = Td3Options::preset(Preset::Sb3, Algorithm::Td3);
            o.actor_hidden = vec![64, 64];
            o.critic_hidden = vec![64, 64];
            o.mini_batch_size = 128;
            ("sb3-64-64", o, (3, 1))
        }
        BenchConfig::MatlabBiped => (
            "matlab-biped",
            Td3Options::preset(Preset::MatlabBiped, Algorithm::Td3),
            (29, 6),
        ),
        BenchConfig::Rltools => return None,
    })
}

/// Runs `rlfc bench`: the benchmarks in the order they print, each a few lines.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    for &threads in &args.threads {
        bounds::capped(
            "--threads",
            threads,
            1,
            2,
            "the twin critics update side by side on at most 2 threads",
        )?;
    }
    // An hour per measurement: long enough for any rate, short enough to end.
    if !(args.seconds > 0.0 && args.seconds <= 3600.0) {
        return Err(OptionError::new(
            "--seconds",
            args.seconds,
            "a number of seconds in (0, 3600] per measurement",
        )
        .into());
    }
    bounds::capped(
        "--repeats",
        args.repeats,
        1,
        1000,
        "each repeat trains a whole RLtools run",
    )?;
    if let Some(path) = &args.json {
        crate::io::check_writable(path)?;
    }
    for precision in &args.precision {
        precision.check_available()?;
    }
    if cfg!(debug_assertions) {
        eprintln!("warning: a debug build; measure with `cargo run --release -- bench`");
    }
    let configs = if args.configs.is_empty() {
        BenchConfig::value_variants().to_vec()
    } else {
        args.configs.clone()
    };
    // Every figure below holds for this CPU and these kernels only.
    outln!("machine: {}", crate::machine::summary());
    outln!(
        "kernels: f32 {}; bf16 {}",
        crate::machine::f32_kernel(),
        crate::machine::bf16_kernel()
    );
    let mut out: Vec<Measurement> = Vec::new();
    let mut record = |name: String, threads: usize, value: f64, unit: &str| {
        outln!("{name:<44} threads {threads}: {value:>12.2} {unit}");
        out.push(Measurement {
            name,
            threads,
            value,
            unit: unit.into(),
        });
    };
    record(
        "pendulum env steps".into(),
        1,
        env_steps_per_sec(args.seconds)?,
        "steps/s",
    );
    record(
        "gemm peak (1024^3)".into(),
        1,
        gemm_peak(1024, args.seconds, Precision::F32),
        "GFLOP/s",
    );
    if args.precision.contains(&Precision::Bf16) {
        record(
            "amx bf16 peak (1024^3)".into(),
            1,
            gemm_peak(1024, args.seconds, Precision::Bf16),
            "GFLOP/s",
        );
    }
    for config in configs {
        for &threads in &args.threads {
            let Some((name, options, (obs, act))) = update_config(config) else {
                // The RLtools run: RLtools' own f32 configuration, in f32 only.
                let (mut loops, mut walls, mut returns) = (Vec::new(), Vec::new(), Vec::new());
                for seed in 0..args.repeats as u64 {
                    let (lp, wall, ret) = rltools_run(seed, threads)?;
                    loops.push(lp);
                    walls.push(wall);
                    returns.push(ret);
                }
                record(
                    "rltools 10,000-step run, median loop time".into(),
                    threads,
                    median(loops),
                    "s",
                );
                record(
                    "rltools 10,000-step run incl. files, median".into(),
                    threads,
                    median(walls),
                    "s",
                );
                record(
                    "rltools final greedy return, median".into(),
                    threads,
                    median(returns),
                    "return",
                );
                continue;
            };
            for &precision in &args.precision {
                let name = match precision {
                    Precision::F32 => name.to_string(),
                    Precision::Bf16 => format!("{name} bf16"),
                };
                let options = Td3Options {
                    precision,
                    ..options.clone()
                };
                let (ups, gflops) = update_rate(&options, obs, act, threads, args.seconds)?;
                record(format!("{name} updates"), threads, ups, "updates/s");
                record(
                    format!("{name} update arithmetic"),
                    threads,
                    gflops,
                    "GFLOP/s",
                );
                if (obs, act) == (3, 1) {
                    let tps = training_rate(&options, threads, args.seconds)?;
                    record(format!("{name} training steps"), threads, tps, "steps/s");
                }
            }
        }
    }
    if let Some(path) = &args.json {
        let report = BenchReport {
            machine: crate::machine::summary(),
            f32_kernel: crate::machine::f32_kernel(),
            bf16_kernel: crate::machine::bf16_kernel(),
            measurements: out,
        };
        crate::io::write_json_atomic(path, &report)?;
    }
    Ok(())
}
