//! The policy file rejects every damaged file: every truncation, every single-bit flip, and
//! (bounded proptest, run in CI) random and mutated bytes never panic the decoder or the
//! forward pass.

use proptest::prelude::*;
use rlfc_core::policy::{NumberFormat, Policy, PolicyError};
use rlfc_host_sim::deploy::{
    InitStyle, QuantizeOptions, encode_f32, quantize, random_actor, random_observations,
};

/// A small actor `3 -> 5 (ReLU) -> 4 (ReLU) -> 2 (tanh)` in every number format, with names.
fn files() -> Vec<(NumberFormat, Vec<u8>)> {
    let mut desc = random_actor(&[3, 5, 4, 2], InitStyle::Trained, 7);
    desc.input_offset = vec![0.5, -0.25, 0.0];
    desc.input_scale = vec![2.0, 1.0, 0.5];
    desc.action_scale = vec![3.0, 0.5];
    desc.metadata.algorithm = "td3".into();
    desc.metadata.episodes = 1200;
    desc.metadata.observation_names = vec!["x".into(), "v".into(), "theta".into()];
    desc.metadata.action_names = vec!["left".into(), "right".into()];
    let calibration = random_observations(3, 200, 8);
    let mut out = vec![(NumberFormat::F32, encode_f32(&desc).unwrap())];
    for format in [
        NumberFormat::Int8,
        NumberFormat::Int16x8,
        NumberFormat::Int16,
        NumberFormat::Int32 { weight_bits: 16 },
        NumberFormat::Int32 { weight_bits: 10 },
        NumberFormat::Int32 { weight_bits: 3 },
    ] {
        let options = QuantizeOptions {
            format,
            ..QuantizeOptions::default()
        };
        out.push((
            format,
            quantize(&desc, &calibration, &options).unwrap().bytes,
        ));
    }
    out
}

/// `bytes` at an 8-byte aligned address (the decoder needs one; a `Vec<u8>` promises 1).
fn aligned(bytes: &[u8]) -> Vec<u64> {
    let mut words = vec![0u64; bytes.len().div_ceil(8)];
    bytemuck::cast_slice_mut::<u64, u8>(&mut words)[..bytes.len()].copy_from_slice(bytes);
    words
}

/// `Policy::decode` of an aligned copy of `bytes`; `f` gets the result.
fn decode<T>(bytes: &[u8], f: impl FnOnce(Result<Policy<'_>, PolicyError>) -> T) -> T {
    let words = aligned(bytes);
    f(Policy::decode(
        &bytemuck::cast_slice::<u64, u8>(&words)[..bytes.len()],
    ))
}

/// Decodes `bytes` and, if they are accepted, runs the forward pass: must never panic.
fn decode_and_run(bytes: &[u8]) -> Result<Vec<f32>, PolicyError> {
    decode(bytes, |policy| {
        let policy = policy?;
        let mut scratch = vec![0u32; policy.scratch_words()];
        let obs = vec![0.3; policy.observations()];
        let mut action = vec![0.0; policy.actions()];
        policy.forward_dyn(&obs, &mut action, &mut scratch)?;
        Ok(action)
    })
}

#[test]
fn every_truncation_is_rejected() {
    for (format, file) in files() {
        assert!(decode_and_run(&file).is_ok(), "{format}");
        for len in 0..file.len() {
            let err = decode(&file[..len], |p| p.map(|_| ())).unwrap_err();
            assert!(
                matches!(err, PolicyError::Truncated { .. } | PolicyError::BadMagic),
                "{format}: {len} bytes gave {err:?}"
            );
        }
    }
}

#[test]
fn every_single_bit_flip_is_rejected() {
    for (format, file) in files() {
        let mut flipped = file.clone();
        let mut kinds = std::collections::BTreeSet::new();
        for bit in 0..8 * file.len() {
            flipped[bit / 8] ^= 1 << (bit % 8);
            match decode(&flipped, |p| p.map(|_| ())) {
                Ok(_) => panic!("{format}: flipping bit {bit} gave a valid file"),
                Err(e) => {
                    kinds.insert(
                        format!("{e:?}")
                            .split([' ', '{', '('])
                            .next()
                            .map(str::to_owned),
                    );
                }
            }
            flipped[bit / 8] ^= 1 << (bit % 8);
        }
        assert_eq!(flipped, file);
        // The header faults are caught before the CRC: more than one kind of error shows up.
        assert!(kinds.len() >= 4, "{format}: {kinds:?}");
    }
}

#[test]
fn crc_valid_value_faults_are_rejected_after_the_crc() {
    // Re-sealing a corrupted file with a fresh CRC must still be caught by the value checks.
    for (format, file) in files() {
        let header_len = decode(&file, |p| p.unwrap().header_len());
        let mut bad = file.clone();
        // The first input offset becomes NaN (all formats keep normalization in f32).
        bad[header_len..header_len + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        let body = bad.len() - 4;
        let crc = rlfc_core::policy::crc32(&bad[..body]);
        bad[body..].copy_from_slice(&crc.to_le_bytes());
        assert!(
            matches!(
                decode(&bad, |p| p.map(|_| ())),
                Err(PolicyError::NonFinite { index: 0, .. })
            ),
            "{format}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = decode_and_run(&bytes);
        let _ = Policy::decode_unverified(&bytes);
    }

    #[test]
    fn random_bytes_after_the_magic_never_panic(
        tail in proptest::collection::vec(any::<u8>(), 0..600)
    ) {
        let mut bytes = b"RLFP\x02".to_vec();
        bytes.extend(tail);
        let _ = decode_and_run(&bytes);
    }

    #[test]
    fn random_format_1_bytes_never_panic_the_upgrade(
        tail in proptest::collection::vec(any::<u8>(), 0..600)
    ) {
        let mut bytes = b"RLFP\x01".to_vec();
        bytes.extend(tail);
        let mut out = vec![0u8; 2048];
        if let Ok(n) = rlfc_core::policy::upgrade(&bytes, &mut out) {
            let _ = decode_and_run(&out[..n]);
        }
        let _ = rlfc_core::policy::upgraded_len(&bytes);
    }

    #[test]
    fn mutated_files_never_panic_and_resealed_ones_still_run(
        which in 0usize..4,
        edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
        cut in any::<usize>(),
        reseal in any::<bool>(),
    ) {
        let (_, file) = files().swap_remove(which);
        let mut bytes = file.clone();
        for (at, value) in edits {
            let at = at % bytes.len();
            bytes[at] = value;
        }
        if cut % 4 == 0 {
            bytes.truncate(cut % (bytes.len() + 1));
        }
        if reseal && bytes.len() >= 4 {
            // A fresh CRC gets past the checksum: the structural and value checks must hold.
            let body = bytes.len() - 4;
            let crc = rlfc_core::policy::crc32(&bytes[..body]);
            bytes[body..].copy_from_slice(&crc.to_le_bytes());
        }
        if let Ok(action) = decode_and_run(&bytes) {
            // Accepted files compute finite or NaN-free actions only if their values are sane;
            // what is required is that no panic happened and the action has the right length.
            prop_assert_eq!(action.len(), decode(&bytes, |p| p.unwrap().actions()));
        }
    }
}
