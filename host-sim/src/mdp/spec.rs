//! The MDP spec file (TOML or JSON, docs/mdp-format.md): a generic MDP (`[mdp]`) or a grid
//! world (`[grid]`), loaded into the core [`HostMdp`] with errors that name the field, state and
//! action at fault.

use std::collections::BTreeMap;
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

/// A spec file: exactly one of `mdp` or `grid`.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpecFile {
    /// A generic MDP (MATLAB `createMDP`).
    pub mdp: Option<MdpSpec>,
    /// A grid world (MATLAB `createGridWorld`).
    pub grid: Option<GridSpec>,
}

/// States or actions: a count (`8` -> `s1..s8` / `a1..a8`) or a list of names.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Names {
    /// `n` names `s1..sN` (`a1..aN` for actions).
    Count(usize),
    /// Explicit names.
    List(Vec<String>),
}

/// `[mdp]`: a generic finite MDP.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MdpSpec {
    /// States: a count or names.
    pub states: Names,
    /// Actions: a count or names.
    pub actions: Names,
    /// Terminal state names.
    #[serde(default)]
    pub terminal: Vec<String>,
    /// `R(:,:,:)`, the reward of every transition not set otherwise. Default 0 (MATLAB).
    #[serde(default)]
    pub reward: f32,
    /// `R(:,s',:)`: the reward for entering these states from anywhere.
    #[serde(default)]
    pub reward_into: BTreeMap<String, f32>,
    /// The nonzero entries of `T`, each with an optional `R(s,s',a)` that overrides the above.
    #[serde(default)]
    pub transitions: Vec<TransitionSpec>,
    /// A fixed start state; default: uniform over non-terminal states.
    pub start: Option<String>,
}

/// One entry `T(from, to, action) = p` (and optionally `R(from, to, action) = reward`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
    pub reward: Option<f32>,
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
#[serde(deny_unknown_fields)]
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
    pub obstacles: Vec<[usize; 2]>,
    /// Terminal cells.
    #[serde(default)]
    pub terminal: Vec<[usize; 2]>,
    /// Jumps `from -> to` with a reward.
    #[serde(default)]
    pub jumps: Vec<JumpSpec>,
    /// Reward of every move not set otherwise. Default 0 (MATLAB).
    #[serde(default)]
    pub step_reward: f32,
    /// Reward for entering a terminal cell.
    pub terminal_reward: Option<f32>,
    /// A fixed start cell; default: uniform over free, non-terminal cells.
    pub start: Option<[usize; 2]>,
}

/// A jump of a grid.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JumpSpec {
    /// The cell that jumps.
    pub from: [usize; 2],
    /// Where it lands.
    pub to: [usize; 2],
    /// `R(from, to, :)`.
    pub reward: f32,
}

/// A loaded spec: the model and its start state, if fixed.
#[derive(Clone, Debug)]
pub struct LoadedMdp {
    /// The validated model.
    pub mdp: HostMdp,
    /// A fixed start state (0-based), or `None` for MATLAB's uniform reset.
    pub start: Option<usize>,
}

