//! The plain-data actor description the trainer exports, and its f32 policy file.
//!
//! A trainer with a layer list writes a file in a few lines:
//!
//! ```
//! use rlfc_host_sim::deploy::{ActorDesc, DenseLayer, LoadedPolicy, encode_f32};
//! use rlfc_core::policy::Activation;
//!
//! let desc = ActorDesc::new(vec![
//!     // y = W x + b with W row-major [outputs][inputs].
//!     DenseLayer::new(2, 3, vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6], vec![0.0; 3], Activation::Relu),
//!     DenseLayer::new(3, 1, vec![1.0, -1.0, 0.5], vec![0.1], Activation::Tanh),
//! ]);
//! let bytes = encode_f32(&desc).unwrap();
//! assert_eq!(LoadedPolicy::from_bytes(bytes).unwrap().actions(), 1);
//! ```

use rlfc_core::policy::layer::push_values;
use rlfc_core::policy::{
    Activation, CRC_BYTES, DenseF32, Header, LayerDesc, Metadata, NumberFormat, Policy, encode,
};
use rlfc_firmware_sim::PolicyBytes;

use super::PolicyBuildError;

/// One dense layer `y = act(W x + b)` in plain f32: what the trainer exports (`actor.json`'s
/// layers) and what a policy file is built from.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DenseLayer {
    /// Input count.
    pub inputs: usize,
    /// Output count.
    pub outputs: usize,
    /// `W`, ROW-MAJOR `[outputs][inputs]`: `weights[o * inputs + i]` multiplies input `i`
    /// for output `o`. (A column-major `[in][out]` matrix must be transposed first.)
    pub weights: Vec<f32>,
    /// `b`, one per output.
    pub bias: Vec<f32>,
    /// Applied to `W x + b`.
    pub activation: Activation,
}

impl DenseLayer {
    /// A layer from its parts (checked when the file is built).
    pub fn new(
        inputs: usize,
        outputs: usize,
        weights: Vec<f32>,
        bias: Vec<f32>,
        activation: Activation,
    ) -> Self {
        Self {
            inputs,
            outputs,
            weights,
            bias,
            activation,
        }
    }
}

/// Who made a policy (owned; stored in the file header).
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ActorMetadata {
    /// Free-form name.
    pub name: String,
    /// Training algorithm (`"td3"`, `"ddpg"`, ...).
    pub algorithm: String,
    /// Training episodes.
    pub episodes: u64,
    /// Training seed.
    pub seed: u64,
    /// One name per observation, or none.
    pub observation_names: Vec<String>,
    /// One name per action, or none.
    pub action_names: Vec<String>,
}

/// A complete actor: normalization, layers, action scaling, metadata. Plain data.
///
/// The computed action is `scale_a * net((obs - input_offset) * input_scale) + offset_a`.
/// An empty normalization or scaling vector means the identity (offset 0, scale 1).
#[derive(Clone, Debug, PartialEq)]
pub struct ActorDesc {
    /// Dense layers, input to output (1 to 4).
    pub layers: Vec<DenseLayer>,
    /// Subtracted from each observation (empty: zeros).
    pub input_offset: Vec<f32>,
    /// Multiplies each offset observation (empty: ones).
    pub input_scale: Vec<f32>,
    /// Multiplies each network output (empty: ones).
    pub action_scale: Vec<f32>,
    /// Added to each scaled output (empty: zeros).
    pub action_offset: Vec<f32>,
    /// Who made it.
    pub metadata: ActorMetadata,
}

impl ActorDesc {
    /// An actor with identity normalization and scaling and empty metadata.
    pub fn new(layers: Vec<DenseLayer>) -> Self {
        Self {
            layers,
            input_offset: Vec::new(),
            input_scale: Vec::new(),
            action_scale: Vec::new(),
            action_offset: Vec::new(),
            metadata: ActorMetadata::default(),
        }
    }

    /// Observation count.
    pub fn observations(&self) -> usize {
        self.layers.first().map_or(0, |l| l.inputs)
    }

    /// Action count.
    pub fn actions(&self) -> usize {
        self.layers.last().map_or(0, |l| l.outputs)
    }

