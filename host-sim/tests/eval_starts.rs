//! Evaluation episodes start from distinct initial states: the biped's MATLAB reset returns the
//! rest pose half the time, and `distinct_eval_seeds` skips the repeats.

use std::collections::HashSet;

use rlfc_host_sim::plant::{EnvError, PlantKind, make};
use rlfc_host_sim::train::{distinct_eval_seeds, eval_seeds, start_fingerprint};

fn first_obs(kind: PlantKind, seed: u64) -> Vec<u32> {
    let mut env = make(kind).unwrap();
    let mut obs = vec![0.0; env.spec().obs_dim()];
    env.reset(seed, &mut obs).unwrap();
    obs.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn plain_biped_seeds_repeat_the_rest_pose_and_distinct_ones_do_not() {
    let plain: HashSet<Vec<u32>> = eval_seeds(20)
        .into_iter()
        .map(|s| first_obs(PlantKind::Biped, s))
        .collect();
    assert!(
        plain.len() < 20,
        "20 plain seeds gave {} starts",
        plain.len()
    );

    let mut env = make(PlantKind::Biped).unwrap();
    let starts = distinct_eval_seeds(env.as_mut(), 20).unwrap();
    assert_eq!(starts.seeds.len(), 20);
    assert!(starts.scanned > 20);
    let distinct: HashSet<Vec<u32>> = starts
        .seeds
        .iter()
        .map(|&s| first_obs(PlantKind::Biped, s))
        .collect();
    assert_eq!(distinct.len(), 20);
    // The fingerprint tells the same starts apart as the bits do.
    let prints: HashSet<u64> = starts
        .seeds
        .iter()
        .map(|&s| {
            let bits = first_obs(PlantKind::Biped, s);
            let obs: Vec<f32> = bits.iter().map(|&b| f32::from_bits(b)).collect();
            start_fingerprint(&obs)
        })
        .collect();
    assert_eq!(prints.len(), 20);
    // The same call gives the same seeds.
    assert_eq!(distinct_eval_seeds(env.as_mut(), 20).unwrap(), starts);
}

#[test]
fn pendulum_starts_are_all_distinct_so_its_seeds_are_the_plain_ones() {
    let mut env = make(PlantKind::Pendulum).unwrap();
    let starts = distinct_eval_seeds(env.as_mut(), 10).unwrap();
    assert_eq!(starts.seeds, eval_seeds(10));
    assert_eq!(starts.scanned, 10);
}

/// A plant whose every reset is the same start: asking for two distinct ones is an error that
/// says so, not an endless search.
#[test]
fn a_plant_without_enough_distinct_starts_is_a_clear_error() {
    struct Fixed(rlfc_host_sim::plant::EnvSpec);
    impl rlfc_host_sim::plant::Env for Fixed {
        fn spec(&self) -> &rlfc_host_sim::plant::EnvSpec {
            &self.0
        }
        fn reset(&mut self, _seed: u64, obs: &mut [f32]) -> Result<(), EnvError> {
            obs.fill(0.5);
            Ok(())
        }
        fn step(
            &mut self,
            _action: &[f32],
            _obs: &mut [f32],
        ) -> Result<rlfc_host_sim::plant::Step, EnvError> {
            Err(EnvError::NotRunning)
        }
    }
    let spec = make(PlantKind::Pendulum).unwrap().spec().clone();
    let mut env = Fixed(spec);
    assert_eq!(distinct_eval_seeds(&mut env, 1).unwrap().seeds.len(), 1);
    let err = distinct_eval_seeds(&mut env, 2).unwrap_err();
    assert!(
        matches!(
            err,
            EnvError::FewDistinctStarts {
                wanted: 2,
                found: 1,
                ..
            }
        ),
        "{err}"
    );
}
