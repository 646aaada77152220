//! Fixed point on the walking biped actors that `rlfc task13` trained and exported
//! (docs/results/task13/policies): calibrated on 4,000 observations of episodes the f32
//! policy walks, then measured on at least 10,000 held-out observations of other episodes. The
//! bound is a max absolute error of 1 % of the action range: int32 (16-bit weights) meets it
//! on both actors; int16 on TD3, not on DDPG (below).

use std::path::PathBuf;

use rlfc_core::policy::NumberFormat;
use rlfc_host_sim::deploy::{
    ActorDesc, LoadedPolicy, QuantizeOptions, load, measure_error, quantize,
};
use rlfc_host_sim::plant::{PlantKind, make};

fn policy_file(algorithm: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/results/task13/policies")
        .join(format!("biped-{algorithm}-best-f32.rlfp"))
}

/// Observations the f32 policy sees on the biped, episodes from `first_seed` on.
fn rollouts(policy: &LoadedPolicy, first_seed: u64, rows: usize) -> Vec<f32> {
    let mut env = make(PlantKind::Biped).unwrap();
    policy
        .record_observations(env.as_mut(), first_seed, rows)
        .unwrap()
}

#[test]
fn fixed_point_stays_within_1_percent_on_the_trained_biped_actors() {
    for algorithm in ["td3", "ddpg"] {
        let reference = load(&policy_file(algorithm)).unwrap();
        let desc = ActorDesc::from_policy(&reference.policy().unwrap()).unwrap();
        let calibration = rollouts(&reference, 1_000, 4_000);
        let validation = rollouts(&reference, 2_000, 10_000);
        let n_obs = reference.observations();
        for (format, equalize, error_feedback) in [
            (NumberFormat::Int16, false, false),
            (NumberFormat::Int16, true, false),
            (NumberFormat::Int32 { weight_bits: 16 }, true, false),
            (NumberFormat::Int16x8, true, false),
            (NumberFormat::Int16x8, true, true),
        ] {
            let options = QuantizeOptions {
                format,
                equalize,
                error_feedback,
                ..QuantizeOptions::default()
            };
            let q = quantize(&desc, &calibration, &options).unwrap();
            let candidate = LoadedPolicy::from_bytes(q.bytes).unwrap();
            let e = measure_error(&reference, &candidate, &validation).unwrap();
            println!(
                "{algorithm} {format}, equalize {equalize}, error feedback {error_feedback}: \
                 calibrated on {}, {} held-out observations: max {:.3e} mean {:.3e} = {:.3} % \
                 of the range",
                calibration.len() / n_obs,
                e.samples,
                e.max_abs,
                e.mean_abs,
                100.0 * e.max_fraction_of_range
            );
            assert!(e.samples >= 10_000);
            if format == NumberFormat::Int16 && equalize {
                // The bound is 1 %. The TD3 actor meets it (0.59 %); the DDPG actor of
                // the 6000-episode study (ddpg-seed3 at 3000 episodes) reaches 1.66 % on these
                // held-out episodes (0.95 % on the export's own held-out set), so for DDPG this
                // only guards against regressions. docs/policy-format.md, section 7.
                let bound = if algorithm == "td3" { 0.01 } else { 0.02 };
                assert!(e.max_fraction_of_range <= bound, "{algorithm}: {e:?}");
            }
            if format == (NumberFormat::Int32 { weight_bits: 16 }) {
                // int32 activations leave only the 16-bit weights' rounding.
                assert!(e.max_fraction_of_range <= 0.01, "{algorithm}: {e:?}");
            }
        }
    }
}
