//! `rlfc policy`: inspect, quantize, evaluate, compare and generate policy files.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use rlfc_core::policy::{NumberFormat, Policy, crc32};
use rlfc_firmware_sim::PolicyBytes;

use crate::deploy::{
    ActorDesc, InitStyle, LoadedPolicy, QuantizeOptions, encode_f32, load, measure_error,
    quantize_and_measure, random_actor, random_observations,
};
use crate::io::{write_atomic, write_json_atomic};

/// Arguments of `rlfc policy`.
#[derive(Debug, Args)]
pub struct PolicyArgs {
    /// What to do with policy files.
    #[command(subcommand)]
    pub command: PolicyCommand,
}

/// The `rlfc policy` subcommands.
#[derive(Debug, Subcommand)]
pub enum PolicyCommand {
    /// Print a file's header, layer sizes, parameter bytes and checksum status.
    Inspect(InspectArgs),
    /// Quantize an f32 policy file to fixed point (int16 by default), calibrated on
    /// observations; report per-layer scales and the action error.
    Quantize(QuantizeArgs),
    /// Print the actions a policy computes for observations.
    Eval(EvalArgs),
    /// Action error of one policy against another (e.g. int16x8 against its f32 original).
    Compare(CompareArgs),
    /// Write a seeded random actor (fixtures, benchmarks, trying the pipeline untrained).
    Random(RandomArgs),
    /// Rewrite a format-1 file in format 2 (every command reads format 1 as well; this writes
    /// the file a device reads in place).
    Upgrade(UpgradeArgs),
}

/// Arguments of `rlfc policy upgrade`.
#[derive(Debug, Args)]
pub struct UpgradeArgs {
    /// The policy file (format 1 or 2).
    pub file: PathBuf,
    /// Where to write the format-2 file.
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `rlfc policy inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The policy file.
    pub file: PathBuf,
}

/// Where observations come from.
#[derive(Debug, Args)]
pub struct ObsSource {
    /// Observations as CSV: one row per observation, one column per observation value; an
    /// optional first line of names and lines starting with '#' are skipped.
    #[arg(long, value_name = "OBS.csv", conflicts_with = "random")]
    pub obs: Option<PathBuf>,
    /// Instead of a CSV, N standard-normal observations (in the policy's raw input units).
    #[arg(long, value_name = "N")]
    pub random: Option<usize>,
    /// Seed for --random.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Arguments of `rlfc policy quantize`.
#[derive(Debug, Args)]
pub struct QuantizeArgs {
    /// The f32 policy file to quantize.
    pub input: PathBuf,
    /// Calibration observations as CSV (recorded from rollouts: the best choice).
    #[arg(long, value_name = "OBS.csv", conflicts_with_all = ["random", "calib_env"])]
    pub calib: Option<PathBuf>,
    /// Instead of --calib, record the observations of the f32 policy's own episodes on this
    /// plant: --calib-rows of them from episode seeds 1000 on for calibration, and 10,000
    /// held-out ones from seeds 2000 on for validation (unless --validate is given).
    #[arg(long, value_name = "PLANT", conflicts_with = "random")]
    pub calib_env: Option<crate::plant::PlantKind>,
    /// With --calib-env: calibration observations to record.
    #[arg(long, default_value_t = 4000, value_name = "N")]
    pub calib_rows: usize,
    /// Instead of --calib, N standard-normal observations.
    #[arg(long, value_name = "N")]
    pub random: Option<usize>,
    /// Seed for --random (validation uses seed + 1).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Held-out validation observations as CSV (with --random: 10,000 fresh random ones
    /// unless given).
    #[arg(long, value_name = "OBS.csv")]
    pub validate: Option<PathBuf>,
    /// Fixed-point format: int16 (int16 weights and activations), int32 (int32 activations,
    /// --weight-bits packed weights: for steep trained actors, or with fewer weight bits for
    /// small flash), int16x8 (int8 weights, int16 activations: half the flash, about twice
    /// the 1 % error bound), or int8.
    #[arg(long, value_enum, default_value_t = FixedFormat::Int16)]
    pub format: FixedFormat,
    /// int32 only: bits per weight code, 2 to 16 (default 16; MATLAB's 29-400-300-6 actor fits
    /// 200 KB of flash with 10).
    #[arg(long, value_parser = clap::value_parser!(u8).range(2..=16))]
    pub weight_bits: Option<u8>,
    /// int16x8 / int16 / int32: activation ranges are this times the calibration maximum.
    #[arg(long, default_value_t = 2.0)]
    pub headroom: f32,
    /// Round weights with error feedback (GPTQ) on the calibration set instead of to nearest.
    #[arg(long)]
    pub error_feedback: bool,
    /// Quantize the network as trained, without first equalizing the ranges of the input
    /// features (the f32 function is the same either way).
    #[arg(long)]
    pub no_equalize: bool,
    /// Where to write the fixed-point policy file.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the report (per-layer scales, errors) as JSON here.
    #[arg(long, value_name = "REPORT.json")]
    pub report: Option<PathBuf>,
}

/// The fixed-point formats `rlfc policy quantize` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FixedFormat {
    /// int8 weights, int16 activations (CMSIS-NN s16).
    Int16x8,
    /// int16 weights and activations (twice the weight flash of int16x8): the default.
    Int16,
    /// int8 weights and activations (CMSIS-NN s8): smallest, least accurate.
    Int8,
    /// int32 activations, packed weights of --weight-bits bits.
    Int32,
}

impl FixedFormat {
    /// The file's number format; `--weight-bits` is for int32 only.
    fn number_format(self, weight_bits: Option<u8>) -> anyhow::Result<NumberFormat> {
        Ok(match (self, weight_bits) {
            (Self::Int32, bits) => NumberFormat::Int32 {
                weight_bits: bits.unwrap_or(16),
            },
            (_, Some(_)) => bail!("--weight-bits is for --format int32 only"),
            (Self::Int16x8, None) => NumberFormat::Int16x8,
            (Self::Int16, None) => NumberFormat::Int16,
            (Self::Int8, None) => NumberFormat::Int8,
        })
    }
}

/// Arguments of `rlfc policy eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The policy file.
    pub file: PathBuf,
    /// Observations.
    #[command(flatten)]
    pub source: ObsSource,
    /// Write the actions as CSV here instead of printing them.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print each action as its f32 bit pattern (hex) too.
    #[arg(long)]
    pub bits: bool,
}

