//! `rlfc homework` (the README's main job) end to end on a tiny Task 13 budget: the MDP part,
//! DDPG vs TD3, export, the robustness of the exported policies and the deployment check all
//! run and land in one report.

use rlfc_host_sim::cli::homework::{HomeworkArgs, run};
use rlfc_host_sim::study::BipedPreset;

#[test]
fn the_homework_runs_end_to_end_into_one_report() {
    let dir = tempfile::tempdir().unwrap();
    run(HomeworkArgs {
        full: false,
        episodes: Some(6),
        seeds: Some(1),
        preset: BipedPreset::Fast,
        qemu: false,
        out: dir.path().to_path_buf(),
        quiet: true,
    })
    .unwrap();
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    for needle in [
        "Tasks 1-12",
        "optimal expected return 9.00",
        "Task 13",
        "Deployment",
        "biped-td3-best-f32.rlfp",
        "biped-td3-best-fixed.rlfp",
        "### Robustness of the exported policies",
        "| push (N s) | 0 | forward |",
        "](task13/robustness/margins.png)",
    ] {
        assert!(report.contains(needle), "report lacks {needle}:\n{report}");
    }
    // Task 12's greedy rollout and the Task 13 and deployment files are there.
    for path in [
        "task13/report.md",
        "task13/learning_curves.png",
        "task13/robustness/report.md",
        "task13/robustness/margins.png",
    ] {
        assert!(dir.path().join(path).exists(), "{path} missing");
    }
    let deploy = std::fs::read_dir(dir.path().join("deploy"))
        .unwrap()
        .count();
    assert_eq!(deploy, 2, "one deployment report per policy file");
}
