//! `rlfc task13` end to end on a tiny budget: training, checkpoints, evaluation, export, report,
//! and a second invocation that resumes (trains nothing again) and reproduces the numbers; and
//! the same study trained one run per invocation and merged (the job-array route without Slurm:
//! tests/slurm_study.rs runs it through Slurm).

use indicatif::MultiProgress;
use rlfc_host_sim::agent::Algorithm;
use rlfc_host_sim::deploy::LoadedPolicy;
use rlfc_host_sim::study::{self, BipedPreset, Task13Config};
use rlfc_host_sim::train::Start;

fn config(out: &std::path::Path) -> Task13Config {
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

#[test]
fn a_tiny_study_trains_evaluates_exports_and_reports() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path());
    let outcome = study::run(&cfg, &MultiProgress::new(), true).unwrap();

    // Two runs, each evaluated at every checkpoint (3, 4, 5, 6) on the same seeds.
    assert_eq!(outcome.runs.len(), 2);
    for run in &outcome.runs {
        assert_eq!(run.summary.episodes, 6);
        let episodes: Vec<usize> = run.evals.iter().map(|e| e.episode).collect();
        assert_eq!(episodes, vec![3, 4, 5, 6]);
        for e in &run.evals {
            assert_eq!(e.episodes.len(), 2);
            for ep in &e.episodes {
                assert!(ep.steps >= 1 && ep.steps <= 400 && ep.ret.is_finite());
                // A fall ends before the time limit; the time limit is not a fall.
                assert!(ep.fell || ep.steps == 400, "{ep:?}");
            }
        }
    }

    // The report and its data exist and name both algorithms and every checkpoint.
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    for needle in [
        "DDPG",
        "TD3",
        "After 3 episodes",
        "After 6 episodes",
        "What the numbers show",
        "2 runs, up to",
    ] {
        assert!(report.contains(needle), "report lacks {needle}");
    }
    assert!(outcome.runs.iter().all(|r| r.trained_now));
    let csv = std::fs::read_to_string(dir.path().join("checkpoints.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 4);
    for png in ["learning_curves.png", "checkpoints.png"] {
        let bytes = std::fs::read(dir.path().join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
    }

    // Exported policies load; the fixed-point file stays within 1 % of the action range.
    assert_eq!(outcome.exports.len(), 2);
    for x in &outcome.exports {
        // The paths are relative to the study.
        let read = |f: &std::path::Path| std::fs::read(dir.path().join(f)).unwrap();
        let f32_policy = LoadedPolicy::from_bytes(read(&x.f32_file)).unwrap();
        let fixed = LoadedPolicy::from_bytes(read(x.fixed_file.as_ref().unwrap())).unwrap();
        assert_eq!(f32_policy.actions(), 6);
        assert_eq!(fixed.observations(), f32_policy.observations());
        assert!(x.error_samples > 0);
        assert!(x.fixed_max_error_fraction < 0.01, "{x:?}");
    }

    // Again: the finished runs are not trained again and the numbers are the same.
    let again = study::run(&cfg, &MultiProgress::new(), true).unwrap();
    for (a, b) in outcome.runs.iter().zip(&again.runs) {
        assert_eq!(
            a.wall_seconds,
            b.wall_seconds,
            "{} was trained again",
            a.label()
        );
        assert_eq!(a.evals, b.evals);
        assert!(!b.trained_now, "{}", b.label());
    }
    let report_again = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(
        report_again.contains("This invocation trained none of the 2 runs"),
        "{report_again}"
    );
    let csv_again = std::fs::read_to_string(dir.path().join("checkpoints.csv")).unwrap();
    assert_eq!(csv, csv_again);
    // The summary of a study on the nominal plant without robustness says nothing of either.
    let summary = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
    assert!(!summary.contains("randomize") && !summary.contains("robustness"));

    // Finished runs of the nominal plant are not reported as randomized ones.
    let randomized = Task13Config {
        randomize: "mass=0.8:1.2".parse().unwrap(),
        ..cfg.clone()
    };
    let err = study::run(&randomized, &MultiProgress::new(), true).unwrap_err();
    assert!(
        format!("{err:#}").contains("choose another --out"),
        "{err:#}"
    );
}

#[test]
fn a_randomized_study_with_robustness_reports_both() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = Task13Config {
        algorithms: vec![Algorithm::Td3],
        randomize: "mass=0.8:1.2,push=-0.05:0.05".parse().unwrap(),
        robustness: true,
        ..config(dir.path())
    };
    let outcome = study::run(&cfg, &MultiProgress::new(), true).unwrap();
    // Run directories are recorded relative to the study.
    let run_dir = &dir.path().join(&outcome.runs[0].dir);
    let options: rlfc_host_sim::train::RunConfig =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("options.json")).unwrap())
            .unwrap();
    assert_eq!(options.randomize, cfg.randomize);
    assert!(run_dir.join("randomization.csv").exists());
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    for needle in [
        "randomized per episode (`--randomize mass=0.8:1.2,push=-0.05:0.05`",
        "## Robustness of the exported policies",
        "| mass (x nominal) | 1 | lower |",
        "robustness/margins.png",
    ] {
        assert!(report.contains(needle), "report lacks {needle}:\n{report}");
    }
    assert!(dir.path().join("robustness/report.md").exists());
    let summary = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
    assert!(summary.contains("\"randomize\"") && summary.contains("\"robustness\": true"));
}

