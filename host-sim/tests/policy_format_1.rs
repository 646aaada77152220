//! Format-1 policy files still load, through the upgrade to format 2, and compute the very
//! actions the format-1 reader computed: every number format, widths that fill no panel or
//! group, and the four committed Task 13 policies (fixtures and their origin:
//! tests/fixtures/policy-format-1/README.md).

use std::path::{Path, PathBuf};

use rlfc_core::policy::upgrade::version;
use rlfc_host_sim::deploy::LoadedPolicy;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/policy-format-1")
}

/// Observations of a fixture CSV, row-major.
fn observations(name: &str) -> Vec<f32> {
    std::fs::read_to_string(fixtures().join(name))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .flat_map(|l| l.split(',').map(|v| v.parse::<f32>().unwrap()))
        .collect()
}

/// The f32 bit patterns of an `.actions` file (`value (bits),value (bits),...` per line).
fn actions(path: &Path) -> Vec<u32> {
    std::fs::read_to_string(path)
        .unwrap()
        .split('(')
        .skip(1)
        .map(|part| u32::from_str_radix(&part[..8], 16).unwrap())
        .collect()
}

fn check(file: &Path, golden: &Path, obs: &[f32]) {
    let bytes = std::fs::read(file).unwrap();
    assert_eq!(version(&bytes), Ok(1), "{}", file.display());
    let policy = LoadedPolicy::from_bytes(bytes).unwrap();
    let got: Vec<u32> = policy
        .forward_batch(obs)
        .unwrap()
        .iter()
        .map(|a| a.to_bits())
        .collect();
    let want = actions(golden);
    assert_eq!(got.len(), want.len(), "{}", file.display());
    assert_eq!(got, want, "{}", file.display());
}

#[test]
fn format_1_files_of_every_format_compute_the_actions_they_did() {
    let mut checked = 0;
    for entry in std::fs::read_dir(fixtures()).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let Some(base) = name.strip_suffix(".rlfp") else {
            continue;
        };
        let obs = if base.starts_with("odd") {
            "obs7.csv"
        } else {
            "obs29.csv"
        };
        check(&path, &path.with_extension("actions"), &observations(obs));
        checked += 1;
    }
    // f32, int8, int16x8, int16 and int32 at 16, 10 and 7 bits, two shapes.
    assert_eq!(checked, 14);
}

#[test]
fn the_committed_task13_policies_compute_the_actions_they_did() {
    let policies = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results/task13/policies");
    let obs = observations("obs25.csv");
    for name in [
        "ddpg-best-f32",
        "ddpg-best-fixed",
        "td3-best-f32",
        "td3-best-fixed",
    ] {
        let file = policies.join(format!("biped-{name}.rlfp"));
        let golden = fixtures().join(format!("task13-biped-{name}.actions"));
        check(&file, &golden, &obs);
    }
}
