//! Bad values on the command line, one table per subcommand: every case must end with exit code
//! 1 and exactly one `error:` line naming the option, before any work starts, without a panic,
//! and without creating or changing a file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Every file under `dir` with its bytes (directories as empty entries).
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Option<Vec<u8>>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let path = entry.unwrap_or_else(|e| panic!("{e}")).path();
            if path.is_dir() {
                out.insert(path.clone(), None);
                stack.push(path);
            } else {
                let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{e}"));
                out.insert(path, Some(bytes));
            }
        }
    }
    out
}

/// A working directory with the inputs the cases read: a trained biped policy, a spec, a file
/// where a directory is expected.
fn workspace() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let copy = |from: &str, to: &str| {
        std::fs::copy(root.join(from), dir.path().join(to))
            .unwrap_or_else(|e| panic!("copying {from}: {e}"));
    };
    copy(
        "docs/results/task13/policies/biped-td3-best-f32.rlfp",
        "biped.rlfp",
    );
    copy("docs/examples/homework.toml", "homework.toml");
    let write = |name: &str, text: &str| {
        std::fs::write(dir.path().join(name), text).unwrap_or_else(|e| panic!("{e}"));
    };
    write("file", "a file, not a directory");
    write(
        "huge.toml",
        "[mdp]\nstates = 1000000000000000000\nactions = 2\n",
    );
    dir
}

/// Runs each case in a fresh workspace and checks the contract.
fn check(table: &[(&[&str], &str)]) {
    for &(args, expected) in table {
        let dir = workspace();
        let before = snapshot(dir.path());
        let output = Command::new(env!("CARGO_BIN_EXE_rlfc"))
            .args(args)
            .current_dir(dir.path())
            .output()
            .unwrap_or_else(|e| panic!("cannot run rlfc: {e}"));
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
        assert_eq!(output.status.code(), Some(1), "{args:?}: {stderr}");
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(
            lines.len(),
            1,
            "{args:?}: one error line expected: {stderr}"
        );
        assert!(
            lines[0].starts_with("error: ") && lines[0].contains(expected),
            "{args:?}: {:?} does not say {expected:?}",
            lines[0]
        );
        assert_eq!(
            snapshot(dir.path()),
            before,
            "{args:?} created or changed a file"
        );
    }
}

#[test]
fn train_refuses_bad_values_before_training() {
    const BASE: [&str; 7] = [
        "train", "--env", "pendulum", "--preset", "rltools", "--out", "run",
    ];
    let cases: &[(&[&str], &str)] = &[
        (&["--target-noise-clip", "nan"], "target_noise_clip = NaN"),
        (
            &["--target-policy-noise", "nan"],
            "target_policy_noise = NaN",
        ),
        (
            &["--target-policy-noise", "inf"],
            "target_policy_noise = inf",
        ),
        (&["--noise-std=-1"], "exploration.std = -1"),
        (&["--noise-std", "inf"], "exploration.std = inf"),
        (&["--noise-std", "nan"], "exploration.std = NaN"),
        (
            &["--noise", "ou", "--ou-theta=-1"],
            "exploration.theta = -1",
        ),
        (&["--actor-l2=-1"], "actor_optimizer.l2_regularization = -1"),
        (
            &["--critic-l2=-1"],
            "critic_optimizer.l2_regularization = -1",
        ),
        (
            &["--critic-l2", "nan"],
            "critic_optimizer.l2_regularization = NaN",
        ),
        (&["--lr", "nan"], "actor_optimizer.learn_rate = NaN"),
        (&["--critic-lr", "0"], "critic_optimizer.learn_rate = 0"),
        (
            &["--actor-grad-threshold", "nan"],
            "actor_optimizer.gradient_threshold",
        ),
        (
            &["--stop-criteria", "average-reward", "--stop-value", "nan"],
            "stop_training_value = NaN",
        ),
        (&["--stop-value", "nan"], "stop_training_value = NaN"),
        (
            &["--randomize", "mass=0.7:1.3"],
            "randomize = mass=0.7:1.3 is out of range",
        ),
        (
            &["--max-episodes", "2", "--checkpoints", "3"],
            "checkpoints = 3",
        ),
        (&["--checkpoints", "1,1"], "checkpoints = 1"),
        (&["--threads", "0"], "threads = 0"),
        (&["--threads", "3"], "threads = 3"),
        (&["--threads", "1000"], "threads = 1000"),
        (
            &["--actor-hidden", "100000,100000"],
            "actor_hidden = 100000,100000",
        ),
        (&["--actor-hidden", "8,8,8,8"], "actor_hidden = 8,8,8,8"),
        (
            &["--critic-hidden", "1000000000"],
            "critic_hidden = 1000000000",
        ),
        (&["--critic-hidden", "0"], "critic_hidden = 0"),
        (
            &["--buffer-size", "100000000000"],
            "experience_buffer_length",
        ),
        (&["--batch-size", "0"], "mini_batch_size = 0"),
        (&["--batch-size", "20000"], "mini_batch_size = 20000"),
        (&["--gamma", "1.5"], "discount_factor = 1.5"),
        (&["--tau", "nan"], "target_smooth_factor = NaN"),
        (&["--num-critics", "3"], "num_critics = 3"),
        (&["--policy-delay", "0"], "policy_update_frequency = 0"),
        (&["--window", "0"], "score_averaging_window_length = 0"),
        (&["--resume-every-secs", "inf"], "resume_every_secs = inf"),
        (&["--resume-every-secs=-1"], "resume_every_secs = -1"),
        (
            &["--eval-every", "1", "--eval-episodes", "0"],
            "eval_episodes = 0",
        ),
        (&["--max-episodes", "0"], "max_episodes = 0"),
        (
            &["--max-episodes", "100000000000"],
            "max_episodes = 100000000000",
        ),
    ];
    let table: Vec<(Vec<&str>, &str)> = cases
        .iter()
        .map(|&(extra, expected)| {
            let mut args = BASE.to_vec();
            args.extend_from_slice(extra);
            (args, expected)
        })
        .collect();
    let table: Vec<(&[&str], &str)> = table.iter().map(|(a, e)| (&a[..], *e)).collect();
    check(&table);
    check(&[
        (
            &["train", "--resume", "missing"],
            "is missing a run directory?",
        ),
        (
            &["train", "--env", "noise", "--out", "run"],
            "the noise plant has nothing to learn",
        ),
        (
            &[
                "train",
                "--env",
                "cart",
                "--randomize",
                "mass=0.9:1.1",
                "--out",
                "run",
            ],
            "only the biped has variation axes",
        ),
    ]);
}