    /// The four normalization and scaling vectors with defaults filled in:
    /// `(input_offset, input_scale, action_scale, action_offset)`.
    pub fn affine(&self) -> Result<[Vec<f32>; 4], PolicyBuildError> {
        let (obs, act) = (self.observations(), self.actions());
        let fill = |what: &'static str, v: &[f32], n: usize, default: f32| {
            if v.is_empty() {
                Ok(vec![default; n])
            } else if v.len() == n {
                check_finite(what, v)?;
                Ok(v.to_vec())
            } else {
                Err(PolicyBuildError::VectorLength {
                    what,
                    expected: n,
                    found: v.len(),
                })
            }
        };
        Ok([
            fill("input_offset", &self.input_offset, obs, 0.0)?,
            fill("input_scale", &self.input_scale, obs, 1.0)?,
            fill("action_scale", &self.action_scale, act, 1.0)?,
            fill("action_offset", &self.action_offset, act, 0.0)?,
        ])
    }

    /// Checks shapes, chaining, finiteness and names.
    pub fn validate(&self) -> Result<(), PolicyBuildError> {
        for (index, layer) in self.layers.iter().enumerate() {
            let shape = |what: String| PolicyBuildError::LayerShape { layer: index, what };
            if layer.weights.len() != layer.inputs * layer.outputs {
                return Err(shape(format!(
                    "{} weights for {} outputs x {} inputs",
                    layer.weights.len(),
                    layer.outputs,
                    layer.inputs
                )));
            }
            if layer.bias.len() != layer.outputs {
                return Err(shape(format!(
                    "{} biases for {} outputs",
                    layer.bias.len(),
                    layer.outputs
                )));
            }
            if index > 0 && self.layers[index - 1].outputs != layer.inputs {
                return Err(shape(format!(
                    "{} inputs but the previous layer has {} outputs",
                    layer.inputs,
                    self.layers[index - 1].outputs
                )));
            }
            check_finite(&format!("layer {index} weights"), &layer.weights)?;
            check_finite(&format!("layer {index} biases"), &layer.bias)?;
        }
        self.affine()?;
        check_names("observation", &self.metadata.observation_names)?;
        check_names("action", &self.metadata.action_names)?;
        Ok(())
    }

    /// The layer descriptions of the header.
    pub fn layer_descs(&self) -> Vec<LayerDesc> {
        self.layers
            .iter()
            .map(|l| LayerDesc::new(l.inputs as u32, l.outputs as u32, l.activation))
            .collect()
    }

    /// Reads an f32 policy file back into a description (exact: the same f32 values).
    pub fn from_policy(policy: &Policy<'_>) -> Result<Self, PolicyBuildError> {
        if policy.format() != NumberFormat::F32 {
            return Err(PolicyBuildError::NotF32(policy.format()));
        }
        let mut layers = Vec::new();
        for index in 0..policy.layers().len() {
            let dense = policy
                .dense_f32(index)
                .ok_or(PolicyBuildError::LayerShape {
                    layer: index,
                    what: "missing from the parameter block".into(),
                })?;
            let d = dense.desc();
            let (inputs, outputs) = (d.inputs as usize, d.outputs as usize);
            let weights = (0..outputs)
                .flat_map(|o| (0..inputs).map(move |i| (o, i)))
                .map(|(o, i)| dense.weight(o, i).unwrap_or(f32::NAN))
                .collect();
            let bias = (0..outputs)
                .map(|o| dense.bias(o).unwrap_or(f32::NAN))
                .collect();
            layers.push(DenseLayer::new(
                inputs,
                outputs,
                weights,
                bias,
                d.activation,
            ));
        }
        let meta = policy.header().metadata;
        let norm = policy.normalization();
        let scaling = policy.action_scaling();
        Ok(Self {
            layers,
            input_offset: norm.offsets().collect(),
            input_scale: norm.scales().collect(),
            action_scale: scaling.scales().collect(),
            action_offset: scaling.offsets().collect(),
            metadata: ActorMetadata::from_core(&meta),
        })
    }

    /// Reference forward pass in f64 (same formula, no f32 rounding): the yardstick for the
    /// f32 kernels.
    pub fn forward_f64(&self, obs: &[f32]) -> Vec<f64> {
        let affine = self.affine().unwrap_or_default();
        let get = |k: usize, i: usize, default: f32| {
            affine
                .get(k)
                .and_then(|v| v.get(i))
                .copied()
                .unwrap_or(default)
        };
        let mut x: Vec<f64> = obs
            .iter()
            .enumerate()
            .map(|(i, &o)| (f64::from(o) - f64::from(get(0, i, 0.0))) * f64::from(get(1, i, 1.0)))
            .collect();
        for layer in &self.layers {
            x = (0..layer.outputs)
                .map(|o| {
                    let row = &layer.weights[o * layer.inputs..(o + 1) * layer.inputs];
                    let z: f64 = row
                        .iter()
                        .zip(&x)
                        .map(|(&w, &x)| f64::from(w) * x)
                        .sum::<f64>()
                        + f64::from(layer.bias[o]);
                    match layer.activation {
                        Activation::Identity => z,
                        Activation::Relu => z.max(0.0),
                        Activation::Tanh => z.tanh(),
                    }
                })
                .collect();
        }
        x.iter()
            .enumerate()
            .map(|(j, &y)| y * f64::from(get(2, j, 1.0)) + f64::from(get(3, j, 0.0)))
            .collect()
    }
}

