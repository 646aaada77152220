//! `rlfc mdp` as a user runs it: the spec examples in docs/, saved agents, and one clear error
//! line with a non-zero exit for every kind of bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn rlfc(args: &[&str]) -> Output {
    let output = Command::new(env!("CARGO_BIN_EXE_rlfc")).args(args).output();
    match output {
        Ok(o) => o,
        Err(e) => panic!("cannot run rlfc: {e}"),
    }
}

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/examples")
        .join(name)
        .display()
        .to_string()
}

fn json(output: &Output) -> serde_json::Value {
    assert!(
        output.status.success(),
        "rlfc failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    match serde_json::from_slice(&output.stdout) {
        Ok(v) => v,
        Err(e) => panic!(
            "not JSON ({e}): {}",
            String::from_utf8_lossy(&output.stdout)
        ),
    }
}

/// Runs and expects failure with exactly one stderr line containing `expected`.
fn fails_with(args: &[&str], expected: &str) {
    let output = rlfc(args);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "{args:?}: one error line expected: {stderr}"
    );
    assert!(
        lines[0].starts_with("error: ") && lines[0].contains(expected),
        "{args:?}: {:?} does not mention {expected:?}",
        lines[0]
    );
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    if let Err(e) = std::fs::write(&path, text) {
        panic!("cannot write {}: {e}", path.display());
    }
    path.display().to_string()
}

fn temp() -> tempfile::TempDir {
    match tempfile::tempdir() {
        Ok(d) => d,
        Err(e) => panic!("no temp dir: {e}"),
    }
}

#[test]
fn solve_gives_the_homework_values_and_policy() {
    let out = json(&rlfc(&[
        "mdp",
        "solve",
        "--spec",
        &example("homework.toml"),
        "--discount",
        "1",
        "--json",
    ]));
    let states = out["states"].as_array().cloned().unwrap_or_default();
    let v: Vec<f64> = states.iter().filter_map(|s| s["v"].as_f64()).collect();
    assert_eq!(v, [0.0, 10.0, 9.0, 8.0, 8.0, 9.0, 10.0, 0.0]);
    let actions: Vec<&str> = states.iter().filter_map(|s| s["action"].as_str()).collect();
    assert_eq!(actions, ["left", "left", "left", "right", "right", "right"]);
    // The action names say which column of every state's q is which.
    assert_eq!(out["actions"], serde_json::json!(["left", "right"]));
}

#[test]
fn solve_text_counts_in_words() {
    let output = rlfc(&["mdp", "solve", "--spec", &example("homework.toml")]);
    let text = String::from_utf8_lossy(&output.stdout);
    let first = text.lines().next().unwrap_or("");
    assert!(first.ends_with("sweeps (1 improvement)"), "{first}");
    assert!(text.contains("Q(s,:) over left right"), "{text}");
}

#[test]
fn solve_reads_the_json_and_grid_examples() {
    let grid = json(&rlfc(&[
        "mdp",
        "solve",
        "--spec",
        &example("gridworld.toml"),
        "--json",
    ]));
    assert_eq!(grid["states"].as_array().map(Vec::len), Some(25));
    let slippery = json(&rlfc(&[
        "mdp",
        "solve",
        "--spec",
        &example("slippery.json"),
        "--method",
        "policy",
        "--json",
    ]));
    assert_eq!(slippery["states"][2]["terminal"].as_bool(), Some(true));
}

