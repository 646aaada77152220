//! Robustness of a policy file: how far from the nominal plant it keeps walking.
//!
//! A study runs one or more policy files (f32 or fixed point, on the host or on the simulated
//! MCU board) on variations of the biped ([`crate::plant::variation`]): each axis swept alone,
//! chosen pairs on a grid, optionally a full grid over several axes. Every point runs the same
//! episodes: one per seed of [`Study::starts`], seeds whose initial states all differ
//! (MATLAB's reset returns the rest pose for half the seeds; see
//! [`train::distinct_eval_seeds`]). An episode walks when it covers at least 2 m in the 10 s without
//! falling. The report ([`report`]) gives each point's walk rate with its Wilson interval and,
//! per axis and side, the margin: the largest deviation from the nominal up to which the walk
//! rate stays >= 90 % ([`stats`]).
//!
//! Output directory: `report.md`, `robustness.json`, `points.csv` (one line per policy and
//! point), `episodes.csv` (every episode), `margins.png` (walk rate against each axis),
//! `pair-<x>-<y>.png` (heat maps), the same figures as SVG, and `cache/` (every measured
//! point, read back when the same `--out` is given again: [`cache`]).

pub mod cache;
pub mod episodes;
pub mod plan;
pub mod report;
pub mod stats;

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::deploy::LoadedPolicy;
use crate::plant::biped::{Biped, BipedOptions, InitialState};
use crate::progress::Progress;
use crate::study::eval::EpisodeEval;
use crate::train;

pub use episodes::{Board, Runner};
pub use plan::{Group, PairSweep, Plan, Point, Sweep};
pub use stats::{Margin, Rate, Side};

