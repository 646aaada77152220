//! The training loop end to end on Pendulum-v1: same seed same bytes, a killed run resumed gives
//! the curve of an uninterrupted one, checkpoints at the requested episodes, and TD3 learns on a
//! small budget.

use std::path::Path;

use rlfc_host_sim::agent::{Algorithm, Preset};
use rlfc_host_sim::plant::PlantKind;
use rlfc_host_sim::plant::pendulum::Pendulum;
use rlfc_host_sim::progress::Progress;
use rlfc_host_sim::train::{self, RunConfig, Start, eval_seeds, evaluate, load_agent};

/// A small, fast TD3 configuration (RLtools' benchmark shape, narrower nets).
fn tiny(algorithm: Algorithm, episodes: usize) -> RunConfig {
    let mut c = RunConfig::preset(PlantKind::Pendulum, algorithm, Preset::Rltools);
    c.agent.actor_hidden = vec![16, 16];
    c.agent.critic_hidden = vec![16, 16];
    c.agent.mini_batch_size = 32;
    c.train.max_episodes = episodes;
    c.train.warmup_steps = 100;
    c.train.seed = 7;
    c
}

fn run(config: &RunConfig, dir: &Path, start: Start) -> train::TrainSummary {
    let mut env = Pendulum::new();
    train::run(config, &mut env, dir, start, 1, &mut Progress::hidden()).unwrap()
}

/// Asserts two files have the same bytes (without printing them).
fn same(a: &Path, b: &Path) -> bool {
    read(a) == read(b)
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

#[test]
fn two_runs_with_one_seed_write_identical_logs_and_agents() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tiny(Algorithm::Td3, 3);
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run(&config, &a, Start::Fresh);
    run(&config, &b, Start::Fresh);
    for file in ["episodes.csv", "agent.bin", "actor.json", "options.json"] {
        assert!(same(&a.join(file), &b.join(file)), "{file} differs");
    }
    // A different seed is a different run.
    let mut other = config.clone();
    other.train.seed = 8;
    let c = tmp.path().join("c");
    run(&other, &c, Start::Fresh);
    assert!(!same(&a.join("episodes.csv"), &c.join("episodes.csv")));
}

#[test]
fn two_threads_give_the_same_bytes_as_one() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tiny(Algorithm::Td3, 2);
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run(&config, &a, Start::Fresh);
    let mut env = Pendulum::new();
    train::run(
        &config,
        &mut env,
        &b,
        Start::Fresh,
        2,
        &mut Progress::hidden(),
    )
    .unwrap();
    assert!(same(&a.join("agent.bin"), &b.join("agent.bin")));
}

#[test]
fn a_killed_and_resumed_run_continues_the_same_curve() {
    let tmp = tempfile::tempdir().unwrap();
    let full = tiny(Algorithm::Td3, 5);
    let whole = tmp.path().join("whole");
    run(&full, &whole, Start::Fresh);

    // The same run stopped after 2 episodes with its resume state written...
    let parts = tmp.path().join("parts");
    let mut first = full.clone();
    first.train.max_episodes = 2;
    run(&first, &parts, Start::Fresh);
    // ... then "killed" later: lines for episodes the resume state does not hold, and no
    // summary, as a crash between two resume writes leaves them.
    let csv = parts.join("episodes.csv");
    let mut text = String::from_utf8(read(&csv)).unwrap();
    text.push_str("3,-1,200,-1,200,600,0,0,,0\n");
    std::fs::write(&csv, text).unwrap();
    std::fs::remove_file(parts.join("summary.json")).unwrap();

    // A fresh start on a run directory is refused; a resume continues it.
    let mut env = Pendulum::new();
    let err = train::run(
        &full,
        &mut env,
        &parts,
        Start::Fresh,
        1,
        &mut Progress::hidden(),
    );
    assert!(err.unwrap_err().to_string().contains("--resume"));
    let summary = run(&full, &parts, Start::Resume);
    assert_eq!(summary.episodes, 5);
    assert_eq!(
        String::from_utf8(read(&whole.join("episodes.csv"))).unwrap(),
        String::from_utf8(read(&csv)).unwrap()
    );
    assert!(same(&whole.join("agent.bin"), &parts.join("agent.bin")));

    // Other options are refused on resume.
    let mut changed = full.clone();
    changed.agent.discount_factor = 0.9;
    let err = train::run(
        &changed,
        &mut env,
        &parts,
        Start::Resume,
        1,
        &mut Progress::hidden(),
    );
    assert!(err.unwrap_err().to_string().contains("other options"));
}