#[test]
fn bad_requests_are_refused_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = config(dir.path());
    cfg.checkpoints = vec![10];
    let err = study::run(&cfg, &MultiProgress::new(), true).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("checkpoints = 10 is out of range"),
        "{err}"
    );
    cfg.checkpoints = vec![3];
    cfg.seeds.clear();
    assert!(study::run(&cfg, &MultiProgress::new(), true).is_err());
    // Nothing was written for a refused request.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn runs_trained_one_per_invocation_merge_into_the_study_of_one_invocation() {
    let single = tempfile::tempdir().unwrap();
    study::run(&config(single.path()), &MultiProgress::new(), true).unwrap();

    let split = tempfile::tempdir().unwrap();
    let cfg = config(split.path());
    let merge = || study::merge(&cfg, &MultiProgress::new(), true);
    let err = merge().unwrap_err().to_string();
    assert!(
        err.contains("2 of the 2 runs") && err.contains("ddpg-seed7 (array task 0, not started)"),
        "{err}"
    );
    let err = study::run_one(&cfg, "td3-seed8", &MultiProgress::new(), true).unwrap_err();
    assert!(err.to_string().contains("ddpg-seed7, td3-seed7"), "{err}");

    // One run: only its own directory is written.
    let one = study::run_one(&cfg, "td3-seed7", &MultiProgress::new(), true).unwrap();
    assert_eq!(one.start, Some(Start::Fresh));
    let names = |d: &std::path::Path| -> Vec<String> {
        let mut n: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        n.sort();
        n
    };
    assert_eq!(names(split.path()), ["runs"]);
    assert_eq!(names(&split.path().join("runs")), ["td3-seed7"]);
    let err = merge().unwrap_err().to_string();
    assert!(err.contains("1 of the 2 runs"), "{err}");

    study::run_one(&cfg, "ddpg-seed7", &MultiProgress::new(), true).unwrap();
    let again = study::run_one(&cfg, "ddpg-seed7", &MultiProgress::new(), true).unwrap();
    assert_eq!(again.start, None, "a finished run is not trained again");
    let merged = merge().unwrap();
    assert!(merged.runs.iter().all(|r| !r.trained_now));

    for file in [
        "checkpoints.csv",
        "evaluations.csv",
        "curves.csv",
        "learning_curves.png",
        "checkpoints.png",
        "policies/biped-ddpg-best-f32.rlfp",
        "policies/biped-td3-best-fixed.rlfp",
        "runs/td3-seed7/agent.bin",
    ] {
        let read = |d: &std::path::Path| std::fs::read(d.join(file)).unwrap();
        assert!(read(single.path()) == read(split.path()), "{file} differs");
    }
}