#[test]
fn eval_hil_and_render_refuse_bad_values_before_running() {
    check(&[
        (
            &["eval", "missing", "--episodes", "1000000000000"],
            "--episodes = 1000000000000",
        ),
        (&["eval", "missing", "--episodes", "0"], "--episodes = 0"),
        (
            &[
                "hil",
                "--policy",
                "biped.rlfp",
                "--plant",
                "biped",
                "--steps",
                "20",
                "--episodes",
                "1000000000000",
            ],
            "episodes: 1000000000000 is out of range",
        ),
        (
            &[
                "hil",
                "--policy",
                "biped.rlfp",
                "--plant",
                "biped",
                "--steps",
                "20000000",
            ],
            "max_steps: 20000000 is out of range",
        ),
        (
            &[
                "hil",
                "--policy",
                "biped.rlfp",
                "--plant",
                "biped",
                "--faults",
                "stuck=99@1",
            ],
            "element 99 is out of range",
        ),
        (
            &[
                "hil",
                "--policy",
                "biped.rlfp",
                "--plant",
                "biped",
                "--steps",
                "20",
                "--faults",
                "stuck=2@20",
            ],
            "step 20 is out of range",
        ),
        (
            &["hil", "--mdp", "--episodes", "1000000000000"],
            "episodes: 1000000000000 is out of range",
        ),
        (
            &[
                "render",
                "--controller",
                "stand",
                "--out",
                "r",
                "--final-time",
                "1",
                "--gravity",
                "1e8",
            ],
            "gravity",
        ),
        (
            &[
                "render",
                "--controller",
                "stand",
                "--out",
                "r",
                "--final-time",
                "1e9",
            ],
            "--final-time = 1000000000 is out of range: a number in (0, 3600] s",
        ),
        (
            &["eval", "missing", "--friction", "-1"],
            "--friction = -1 is out of range: a number in [0, 5]",
        ),
        (
            &["robustness", "--policy", "biped.rlfp", "--episodes", "5"],
            "--episodes = 5 is out of range",
        ),
        (
            &[
                "render",
                "--controller",
                "stand",
                "--out",
                "r",
                "--frame-every",
                "0",
            ],
            "--frame-every = 0",
        ),
        (
            &[
                "render",
                "--controller",
                "stand",
                "--out",
                "file/r",
                "--final-time",
                "1",
            ],
            "not a directory",
        ),
    ]);
}

#[test]
fn hil_faults_given_twice_are_refused() {
    let dir = workspace();
    let output = Command::new(env!("CARGO_BIN_EXE_rlfc"))
        .args([
            "hil",
            "--policy",
            "biped.rlfp",
            "--faults",
            "drop=0.1,drop=0.2",
        ])
        .current_dir(dir.path())
        .output()
        .unwrap_or_else(|e| panic!("cannot run rlfc: {e}"));
    let stderr = String::from_utf8_lossy(&output.stderr);
    // A parse error of clap's: exit code 2, still one line.
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("given twice"), "{stderr}");
}