/// Reads and loads a `.toml` or `.json` spec.
pub fn load_spec(path: &Path) -> Result<LoadedMdp, SpecError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| SpecError::Io {
        path: shown.clone(),
        source,
    })?;
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let spec: SpecFile = match ext.to_ascii_lowercase().as_str() {
        "toml" => toml::from_str(&text).map_err(|e| SpecError::Parse {
            path: shown.clone(),
            message: e.message().to_string() + &toml_location(&text, e.span()),
        })?,
        "json" => serde_json::from_str(&text).map_err(|e| SpecError::Parse {
            path: shown.clone(),
            message: e.to_string(),
        })?,
        _ => {
            return Err(SpecError::Parse {
                path: shown,
                message: "the spec must be a .toml or .json file".into(),
            });
        }
    };
    spec.load()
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
    /// Builds and validates the model.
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
        let states = resolve_names(&self.states, "s");
        let actions = resolve_names(&self.actions, "a");
        let mut mdp = new_mdp(states.len(), actions.len(), "mdp.states", "mdp.actions")?;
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

        let state = |mdp: &HostMdp, name: &str, at: String| {
            mdp.state_index(name)
                .map_err(|_| field(at, format!("unknown state \"{name}\"")))
        };
        for (i, name) in self.terminal.iter().enumerate() {
            let s = state(&mdp, name, format!("mdp.terminal[{i}]"))?;
            mdp.set_terminal(s, true)
                .map_err(|e| field(format!("mdp.terminal[{i}]"), e.to_string()))?;
        }
        mdp.fill_r(self.reward);
        for (name, &reward) in &self.reward_into {
            let s = state(&mdp, name, format!("mdp.reward_into.{name}"))?;
            mdp.set_r_into(s, reward)
                .map_err(|e| field(format!("mdp.reward_into.{name}"), e.to_string()))?;
        }
        let mut seen: BTreeMap<(usize, usize, usize), usize> = BTreeMap::new();
        for (i, t) in self.transitions.iter().enumerate() {
            let at = |what: &str| format!("mdp.transitions[{i}].{what}");
            let from = state(&mdp, &t.from, at("from"))?;
            let to = state(&mdp, &t.to, at("to"))?;
            let action = mdp
                .action_index(&t.action)
                .map_err(|_| field(at("action"), format!("unknown action \"{}\"", t.action)))?;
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
            if let Some(reward) = t.reward {
                if !reward.is_finite() {
                    return Err(field(at("reward"), "must be finite"));
                }
                mdp.set_r(from, to, action, reward)
                    .map_err(|e| field(format!("mdp.transitions[{i}]"), e.to_string()))?;
            }
        }
        if !self.reward.is_finite() {
            return Err(field("mdp.reward", "must be finite"));
        }
        if let Some((name, _)) = self.reward_into.iter().find(|(_, r)| !r.is_finite()) {
            return Err(field(format!("mdp.reward_into.{name}"), "must be finite"));
        }
        mdp.validate()
            .map_err(|e| field("mdp.transitions", describe(&e, &mdp)))?;
        let start = match &self.start {
            None => None,
            Some(name) => {
                let s = state(&mdp, name, "mdp.start".into())?;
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
        let n_actions = moves.names().len();
        let shape = GridWorld::new(self.rows, self.cols);
        let cell = |at: String, [row, col]: [usize; 2]| -> Result<Cell, SpecError> {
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
        let cells = |name: &str, list: &[[usize; 2]]| -> Result<Vec<Cell>, SpecError> {
            list.iter()
                .enumerate()
                .map(|(i, &c)| cell(format!("grid.{name}[{i}]"), c))
                .collect()
        };
        let obstacles = cells("obstacles", &self.obstacles)?;
        let terminals = cells("terminal", &self.terminal)?;
        let mut jumps = Vec::new();
        for (i, j) in self.jumps.iter().enumerate() {
            if !j.reward.is_finite() {
                return Err(field(format!("grid.jumps[{i}].reward"), "must be finite"));
            }
            jumps.push(Jump {
                from: cell(format!("grid.jumps[{i}].from"), j.from)?,
                to: cell(format!("grid.jumps[{i}].to"), j.to)?,
                reward: j.reward,
            });
        }
        if !self.step_reward.is_finite() {
            return Err(field("grid.step_reward", "must be finite"));
        }
        if self.terminal_reward.is_some_and(|r| !r.is_finite()) {
            return Err(field("grid.terminal_reward", "must be finite"));
        }
        let grid = GridWorld {
            moves,
            obstacles: &obstacles,
            terminals: &terminals,
            jumps: &jumps,
            step_reward: self.step_reward,
            terminal_reward: self.terminal_reward,
            ..shape
        };
        if n_states > HOST_MAX_STATES {
            return Err(field(
                "grid.rows",
                format!("{n_states} cells, at most {HOST_MAX_STATES} are supported"),
            ));
        }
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
                        format!("cell [{},{}] is terminal or an obstacle", c[0], c[1]),
                    ));
                }
                Some(s)
            }
        };
        Ok(LoadedMdp { mdp, start })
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
}
