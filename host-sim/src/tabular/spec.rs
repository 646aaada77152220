//! The MDP spec file (TOML or JSON, docs/mdp-format.md): a generic MDP (`[mdp]`) or a grid
//! world (`[grid]`), loaded into the core [`HostMdp`] with errors that name the field, state and
//! action at fault.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use rlfc_core::tabular::{Cell, GridWorld, Jump, Mdp, MdpError, Moves, model_len};
use serde::{Deserialize, Serialize};

use super::{HOST_MAX_ACTIONS, HOST_MAX_STATES, HostMdp};

/// What can go wrong loading a spec; each message names the field (and state/action) at fault.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not valid TOML/JSON, or a field of the wrong type, missing or unknown.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (with line and field).
        message: String,
    },
    /// A value that parses but is wrong (an unknown name, a bad probability...).
    #[error("{field}: {message}")]
    Field {
        /// The field path, e.g. `mdp.transitions[3].to`.
        field: String,
        /// What is wrong with it.
        message: String,
    },
}

fn field(field: impl Into<String>, message: impl Into<String>) -> SpecError {
    SpecError::Field {
        field: field.into(),
        message: message.into(),
    }
}

/// A reward as the model stores it: an f32, so finite and within f32's range.
fn reward(at: &str, value: f64) -> Result<f32, SpecError> {
    if value.is_finite() && value.abs() <= f64::from(f32::MAX) {
        Ok(value as f32)
    } else {
        Err(field(
            at,
            format!(
                "{value} is out of range: a finite number within +-{:e} (rewards are f32)",
                f32::MAX
            ),
        ))
    }
}

/// A spec file: exactly one of `mdp` or `grid`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a table with [mdp] or [grid]")]
pub struct SpecFile {
    /// A generic MDP (MATLAB `createMDP`).
    pub mdp: Option<MdpSpec>,
    /// A grid world (MATLAB `createGridWorld`).
    pub grid: Option<GridSpec>,
}

/// States or actions: a count (`8` -> `s1..s8` / `a1..a8`) or a list of names.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum Names {
    /// `n` names `s1..sN` (`a1..aN` for actions).
    Count(usize),
    /// Explicit names.
    List(Vec<String>),
}

impl<'de> Deserialize<'de> for Names {
    /// A count or a list of names, with a message that says so (serde's untagged enums name
    /// their Rust type instead).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = Names;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a count (a whole number) or a list of names")
            }
            fn visit_u64<E: serde::de::Error>(self, n: u64) -> Result<Names, E> {
                Ok(Names::Count(usize::try_from(n).unwrap_or(usize::MAX)))
            }
            fn visit_i64<E: serde::de::Error>(self, n: i64) -> Result<Names, E> {
                match u64::try_from(n) {
                    Ok(n) => self.visit_u64(n),
                    Err(_) => Err(E::invalid_value(serde::de::Unexpected::Signed(n), &self)),
                }
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Names, A::Error> {
                let mut names = Vec::new();
                while let Some(name) = seq.next_element::<String>()? {
                    // Past the cap the spec is refused anyway: stop collecting.
                    if names.len() > HOST_MAX_STATES {
                        return Err(serde::de::Error::custom(format!(
                            "more than {HOST_MAX_STATES} names"
                        )));
                    }
                    names.push(name);
                }
                Ok(Names::List(names))
            }
        }
        d.deserialize_any(Visitor)
    }
}

impl Names {
    fn len(&self) -> usize {
        match self {
            Names::Count(n) => *n,
            Names::List(list) => list.len(),
        }
    }
}

/// A grid cell `[row, col]`: exactly two whole numbers (TOML would otherwise drop extras).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "Vec<usize>", into = "[usize; 2]")]
pub struct CellSpec(pub [usize; 2]);

impl TryFrom<Vec<usize>> for CellSpec {
    type Error = String;
    fn try_from(v: Vec<usize>) -> Result<Self, String> {
        match v[..] {
            [row, col] => Ok(CellSpec([row, col])),
            _ => Err(format!(
                "a cell is [row, col], two numbers; got {} numbers",
                v.len()
            )),
        }
    }
}

impl From<CellSpec> for [usize; 2] {
    fn from(c: CellSpec) -> Self {
        c.0
    }
}

