//! `rlMDPEnv.step` samples s' with the probabilities of `T(s,:,a)` (a chi-square test).

use rand_core::SeedableRng;
use rand_pcg::Pcg32;
use rlfc_core::tabular::{ArrayMdp, FiniteEnv, MdpEnv, MdpError, ResetMode, model_len};

#[test]
fn stochastic_transitions_follow_t() -> Result<(), MdpError> {
    // From s1: s2..s5 with 0.1, 0.2, 0.3, 0.4 (s6 has probability 0 and must never appear).
    let probabilities = [0.0f32, 0.1, 0.2, 0.3, 0.4, 0.0];
    let mut mdp = ArrayMdp::<6, 1, { model_len(6, 1) }>::new(6, 1, [0.0; 36], [0.0; 36])?;
    for (next, &p) in probabilities.iter().enumerate() {
        mdp.set_t(0, next, 0, p)?;
        if next > 0 {
            mdp.set_terminal(next, true)?;
        }
    }
    let mut env = MdpEnv::new(&mdp)?.with_reset(ResetMode::Fixed(0))?;
    let mut rng = Pcg32::seed_from_u64(2024);
    let n = 100_000;
    let mut counts = [0u32; 6];
    for _ in 0..n {
        env.reset(&mut rng)?;
        let t = env.step(0, &mut rng)?;
        assert!(t.done);
        counts[t.next] += 1;
    }
    assert_eq!(counts[0], 0);
    assert_eq!(counts[5], 0);
    let chi2: f64 = probabilities
        .iter()
        .zip(&counts)
        .filter(|&(&p, _)| p > 0.0)
        .map(|(&p, &c)| {
            let expected = f64::from(p) * f64::from(n);
            (f64::from(c) - expected).powi(2) / expected
        })
        .sum();
    // 3 degrees of freedom: P(chi2 > 16.27) = 0.001 for a correct sampler.
    assert!(chi2 < 16.27, "chi2 = {chi2}, counts {counts:?}");
    Ok(())
}

#[test]
fn uniform_reset_covers_the_non_terminal_states_evenly() -> Result<(), MdpError> {
    let mdp = rlfc_core::tabular::homework_mdp()?;
    let mut env = MdpEnv::new(&mdp)?;
    let mut rng = Pcg32::seed_from_u64(7);
    let n = 60_000;
    let mut counts = [0u32; 8];
    for _ in 0..n {
        counts[env.reset(&mut rng)?] += 1;
    }
    assert_eq!(counts[0] + counts[7], 0, "never a terminal start");
    let expected = f64::from(n) / 6.0;
    let chi2: f64 = counts[1..7]
        .iter()
        .map(|&c| (f64::from(c) - expected).powi(2) / expected)
        .sum();
    // 5 degrees of freedom: P(chi2 > 20.52) = 0.001.
    assert!(chi2 < 20.52, "chi2 = {chi2}, counts {counts:?}");
    Ok(())
}
