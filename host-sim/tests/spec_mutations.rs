//! The MDP spec parser on mutated examples (the bounded, stable-toolchain companion of the
//! `spec_parse` fuzz target in host-sim/fuzz): every mutation of a docs/examples spec loads or
//! is refused with an error, never a panic, and a spec that loads solves or fails cleanly.
//! `PROPTEST_CASES=200000 cargo test -p rlfc-host-sim --test spec_mutations` runs it longer.

use proptest::prelude::*;
use rlfc_core::tabular::DpOptions;
use rlfc_host_sim::tabular::spec::{SpecFormat, parse_spec};
use rlfc_host_sim::tabular::{DpMethod, solve};

fn example(name: &str) -> String {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../docs/examples")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Replaces bytes, inserts fragments that spell the spec's own syntax, and cuts the text.
fn mutate(text: &str, edits: &[(usize, u8, u8)]) -> String {
    const FRAGMENTS: [&str; 12] = [
        "[",
        "]",
        "{",
        "}",
        ",",
        "=",
        "\"",
        "1e39",
        "-1",
        "1000000000000000000",
        "[1, 2, 3]",
        "\n",
    ];
    let mut bytes = text.as_bytes().to_vec();
    for &(at, kind, value) in edits {
        if bytes.is_empty() {
            break;
        }
        let at = at % bytes.len();
        match kind % 3 {
            0 => bytes[at] = value,
            1 => {
                let fragment = FRAGMENTS[usize::from(value) % FRAGMENTS.len()];
                bytes.splice(at..at, fragment.bytes());
            }
            _ => bytes.truncate(at.max(1)),
        }
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

proptest! {
    // 256 cases by default; PROPTEST_CASES=N for a longer run.
    #[test]
    fn mutated_specs_load_or_fail_cleanly(
        which in 0usize..3,
        edits in proptest::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..6),
    ) {
        let (name, format) = [
            ("homework.toml", SpecFormat::Toml),
            ("gridworld.toml", SpecFormat::Toml),
            ("slippery.json", SpecFormat::Json),
        ][which];
        let text = mutate(&example(name), &edits);
        if let Ok(loaded) = parse_spec(&text, format, name) {
            for method in [DpMethod::Value, DpMethod::Policy] {
                let options = DpOptions { max_iterations: 20, ..DpOptions::new(0.9) };
                let _ = solve(&loaded.mdp, method, &options);
            }
        }
    }
}
