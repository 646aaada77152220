//! Domain randomization in training: every episode's plant is drawn from the run seed, so a
//! randomized run repeats itself bit for bit and a killed run resumes onto the same curve.

use std::path::Path;

use rlfc_host_sim::agent::{Algorithm, Preset};
use rlfc_host_sim::plant::{PlantKind, Randomization, make};
use rlfc_host_sim::progress::Progress;
use rlfc_host_sim::train::{self, RunConfig, Start};

fn tiny(randomize: &str, episodes: usize) -> RunConfig {
    let mut c = RunConfig::preset(PlantKind::Biped, Algorithm::Td3, Preset::Rltools);
    c.agent.actor_hidden = vec![16, 16];
    c.agent.critic_hidden = vec![16, 16];
    c.agent.mini_batch_size = 16;
    c.train.max_episodes = episodes;
    c.train.max_steps_per_episode = 30;
    c.train.warmup_steps = 20;
    c.train.seed = 3;
    c.randomize = randomize.parse().expect("valid randomization");
    c
}

fn run(config: &RunConfig, dir: &Path, start: Start) -> anyhow::Result<train::TrainSummary> {
    let mut env = make(PlantKind::Biped)?;
    Ok(train::run(
        config,
        env.as_mut(),
        dir,
        start,
        1,
        &mut Progress::hidden(),
    )?)
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

const RANDOMIZE: &str = "mass=0.7:1.3,friction=0.4:1,slope=-5:5,push=-0.05:0.05";

#[test]
fn a_randomized_run_repeats_itself_and_differs_from_the_nominal_one() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tiny(RANDOMIZE, 4);
    let (a, b, nominal) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("n"),
    );
    run(&config, &a, Start::Fresh).unwrap();
    run(&config, &b, Start::Fresh).unwrap();
    for file in [
        "episodes.csv",
        "agent.bin",
        "randomization.csv",
        "options.json",
    ] {
        assert_eq!(read(&a.join(file)), read(&b.join(file)), "{file} differs");
    }
    run(&tiny("", 4), &nominal, Start::Fresh).unwrap();
    assert_ne!(
        read(&a.join("episodes.csv")),
        read(&nominal.join("episodes.csv"))
    );
    assert!(!nominal.join("randomization.csv").exists());

    // One line per episode, every value inside its range, different episodes different draws.
    let text = String::from_utf8(read(&a.join("randomization.csv"))).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "episode,mass,friction,slope,push");
    assert_eq!(lines.len(), 5);
    let r: Randomization = RANDOMIZE.parse().unwrap();
    for (e, line) in lines[1..].iter().enumerate() {
        let v: Vec<f32> = line.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v[0] as usize, e + 1);
        for (x, range) in v[1..].iter().zip(&r.ranges) {
            assert!((range.lo..=range.hi).contains(x), "{line}");
        }
    }
    assert_ne!(lines[1], lines[2]);
    let options: RunConfig = serde_json::from_slice(&read(&a.join("options.json"))).unwrap();
    assert_eq!(options.randomize, r);
}

#[test]
fn a_killed_randomized_run_resumes_onto_the_same_curve() {
    let tmp = tempfile::tempdir().unwrap();
    let full = tiny(RANDOMIZE, 5);
    let whole = tmp.path().join("whole");
    run(&full, &whole, Start::Fresh).unwrap();
    let parts = tmp.path().join("parts");
    let mut first = full.clone();
    first.train.max_episodes = 2;
    run(&first, &parts, Start::Fresh).unwrap();
    std::fs::remove_file(parts.join("summary.json")).unwrap();
    run(&full, &parts, Start::Resume).unwrap();
    for file in ["episodes.csv", "agent.bin", "randomization.csv"] {
        assert_eq!(read(&whole.join(file)), read(&parts.join(file)), "{file}");
    }
    // Another randomization is another run.
    let other = tiny("mass=0.8:1.2", 6);
    let err = run(&other, &parts, Start::Resume).unwrap_err().to_string();
    assert!(err.contains("other options"), "{err}");
}

#[test]
fn a_randomization_is_refused_before_any_work_when_it_cannot_apply() {
    let tmp = tempfile::tempdir().unwrap();
    let mut pendulum = RunConfig::preset(PlantKind::Pendulum, Algorithm::Td3, Preset::Rltools);
    pendulum.randomize = "mass=0.7:1.3".parse().unwrap();
    let err = pendulum.validate().unwrap_err().to_string();
    assert!(
        err.starts_with("randomize = mass=0.7:1.3 is out of range") && err.contains("pendulum"),
        "{err}"
    );
    let dir = tmp.path().join("p");
    let mut env = make(PlantKind::Pendulum).unwrap();
    assert!(
        train::run(
            &pendulum,
            env.as_mut(),
            &dir,
            Start::Fresh,
            1,
            &mut Progress::hidden()
        )
        .is_err()
    );
    assert!(!dir.exists(), "nothing written");
    let err = "slope=-40:5"
        .parse::<Randomization>()
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("slope = -40") && err.contains("[-25, 25]"),
        "{err}"
    );
}
