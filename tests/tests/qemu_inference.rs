//! The actor alone on the Cortex-M4F (issue #3, "Done when": flash and RAM of an inference
//! build for thumbv7em-none-eabihf): the inference firmware (firmware-sim/qemu/src/bin/infer.rs)
//! with MATLAB's 29-400-300-6 actor in the int32 format with 10-bit weights fits 200 KB of
//! flash and 16 KB of RAM, and under QEMU computes the host's actions bit for bit; the DSP
//! kernels' Cortex-M4F asm gives the bits of their portable code (rlfc_dsp).

use rlfc_core::policy::NumberFormat;
use rlfc_e2e::qemu_or_skip;
use rlfc_firmware_sim::{
    FirmwareKind, INFERENCE_SAMPLES, QemuOptions, build_firmware, inference_observations,
    run_dsp_check, run_inference,
};
use rlfc_host_sim::deploy::{
    InitStyle, LoadedPolicy, QuantizeOptions, quantize, random_actor, random_observations,
};

#[test]
fn the_inference_firmware_fits_and_computes_the_host_actions_bit_for_bit() {
    if !qemu_or_skip("the_inference_firmware_fits_and_computes_the_host_actions_bit_for_bit") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ([29, 400, 300, 6], NumberFormat::Int32 { weight_bits: 10 }),
        ([29, 64, 64, 6], NumberFormat::Int32 { weight_bits: 16 }),
        ([29, 64, 64, 6], NumberFormat::Int16),
        ([29, 64, 64, 6], NumberFormat::Int8),
    ];
    for (sizes, format) in cases {
        let desc = random_actor(&sizes, InitStyle::Trained, 11);
        let calibration = random_observations(29, 300, 21);
        let options = QuantizeOptions {
            format,
            ..QuantizeOptions::default()
        };
        let bytes = quantize(&desc, &calibration, &options).unwrap().bytes;
        let path = dir.path().join(format!("actor-{}-{format}.rlfp", sizes[1]));
        std::fs::write(&path, &bytes).unwrap();
        let elf = build_firmware(&FirmwareKind::Inference(path)).unwrap();
        let run = run_inference(&elf, &QemuOptions::default()).unwrap();
        let host = LoadedPolicy::from_bytes(bytes.clone())
            .unwrap()
            .forward_batch(&inference_observations(29))
            .unwrap();
        println!(
            "{sizes:?} {format}: file {} B, flash {} B, RAM static {} B, stack peak {} B, \
             {:.0} instructions per forward pass",
            bytes.len(),
            run.memory.flash,
            run.memory.ram_static,
            run.stack_peak,
            run.instructions
        );
        assert_eq!(run.actions.len(), 6 * INFERENCE_SAMPLES);
        let bits = |v: &[f32]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&run.actions), bits(&host), "{sizes:?} {format}");
        assert!(
            run.actions.iter().any(|&a| a != run.actions[0]),
            "the actions do not depend on the observations"
        );
        assert!(
            u64::from(run.stack_peak) + run.memory.ram_static < 16 * 1024,
            "{run:?}"
        );
        if sizes[1] == 400 {
            assert!(run.memory.flash < 200_000, "{run:?}");
        }
    }
}

#[test]
fn the_dsp_kernels_asm_gives_the_portable_bits_on_the_emulated_cortex_m4f() {
    if !qemu_or_skip("the_dsp_kernels_asm_gives_the_portable_bits_on_the_emulated_cortex_m4f") {
        return;
    }
    let elf = build_firmware(&FirmwareKind::DspCheck).unwrap();
    // The image exits with a failure, which `run_dsp_check` reports as an error, when any case
    // of any kernel differs.
    let cases = run_dsp_check(&elf, &QemuOptions::default()).unwrap();
    assert_eq!(cases, 400);
}
