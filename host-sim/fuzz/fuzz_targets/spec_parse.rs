//! Fuzz target: the MDP spec parser (`rlfc_host_sim::tabular::spec::parse_spec`) on arbitrary text
//! must return (never panic, abort on an allocation or hang), and a spec it accepts must go
//! through value and policy iteration (a few sweeps) without panicking.
#![no_main]

use libfuzzer_sys::fuzz_target;
use rlfc_core::tabular::DpOptions;
use rlfc_host_sim::tabular::spec::{SpecFormat, parse_spec};
use rlfc_host_sim::tabular::{DpMethod, solve};

fuzz_target!(|input: &[u8]| {
    // First byte: the format (even: TOML, odd: JSON); the rest is the file.
    let Some((&mode, data)) = input.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let format = if mode % 2 == 0 {
        SpecFormat::Toml
    } else {
        SpecFormat::Json
    };
    let Ok(loaded) = parse_spec(text, format, "fuzz") else {
        return;
    };
    for method in [DpMethod::Value, DpMethod::Policy] {
        let options = DpOptions {
            max_iterations: 20,
            ..DpOptions::new(0.9)
        };
        let _ = solve(&loaded.mdp, method, &options);
    }
});