/// `[mdp]`: a generic finite MDP.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, expecting = "an [mdp] table")]
pub struct MdpSpec {
    /// States: a count or names.
    pub states: Names,
    /// Actions: a count or names.
    pub actions: Names,
    /// Terminal state names.
    #[serde(default)]
    pub terminal: Vec<String>,
    /// `R(:,:,:)`, the reward of every transition not set otherwise. Default 0 (MATLAB).
    /// Rewards are read as f64 and must fit an f32 (the model's type).
    #[serde(default)]
    pub reward: f64,
    /// `R(:,s',:)`: the reward for entering these states from anywhere.
    #[serde(default)]
    pub reward_into: BTreeMap<String, f64>,
    /// The nonzero entries of `T`, each with an optional `R(s,s',a)` that overrides the above.
    #[serde(default)]
    pub transitions: Vec<TransitionSpec>,
    /// A fixed start state; default: uniform over non-terminal states.
    pub start: Option<String>,
}

/// One entry `T(from, to, action) = p` (and optionally `R(from, to, action) = reward`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a transition { from, action, to, p, reward }"
)]
pub struct TransitionSpec {
    /// s.
    pub from: String,
    /// a.
    pub action: String,
    /// s'.
    pub to: String,
    /// `P(s'|s,a)`.
    pub p: f32,
    /// `R(s,s',a)`, if not the default.
    pub reward: Option<f64>,
}

/// The move set of a grid.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MovesSpec {
    /// N, S, E, W.
    #[default]
    Standard,
    /// N, S, E, W, NE, NW, SE, SW.
    Kings,
}

/// `[grid]`: a grid world. Cells are `[row, col]`, 1-based.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a [grid] table")]
pub struct GridSpec {
    /// Rows m.
    pub rows: usize,
    /// Columns n.
    pub cols: usize,
    /// `"standard"` (default) or `"kings"`.
    #[serde(default)]
    pub moves: MovesSpec,
    /// Blocked cells.
    #[serde(default)]
    pub obstacles: Vec<CellSpec>,
    /// Terminal cells.
    #[serde(default)]
    pub terminal: Vec<CellSpec>,
    /// Jumps `from -> to` with a reward.
    #[serde(default)]
    pub jumps: Vec<JumpSpec>,
    /// Reward of every move not set otherwise. Default 0 (MATLAB).
    #[serde(default)]
    pub step_reward: f64,
    /// Reward for entering a terminal cell.
    pub terminal_reward: Option<f64>,
    /// A fixed start cell; default: uniform over free, non-terminal cells.
    pub start: Option<CellSpec>,
}

/// A jump of a grid.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a jump { from, to, reward }")]
pub struct JumpSpec {
    /// The cell that jumps.
    pub from: CellSpec,
    /// Where it lands.
    pub to: CellSpec,
    /// `R(from, to, :)`.
    pub reward: f64,
}

/// A loaded spec: the model and its start state, if fixed.
#[derive(Clone, Debug)]
pub struct LoadedMdp {
    /// The validated model.
    pub mdp: HostMdp,
    /// A fixed start state (0-based), or `None` for MATLAB's uniform reset.
    pub start: Option<usize>,
}

/// The text format of a spec.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpecFormat {
    /// TOML (`.toml`).
    Toml,
    /// JSON (`.json`).
    Json,
}

impl SpecFormat {
    /// The format of a file by its extension.
    pub fn of(path: &Path) -> Option<Self> {
        let ext = path.extension().and_then(|e| e.to_str())?;
        match ext.to_ascii_lowercase().as_str() {
            "toml" => Some(SpecFormat::Toml),
            "json" => Some(SpecFormat::Json),
            _ => None,
        }
    }

    /// The largest file read: parsing takes about 48x the file size in memory for TOML (the
    /// `toml` crate's document tree) and 7x for JSON, so both stay under 1 GB. A spec at the
    /// caps, 1024 states x 16 actions with 8 successors each, is 12 MB of JSON.
    pub fn max_bytes(self) -> u64 {
        match self {
            SpecFormat::Toml => 16 << 20,
            SpecFormat::Json => 128 << 20,
        }
    }
}

