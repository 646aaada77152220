//! `rlfc robustness` on the committed TD3 policy (docs/results/task13/policies): it walks on
//! the nominal plant and stops walking under a hard forward push; the study repeats itself byte
//! for byte whatever the number of threads; the fixed-point file and the simulated board run
//! the same points; bad requests are refused before any episode.

use std::path::{Path, PathBuf};

use rlfc_host_sim::plant::biped::BipedOptions;
use rlfc_host_sim::progress::Progress;
use rlfc_host_sim::robustness::{
    self, Board, Group, PairSweep, Plan, PolicyEntry, Side, Study, Sweep,
};

fn policy(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/results/task13/policies")
        .join(name)
}

fn study(out: &Path, jobs: usize) -> Study {
    let base = BipedOptions::default();
    Study {
        policies: vec![
            PolicyEntry {
                label: "td3".into(),
                path: policy("biped-td3-best-f32.rlfp"),
            },
            PolicyEntry {
                label: "td3-int16".into(),
                path: policy("biped-td3-best-fixed.rlfp"),
            },
        ],
        base,
        plan: Plan {
            sweeps: vec![Sweep::parse("push=-0.2:0.2:3", &base).unwrap()],
            pairs: vec![PairSweep {
                x: Sweep::parse("mass=1:1.2:2", &base).unwrap(),
                y: Sweep::parse("friction=0.6:0.8:2", &base).unwrap(),
            }],
            grid: Vec::new(),
        },
        episodes: 20,
        board: Board::Host,
        jobs,
        out: out.to_path_buf(),
        command: "test".into(),
    }
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

#[test]
fn the_committed_td3_walks_nominally_falls_under_a_hard_push_and_repeats_itself() {
    let tmp = tempfile::tempdir().unwrap();
    let (one, two) = (tmp.path().join("one"), tmp.path().join("two"));
    let a = robustness::run(&study(&one, 1), Progress::hidden()).unwrap();
    robustness::run(&study(&two, 2), Progress::hidden()).unwrap();
    for file in ["points.csv", "episodes.csv"] {
        assert_eq!(read(&one.join(file)), read(&two.join(file)), "{file}");
    }
    // 20 distinct initial states, one of them the rest pose.
    assert_eq!(a.starts.distinct, 20);
    assert_eq!(a.starts.rest, 1);
    let analysis = a.analysis();
    for p in 0..2 {
        let nominal = analysis.nominal[p].as_ref().unwrap();
        assert!(nominal.walk.rate >= 0.9, "{nominal:?}");
        assert!(nominal.mean_distance > 8.0, "{nominal:?}");
        // A 0.2 N s forward push (0.8 m/s for the 0.24 kg robot) is past its margin.
        let rates = a.sweep_rates(p, 0);
        let (v, hard) = rates.last().unwrap();
        assert!((*v - 0.2).abs() < 1e-6 && hard.rate < 0.5, "{rates:?}");
        let forward = analysis.axes[0].margins[p]
            .iter()
            .find(|m| m.side == Side::Above)
            .unwrap();
        assert!(forward.estimate.unwrap() < 0.2, "{forward:?}");
    }
    // The nominal plant of every group ran once: the push sweep's 0 and the pair's (1, 0.8)
    // are the nominal point.
    assert_eq!(a.distinct_plants, 1 + 2 + 3);
    let zero = a
        .points
        .iter()
        .position(|p| p.group == Group::Sweep(0) && p.variation[0].1 == 0.0)
        .unwrap();
    assert_eq!(
        a.result(0, zero).unwrap().episodes,
        a.result(0, 0).unwrap().episodes
    );

    let report = String::from_utf8(read(&one.join("report.md"))).unwrap();
    for text in [
        "20 distinct initial states",
        "| push (N s) | 0 | forward |",
        "pair-mass-friction.png",
    ] {
        assert!(report.contains(text), "{text} missing:\n{report}");
    }
    assert!(read(&one.join("margins.png")).starts_with(b"\x89PNG"));
    assert!(read(&one.join("pair-mass-friction.png")).starts_with(b"\x89PNG"));
    let csv = String::from_utf8(read(&one.join("points.csv"))).unwrap();
    // Header + 2 policies x (nominal + 3 sweep + 2 x 2 pair points).
    assert_eq!(csv.lines().count(), 1 + 2 * 8);
}

#[test]
fn the_simulated_board_runs_the_study_too() {
    let tmp = tempfile::tempdir().unwrap();
    let mut s = study(tmp.path(), 2);
    s.board = Board::Sim;
    s.policies.truncate(1);
    s.plan = Plan {
        sweeps: Vec::new(),
        pairs: Vec::new(),
        grid: Vec::new(),
    };
    let outcome = robustness::run(&s, Progress::hidden()).unwrap();
    let nominal = outcome.analysis().nominal[0].clone().unwrap();
    // docs/results/task13/README.md: 8.76 m on the simulated board.
    assert!(
        nominal.walk.rate >= 0.9 && nominal.mean_distance > 8.0,
        "{nominal:?}"
    );
    // The board quantizes and delays: its episodes are not the host's.
    let host = robustness::run(
        &Study {
            board: Board::Host,
            out: tmp.path().join("host"),
            ..s.clone()
        },
        Progress::hidden(),
    )
    .unwrap();
    assert_ne!(
        outcome.results[0].episodes[0].distance,
        host.results[0].episodes[0].distance
    );
}

#[test]
fn bad_requests_are_refused_before_any_episode() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("never");
    let cases: Vec<(Study, &str)> = vec![
        (
            Study {
                episodes: 10,
                ..study(&out, 1)
            },
            "--episodes = 10 is out of range: a whole number in 20..=10000",
        ),
        (
            Study {
                policies: vec![
                    study(&out, 1).policies[0].clone(),
                    study(&out, 1).policies[0].clone(),
                ],
                ..study(&out, 1)
            },
            "two policies are labelled `td3`",
        ),
        (
            Study {
                base: BipedOptions {
                    randomize_reset: false,
                    ..BipedOptions::default()
                },
                ..study(&out, 1)
            },
            "distinct initial states",
        ),
        (
            Study {
                jobs: 0,
                ..study(&out, 1)
            },
            "--jobs = 0 is out of range",
        ),
    ];
    for (s, text) in cases {
        let err = robustness::run(&s, Progress::hidden()).unwrap_err();
        assert!(format!("{err:#}").contains(text), "{err:#}");
    }
    let missing = Study {
        policies: vec![PolicyEntry {
            label: "x".into(),
            path: tmp.path().join("missing.rlfp"),
        }],
        ..study(&out, 1)
    };
    let err = robustness::run(&missing, Progress::hidden()).unwrap_err();
    assert!(format!("{err:#}").contains("missing.rlfp"), "{err:#}");
    assert!(!out.exists(), "nothing written");
}
