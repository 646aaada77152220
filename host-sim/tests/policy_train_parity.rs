//! The device kernels (rlfc-core f32) against the host training network's own forward pass
//! (`nn::Mlp`, batched gemm), on the actor a training run exports: how many outputs are
//! bit-identical, how many ulps and how much the others differ by.

use rand_core::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rlfc_host_sim::nn::{Activation, Init, Mlp, MlpSpec};
use rlfc_host_sim::policy::{
    ActorMetadata, LoadedPolicy, compare_forward, encode_f32, random_observations,
};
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
fn core_f32_matches_the_training_network_to_1e_6_absolute() {
    for (hidden, init) in [
        (&[400, 300][..], Init::Torch),
        (&[400, 300][..], Init::Matlab),
        (&[64, 64][..], Init::Torch),
    ] {
        let mlp = actor(hidden, init, 3);
        let desc = ActorFile::from_actor(&mlp).to_policy_desc(ActorMetadata::default());
        let policy = LoadedPolicy::from_bytes(encode_f32(&desc).unwrap()).unwrap();
        let obs = random_observations(29, 2000, 4);
        let mut tape = mlp.tape(1);
        let parity = compare_forward(&policy, &obs, |o, a| {
            a.copy_from_slice(mlp.forward(o, &[], 1, &mut tape));
        })
        .unwrap();
        println!(
            "29-{hidden:?}-6 {init:?}: {} of {} outputs bit-identical, max {} ulp, max abs {:.3e}",
            parity.identical, parity.outputs, parity.max_ulp, parity.max_abs
        );
        assert_eq!(parity.samples, 2000);
        // Not bit for bit, nor within 1 ulp: the trainer sums with a blocked gemm and uses
        // std's tanh, the device sums sequentially and uses libm's tanhf. Measured: at most
        // 2.6e-7 (about 2 ulp of 1.0) on these actors; outputs near 0 differ by many ulps of
        // their own small magnitude.
        assert!(parity.max_abs <= 1e-6, "{parity:?}");
        assert!(parity.identical > 0, "{parity:?}");
    }
}