#[test]
fn a_resume_cleans_up_after_a_killed_write_and_says_when_there_is_nothing_to_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tiny(Algorithm::Td3, 2);
    let dir = tmp.path().join("run");
    let mut first = config.clone();
    first.train.max_episodes = 1;
    run(&first, &dir, Start::Fresh);
    // A write killed between its temporary file and the rename leaves the temporary file.
    let stale = [
        dir.join("resume").join(".rlfc-state.bin.Xy12Ab.tmp"),
        dir.join(".rlfc-episodes.csv.Qw34Er.tmp"),
        dir.join("checkpoints")
            .join("episode-9")
            .join(".rlfc-agent.bin.Zx56Cv.tmp"),
    ];
    for path in &stale {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(path, b"half a file").unwrap();
    }
    let summary = run(&config, &dir, Start::Resume);
    assert_eq!(summary.episodes, 2);
    for path in &stale {
        assert!(!path.exists(), "{} is left", path.display());
    }

    // A run killed before its first resume state: options.json is there, the state is not.
    std::fs::remove_file(dir.join("resume").join("state.bin")).unwrap();
    let mut env = Pendulum::new();
    let err = train::run(
        &config,
        &mut env,
        &dir,
        Start::Resume,
        1,
        &mut Progress::hidden(),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("holds no resume state yet"), "{err}");
    assert!(err.contains("start it over with --out"), "{err}");
    // The default cadence loses at most about a minute of a killed run.
    assert!(
        RunConfig::preset(PlantKind::Biped, Algorithm::Td3, Preset::MatlabBiped)
            .train
            .resume_every_secs
            <= 60.0
    );
}

#[test]
fn checkpoints_are_kept_at_the_requested_episodes_and_load_back() {
    let tmp = tempfile::tempdir().unwrap();
    let mut config = tiny(Algorithm::Ddpg, 3);
    config.train.checkpoints = vec![1, 3];
    let dir = tmp.path().join("run");
    run(&config, &dir, Start::Fresh);
    assert!(!dir.join("checkpoints/episode-2").exists());
    for episode in [1, 3] {
        let cp = dir.join(format!("checkpoints/episode-{episode}"));
        let stats: Vec<train::EpisodeStats> =
            serde_json::from_slice(&read(&cp.join("stats.json"))).unwrap();
        assert_eq!(stats.len(), episode);
        let (file, mut agent) = load_agent(&cp.join("agent.bin")).unwrap();
        assert_eq!(file.agent.critics.len(), 1, "DDPG has one critic");
        let mut env = Pendulum::new();
        let eval = evaluate(&mut agent, &mut env, &eval_seeds(2), 0).unwrap();
        assert_eq!(eval.steps, vec![200, 200]);
        assert!(eval.mean_return.is_finite());
    }
    // The last checkpoint is the final agent.
    assert!(same(
        &dir.join("checkpoints/episode-3/agent.bin"),
        &dir.join("agent.bin")
    ));
}

/// TD3 learns to swing up and hold the pendulum: RLtools' configuration (64-64, batch 100,
/// buffer 1e4) for 40 episodes (8,000 steps). The untrained actor scores about -1300 on these
/// seeds (`rlfc eval` after a 1-episode run without updates); this run about -195.
#[test]
fn td3_learns_pendulum_on_a_small_budget() {
    let tmp = tempfile::tempdir().unwrap();
    let mut config = RunConfig::preset(PlantKind::Pendulum, Algorithm::Td3, Preset::Rltools);
    config.train.max_episodes = 40;
    config.train.seed = 1;
    let dir = tmp.path().join("run");
    run(&config, &dir, Start::Fresh);
    let (_, mut agent) = load_agent(&dir.join("agent.bin")).unwrap();
    let mut env = Pendulum::new();
    let eval = evaluate(&mut agent, &mut env, &eval_seeds(10), 0).unwrap();
    assert!(
        eval.mean_return > -400.0,
        "greedy return {:.1} on 10 seeds: {:?}",
        eval.mean_return,
        eval.returns
    );
}

