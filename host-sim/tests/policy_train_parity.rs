//! The device kernels (rlfc-core f32) against the host training network's own forward passes
//! on the actor a training run exports: the one-sample pass the agent acts with must give the
//! device's bits exactly; the batched GEMM pass of training is measured (ulps, absolute).

use rand_core::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rlfc_host_sim::deploy::{
    ActorMetadata, LoadedPolicy, compare_forward, encode_f32, random_observations,
};
use rlfc_host_sim::nn::{Activation, Init, Mlp, MlpSpec};
use rlfc_host_sim::train::ActorFile;

fn actor(hidden: &[usize], init: Init, seed: u64) -> Mlp {
    let spec = MlpSpec {
        inputs: 29,
        hidden: hidden.to_vec(),
        outputs: 6,
        hidden_activation: Activation::Relu,
        output_activation: Activation::Tanh,
        side: None,
    };
    Mlp::new(&spec, init, &mut Pcg64Mcg::seed_from_u64(seed))
}

#[test]
fn the_agent_acts_with_the_device_bits_and_batches_stay_within_1e_6() {
    for (hidden, init) in [
        (&[400, 300][..], Init::Torch),
        (&[400, 300][..], Init::Matlab),
        (&[64, 64][..], Init::Torch),
        (&[128, 128][..], Init::Matlab),
    ] {
        let mlp = actor(hidden, init, 3);
        let desc = ActorFile::from_actor(&mlp).to_policy_desc(ActorMetadata::default());
        let policy = LoadedPolicy::from_bytes(encode_f32(&desc).unwrap()).unwrap();
        let obs = random_observations(29, 2000, 4);
        let mut tape = mlp.tape(1);

        // The pass the agent acts with (`Td3::act`): the device's kernel, bit for bit.
        let sample = compare_forward(&policy, &obs, |o, a| {
            a.copy_from_slice(mlp.forward_sample(o, &mut tape));
        })
        .unwrap();
        println!(
            "29-{hidden:?}-6 {init:?} forward_sample: {} of {} outputs bit-identical",
            sample.identical, sample.outputs
        );
        assert_eq!(sample.samples, 2000);
        assert_eq!(sample.identical, sample.outputs, "{sample:?}");
        assert_eq!(sample.max_ulp, 0, "{sample:?}");

        // The batched training pass: the blocked GEMM sums in another order and std's tanh is
        // not libm's tanhf, so it is only close. Measured: at most about 2.6e-7 (2 ulp of 1.0)
        // on these actors; outputs near 0 differ by many ulps of their own small magnitude.
        let batched = compare_forward(&policy, &obs, |o, a| {
            a.copy_from_slice(mlp.forward(o, &[], 1, &mut tape));
        })
        .unwrap();
        println!(
            "29-{hidden:?}-6 {init:?} batched forward: {} of {} bit-identical, max {} ulp, max abs {:.3e}",
            batched.identical, batched.outputs, batched.max_ulp, batched.max_abs
        );
        assert!(batched.max_abs <= 1e-6, "{batched:?}");
    }
}
