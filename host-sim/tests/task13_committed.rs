//! A Task 13 study regenerated from the files a repository commits of it (episode logs, options,
//! summaries, timings, evaluations and the checkpoints' f32 policy files; no agents, actors or
//! resume states): a checkpoint's policy file acts as its agent bit for bit, and the merge of
//! the committed files writes the report of the full study directory.

use std::path::{Path, PathBuf};

use indicatif::MultiProgress;
use rlfc_host_sim::agent::{Algorithm, Preset};
use rlfc_host_sim::deploy::{ActorMetadata, encode_f32};
use rlfc_host_sim::plant::{PlantKind, make};
use rlfc_host_sim::progress::Progress;
use rlfc_host_sim::study::eval::{CheckpointActor, POLICY_FILES};
use rlfc_host_sim::study::{self, BipedPreset, StudyError, Task13Config};
use rlfc_host_sim::train::{self, ActorFile, RunConfig, Start};

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

fn metadata() -> ActorMetadata {
    ActorMetadata {
        name: "biped td3 test".into(),
        algorithm: "td3".into(),
        episodes: 3,
        seed: 5,
        observation_names: Vec::new(),
        action_names: Vec::new(),
    }
}

#[test]
fn a_checkpoint_policy_file_acts_as_its_agent_bit_for_bit() {
    // A biped run that updates from its first steps (MATLAB's preset has no warm-up), with
    // small networks.
    let tmp = tempfile::tempdir().unwrap();
    let mut config = RunConfig::preset(PlantKind::Biped, Algorithm::Td3, Preset::MatlabBiped);
    config.agent.actor_hidden = vec![16, 16];
    config.agent.critic_hidden = vec![16, 16];
    config.agent.mini_batch_size = 16;
    config.train.max_episodes = 4;
    config.train.max_steps_per_episode = 60;
    config.train.checkpoints = vec![3];
    config.train.seed = 5;
    let dir = tmp.path().join("run");
    let mut env = make(PlantKind::Biped).unwrap();
    let summary = train::run(
        &config,
        env.as_mut(),
        &dir,
        Start::Fresh,
        1,
        &mut Progress::hidden(),
    )
    .unwrap();
    assert!(summary.updates > 50, "{summary:?}");
    let checkpoint = dir.join("checkpoints/episode-3");

    // The same checkpoint with only its policy file, under the older name.
    let committed = tmp.path().join("committed");
    std::fs::create_dir_all(&committed).unwrap();
    std::fs::copy(
        checkpoint.join("policy.rlfp"),
        committed.join(POLICY_FILES[1]),
    )
    .unwrap();

    let spec = env.spec().clone();
    let mut from_agent = CheckpointActor::open(&checkpoint, &spec).unwrap();
    let mut from_policy = CheckpointActor::open(&committed, &spec).unwrap();
    assert!(matches!(from_agent, CheckpointActor::Agent(_)));
    assert!(matches!(from_policy, CheckpointActor::Policy(_)));
    let seeds = train::distinct_eval_seeds(env.as_mut(), 4).unwrap().seeds;
    let (mut seen_agent, mut seen_policy) = (Vec::new(), Vec::new());
    let a = from_agent
        .evaluate(env.as_mut(), &seeds, Some(&mut seen_agent))
        .unwrap();
    let b = from_policy
        .evaluate(env.as_mut(), &seeds, Some(&mut seen_policy))
        .unwrap();
    // Same returns, distances, steps and falls, and every observation on the way the same bits:
    // the actions were.
    assert_eq!(a, b);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
    assert_eq!(bits(&seen_agent), bits(&seen_policy));
    assert!(
        seen_agent.len() > 4 * 20 * spec.obs_dim(),
        "too short to tell"
    );

    // The actor's layers are the same from either file and from actor.json: the same f32 file.
    let json: ActorFile =
        serde_json::from_slice(&read(&checkpoint.join("actor.json"))).expect("actor.json");
    let from_json = encode_f32(&json.to_policy_desc(metadata())).unwrap();
    assert_eq!(
        encode_f32(&from_agent.desc(metadata()).unwrap()).unwrap(),
        from_json
    );
    assert_eq!(
        encode_f32(&from_policy.desc(metadata()).unwrap()).unwrap(),
        from_json
    );

    // Neither file: an error that names both.
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let err = CheckpointActor::open(&empty, &spec).err().unwrap();
    assert!(matches!(err, StudyError::NoCheckpoint { .. }));
    let message = err.to_string();
    for file in ["agent.bin", "policy.rlfp"] {
        let path = empty.join(file).display().to_string();
        assert!(message.contains(&path), "{message}");
    }
}

fn tiny_study(out: &Path) -> Task13Config {
    Task13Config {
        preset: BipedPreset::Fast,
        episodes: 6,
        checkpoints: Task13Config::scaled_checkpoints(6),
        seeds: vec![7],
        algorithms: vec![Algorithm::Ddpg, Algorithm::Td3],
        eval_episodes: 2,
        jobs: 2,
        out: out.to_path_buf(),
        command: "rlfc task13 --episodes 6 (test)".into(),
        precision: rlfc_host_sim::nn::gemm::Precision::F32,
        resume_every_episodes: 0,
        randomize: Default::default(),
        robustness: false,
    }
}