#[test]
fn train_saves_an_agent_that_sim_loads_and_runs_optimally() {
    let dir = temp();
    let agent = dir.path().join("homework.agent").display().to_string();
    let csv = dir.path().join("train.csv").display().to_string();
    let trained = json(&rlfc(&[
        "mdp",
        "train",
        "--spec",
        &example("homework.toml"),
        "--discount",
        "1",
        "--rule",
        "textbook",
        "--learn-rate",
        "0.5",
        "--epsilon",
        "0.9",
        "--epsilon-decay",
        "1e-3",
        "--epsilon-min",
        "0.1",
        "--max-episodes",
        "400",
        "--max-steps",
        "50",
        "--stop-criterion",
        "none",
        "--seed",
        "3",
        "--out",
        &agent,
        "--csv",
        &csv,
        "--json",
    ]));
    assert_eq!(trained["episodes"].as_u64(), Some(400));
    let comparison = trained["comparison"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    assert_eq!(comparison.len(), 6);
    for c in &comparison {
        assert_eq!(c["policy_matches"].as_bool(), Some(true), "{c}");
        assert!(c["max_q_error"].as_f64().is_some_and(|e| e < 0.1), "{c}");
    }
    let rows = std::fs::read_to_string(&csv)
        .unwrap_or_default()
        .lines()
        .count();
    assert_eq!(rows, 401, "header + one row per episode");
    for seed in ["0", "1", "2"] {
        let sim = json(&rlfc(&[
            "mdp",
            "sim",
            "--spec",
            &example("homework.toml"),
            "--agent",
            &agent,
            "--seed",
            seed,
            "--json",
        ]));
        let start = sim["start_state"].as_str().unwrap_or("");
        let v_star = match start {
            "s2" | "s7" => 10.0,
            "s3" | "s6" => 9.0,
            _ => 8.0,
        };
        assert_eq!(sim["cumulative_reward"].as_f64(), Some(v_star), "{sim}");
        assert_eq!(sim["done"].as_bool(), Some(true));
    }
    let from_s4 = json(&rlfc(&[
        "mdp",
        "sim",
        "--spec",
        &example("homework.toml"),
        "--agent",
        &agent,
        "--start",
        "s4",
        "--json",
    ]));
    assert_eq!(from_s4["start_state"].as_str(), Some("s4"));
    assert_eq!(from_s4["cumulative_reward"].as_f64(), Some(8.0));
    assert_eq!(from_s4["trajectory"].as_array().map(Vec::len), Some(3));
}

#[test]
fn a_bad_spec_gives_one_line_naming_the_field_state_and_action() {
    let dir = temp();
    let base = std::fs::read_to_string(example("homework.toml")).unwrap_or_default();
    let cases = [
        (
            base.replace(
                r#"{ from = "s3", action = "left",  to = "s2", p = 1 }"#,
                r#"{ from = "s3", action = "left",  to = "s2", p = 0.5 }"#,
            ),
            "row T(s3,:,left) of non-terminal state s3 sums to 0.5",
        ),
        (
            base.replace(r#"to = "s5", p = 1"#, r#"to = "s9", p = 1"#),
            "mdp.transitions[7].to: unknown state \"s9\"",
        ),
        (
            base.replace(
                r#"{ from = "s5", action = "left""#,
                r#"{ from = "s5", action = "up""#,
            ),
            "mdp.transitions[8].action: unknown action \"up\"",
        ),
        (
            base.replace(
                r#"to = "s1", p = 1 },
  { from = "s2", action = "right""#,
                r#"to = "s1", p = 1.5 },
  { from = "s2", action = "right""#,
            ),
            "mdp.transitions[2].p: T(s2,s1,left) = 1.5 is not a probability in [0, 1]",
        ),
        (
            base.replace(
                r#"actions = ["left", "right"]"#,
                r#"actions = ["left", "left"]"#,
            ),
            "mdp.actions[1]: duplicate name",
        ),
        (
            base.replace("reward = -1 ", "rewrd = -1 "),
            "unknown field `rewrd`",
        ),
        (
            base.replace("states = 8 ", "states = \"eight\" "),
            "spec.toml",
        ),
        (
            "[grid]\nrows = 5\ncols = 5\nobstacles = [[6, 1]]\n".into(),
            "grid.obstacles[0]: cell [6,1] is off the 5x5 grid",
        ),
    ];
    for (text, expected) in &cases {
        let spec = write(dir.path(), "spec.toml", text);
        fails_with(&["mdp", "solve", "--spec", &spec], expected);
        fails_with(
            &["mdp", "train", "--spec", &spec, "--max-episodes", "1"],
            expected,
        );
    }
    let missing = dir.path().join("nope.toml").display().to_string();
    fails_with(&["mdp", "solve", "--spec", &missing], "cannot read");
    let yaml = write(dir.path(), "spec.yaml", "mdp: {}");
    fails_with(
        &["mdp", "solve", "--spec", &yaml],
        "must be a .toml or .json file",
    );
    let broken = write(dir.path(), "spec.json", "{\"mdp\": {\"states\": 2,");
    fails_with(&["mdp", "solve", "--spec", &broken], "spec.json");
}

#[test]
fn bad_options_and_agent_files_are_refused_clearly() {
    let dir = temp();
    let spec = example("homework.toml");
    fails_with(
        &["mdp", "train", "--spec", &spec, "--discount", "1.5"],
        "DiscountFactor",
    );
    fails_with(
        &["mdp", "train", "--spec", &spec, "--momentum", "1"],
        "Momentum",
    );
    fails_with(
        &[
            "mdp",
            "train",
            "--spec",
            &spec,
            "--stop-criterion",
            "episode-count",
            "--stop-value",
            "2.5",
        ],
        "whole number",
    );
    // A saved table is checked: corrupt bytes and another MDP's table are refused.
    let agent: PathBuf = dir.path().join("a.agent");
    let agent_arg = agent.display().to_string();
    let trained = rlfc(&[
        "mdp",
        "train",
        "--spec",
        &spec,
        "--max-episodes",
        "5",
        "--out",
        &agent_arg,
        "--json",
    ]);
    assert!(trained.status.success());
    let mut bytes = std::fs::read(&agent).unwrap_or_default();
    if let Some(b) = bytes.get_mut(20) {
        *b ^= 0xff;
    }
    let corrupt = dir.path().join("corrupt.agent");
    if let Err(e) = std::fs::write(&corrupt, &bytes) {
        panic!("{e}");
    }
    fails_with(
        &[
            "mdp",
            "sim",
            "--spec",
            &spec,
            "--agent",
            &corrupt.display().to_string(),
        ],
        "CRC mismatch",
    );
    fails_with(
        &[
            "mdp",
            "sim",
            "--spec",
            &example("gridworld.toml"),
            "--agent",
            &agent_arg,
        ],
        "agent does not match the spec",
    );
    fails_with(
        &["mdp", "sim", "--spec", &spec, "--agent", &spec],
        "not an rlfc agent file",
    );
    fails_with(
        &[
            "mdp", "sim", "--spec", &spec, "--agent", &agent_arg, "--start", "s1",
        ],
        "--start: \"s1\" is terminal",
    );
    fails_with(
        &["mdp", "train", "--spec", &spec, "--start", "s0"],
        "--start: unknown state \"s0\"",
    );
}

#[test]
fn homework_writes_its_outputs_and_answers_task_12() {
    let dir = temp();
    let out = dir.path().display().to_string();
    let output = rlfc(&["mdp", "homework", "--out", &out]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = String::from_utf8_lossy(&output.stdout);
    for task in [
        "Task 1:",
        "Task 3:",
        "Task 4:",
        "Task 8:",
        "Tasks 9-10:",
        "Task 11:",
        "Task 12:",
    ] {
        assert!(text.contains(task), "{task} missing");
    }
    assert!(text.contains("cumulativeReward = sum(Data.Reward)"));
    for file in rlfc_host_sim::tabular::homework::OUTPUT_FILES {
        let len = std::fs::metadata(dir.path().join(file)).map_or(0, |m| m.len());
        assert!(len > 0, "{file} missing or empty");
    }
}

/// `rlfc ... | head`: when the reader closes the pipe, rlfc ends quietly with success instead
/// of panicking on the next write.
#[test]
fn a_closed_stdout_ends_the_command_quietly() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let policy = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/results/task13/policies/biped-td3-best-f32.rlfp");
    let mut child = Command::new(env!("CARGO_BIN_EXE_rlfc"))
        .args(["policy", "eval", "--random", "200000"])
        .arg(&policy)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("cannot run rlfc");
    let mut first = String::new();
    let stdout = child.stdout.take().expect("piped stdout");
    BufReader::new(stdout)
        .read_line(&mut first)
        .expect("reading the first line");
    // The reader is dropped here: the pipe is closed with most of the output unwritten.
    assert_eq!(first.trim().split(',').count(), 6, "first line: {first}");
    let output = child.wait_with_output().expect("waiting for rlfc");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "exit {:?}: {stderr}",
        output.status
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// Bad options of the other commands: one `error:` line each, naming the option, never a
/// silent fallback.
#[test]
fn bad_options_of_the_policy_commands_are_one_clear_error() {
    let policy = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/results/task13/policies/biped-td3-best-f32.rlfp")
        .display()
        .to_string();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("q.rlfp").display().to_string();
    for headroom in ["nan", "0.5", "inf"] {
        fails_with(
            &[
                "policy",
                "quantize",
                &policy,
                "--random",
                "10",
                "--headroom",
                headroom,
                "--out",
                &out,
            ],
            "headroom must be a number of at least 1",
        );
    }
    assert!(!dir.path().join("q.rlfp").exists(), "nothing written");
    // Weight bits for a format that has none.
    fails_with(
        &[
            "policy",
            "quantize",
            &policy,
            "--random",
            "10",
            "--weight-bits",
            "10",
            "--out",
            &out,
        ],
        "--weight-bits is for --format int32 only",
    );
    // A plant whose sizes are not the policy's.
    fails_with(
        &[
            "policy",
            "quantize",
            &policy,
            "--calib-env",
            "pendulum",
            "--out",
            &out,
        ],
        "pendulum takes 3 observations and 1 actions",
    );
    assert!(!dir.path().join("q.rlfp").exists(), "nothing written");
    fails_with(
        &[
            "hil",
            "--policy",
            &policy,
            "--plant",
            "biped",
            "--episodes",
            "1",
            "--steps",
            "0",
        ],
        "max_steps: 0 is out of range",
    );
    // The I/O error is said once, not once per level of the error chain.
    let missing = dir.path().join("no-such-run").display().to_string();
    let output = rlfc(&["eval", &missing]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.matches("No such file").count(), 1, "{stderr}");
}