#[test]
fn task13_homework_and_bench_refuse_bad_values_before_training() {
    check(&[
        (
            &[
                "task13",
                "--episodes",
                "2",
                "--seed-list",
                "1,1",
                "--algos",
                "td3",
                "--eval-episodes",
                "1",
                "--out",
                "d",
            ],
            "seed_list = 1",
        ),
        (
            &[
                "task13",
                "--episodes",
                "2",
                "--algos",
                "td3,td3",
                "--out",
                "d",
            ],
            "algos = td3",
        ),
        (
            &["task13", "--episodes", "2", "--jobs", "0", "--out", "d"],
            "jobs = 0",
        ),
        (
            &["task13", "--episodes", "2", "--jobs", "1000", "--out", "d"],
            "jobs = 1000",
        ),
        (
            &["task13", "--seeds", "1000000000000", "--out", "d"],
            "seeds = 1000000000000",
        ),
        (&["task13", "--episodes", "0", "--out", "d"], "episodes = 0"),
        (
            &[
                "task13",
                "--episodes",
                "2",
                "--eval-episodes",
                "0",
                "--out",
                "d",
            ],
            "eval_episodes = 0",
        ),
        (
            &[
                "task13",
                "--episodes",
                "2",
                "--checkpoints",
                "5",
                "--out",
                "d",
            ],
            "checkpoints = 5",
        ),
        (
            &["task13", "--episodes", "100000000000", "--out", "d"],
            "episodes = 100000000000",
        ),
        (
            &["homework", "--episodes", "0", "--out", "h"],
            "episodes = 0",
        ),
        (
            &["homework", "--seeds", "1000000000000", "--out", "h"],
            "--seeds = 1000000000000",
        ),
        (&["bench", "--seconds", "inf"], "--seconds = inf"),
        (&["bench", "--seconds", "0"], "--seconds = 0"),
        (&["bench", "--threads", "3"], "--threads = 3"),
        (&["bench", "--repeats", "0"], "--repeats = 0"),
        (&["bench", "--json", "file/b.json"], "not a directory"),
    ]);
}

#[test]
fn policy_commands_refuse_bad_values_before_the_work() {
    check(&[
        (
            &[
                "policy",
                "quantize",
                "biped.rlfp",
                "--random",
                "10",
                "--out",
                "q.rlfp",
                "--headroom",
                "nan",
            ],
            "headroom",
        ),
        (
            &[
                "policy",
                "quantize",
                "biped.rlfp",
                "--random",
                "10",
                "--out",
                "q.rlfp",
                "--headroom",
                "0.5",
            ],
            "headroom",
        ),
        (
            &[
                "policy",
                "quantize",
                "biped.rlfp",
                "--random",
                "0",
                "--out",
                "q.rlfp",
            ],
            "--random = 0",
        ),
        (
            &[
                "policy",
                "quantize",
                "biped.rlfp",
                "--random",
                "100000000000",
                "--out",
                "q.rlfp",
            ],
            "--random = 100000000000",
        ),
        (
            &[
                "policy",
                "quantize",
                "biped.rlfp",
                "--calib-env",
                "biped",
                "--calib-rows",
                "100000000000",
                "--out",
                "q.rlfp",
            ],
            "--calib-rows = 100000000000",
        ),
        (
            &[
                "policy",
                "quantize",
                "biped.rlfp",
                "--random",
                "10",
                "--out",
                "file/q.rlfp",
            ],
            "not a directory",
        ),
        (
            &[
                "policy",
                "quantize",
                "biped.rlfp",
                "--random",
                "10",
                "--out",
                "q.rlfp",
                "--report",
                "file/r.json",
            ],
            "not a directory",
        ),
        (
            &["policy", "eval", "biped.rlfp", "--random", "100000000000"],
            "--random = 100000000000",
        ),
    ]);
}

#[test]
fn mdp_commands_refuse_bad_values_and_specs() {
    check(&[
        (
            &[
                "mdp",
                "solve",
                "--spec",
                "homework.toml",
                "--discount",
                "1.5",
            ],
            "DiscountFactor",
        ),
        (
            &[
                "mdp",
                "solve",
                "--spec",
                "homework.toml",
                "--discount",
                "nan",
            ],
            "DiscountFactor",
        ),
        (
            &[
                "mdp",
                "solve",
                "--spec",
                "homework.toml",
                "--tolerance",
                "0",
            ],
            "tolerance",
        ),
        (
            &["mdp", "solve", "--spec", "huge.toml"],
            "huge.toml: mdp.states",
        ),
        (
            &["mdp", "train", "--spec", "homework.toml", "--epsilon", "2"],
            "Epsilon",
        ),
        (
            &[
                "mdp",
                "train",
                "--spec",
                "homework.toml",
                "--learn-rate",
                "nan",
            ],
            "LearnRate",
        ),
        (
            &[
                "mdp",
                "train",
                "--spec",
                "homework.toml",
                "--max-episodes",
                "0",
            ],
            "MaxEpisodes",
        ),
        (
            &[
                "mdp",
                "train",
                "--spec",
                "homework.toml",
                "--stop-value",
                "nan",
            ],
            "StopTrainingValue",
        ),
        (
            &[
                "mdp",
                "train",
                "--spec",
                "homework.toml",
                "--out",
                "file/a.bin",
            ],
            "not a directory",
        ),
        (&["mdp", "homework", "--out", "file/h"], "not a directory"),
        (
            &["mdp", "homework", "--discount", "2", "--out", "h"],
            "DiscountFactor",
        ),
    ]);
}
