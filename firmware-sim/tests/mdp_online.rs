//! Online Q-learning on the host-native board: the homework MDP on the host side of the link,
//! the learner in the firmware (issue #7, "Done when": it reaches the optimal policy).

use rlfc_core::firmware::{MdpFirmware, online_options};
use rlfc_core::tabular::{HOMEWORK_ACTIONS, HOMEWORK_STATES};
use rlfc_firmware_sim::{MdpHilOptions, MdpHilReport, SimDevice, run_mdp};

type Learner = MdpFirmware<HOMEWORK_STATES, HOMEWORK_ACTIONS>;

fn learn(options: &MdpHilOptions) -> MdpHilReport {
    let firmware = Learner::new(HOMEWORK_STATES, HOMEWORK_ACTIONS, online_options()).unwrap();
    run_mdp(&mut SimDevice::new(firmware), options).unwrap()
}

#[test]
fn the_device_learns_the_optimal_policy_online() {
    for seed in 0..3 {
        let r = learn(&MdpHilOptions {
            seed,
            ..MdpHilOptions::default()
        });
        assert!(
            r.learned_optimal,
            "seed {seed}: greedy {:?}, optimal {:?}",
            r.policy.greedy, r.optimal
        );
        assert!(
            r.worst_value_error < 0.1,
            "seed {seed}: {}",
            r.worst_value_error
        );
        // Left from s2..s4, right from s5..s7 (terminal s1 and s8 report action 0).
        assert_eq!(&r.policy.greedy[1..7], &[0, 0, 0, 1, 1, 1]);
        let m = r.device_stats.mdp;
        assert_eq!(m.episodes, 400);
        assert_eq!(u64::from(m.updates) + 400, r.transitions);
        assert_eq!((m.repeats, m.missing, m.broken_transitions), (0, 0, 0));
        assert_eq!(r.periods, r.transitions);
    }
}

#[test]
fn link_faults_cost_retransmissions_not_wrong_updates() {
    let options = MdpHilOptions {
        seed: 5,
        faults: "drop=0.01,corrupt=0.01,delay=0.01".parse().unwrap(),
        ..MdpHilOptions::default()
    };
    let faulty = learn(&options);
    let clean = learn(&MdpHilOptions {
        faults: Default::default(),
        ..options
    });
    let f = faulty.faults;
    assert!(
        f.obs_dropped > 0 && f.obs_corrupted > 0 && f.obs_delayed > 0,
        "{f:?}"
    );
    assert!(f.action_dropped > 0 && f.action_corrupted > 0, "{f:?}");
    let m = faulty.device_stats.mdp;
    // A lost state or a late one leaves the device without a fresh state at its tick; a lost
    // answer makes the host repeat a state the device already learned from (unless the lost
    // answer was itself one without a transition, to a missing state).
    assert_eq!(m.missing, f.obs_dropped + f.obs_corrupted + f.obs_delayed);
    let lost_answers = f.action_dropped + f.action_corrupted;
    assert!(m.repeats > 0 && m.repeats <= lost_answers && m.repeats + m.missing >= lost_answers);
    assert_eq!(
        faulty.periods,
        faulty.transitions + u64::from(m.missing + m.repeats)
    );
    assert_eq!(faulty.device_stats.link.late, f.obs_delayed);
    assert_eq!(m.broken_transitions, 0);
    // Every transition was learned exactly once, in the same order as without faults: the
    // learned table is bit for bit the clean one.
    assert_eq!(m.updates, clean.device_stats.mdp.updates);
    let bits = |r: &MdpHilReport| {
        r.policy
            .values
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&faulty), bits(&clean));
    assert!(faulty.learned_optimal);
}

#[test]
fn bad_options_are_errors() {
    let firmware = Learner::new(HOMEWORK_STATES, HOMEWORK_ACTIONS, online_options()).unwrap();
    let mut device = SimDevice::new(firmware);
    let zero = MdpHilOptions {
        episodes: 0,
        ..MdpHilOptions::default()
    };
    assert!(run_mdp(&mut device, &zero).is_err());
    let bad = MdpHilOptions {
        faults: rlfc_firmware_sim::FaultConfig {
            drop: 2.0,
            ..Default::default()
        },
        ..MdpHilOptions::default()
    };
    assert!(run_mdp(&mut device, &bad).is_err());
}
