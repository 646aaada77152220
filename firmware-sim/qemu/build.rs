//! Puts memory.x on the linker's path and, for the control, inference and period firmware,
//! embeds the policy file named by `RLFC_POLICY`: its bytes go to flash and its layer sizes become
//! the actor's const generics (`$OUT_DIR/policy.rs`, included by src/bin/control.rs,
//! src/bin/infer.rs and src/bin/period.rs).
use std::fmt::Write as _;
use std::path::PathBuf;

use rlfc_core::policy::NumberFormat;

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    std::fs::copy("memory.x", out.join("memory.x")).expect("memory.x is next to build.rs");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=RLFC_POLICY");
    std::fs::write(out.join("policy.rs"), policy_source(&out)).expect("OUT_DIR is writable");
}

/// The generated module: the policy's bytes, sizes and actor type, or a compile error that
/// says what is missing (only the binaries that run a policy include it).
fn policy_source(out: &std::path::Path) -> String {
    let Some(path) = std::env::var_os("RLFC_POLICY") else {
        return "compile_error!(\"set RLFC_POLICY to a policy file to build the control \
                firmware (scripts/build-firmware.sh control FILE)\");"
            .into();
    };
    let path = PathBuf::from(path);
    println!("cargo:rerun-if-changed={}", path.display());
    let fail = |reason: String| {
        format!(
            "compile_error!({:?});",
            format!("RLFC_POLICY={}: {reason}", path.display())
        )
    };
    let file = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) => return fail(e.to_string()),
    };
    // A format-1 file is rewritten in format 2, which the firmware reads in place; then every
    // check of the file.
    let upgraded = rlfc_core::policy::upgraded_len(&file).and_then(|len| {
        let mut out = vec![0u8; len];
        let n = rlfc_core::policy::upgrade(&file, &mut out)?;
        out.truncate(n);
        Ok(out)
    });
    let bytes = match upgraded {
        Ok(b) => b,
        Err(e) => return fail(format!("not a valid policy file: {e}")),
    };
    let mut words = vec![0u64; bytes.len().div_ceil(8)];
    let policy = match rlfc_core::policy::load(&bytes, &mut words) {
        Ok(p) => p,
        Err(e) => return fail(format!("not a valid policy file: {e}")),
    };
    let hidden: Vec<usize> = policy.layers()[..policy.layers().len() - 1]
        .iter()
        .map(|l| l.outputs as usize)
        .collect();
    let (obs, act) = (policy.observations(), policy.actions());
    let mut dims = format!("{obs}");
    for h in &hidden {
        let _ = write!(dims, ", {h}");
    }
    let buffer_dims = dims.clone();
    let _ = write!(dims, ", {act}");
    let actor = match hidden.len() {
        1 => "Actor1",
        2 => "Actor2",
        3 => "Actor3",
        n => return fail(format!("{n} hidden layers; the firmware takes 1 to 3")),
    };
    let copy = out.join("policy.rlfp");
    if let Err(e) = std::fs::write(&copy, &bytes) {
        return fail(e.to_string());
    }
    let fixed = policy.format() != NumberFormat::F32;
    let layer = policy.format().layer_type();
    format!(
        "/// The policy file's bytes at an 8-byte aligned address (its parts are read in place as\n\
         /// typed slices).\n\
         #[repr(C, align(8))]\n\
         pub struct Aligned<const N: usize>(pub [u8; N]);\n\
         /// The policy file (format {version}), in flash.\n\
         pub static POLICY_FILE: Aligned<{len}> = Aligned(*include_bytes!({copy:?}));\n\
         /// The policy file's bytes.\n\
         pub static POLICY: &[u8] = &POLICY_FILE.0;\n\
         /// Observation elements.\n\
         pub const OBS: usize = {obs};\n\
         /// Action elements.\n\
         pub const ACT: usize = {act};\n\
         /// The policy computes in fixed point ({format}).\n\
         pub const FIXED_POINT: bool = {fixed};\n\
         /// The actor of the policy's architecture and number format (only that format's kernels\n\
         /// are linked).\n\
         pub type Actor = rlfc_core::policy::{actor}<'static, {layer}<'static>, {dims}>;\n\
         /// The buffers of the actor's forward pass, kept from one step to the next.\n\
         pub type Buffers = rlfc_core::policy::Buffers<\n\
             <{layer}<'static> as rlfc_core::policy::Layer<'static>>::Code, {buffer_dims}>;\n",
        len = bytes.len(),
        version = rlfc_core::policy::VERSION,
        format = policy.format(),
    )
}
