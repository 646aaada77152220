//! Inference time of the device actor on the host: 29-400-300-6 (MATLAB's actor) and
//! 29-64-64-6, f32 and each fixed-point format, through the typed `Actor2` (the firmware's
//! path: weights read in place from the file bytes).

use std::hint::black_box;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, criterion_group, criterion_main};
use rlfc_core::policy::{
    Actor2, DenseF32, DenseInt8, DenseInt16, DenseInt32, Layer, NumberFormat, Policy,
};
use rlfc_firmware_sim::PolicyBytes;
use rlfc_host_sim::deploy::{
    InitStyle, QuantizeOptions, encode_f32, quantize, random_actor, random_observations,
};

const OBS: usize = 29;
const ACT: usize = 6;

/// The f32 file and its quantized versions for hidden widths `H1`, `H2`.
fn files(h1: usize, h2: usize) -> Vec<(NumberFormat, Vec<u8>)> {
    let desc = random_actor(&[OBS, h1, h2, ACT], InitStyle::Trained, 1);
    let calibration = random_observations(OBS, 500, 2);
    let mut out = vec![(NumberFormat::F32, encode_f32(&desc).expect("f32 file"))];
    for format in [
        NumberFormat::Int16x8,
        NumberFormat::Int16,
        NumberFormat::Int8,
        NumberFormat::Int32 { weight_bits: 16 },
        NumberFormat::Int32 { weight_bits: 10 },
    ] {
        let options = QuantizeOptions {
            format,
            ..QuantizeOptions::default()
        };
        let q = quantize(&desc, &calibration, &options).expect("quantize");
        out.push((format, q.bytes));
    }
    out
}

fn bench_actor<const H1: usize, const H2: usize>(c: &mut Criterion) {
    let mut group = c.benchmark_group(format!("actor_{OBS}-{H1}-{H2}-{ACT}"));
    let obs_rows = random_observations(OBS, 64, 3);
    let obs: Vec<[f32; OBS]> = obs_rows
        .chunks_exact(OBS)
        .map(|r| r.try_into().expect("row"))
        .collect();
    for (format, bytes) in files(H1, H2) {
        let file = PolicyBytes::new(&bytes).expect("valid file");
        let policy = file.policy().expect("valid file");
        match format {
            NumberFormat::F32 => bench_one::<DenseF32<'_>, H1, H2>(&mut group, &policy, &obs),
            NumberFormat::Int8 => bench_one::<DenseInt8<'_>, H1, H2>(&mut group, &policy, &obs),
            NumberFormat::Int16x8 | NumberFormat::Int16 => {
                bench_one::<DenseInt16<'_>, H1, H2>(&mut group, &policy, &obs)
            }
            NumberFormat::Int32 { .. } => {
                bench_one::<DenseInt32<'_>, H1, H2>(&mut group, &policy, &obs)
            }
        }
    }
    group.finish();
}

/// The typed actor of layer type `L` (the firmware's: one format's kernels) on `obs`.
fn bench_one<'a, L: Layer<'a>, const H1: usize, const H2: usize>(
    group: &mut BenchmarkGroup<'_, WallTime>,
    policy: &Policy<'a>,
    obs: &[[f32; OBS]],
) {
    let actor = Actor2::<L, OBS, H1, H2, ACT>::new(policy).expect("sizes");
    let mut k = 0;
    group.bench_function(policy.format().to_string(), |b| {
        b.iter(|| {
            let mut action = [0.0f32; ACT];
            actor.forward(black_box(&obs[k % obs.len()]), &mut action);
            k += 1;
            black_box(action)
        })
    });
}

fn bench_decode(c: &mut Criterion) {
    let (_, bytes) = files(400, 300).swap_remove(1);
    let file = PolicyBytes::new(&bytes).expect("valid file");
    c.bench_function("decode_29-400-300-6_int16x8 (CRC and checks)", |b| {
        b.iter(|| Policy::decode(black_box(file.bytes())).map(|p| p.params().len()))
    });
}

criterion_group!(
    benches,
    bench_actor::<400, 300>,
    bench_actor::<64, 64>,
    bench_decode
);
criterion_main!(benches);