/// Reads and loads a `.toml` or `.json` spec. The size is checked before the file is read
/// ([`SpecFormat::max_bytes`]); every error names the file.
pub fn load_spec(path: &Path) -> Result<LoadedMdp, SpecError> {
    use std::io::Read;
    let shown = path.display().to_string();
    let Some(format) = SpecFormat::of(path) else {
        return Err(SpecError::Parse {
            path: shown,
            message: "the spec must be a .toml or .json file".into(),
        });
    };
    let io = |source| SpecError::Io {
        path: shown.clone(),
        source,
    };
    let max = format.max_bytes();
    let file = std::fs::File::open(path).map_err(io)?;
    let mut text = String::new();
    // `take`, not the size on disk: a pipe or a growing file is bounded too.
    file.take(max + 1).read_to_string(&mut text).map_err(io)?;
    if text.len() as u64 > max {
        return Err(SpecError::Parse {
            path: shown,
            message: format!(
                "larger than {} MiB, the most a {format:?} spec may be (parsing it takes many \
                 times its size in memory)",
                max >> 20
            ),
        });
    }
    parse_spec(&text, format, &shown)
}

/// Parses and loads spec text; `shown` names its file in the errors.
pub fn parse_spec(text: &str, format: SpecFormat, shown: &str) -> Result<LoadedMdp, SpecError> {
    let spec: SpecFile = match format {
        SpecFormat::Toml => toml::from_str(text).map_err(|e| SpecError::Parse {
            path: shown.to_string(),
            message: e.message().to_string() + &toml_location(text, e.span()),
        })?,
        SpecFormat::Json => serde_json::from_str(text).map_err(|e| SpecError::Parse {
            path: shown.to_string(),
            message: e.to_string(),
        })?,
    };
    spec.load().map_err(|e| match e {
        SpecError::Field { field, message } => SpecError::Field {
            field: format!("{shown}: {field}"),
            message,
        },
        other => other,
    })
}

fn toml_location(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    let Some(span) = span else {
        return String::new();
    };
    let before = text.get(..span.start).unwrap_or("");
    let line = before.matches('\n').count() + 1;
    let col = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    format!(" (line {line}, column {col})")
}

impl SpecFile {
    /// Builds and validates the model: every check in the order the errors are reported
    /// (caps before names, names before entries), so one function.
    pub fn load(&self) -> Result<LoadedMdp, SpecError> {
        match (&self.mdp, &self.grid) {
            (Some(mdp), None) => mdp.load(),
            (None, Some(grid)) => grid.load(),
            (Some(_), Some(_)) => Err(field("spec", "give either [mdp] or [grid], not both")),
            (None, None) => Err(field("spec", "missing [mdp] or [grid] table")),
        }
    }
}

/// The names of `names`, with MATLAB's `s1..sN` for a count.
fn resolve_names(names: &Names, prefix: &str) -> Vec<String> {
    match names {
        Names::Count(n) => (1..=*n).map(|i| format!("{prefix}{i}")).collect(),
        Names::List(list) => list.clone(),
    }
}

fn new_mdp(
    n_states: usize,
    n_actions: usize,
    states_field: &str,
    actions_field: &str,
) -> Result<HostMdp, SpecError> {
    if n_states > HOST_MAX_STATES {
        return Err(field(
            states_field,
            format!("{n_states} states, at most {HOST_MAX_STATES} are supported"),
        ));
    }
    if n_actions > HOST_MAX_ACTIONS {
        return Err(field(
            actions_field,
            format!("{n_actions} actions, at most {HOST_MAX_ACTIONS} are supported"),
        ));
    }
    let len = model_len(n_states, n_actions);
    Mdp::new(n_states, n_actions, vec![0.0; len], vec![0.0; len]).map_err(|e| match e {
        MdpError::Empty { what } => field(
            if what == rlfc_core::tabular::Item::State {
                states_field
            } else {
                actions_field
            },
            "must not be empty",
        ),
        other => field("spec", other.to_string()),
    })
}