/// Every file under `dir`, relative to it, sorted.
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.push(path.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

/// Whether a run file is one a repository commits of a study (with the checkpoints' policy
/// files under `policy`, and the evaluations when `evals`).
fn committed(file: &Path, evals: bool) -> bool {
    let name = file.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let parent = file
        .parent()
        .and_then(|p| p.file_name())
        .and_then(|n| n.to_str());
    match name {
        "episodes.csv" | "options.json" | "summary.json" | "timing.json" => {
            file.components().count() == 2
        }
        "policy.rlfp" => parent.is_some_and(|p| p.starts_with("episode-")),
        _ => evals && parent == Some("eval"),
    }
}

/// Copies the committed files of the study in `from` into `to`, the policy files renamed to
/// `policy_name`.
fn copy_committed(from: &Path, to: &Path, evals: bool, policy_name: &str) {
    for file in files(&from.join("runs")) {
        if !committed(&file, evals) {
            continue;
        }
        let mut target = to.join("runs").join(&file);
        if target.file_name().is_some_and(|n| n == "policy.rlfp") {
            target.set_file_name(policy_name);
        }
        std::fs::create_dir_all(target.parent().unwrap()).unwrap();
        std::fs::copy(from.join("runs").join(&file), &target).unwrap();
    }
}

/// `summary.json` without what differs from one invocation to the next: its wall time and
/// the output directory.
fn summary_of(out: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_slice(&read(&out.join("summary.json"))).unwrap();
    let o = v.as_object_mut().unwrap();
    o.remove("wall_seconds").unwrap();
    o["config"].as_object_mut().unwrap().remove("out").unwrap();
    v
}

/// `report.md` without the invocation's wall time (the one number in it that is not the
/// study's).
fn report_of(out: &Path) -> String {
    let text = String::from_utf8(read(&out.join("report.md"))).unwrap();
    let key = "Wall time of this invocation: ";
    let at = text.find(key).expect("the report states its wall time") + key.len();
    let end = at + text[at..].find(" s.").unwrap();
    format!("{}<wall> s.{}", &text[..at], &text[end + 3..])
}

#[test]
fn a_study_regenerates_from_its_committed_files() {
    let tmp = tempfile::tempdir().unwrap();
    let full = tmp.path().join("full");
    study::run(&tiny_study(&full), &MultiProgress::new(), true).unwrap();
    // The full directory merged again: the reference (its wall time is a merge's, like theirs).
    study::merge(&tiny_study(&full), &MultiProgress::new(), true).unwrap();
    assert!(
        full.join("runs/td3-seed7/checkpoints/episode-6/agent.bin")
            .exists()
    );

    // As committed, with the evaluations; and without them, so that every checkpoint is
    // evaluated again from its policy file (under the older name).
    let with_evals = tmp.path().join("with-evals");
    let without_evals = tmp.path().join("without-evals");
    copy_committed(&full, &with_evals, true, POLICY_FILES[0]);
    copy_committed(&full, &without_evals, false, POLICY_FILES[1]);
    for dir in [&with_evals, &without_evals] {
        let kept = files(dir);
        assert!(
            kept.iter().all(|f| {
                let name = f.file_name().unwrap();
                name != "agent.bin"
                    && name != "actor.json"
                    && !f.starts_with("runs/td3-seed7/resume")
            }),
            "{kept:?}"
        );
        study::merge(&tiny_study(dir), &MultiProgress::new(), true)
            .unwrap_or_else(|e| panic!("merging {}: {e}", dir.display()));
    }

    let regenerated = [
        "checkpoints.csv",
        "evaluations.csv",
        "curves.csv",
        "learning_curves.png",
        "checkpoints.png",
        "policies/biped-ddpg-best-f32.rlfp",
        "policies/biped-ddpg-best-fixed.rlfp",
        "policies/biped-td3-best-f32.rlfp",
        "policies/biped-td3-best-fixed.rlfp",
    ];
    for dir in [&with_evals, &without_evals] {
        for file in regenerated {
            assert!(
                read(&full.join(file)) == read(&dir.join(file)),
                "{file} of {} differs",
                dir.display()
            );
        }
        assert_eq!(summary_of(&full), summary_of(dir), "{}", dir.display());
        assert_eq!(report_of(&full), report_of(dir), "{}", dir.display());
    }
    // The evaluations made again from the policy files are those made from the agents.
    for run in ["ddpg-seed7", "td3-seed7"] {
        for episode in [3, 4, 5, 6] {
            let file = format!("runs/{run}/eval/episode-{episode}.json");
            assert!(
                read(&full.join(&file)) == read(&without_evals.join(&file)),
                "{file} differs"
            );
        }
    }

    // A checkpoint with neither file left, and no evaluation to stand in: the merge says which
    // files it looked for.
    let checkpoint = without_evals.join("runs/td3-seed7/checkpoints/episode-4");
    std::fs::remove_file(checkpoint.join(POLICY_FILES[1])).unwrap();
    std::fs::remove_file(without_evals.join("runs/td3-seed7/eval/episode-4.json")).unwrap();
    let err = study::merge(&tiny_study(&without_evals), &MultiProgress::new(), true)
        .unwrap_err()
        .to_string();
    for file in ["agent.bin", "policy.rlfp"] {
        let path = checkpoint.join(file).display().to_string();
        assert!(err.contains(&path), "{err}");
    }
    assert!(err.starts_with("run td3-seed7: "), "{err}");
}