/// The same run with bf16 products on the AMX tile unit (`--precision bf16`) learns as well, and
/// is as reproducible: two runs with one seed give the same bytes, with one thread or two. On a CPU without the tile
/// unit the option is refused by name instead.
#[test]
fn td3_with_bf16_products_learns_pendulum_and_repeats_itself() {
    use rlfc_host_sim::nn::amx;
    use rlfc_host_sim::nn::gemm::Precision;
    let tmp = tempfile::tempdir().unwrap();
    let mut config = RunConfig::preset(PlantKind::Pendulum, Algorithm::Td3, Preset::Rltools);
    config.agent.precision = Precision::Bf16;
    config.train.max_episodes = 40;
    config.train.seed = 1;
    if !amx::available() {
        let mut env = Pendulum::new();
        let err = train::run(
            &config,
            &mut env,
            &tmp.path().join("x"),
            Start::Fresh,
            1,
            &mut Progress::hidden(),
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("bf16") && err.contains("AMX"), "{err}");
        eprintln!("no AMX-BF16 here: checked that bf16 is refused ({err})");
        return;
    }
    let dir = tmp.path().join("run");
    run(&config, &dir, Start::Fresh);
    let (_, mut agent) = load_agent(&dir.join("agent.bin")).unwrap();
    assert_eq!(agent.options().precision, Precision::Bf16);
    let mut env = Pendulum::new();
    let eval = evaluate(&mut agent, &mut env, &eval_seeds(10), 0).unwrap();
    assert!(
        eval.mean_return > -400.0,
        "greedy return {:.1} on 10 seeds: {:?}",
        eval.mean_return,
        eval.returns
    );
    let mut short = config.clone();
    short.train.max_episodes = 3;
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run(&short, &a, Start::Fresh);
    run(&short, &b, Start::Fresh);
    // Two threads (the twin critics side by side, each with its own packing buffers) too.
    let two = tmp.path().join("two");
    let mut env = Pendulum::new();
    train::run(
        &short,
        &mut env,
        &two,
        Start::Fresh,
        2,
        &mut Progress::hidden(),
    )
    .unwrap();
    for file in ["episodes.csv", "agent.bin"] {
        assert!(same(&a.join(file), &b.join(file)), "{file} differs");
        assert!(
            same(&a.join(file), &two.join(file)),
            "{file} differs with 2 threads"
        );
    }
    // ... and differ from the f32 run: the products did run in bf16.
    short.agent.precision = Precision::F32;
    let c = tmp.path().join("c");
    run(&short, &c, Start::Fresh);
    assert!(!same(&a.join("episodes.csv"), &c.join("episodes.csv")));
}

#[test]
fn the_run_writes_a_policy_file_that_acts_like_the_actor() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    run(&tiny(Algorithm::Td3, 2), &dir, Start::Fresh);
    let policy = rlfc_host_sim::deploy::load(&dir.join("policy.rlfp")).unwrap();
    assert_eq!((policy.observations(), policy.actions()), (3, 1));
    let (_, mut agent) = load_agent(&dir.join("agent.bin")).unwrap();
    let obs: Vec<f32> = (0..300)
        .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
        .collect();
    let parity =
        rlfc_host_sim::deploy::compare_forward(&policy, &obs, |o, a| agent.act(o, a)).unwrap();
    assert_eq!(parity.samples, 100);
    assert!(parity.max_abs < 1e-5, "{parity:?}");
}