impl MdpSpec {
    fn load(&self) -> Result<LoadedMdp, SpecError> {
        // The caps first: a count of 10^18 must not build 10^18 names.
        let mut mdp = new_mdp(
            self.states.len(),
            self.actions.len(),
            "mdp.states",
            "mdp.actions",
        )?;
        let states = resolve_names(&self.states, "s");
        let actions = resolve_names(&self.actions, "a");
        let names_error = |what: &str, e: MdpError| match e {
            MdpError::DuplicateName { first, second, .. } => field(
                format!("mdp.{what}[{second}]"),
                format!("duplicate name (same as mdp.{what}[{first}])"),
            ),
            MdpError::BadName { index, .. } => field(
                format!("mdp.{what}[{index}]"),
                format!(
                    "a name must be 1 to {} bytes",
                    rlfc_core::tabular::NAME_CAPACITY
                ),
            ),
            other => field(format!("mdp.{what}"), other.to_string()),
        };
        let state_refs: Vec<&str> = states.iter().map(String::as_str).collect();
        let action_refs: Vec<&str> = actions.iter().map(String::as_str).collect();
        mdp.set_state_names(&state_refs)
            .map_err(|e| names_error("states", e))?;
        mdp.set_action_names(&action_refs)
            .map_err(|e| names_error("actions", e))?;

        // Names to indices through hash maps: the core's lookup scans the name table, which at
        // 1024 states x 16 actions x 8 successors made loading take seconds.
        let state_of: HashMap<&str, usize> = states
            .iter()
            .enumerate()
            .map(|(i, n)| (n.as_str(), i))
            .collect();
        let action_of: HashMap<&str, usize> = actions
            .iter()
            .enumerate()
            .map(|(i, n)| (n.as_str(), i))
            .collect();
        let state = |name: &str, at: &dyn Fn() -> String| {
            state_of
                .get(name)
                .copied()
                .ok_or_else(|| field(at(), format!("unknown state \"{name}\"")))
        };
        for (i, name) in self.terminal.iter().enumerate() {
            let s = state(name, &|| format!("mdp.terminal[{i}]"))?;
            mdp.set_terminal(s, true)
                .map_err(|e| field(format!("mdp.terminal[{i}]"), e.to_string()))?;
        }
        // R starts as +0.0 everywhere; writing +0.0 again would touch all n_states^2 *
        // n_actions entries (64 MB at the caps) for nothing.
        let default_reward = reward("mdp.reward", self.reward)?;
        if default_reward.to_bits() != 0 {
            mdp.fill_r(default_reward);
        }
        for (name, &r) in &self.reward_into {
            let at = format!("mdp.reward_into.{name}");
            let s = state(name, &|| at.clone())?;
            mdp.set_r_into(s, reward(&at, r)?)
                .map_err(|e| field(at, e.to_string()))?;
        }
        let mut seen: BTreeMap<(usize, usize, usize), usize> = BTreeMap::new();
        for (i, t) in self.transitions.iter().enumerate() {
            let at = |what: &str| format!("mdp.transitions[{i}].{what}");
            let from = state(&t.from, &|| at("from"))?;
            let to = state(&t.to, &|| at("to"))?;
            let action = action_of
                .get(t.action.as_str())
                .copied()
                .ok_or_else(|| field(at("action"), format!("unknown action \"{}\"", t.action)))?;
            if let Some(first) = seen.insert((from, to, action), i) {
                return Err(field(
                    format!("mdp.transitions[{i}]"),
                    format!(
                        "T({},{},{}) is already set by mdp.transitions[{first}]",
                        t.from, t.to, t.action
                    ),
                ));
            }
            if !(0.0..=1.0).contains(&t.p) {
                return Err(field(
                    at("p"),
                    format!(
                        "T({},{},{}) = {} is not a probability in [0, 1]",
                        t.from, t.to, t.action, t.p
                    ),
                ));
            }
            mdp.set_t(from, to, action, t.p)
                .map_err(|e| field(format!("mdp.transitions[{i}]"), e.to_string()))?;
            if let Some(r) = t.reward {
                mdp.set_r(from, to, action, reward(&at("reward"), r)?)
                    .map_err(|e| field(format!("mdp.transitions[{i}]"), e.to_string()))?;
            }
        }
        mdp.validate()
            .map_err(|e| field("mdp.transitions", describe(&e, &mdp)))?;
        let start = match &self.start {
            None => None,
            Some(name) => {
                let s = state(name, &|| "mdp.start".into())?;
                if !mdp.is_start_state(s) {
                    return Err(field("mdp.start", format!("\"{name}\" is terminal")));
                }
                Some(s)
            }
        };
        Ok(LoadedMdp { mdp, start })
    }
}