/// Why a robustness study could not run or be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RobustnessError {
    /// No policy file was given.
    #[error("give at least one --policy FILE")]
    NoPolicy,
    /// Two policies share a label.
    #[error("two policies are labelled `{0}`: name them with --policy LABEL=FILE")]
    DuplicateLabel(String),
    /// The study was asked to start every episode from the rest pose.
    #[error("a robustness study needs distinct initial states: drop --rest-start")]
    RestStart,
    /// No sweep, pair or grid was asked for.
    #[error("nothing to sweep: choose --axes, --pairs or --grid")]
    NothingToSweep,
    /// An option outside its allowed range.
    #[error(transparent)]
    Option(#[from] crate::bounds::OptionError),
    /// The plan is unusable.
    #[error(transparent)]
    Plan(#[from] plan::PlanError),
    /// A plant could not be built or refused a call; `what` names it.
    #[error("{what}: {error}")]
    Plant {
        /// Which plant (`the base plant`, `the nominal biped`, ...).
        what: &'static str,
        /// Its error.
        error: crate::plant::EnvError,
    },
    /// The plant refused a call.
    #[error(transparent)]
    Env(#[from] crate::plant::EnvError),
    /// A policy file could not be loaded.
    #[error("loading {}: {error}", .path.display())]
    Load {
        /// The file.
        path: PathBuf,
        /// Why.
        error: crate::deploy::PolicyBuildError,
    },
    /// A policy refused to run.
    #[error(transparent)]
    Policy(#[from] crate::deploy::PolicyBuildError),
    /// A policy's sizes are not the plant's or the board's.
    #[error("{0}")]
    Sizes(String),
    /// The simulated board refused the policy.
    #[error(transparent)]
    Controller(#[from] rlfc_firmware_sim::PolicyControllerError),
    /// The HIL session on the simulated board failed.
    #[error(transparent)]
    Hil(#[from] rlfc_firmware_sim::HilError),
    /// A point's episodes failed: `label` names the policy and the point.
    #[error("{label}: {error}")]
    Point {
        /// `POLICY at POINT`.
        label: String,
        /// Why.
        error: Box<RobustnessError>,
    },
    /// A worker thread panicked, or a point was left without a result.
    #[error("{0}")]
    Internal(&'static str),
    /// A file could not be written.
    #[error(transparent)]
    File(#[from] crate::io::FileError),
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
}

/// One policy file under test.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyEntry {
    /// The name in tables and figures (default: the file's stem).
    pub label: String,
    /// The file.
    pub path: PathBuf,
}

/// What `rlfc robustness` was asked to do.
#[derive(Clone, Debug, Serialize)]
pub struct Study {
    /// The policies, compared side by side.
    pub policies: Vec<PolicyEntry>,
    /// The nominal plant the axes vary.
    pub base: BipedOptions,
    /// The sweeps, pairs and grid.
    pub plan: Plan,
    /// Episodes per point (each from another initial state).
    pub episodes: usize,
    /// Where the policies run.
    pub board: Board,
    /// Worker threads.
    pub jobs: usize,
    /// Output directory.
    pub out: PathBuf,
    /// The command line, for the report.
    pub command: String,
}

/// Most episodes per point (each needs a distinct initial state; MATLAB's reset has a
/// continuum of them, the seeds run out long after this).
pub const MAX_EPISODES: usize = 10_000;
/// Most worker threads.
pub const MAX_JOBS: usize = 256;

impl Study {
    /// Checks the request before any work: policies present and distinctly labelled, episode
    /// and thread counts in range, the plan (see [`Plan::check`]), the base plant.
    pub fn validate(&self) -> Result<(), RobustnessError> {
        if self.policies.is_empty() {
            return Err(RobustnessError::NoPolicy);
        }
        for (i, p) in self.policies.iter().enumerate() {
            if self.policies[..i].iter().any(|q| q.label == p.label) {
                return Err(RobustnessError::DuplicateLabel(p.label.clone()));
            }
        }
        crate::bounds::capped(
            "--episodes",
            self.episodes,
            20,
            MAX_EPISODES,
            "a walk rate needs at least 20 distinct initial states",
        )?;
        crate::bounds::count("--jobs", self.jobs, 1, MAX_JOBS)?;
        if !self.base.randomize_reset {
            return Err(RobustnessError::RestStart);
        }
        Biped::new(self.base).map_err(|error| RobustnessError::Plant {
            what: "the base plant",
            error,
        })?;
        self.plan.check(&self.base)?;
        if self.plan.points(&self.base).is_empty() {
            return Err(RobustnessError::NothingToSweep);
        }
        Ok(())
    }

    /// The reset seeds of every point's episodes: the first `episodes` evaluation seeds
    /// (`rlfc eval`'s) with a distinct initial state ([`train::distinct_eval_seeds`] on the
    /// nominal biped; the reset's draw depends on the seed alone, not on the plant's options).
    pub fn starts(&self) -> Result<Vec<u64>, RobustnessError> {
        let mut nominal =
            Biped::new(BipedOptions::default()).map_err(|error| RobustnessError::Plant {
                what: "the nominal biped",
                error,
            })?;
        Ok(train::distinct_eval_seeds(&mut nominal, self.episodes)?.seeds)
    }
}

/// How the episodes' initial states are made up.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Starts {
    /// Distinct initial states (one per episode).
    pub distinct: usize,
    /// Of them, the rest pose.
    pub rest: usize,
    /// With MATLAB's random foot placement and no initial speed.
    pub split_feet: usize,
    /// With random foot placement and an initial speed.
    pub moving: usize,
}

impl Starts {
    fn of(seeds: &[u64]) -> Self {
        let states: Vec<InitialState> = seeds.iter().map(|&s| InitialState::of_seed(s)).collect();
        let rest = states
            .iter()
            .filter(|s| **s == InitialState::rest())
            .count();
        let moving = states.iter().filter(|s| s.vx != 0.0).count();
        let distinct = states
            .iter()
            .enumerate()
            .filter(|(i, s)| !states[..*i].contains(s))
            .count();
        Self {
            distinct,
            rest,
            split_feet: states.len() - rest - moving,
            moving,
        }
    }
}

/// One policy at one point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    /// Index into [`Study::policies`].
    pub policy: usize,
    /// Index into the plan's points.
    pub point: usize,
    /// Walks out of episodes, with its interval.
    pub walk: Rate,
    /// Episodes that ended in a fall.
    pub falls: usize,
    /// Mean distance, m.
    pub mean_distance: f64,
    /// Mean return.
    pub mean_return: f64,
    /// Every episode.
    pub episodes: Vec<EpisodeEval>,
}

/// Everything a study produced.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    /// The request.
    pub study: Study,
    /// The reset seeds of every point's episodes.
    pub seeds: Vec<u64>,
    /// How their initial states are made up.
    pub starts: Starts,
    /// The plan's points.
    pub points: Vec<Point>,
    /// Every (policy, point), policy by policy in point order.
    pub results: Vec<PointResult>,
    /// Distinct plants among the points (points that vary the plant alike ran once).
    pub distinct_plants: usize,
    /// Of the (policy, distinct plant) pairs, those read from the cache of an earlier
    /// invocation ([`cache`]).
    pub cached_plants: usize,
    /// Wall time, s.
    pub wall_seconds: f64,
}

/// Runs the study and writes its report; `progress` counts episodes. One function for the
/// worker threads and the shared queue of points they take from, whose lifetimes are bound
/// together by the thread scope.
pub fn run(study: &Study, progress: Progress) -> Result<Outcome, RobustnessError> {
    study.validate()?;
    let t0 = Instant::now();
    let policies = study
        .policies
        .iter()
        .map(|p| {
            crate::deploy::load(&p.path).map_err(|error| RobustnessError::Load {
                path: p.path.clone(),
                error,
            })
        })
        .collect::<Result<Vec<LoadedPolicy>, _>>()?;
    // Every runner is built once up front, so that a policy that does not fit the plant is
    // refused before any episode.
    for p in &policies {
        Runner::new(p, study.base, study.board)?;
    }
    let seeds = study.starts()?;
    let points = study.plan.points(&study.base);
    // Points that vary the plant into the same options (the nominal value of every sweep) run
    // once: the same plant and seeds give the same episodes, bit for bit.
    let plants: Vec<BipedOptions> = points
        .iter()
        .map(|p| crate::plant::variation::apply(&study.base, &p.variation))
        .collect();
    let first: Vec<usize> = (0..points.len())
        .map(|i| plants.iter().position(|o| *o == plants[i]).unwrap_or(i))
        .collect();
    let unique: Vec<usize> = (0..points.len()).filter(|&i| first[i] == i).collect();
    crate::io::step(std::fs::create_dir_all(&study.out), || {
        format!("creating {}", study.out.display())
    })?;
    // Points an earlier invocation with this --out measured are read back.
    let mut cached = Vec::new();
    let mut jobs = Vec::new();
    for (p, policy) in policies.iter().enumerate() {
        for &i in &unique {
            let key = cache::path(&study.out, policy.bytes(), study.board, &plants[i], &seeds);
            match cache::read(&key, seeds.len()) {
                Some(episodes) => cached.push(summarize(p, i, episodes)),
                None => jobs.push((p, i, key)),
            }
        }
    }

    let next = AtomicUsize::new(0);
    let mut progress = progress;
    progress.set_length((jobs.len() * seeds.len()) as u64);
    let done = Mutex::new((0u64, progress));
    let results: Mutex<Vec<Option<Result<PointResult, RobustnessError>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..study.jobs.min(jobs.len()) {
            scope.spawn(|| {
                let mut runners: Vec<Option<Runner<'_>>> = policies.iter().map(|_| None).collect();
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some((p, point, key)) = jobs.get(i) else {
                        break;
                    };
                    let (p, point) = (*p, *point);
                    let result =
                        evaluate(&mut runners[p], &policies[p], study, &points[point], &seeds)
                            .and_then(|episodes| {
                                cache::write(key, &episodes)?;
                                Ok(summarize(p, point, episodes))
                            })
                            .map_err(|error| RobustnessError::Point {
                                label: format!(
                                    "{} at {}",
                                    study.policies[p].label,
                                    points[point].label()
                                ),
                                error: Box::new(error),
                            });
                    if let Ok(mut d) = done.lock() {
                        d.0 += seeds.len() as u64;
                        let pos = d.0;
                        d.1.update(pos, "");
                    }
                    if let Ok(mut r) = results.lock() {
                        r[i] = Some(result);
                    }
                }
            });
        }
    });
    if let Ok(d) = done.lock() {
        d.1.finish();
    }
    let measured = results
        .into_inner()
        .map_err(|_| RobustnessError::Internal("a worker thread panicked"))?
        .into_iter()
        .map(|r| r.unwrap_or(Err(RobustnessError::Internal("a point was not evaluated"))))
        .collect::<Result<Vec<_>, _>>()?;
    let cached_plants = cached.len();
    let measured: Vec<PointResult> = measured.into_iter().chain(cached).collect();
    let mut results = Vec::with_capacity(policies.len() * points.len());
    for p in 0..policies.len() {
        for (i, &f) in first.iter().enumerate() {
            let r = measured
                .iter()
                .find(|r| r.policy == p && r.point == f)
                .ok_or(RobustnessError::Internal("a point was not evaluated"))?;
            results.push(PointResult {
                point: i,
                ..r.clone()
            });
        }
    }
    let outcome = Outcome {
        study: study.clone(),
        starts: Starts::of(&seeds),
        seeds,
        points,
        results,
        distinct_plants: unique.len(),
        cached_plants,
        wall_seconds: t0.elapsed().as_secs_f64(),
    };
    report::write(&outcome)?;
    Ok(outcome)
}

fn evaluate<'a>(
    runner: &mut Option<Runner<'a>>,
    policy: &'a LoadedPolicy,
    study: &Study,
    point: &Point,
    seeds: &[u64],
) -> Result<Vec<EpisodeEval>, RobustnessError> {
    if runner.is_none() {
        *runner = Some(Runner::new(policy, study.base, study.board)?);
    }
    runner
        .as_mut()
        .ok_or(RobustnessError::Internal("runner"))?
        .run(&point.variation, seeds)
}

fn summarize(policy: usize, point: usize, episodes: Vec<EpisodeEval>) -> PointResult {
    let n = episodes.len();
    let walks = episodes.iter().filter(|e| e.walked()).count();
    let mean = |f: fn(&EpisodeEval) -> f64| episodes.iter().map(f).sum::<f64>() / n.max(1) as f64;
    PointResult {
        policy,
        point,
        walk: Rate::new(walks, n),
        falls: episodes.iter().filter(|e| e.fell).count(),
        mean_distance: mean(|e| e.distance),
        mean_return: mean(|e| e.ret),
        episodes,
    }
}