#[test]
fn the_loop_trains_the_biped_with_the_matlab_preset() {
    let tmp = tempfile::tempdir().unwrap();
    let mut config = RunConfig::preset(PlantKind::Biped, Algorithm::Td3, Preset::MatlabBiped);
    config.agent.actor_hidden = vec![16, 16];
    config.agent.critic_hidden = vec![16, 16];
    config.agent.mini_batch_size = 16;
    config.train.max_episodes = 2;
    config.train.max_steps_per_episode = 40;
    config.train.checkpoints = vec![1];
    let dir = tmp.path().join("run");
    let mut env = rlfc_host_sim::plant::make(PlantKind::Biped).unwrap();
    let summary = train::run(
        &config,
        env.as_mut(),
        &dir,
        Start::Fresh,
        1,
        &mut Progress::hidden(),
    )
    .unwrap();
    assert_eq!(summary.episodes, 2);
    assert!(summary.updates > 0);
    let stats: Vec<train::EpisodeStats> =
        serde_json::from_slice(&read(&dir.join("checkpoints/episode-1/stats.json"))).unwrap();
    assert!(stats[0].episode_steps <= 40 && stats[0].episode_q0.is_finite());
    let policy = rlfc_host_sim::deploy::load(&dir.join("policy.rlfp")).unwrap();
    let spec = env.spec();
    assert_eq!(
        (policy.observations(), policy.actions()),
        (spec.obs_dim(), spec.act_dim())
    );
}

/// Run files of formats 1 and 2 still load: format 2 (`RLFCAGT2`, `RLFCRES2`, written before
/// `randomize` existed) as runs without randomization, format 1 (`...1`, before `precision`)
/// also as f32 runs, with the same networks. The test makes them from format-3 files by dropping
/// the randomization's byte (an empty list, the last of the configuration) and for format 1 the
/// precision byte (the last of the agent's options, which come after the plant, algorithm and
/// preset).
#[test]
fn run_files_of_formats_1_and_2_still_load() {
    use rlfc_host_sim::nn::gemm::Precision;
    use rlfc_host_sim::train::load_resume;
    let tmp = tempfile::tempdir().unwrap();
    let config = tiny(Algorithm::Td3, 2);
    let dir = tmp.path().join("run");
    run(&config, &dir, Start::Fresh);
    let head = postcard::to_allocvec(&(config.env, config.algorithm, config.preset, &config.agent))
        .unwrap();
    let precision_at = 8 + head.len() - 1;
    let randomize_at = 8 + postcard::to_allocvec(&config).unwrap().len() - 1;
    let downgrade = |path: &Path, magic: &[u8; 8]| {
        let bytes = read(path);
        assert_eq!(bytes[randomize_at], 0, "the randomization byte (none)");
        assert_eq!(bytes[precision_at], 0, "the precision byte (f32)");
        let format_1 = magic.ends_with(b"1");
        let mut old = magic.to_vec();
        for (i, b) in bytes.iter().enumerate().skip(8) {
            if i != randomize_at && !(format_1 && i == precision_at) {
                old.push(*b);
            }
        }
        let out = tmp.path().join(format!(
            "old-{}-{}",
            String::from_utf8_lossy(magic),
            path.file_name().unwrap().to_string_lossy()
        ));
        std::fs::write(&out, old).unwrap();
        out
    };
    let new_agent = dir.join("agent.bin");
    assert!(read(&new_agent).starts_with(b"RLFCAGT3"));
    let (file, agent) = load_agent(&new_agent).unwrap();
    assert!(file.config.randomize.is_empty());
    for magic in [b"RLFCAGT1", b"RLFCAGT2"] {
        let (old_file, old_agent) = load_agent(&downgrade(&new_agent, magic)).unwrap();
        assert_eq!(old_file.config, file.config);
        assert_eq!(old_agent.state(), agent.state());
        assert_eq!(old_agent.options().precision, Precision::F32);
    }
    let state = dir.join("resume").join("state.bin");
    let new = load_resume(&state).unwrap();
    for magic in [b"RLFCRES1", b"RLFCRES2"] {
        let old = load_resume(&downgrade(&state, magic)).unwrap();
        assert_eq!(old.config, new.config);
        assert_eq!(old.total_steps, new.total_steps);
        assert_eq!(old.stats, new.stats);
    }
    // A file of an unknown format is refused by name, not misread.
    let future = downgrade(&state, b"RLFCRES9");
    let err = load_resume(&future).unwrap_err().to_string();
    assert!(err.contains("bad magic"), "{err}");
}