impl GridSpec {
    fn load(&self) -> Result<LoadedMdp, SpecError> {
        let moves = match self.moves {
            MovesSpec::Standard => Moves::Standard,
            MovesSpec::Kings => Moves::Kings,
        };
        if self.rows == 0 || self.cols == 0 {
            return Err(field("grid.rows", "rows and cols must be at least 1"));
        }
        let n_states = self.rows.saturating_mul(self.cols);
        if n_states > HOST_MAX_STATES {
            return Err(field(
                "grid.rows",
                format!("{n_states} cells, at most {HOST_MAX_STATES} are supported"),
            ));
        }
        let n_actions = moves.names().len();
        let shape = GridWorld::new(self.rows, self.cols);
        let cell = |at: String, CellSpec([row, col]): CellSpec| -> Result<Cell, SpecError> {
            let c = Cell::new(row, col);
            shape.state(c).map(|_| c).map_err(|_| {
                field(
                    at,
                    format!(
                        "cell [{row},{col}] is off the {}x{} grid",
                        self.rows, self.cols
                    ),
                )
            })
        };
        // Each list names a cell once.
        let cells = |name: &str, list: &[CellSpec]| -> Result<Vec<Cell>, SpecError> {
            let mut out: Vec<Cell> = Vec::with_capacity(list.len());
            for (i, &c) in list.iter().enumerate() {
                let at = format!("grid.{name}[{i}]");
                let parsed = cell(at.clone(), c)?;
                if let Some(first) = out.iter().position(|&o| o == parsed) {
                    return Err(field(
                        at,
                        format!(
                            "cell [{},{}] is listed twice (also grid.{name}[{first}])",
                            c.0[0], c.0[1]
                        ),
                    ));
                }
                out.push(parsed);
            }
            Ok(out)
        };
        let obstacles = cells("obstacles", &self.obstacles)?;
        let terminals = cells("terminal", &self.terminal)?;
        if let Some(i) = terminals.iter().position(|t| obstacles.contains(t)) {
            let c = self.terminal[i].0;
            return Err(field(
                format!("grid.terminal[{i}]"),
                format!(
                    "cell [{},{}] is also an obstacle: an obstacle cannot be entered",
                    c[0], c[1]
                ),
            ));
        }
        let jumps = self.jumps(&obstacles, &terminals, cell)?;
        let grid = GridWorld {
            moves,
            obstacles: &obstacles,
            terminals: &terminals,
            jumps: &jumps,
            step_reward: reward("grid.step_reward", self.step_reward)?,
            terminal_reward: self
                .terminal_reward
                .map(|r| reward("grid.terminal_reward", r))
                .transpose()?,
            ..shape
        };
        let len = model_len(n_states, n_actions);
        let mdp: HostMdp = grid
            .build(vec![0.0; len], vec![0.0; len])
            .map_err(|e| field("grid", e.to_string()))?;
        let start = match self.start {
            None => None,
            Some(c) => {
                let s = grid.state(cell("grid.start".into(), c)?).unwrap_or(0);
                if !mdp.is_start_state(s) {
                    return Err(field(
                        "grid.start",
                        format!("cell [{},{}] is terminal or an obstacle", c.0[0], c.0[1]),
                    ));
                }
                Some(s)
            }
        };
        Ok(LoadedMdp { mdp, start })
    }

    /// The jumps, refused where they contradict the grid: a jump from an obstacle (never
    /// entered) or a terminal cell (the episode has ended there), into an obstacle, or a
    /// second jump from one cell (the first would be lost).
    fn jumps(
        &self,
        obstacles: &[Cell],
        terminals: &[Cell],
        cell: impl Fn(String, CellSpec) -> Result<Cell, SpecError>,
    ) -> Result<Vec<Jump>, SpecError> {
        let mut jumps: Vec<Jump> = Vec::with_capacity(self.jumps.len());
        for (i, j) in self.jumps.iter().enumerate() {
            let at = |what: &str| format!("grid.jumps[{i}].{what}");
            let from = cell(at("from"), j.from)?;
            let to = cell(at("to"), j.to)?;
            let [fr, fc] = j.from.0;
            let [tr, tc] = j.to.0;
            if obstacles.contains(&from) {
                return Err(field(
                    at("from"),
                    format!("cell [{fr},{fc}] is an obstacle: it is never entered, so never left"),
                ));
            }
            if terminals.contains(&from) {
                return Err(field(
                    at("from"),
                    format!("cell [{fr},{fc}] is terminal: an episode ends there"),
                ));
            }
            if obstacles.contains(&to) {
                return Err(field(
                    at("to"),
                    format!("cell [{tr},{tc}] is an obstacle: it cannot be entered"),
                ));
            }
            if let Some(first) = jumps.iter().position(|k| k.from == from) {
                return Err(field(
                    at("from"),
                    format!(
                        "cell [{fr},{fc}] already jumps (grid.jumps[{first}]): one jump per cell"
                    ),
                ));
            }
            jumps.push(Jump {
                from,
                to,
                reward: reward(&at("reward"), j.reward)?,
            });
        }
        Ok(jumps)
    }
}