impl ActorMetadata {
    /// Owned copy of a file's metadata.
    pub fn from_core(meta: &Metadata<'_>) -> Self {
        Self {
            name: meta.name.to_owned(),
            algorithm: meta.algorithm.to_owned(),
            episodes: meta.episodes,
            seed: meta.seed,
            observation_names: meta.observation_names().map(str::to_owned).collect(),
            action_names: meta.action_names().map(str::to_owned).collect(),
        }
    }
}

fn check_finite(what: &str, values: &[f32]) -> Result<(), PolicyBuildError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(PolicyBuildError::NonFinite {
            what: what.to_owned(),
            index,
        }),
        None => Ok(()),
    }
}

fn check_names(what: &'static str, names: &[String]) -> Result<(), PolicyBuildError> {
    for (index, name) in names.iter().enumerate() {
        if name.is_empty() || name.contains('\n') {
            return Err(PolicyBuildError::BadName {
                what,
                index,
                name: name.clone(),
            });
        }
    }
    Ok(())
}

/// Appends little-endian f32 values as one part of a parameter block (padded).
pub(crate) fn push_f32s(out: &mut Vec<u8>, values: &[f32]) {
    push_values(out, values.iter().map(|v| v.to_le_bytes()));
}

/// Writes header, `params` and CRC for `desc`'s architecture in `format`, then decodes the
/// result with every check (so a file this returns always loads).
pub(crate) fn write_file(
    desc: &ActorDesc,
    format: NumberFormat,
    params: &[u8],
) -> Result<Vec<u8>, PolicyBuildError> {
    let m = &desc.metadata;
    let observation_names = m.observation_names.join("\n");
    let action_names = m.action_names.join("\n");
    let metadata = Metadata {
        name: &m.name,
        algorithm: &m.algorithm,
        episodes: m.episodes,
        seed: m.seed,
        observation_names: &observation_names,
        action_names: &action_names,
    };
    let header = Header::new(format, &desc.layer_descs(), metadata)?;
    let mut out = vec![0u8; header.max_encoded_len() + params.len() + CRC_BYTES];
    let len = encode(&header, params, &mut out)?;
    out.truncate(len);
    PolicyBytes::new(&out)?;
    Ok(out)
}

/// Encodes `desc` as an f32 policy file (parameters bit-exact).
pub fn encode_f32(desc: &ActorDesc) -> Result<Vec<u8>, PolicyBuildError> {
    desc.validate()?;
    let [input_offset, input_scale, action_scale, action_offset] = desc.affine()?;
    let mut params = Vec::new();
    push_f32s(&mut params, &input_offset);
    push_f32s(&mut params, &input_scale);
    for (layer, l) in desc.layers.iter().zip(desc.layer_descs()) {
        let weight = |o: usize, i: usize| layer.weights[o * layer.inputs + i];
        DenseF32::write_block(l, weight, &layer.bias, &mut params);
    }
    push_f32s(&mut params, &action_scale);
    push_f32s(&mut params, &action_offset);
    write_file(desc, NumberFormat::F32, &params)
}