/// Arguments of `rlfc policy compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The reference policy (e.g. the f32 file).
    pub reference: PathBuf,
    /// The candidate (e.g. the int8 file).
    pub candidate: PathBuf,
    /// Observations.
    #[command(flatten)]
    pub source: ObsSource,
}

/// Arguments of `rlfc policy random`.
#[derive(Debug, Args)]
pub struct RandomArgs {
    /// Layer widths, observations first, actions last (ReLU hidden layers, tanh output).
    #[arg(long, value_delimiter = ',', default_value = "29,400,300,6")]
    pub sizes: Vec<usize>,
    /// How the weights are drawn.
    #[arg(long, value_enum, default_value_t = InitStyle::Trained)]
    pub init: InitStyle,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Where to write the f32 policy file.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `rlfc policy`.
pub fn run(args: PolicyArgs) -> anyhow::Result<()> {
    match args.command {
        PolicyCommand::Inspect(a) => inspect(&a),
        PolicyCommand::Quantize(a) => run_quantize(&a),
        PolicyCommand::Eval(a) => eval(&a),
        PolicyCommand::Compare(a) => compare(&a),
        PolicyCommand::Random(a) => random(&a),
        PolicyCommand::Upgrade(a) => upgrade(&a),
    }
}

fn upgrade(args: &UpgradeArgs) -> anyhow::Result<()> {
    let bytes =
        std::fs::read(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let from = rlfc_core::policy::upgrade::version(&bytes)
        .with_context(|| format!("{} is not a valid policy", args.file.display()))?;
    let file = PolicyBytes::new(&bytes)
        .with_context(|| format!("{} is not a valid policy", args.file.display()))?;
    write_atomic(&args.out, file.bytes())?;
    out!(
        "wrote {} (format {}, {} bytes; {} was format {from}, {} bytes)",
        args.out.display(),
        rlfc_core::policy::VERSION,
        file.bytes().len(),
        args.file.display(),
        bytes.len()
    );
    Ok(())
}

fn inspect(args: &InspectArgs) -> anyhow::Result<()> {
    let bytes =
        std::fs::read(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    out!("{}", describe(&args.file, &bytes));
    PolicyBytes::new(&bytes)
        .with_context(|| format!("{} is not a valid policy", args.file.display()))?;
    Ok(())
}

/// The file as the reader takes it: format 2 (a format-1 file rewritten) at an 8-byte aligned
/// address, with its version; a format-2 file is copied as it is, damage included.
fn as_read(bytes: &[u8]) -> Result<(u16, Vec<u64>, usize), rlfc_core::policy::PolicyError> {
    let version = rlfc_core::policy::upgrade::version(bytes)?;
    let room = rlfc_core::policy::upgraded_len(bytes)?.max(bytes.len());
    let mut words = vec![0u64; room.div_ceil(8)];
    let len = rlfc_core::policy::upgrade(bytes, bytemuck::cast_slice_mut(&mut words))?;
    Ok((version, words, len))
}

/// The text `rlfc policy inspect` prints: everything decodable, then the check results.
pub fn describe(path: &Path, file: &[u8]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "file:        {} ({} bytes)", path.display(), file.len());
    let (version, words, len) = match as_read(file) {
        Ok(read) => read,
        Err(e) => {
            let _ = writeln!(s, "status:      INVALID: {e}");
            return s;
        }
    };
    let bytes: &[u8] = &bytemuck::cast_slice(&words)[..len];
    let policy = match Policy::decode_unverified(bytes) {
        Ok(p) => p,
        Err(e) => {
            let _ = writeln!(s, "status:      INVALID: {e}");
            return s;
        }
    };
    let h = policy.header();
    let m = &h.metadata;
    let read_as = if version == rlfc_core::policy::VERSION {
        String::new()
    } else {
        format!(" (read as version {}, below)", rlfc_core::policy::VERSION)
    };
    let _ = writeln!(s, "format:      version {version}{read_as}, {}", h.format);
    let _ = writeln!(s, "name:        {:?}", m.name);
    let _ = writeln!(
        s,
        "algorithm:   {:?}, episodes {}, seed {}",
        m.algorithm, m.episodes, m.seed
    );
    let sizes: Vec<String> = std::iter::once(policy.observations())
        .chain(policy.layers().iter().map(|l| l.outputs as usize))
        .map(|n| n.to_string())
        .collect();
    let _ = writeln!(s, "architecture: {}", sizes.join(" -> "));
    for (i, l) in policy.layers().iter().enumerate() {
        let _ = writeln!(
            s,
            "  layer {i}: {} -> {} {}, {} parameter bytes",
            l.inputs,
            l.outputs,
            l.activation,
            l.param_bytes(h.format)
        );
        if let Some(qp) = policy.layer_quant(i) {
            let _ = writeln!(
                s,
                "    {}: input scale {:e} zero {}, output scale {:e} zero {}",
                h.format,
                qp.input_scale,
                qp.input_zero_point,
                qp.output_scale,
                qp.output_zero_point
            );
        }
    }
    let names = |it: &mut dyn Iterator<Item = &str>| it.collect::<Vec<_>>().join(", ");
    let _ = writeln!(s, "observations: [{}]", names(&mut m.observation_names()));
    let _ = writeln!(s, "actions:      [{}]", names(&mut m.action_names()));
    let _ = writeln!(
        s,
        "sizes:       header {} bytes, parameters {} bytes, CRC 4 bytes",
        policy.header_len(),
        policy.params().len()
    );
    let body_end = policy.header_len() + policy.params().len();
    let stored = bytes
        .get(body_end..)
        .and_then(|c| c.try_into().ok())
        .map(u32::from_le_bytes);
    let computed = crc32(bytes.get(..body_end).unwrap_or_default());
    match stored {
        Some(stored) if stored == computed => {
            let _ = writeln!(s, "checksum:    OK ({computed:#010x})");
        }
        Some(stored) => {
            let _ = writeln!(
                s,
                "checksum:    MISMATCH (stored {stored:#010x}, computed {computed:#010x})"
            );
        }
        None => {
            let _ = writeln!(s, "checksum:    missing");
        }
    }
    match Policy::decode(bytes) {
        Ok(_) => {
            let _ = writeln!(s, "status:      valid");
        }
        Err(e) => {
            let _ = writeln!(s, "status:      INVALID: {e}");
        }
    }
    s
}

/// Reads observations from CSV (row-major), checking every row has `n_obs` values.
pub fn read_obs_csv(path: &Path, n_obs: usize) -> anyhow::Result<Vec<f32>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    let mut first = true;
    for (line_no, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed: Result<Vec<f32>, _> = fields.iter().map(|f| f.parse::<f32>()).collect();
        match parsed {
            Ok(row) => {
                if row.len() != n_obs {
                    bail!(
                        "{} line {}: {} values, the policy takes {n_obs} observations",
                        path.display(),
                        line_no + 1,
                        row.len()
                    );
                }
                if let Some(i) = row.iter().position(|v| !v.is_finite()) {
                    bail!(
                        "{} line {}: value {} is not finite",
                        path.display(),
                        line_no + 1,
                        i + 1
                    );
                }
                out.extend(row);
            }
            Err(_) if first => {} // a header line of names
            Err(e) => bail!("{} line {}: {e}", path.display(), line_no + 1),
        }
        first = false;
    }
    if out.is_empty() {
        bail!("{} holds no observations", path.display());
    }
    Ok(out)
}

fn observations(source: &ObsSource, n_obs: usize) -> anyhow::Result<Vec<f32>> {
    match (&source.obs, source.random) {
        (Some(path), _) => read_obs_csv(path, n_obs),
        (None, Some(n)) => {
            crate::bounds::capped("--random", n, 1, MAX_ROWS, "every row stays in memory")?;
            Ok(random_observations(n_obs, n, source.seed))
        }
        (None, None) => bail!("give --obs OBS.csv or --random N"),
    }
}

/// Most observation rows generated or recorded for calibration or evaluation: each row is kept
/// in memory (29 floats for the biped) and costs one forward pass per candidate.
const MAX_ROWS: usize = 1_000_000;

/// `rlfc policy quantize`: every option and output path checked, the observations gathered,
/// the quantization and its error ([`quantize_and_measure`]), then the table it prints.
fn run_quantize(args: &QuantizeArgs) -> anyhow::Result<()> {
    let format = args.format.number_format(args.weight_bits)?;
    // Every option and output path before the calibration work.
    let options = QuantizeOptions {
        format,
        headroom: args.headroom,
        error_feedback: args.error_feedback,
        equalize: !args.no_equalize,
    };
    options.validate()?;
    let reason = "every row stays in memory";
    crate::bounds::capped("--calib-rows", args.calib_rows, 1, MAX_ROWS, reason)?;
    if let Some(n) = args.random {
        crate::bounds::capped("--random", n, 1, MAX_ROWS, reason)?;
    }
    crate::io::check_writable(&args.out)?;
    if let Some(path) = &args.report {
        crate::io::check_writable(path)?;
    }
    let bytes =
        std::fs::read(&args.input).with_context(|| format!("reading {}", args.input.display()))?;
    let file =
        PolicyBytes::new(&bytes).with_context(|| format!("decoding {}", args.input.display()))?;
    let policy = file.policy()?;
    if policy.format() != NumberFormat::F32 {
        bail!(
            "{} is already {}; quantize an f32 file",
            args.input.display(),
            policy.format()
        );
    }
    let desc = ActorDesc::from_policy(&policy)?;
    let n_obs = desc.observations();
    let reference = LoadedPolicy::from_bytes(bytes.clone())?;
    let record = |first_seed: u64, rows: usize| -> anyhow::Result<Vec<f32>> {
        let kind = args.calib_env.context("no plant")?;
        let mut env = crate::plant::make(kind)?;
        let spec = env.spec().clone();
        if spec.obs_dim() != n_obs || spec.act_dim() != desc.actions() {
            bail!(
                "{} takes {} observations and {} actions; {} has {n_obs} and {}",
                kind.name(),
                spec.obs_dim(),
                spec.act_dim(),
                args.input.display(),
                desc.actions()
            );
        }
        Ok(reference.record_observations(env.as_mut(), first_seed, rows)?)
    };
    let calib = match (&args.calib, args.random, args.calib_env) {
        (Some(path), _, _) => read_obs_csv(path, n_obs)?,
        (None, Some(n), _) => random_observations(n_obs, n, args.seed),
        (None, None, Some(_)) => record(1000, args.calib_rows)?,
        (None, None, None) => bail!("give --calib OBS.csv, --calib-env PLANT or --random N"),
    };
    let validation = match (&args.validate, args.random, args.calib_env) {
        (Some(path), _, _) => Some(read_obs_csv(path, n_obs)?),
        (None, Some(_), _) => Some(random_observations(n_obs, 10_000, args.seed + 1)),
        (None, None, Some(_)) => Some(record(2000, 10_000)?),
        (None, None, None) => None,
    };
    let (q, validation_error) =
        quantize_and_measure(&desc, &reference, &calib, validation.as_deref(), &options)?;
    outln!(
        "format {}, headroom {}, rounding {}",
        options.format,
        options.headroom,
        if options.error_feedback {
            "with error feedback"
        } else {
            "to nearest"
        }
    );
    outln!(
        "layer  act       input scale  zero  output scale  zero  weight scales            f32 output range"
    );
    for l in &q.layers {
        outln!(
            "{:>5}  {:<8}  {:>11.4e}  {:>4}  {:>12.4e}  {:>4}  [{:.3e}, {:.3e}]  [{:.3}, {:.3}]",
            l.layer,
            l.activation,
            l.input_scale,
            l.input_zero_point,
            l.output_scale,
            l.output_zero_point,
            l.weight_scale_min,
            l.weight_scale_max,
            l.output_min,
            l.output_max
        );
    }
    let print = |what: &str, e: &crate::deploy::ErrorStats| {
        outln!(
            "{what}: {} observations, action error max {:.3e} mean {:.3e} ({:.3} % of the action range)",
            e.samples,
            e.max_abs,
            e.mean_abs,
            100.0 * e.max_fraction_of_range
        );
    };
    print("calibration", &q.calibration_error);
    if let Some(e) = &validation_error {
        print("validation", e);
        if e.max_fraction_of_range > 0.01 {
            let hint = match options.format {
                NumberFormat::Int32 { weight_bits } if weight_bits < 16 => "more --weight-bits",
                NumberFormat::Int32 { .. } => "more calibration observations",
                _ => "--format int32 (int32 activations)",
            };
            outln!("note: above 1 % of the action range; try {hint}");
        }
    }
    write_atomic(&args.out, &q.bytes)?;
    outln!(
        "wrote {} ({} bytes; f32 file {} bytes)",
        args.out.display(),
        q.bytes.len(),
        bytes.len()
    );
    if let Some(path) = &args.report {
        let report = serde_json::json!({
            "input": args.input, "output": args.out, "layers": q.layers,
            "calibration": q.calibration_error, "validation": validation_error,
        });
        write_json_atomic(path, &report)?;
    }
    Ok(())
}

fn eval(args: &EvalArgs) -> anyhow::Result<()> {
    let policy = load(&args.file)?;
    let obs = observations(&args.source, policy.observations())?;
    let actions = policy.forward_batch(&obs)?;
    let mut text = String::new();
    for row in actions.chunks_exact(policy.actions()) {
        let values: Vec<String> = row
            .iter()
            .map(|a| {
                if args.bits {
                    format!("{a:e} ({:08x})", a.to_bits())
                } else {
                    format!("{a:e}")
                }
            })
            .collect();
        let _ = writeln!(text, "{}", values.join(","));
    }
    match &args.out {
        Some(path) => {
            write_atomic(path, text.as_bytes())?;
            outln!(
                "wrote {} actions to {}",
                actions.len() / policy.actions(),
                path.display()
            );
        }
        None => out!("{text}"),
    }
    Ok(())
}

fn compare(args: &CompareArgs) -> anyhow::Result<()> {
    let reference = load(&args.reference)?;
    let candidate = load(&args.candidate)?;
    if (reference.observations(), reference.actions())
        != (candidate.observations(), candidate.actions())
    {
        bail!("the two policies have different observation or action counts");
    }
    let obs = observations(&args.source, reference.observations())?;
    let e = measure_error(&reference, &candidate, &obs)?;
    outln!(
        "{} observations: action error max {:.3e} mean {:.3e} ({:.3} % of the action range)",
        e.samples,
        e.max_abs,
        e.mean_abs,
        100.0 * e.max_fraction_of_range
    );
    Ok(())
}

fn random(args: &RandomArgs) -> anyhow::Result<()> {
    if args.sizes.len() < 2 {
        bail!("--sizes needs at least two widths (observations and actions)");
    }
    let desc = random_actor(&args.sizes, args.init, args.seed);
    let bytes = encode_f32(&desc)?;
    write_atomic(&args.out, &bytes)?;
    outln!("wrote {} ({} bytes)", args.out.display(), bytes.len());
    Ok(())
}