/// A core error in words, with the MDP's state and action names instead of indices.
pub fn describe(error: &MdpError, mdp: &HostMdp) -> String {
    let s = |i: usize| mdp.state_name(i).to_string();
    let a = |i: usize| mdp.action_name(i).to_string();
    match *error {
        MdpError::ProbabilityOutOfRange {
            state,
            next,
            action,
        } => format!(
            "T({},{},{}) is not a probability in [0, 1]",
            s(state),
            s(next),
            a(action)
        ),
        MdpError::RewardNotFinite {
            state,
            next,
            action,
        } => format!("R({},{},{}) is not finite", s(state), s(next), a(action)),
        MdpError::MdpRowSum { state, action } => {
            let sum: f64 = mdp
                .t_row(state, action)
                .map(|row| row.iter().map(|&p| f64::from(p)).sum())
                .unwrap_or(f64::NAN);
            // Printed as the f32 nearest the sum: "0.9", not the f64 "0.8999999761581421".
            let sum = sum as f32;
            format!(
                "row T({},:,{}) of non-terminal state {} sums to {sum}, not 1 (or 0 for an invalid action)",
                s(state),
                a(action),
                s(state)
            )
        }
        MdpError::ZeroRow { state, action } => format!(
            "action {} is not valid in state {}: row T({},:,{}) is all zero",
            a(action),
            s(state),
            s(state),
            a(action)
        ),
        MdpError::DpNoAction { state } => {
            format!("state {} has no valid action (every row is zero)", s(state))
        }
        MdpError::DpNoTermination { state } => format!(
            "with discount 1 no policy reaches a terminal state from {}",
            s(state)
        ),
        MdpError::BadStartState { state } => {
            format!("start state {} is terminal or an obstacle", s(state))
        }
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_toml(text: &str) -> Result<LoadedMdp, SpecError> {
        let spec: SpecFile = toml::from_str(text).map_err(|e| SpecError::Parse {
            path: "test".into(),
            message: e.to_string(),
        })?;
        spec.load()
    }

    const CHAIN: &str = r#"
[mdp]
states = ["a", "b", "c"]
actions = ["left", "right"]
terminal = ["a"]
reward = -1
reward_into = { a = 10 }
transitions = [
  { from = "b", action = "left", to = "a", p = 1.0 },
  { from = "b", action = "right", to = "c", p = 1.0 },
  { from = "c", action = "left", to = "b", p = 0.5 },
  { from = "c", action = "left", to = "c", p = 0.5, reward = -2 },
  { from = "c", action = "right", to = "c", p = 1.0 },
]
"#;

    #[test]
    fn a_generic_mdp_loads_with_names_rewards_and_terminals() -> Result<(), SpecError> {
        let loaded = load_toml(CHAIN)?;
        let mdp = &loaded.mdp;
        let err = |e: MdpError| field("test", e.to_string());
        assert_eq!(mdp.n_states(), 3);
        assert!(mdp.is_terminal(0));
        assert_eq!(mdp.r(1, 0, 0).map_err(err)?, 10.0);
        assert_eq!(mdp.r(2, 2, 0).map_err(err)?, -2.0);
        assert_eq!(mdp.r(2, 1, 0).map_err(err)?, -1.0);
        assert_eq!(mdp.t(2, 1, 0).map_err(err)?, 0.5);
        assert_eq!(loaded.start, None);
        Ok(())
    }

    fn message(text: &str) -> String {
        match load_toml(text) {
            Ok(_) => "loaded".into(),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn errors_name_the_field_state_and_action() {
        let unknown = CHAIN.replace(
            r#"to = "c", p = 1.0 },
  { from = "c", action = "left""#,
            r#"to = "z", p = 1.0 },
  { from = "c", action = "left""#,
        );
        assert_eq!(
            message(&unknown),
            "mdp.transitions[1].to: unknown state \"z\""
        );
        let bad_action = CHAIN.replace(
            r#"action = "right", to = "c", p = 1.0 },
]"#,
            r#"action = "up", to = "c", p = 1.0 },
]"#,
        );
        assert_eq!(
            message(&bad_action),
            "mdp.transitions[4].action: unknown action \"up\""
        );
        let row = CHAIN.replace("p = 0.5, reward", "p = 0.25, reward");
        assert_eq!(
            message(&row),
            "mdp.transitions: row T(c,:,left) of non-terminal state c sums to 0.75, not 1 (or 0 for an invalid action)"
        );
        let prob = CHAIN.replace(r#"to = "a", p = 1.0"#, r#"to = "a", p = 1.5"#);
        assert_eq!(
            message(&prob),
            "mdp.transitions[0].p: T(b,a,left) = 1.5 is not a probability in [0, 1]"
        );
        let dup = CHAIN.replace(r#"["a", "b", "c"]"#, r#"["a", "b", "a"]"#);
        assert_eq!(
            message(&dup),
            "mdp.states[2]: duplicate name (same as mdp.states[0])"
        );
        let twice = CHAIN.replace(
            r#"{ from = "c", action = "right", to = "c", p = 1.0 },"#,
            r#"{ from = "c", action = "right", to = "c", p = 1.0 },
  { from = "c", action = "right", to = "c", p = 1.0 },"#,
        );
        assert_eq!(
            message(&twice),
            "mdp.transitions[5]: T(c,c,right) is already set by mdp.transitions[4]"
        );
        let terminal = CHAIN.replace(r#"terminal = ["a"]"#, r#"terminal = ["q"]"#);
        assert_eq!(message(&terminal), "mdp.terminal[0]: unknown state \"q\"");
        let start = CHAIN.replace("reward = -1\n", "reward = -1\nstart = \"a\"\n");
        assert_eq!(message(&start), "mdp.start: \"a\" is terminal");
        assert!(message(&CHAIN.replace("reward = -1", "rewrd = -1")).contains("unknown field"));
        assert_eq!(message(""), "spec: missing [mdp] or [grid] table");
        assert_eq!(
            message("[mdp]\nstates = 2000\nactions = 2\n"),
            "mdp.states: 2000 states, at most 1024 are supported"
        );
        assert_eq!(
            message("[mdp]\nstates = 0\nactions = 2\n"),
            "mdp.states: must not be empty"
        );
    }

    #[test]
    fn a_grid_loads_and_reports_cells_off_the_grid() -> Result<(), SpecError> {
        let grid = r#"
[grid]
rows = 3
cols = 3
obstacles = [[2, 2]]
terminal = [[3, 3]]
step_reward = -1
terminal_reward = 10
start = [1, 1]
"#;
        let loaded = load_toml(grid)?;
        assert_eq!(loaded.mdp.state_name(8), "[3,3]");
        assert_eq!(loaded.start, Some(0));
        assert_eq!(
            message(&grid.replace("[[2, 2]]", "[[2, 2], [4, 1]]")),
            "grid.obstacles[1]: cell [4,1] is off the 3x3 grid"
        );
        assert_eq!(
            message(&grid.replace("start = [1, 1]", "start = [3, 3]")),
            "grid.start: cell [3,3] is terminal or an obstacle"
        );
        Ok(())
    }
    #[test]
    fn a_huge_count_is_refused_before_any_name_is_built() {
        // 10^18 names would overflow the capacity (a panic); 10^9 would need 24 GB.
        for n in ["1000000000000000000", "1000000000", "100000000"] {
            assert_eq!(
                message(&format!("[mdp]\nstates = {n}\nactions = 2\n")),
                format!("mdp.states: {n} states, at most 1024 are supported")
            );
            assert_eq!(
                message(&format!("[mdp]\nstates = 2\nactions = {n}\n")),
                format!("mdp.actions: {n} actions, at most 16 are supported")
            );
        }
        assert!(message("[mdp]\nstates = -3\nactions = 2\n").contains("a count"));
    }

    #[test]
    fn parse_errors_say_what_was_expected_not_the_rust_type() {
        let names = message("[mdp]\nstates = \"three\"\nactions = 2\n");
        assert!(
            names.contains("a count (a whole number) or a list of names"),
            "{names}"
        );
        assert!(
            !names.contains("untagged") && !names.contains("Names"),
            "{names}"
        );
        let table = message("mdp = \"x\"\n");
        assert!(table.contains("an [mdp] table"), "{table}");
        assert!(!table.contains("struct"), "{table}");
    }

    const GRID: &str = "[grid]\nrows = 3\ncols = 3\n";

    #[test]
    fn a_cell_is_exactly_two_numbers() {
        let three = message(&format!("{GRID}obstacles = [[1, 2, 3]]\n"));
        assert!(three.contains("a cell is [row, col]"), "{three}");
        let junk = message(&format!("{GRID}start = [2, 1, \"junk\", {{ a = 1 }}]\n"));
        assert_ne!(junk, "loaded", "extra elements must not be dropped");
        let one = message(&format!("{GRID}terminal = [[1]]\n"));
        assert!(one.contains("got 1 numbers"), "{one}");
        assert_eq!(message(&format!("{GRID}obstacles = [[1, 2]]\n")), "loaded");
    }

    #[test]
    fn contradictory_grids_are_refused_with_the_field_at_fault() {
        let cases = [
            (
                "obstacles = [[2, 2]]\njumps = [{ from = [1, 1], to = [2, 2], reward = 1 }]\n",
                "grid.jumps[0].to: cell [2,2] is an obstacle: it cannot be entered",
            ),
            (
                "obstacles = [[2, 2]]\njumps = [{ from = [2, 2], to = [1, 1], reward = 1 }]\n",
                "grid.jumps[0].from: cell [2,2] is an obstacle: it is never entered, so never left",
            ),
            (
                "terminal = [[3, 3]]\njumps = [{ from = [3, 3], to = [1, 1], reward = 1 }]\n",
                "grid.jumps[0].from: cell [3,3] is terminal: an episode ends there",
            ),
            (
                "jumps = [{ from = [1, 1], to = [3, 3], reward = 1 }, { from = [1, 1], to = [2, 2], reward = 2 }]\n",
                "grid.jumps[1].from: cell [1,1] already jumps (grid.jumps[0]): one jump per cell",
            ),
            (
                "obstacles = [[2, 2]]\nterminal = [[2, 2]]\n",
                "grid.terminal[0]: cell [2,2] is also an obstacle: an obstacle cannot be entered",
            ),
            (
                "obstacles = [[2, 2], [1, 3], [2, 2]]\n",
                "grid.obstacles[2]: cell [2,2] is listed twice (also grid.obstacles[0])",
            ),
            (
                "terminal = [[3, 3], [3, 3]]\n",
                "grid.terminal[1]: cell [3,3] is listed twice (also grid.terminal[0])",
            ),
        ];
        for (body, expected) in cases {
            assert_eq!(message(&format!("{GRID}{body}")), expected, "{body}");
        }
    }

    #[test]
    fn a_reward_beyond_f32_is_out_of_range_not_infinite() {
        let m = message(&CHAIN.replace("reward = -1\n", "reward = 1e39\n"));
        assert!(
            m.starts_with("mdp.reward: 1000000000000000000000000000000000000000 is out of range")
                || m.starts_with("mdp.reward: 1e39 is out of range"),
            "{m}"
        );
        assert!(m.contains("rewards are f32"), "{m}");
        let m = message(&format!("{GRID}step_reward = -1e40\n"));
        assert!(m.starts_with("grid.step_reward: "), "{m}");
        // Within range: loaded as the f32 nearest the value, as before.
        let loaded = load_toml(&CHAIN.replace("reward = -1\n", "reward = 3e38\n"));
        assert!(loaded.is_ok());
    }

    #[test]
    fn row_sums_print_as_the_f32_they_are() {
        let row = CHAIN.replace("p = 0.5, reward", "p = 0.4, reward");
        assert_eq!(
            message(&row),
            "mdp.transitions: row T(c,:,left) of non-terminal state c sums to 0.9, not 1 (or 0 for an invalid action)"
        );
    }

    #[test]
    fn every_error_of_a_file_names_the_file() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let empty = dir.path().join("empty.toml");
        std::fs::write(&empty, "")?;
        let e = load_spec(&empty).err().map(|e| e.to_string());
        assert_eq!(
            e,
            Some(format!(
                "{}: spec: missing [mdp] or [grid] table",
                empty.display()
            ))
        );
        let big = dir.path().join("big.toml");
        let file = std::fs::File::create(&big)?;
        file.set_len(SpecFormat::Toml.max_bytes() + 1)?;
        let e = load_spec(&big)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("larger than 16 MiB"), "{e}");
        Ok(())
    }
}
