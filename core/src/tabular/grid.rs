//! `createGridWorld(m, n, moves)`: an m x n grid as an [`Mdp`] of the same type as any other.
//!
//! MATLAB's conventions, kept here:
//! - cells are written `[r,c]` (1-based) and numbered column-major: state `(c-1)*m + (r-1)`
//!   (0-based), named `"[r,c]"`;
//! - actions `N, S, E, W` (`Standard`), plus `NE, NW, SE, SW` (`Kings`), in that order; N is
//!   row - 1;
//! - a move off the grid or into an obstacle leaves the agent where it is;
//! - obstacle rows `T(obstacle,:,:)` are zero and obstacles are never start states;
//! - a jump `from -> to` replaces every action of `from` by a move to `to` with its reward;
//! - rewards: `R(:,:,:) = step_reward` (MATLAB's default 0), then
//!   `R(:,terminal,:) = terminal_reward` if given, then each jump's `R(from,to,:)`.

use core::fmt::Write;

use super::error::MdpError;
use super::mdp::{Mdp, Name};

/// A grid cell, 1-based as MATLAB writes `[row,col]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cell {
    /// 1-based row (1 = top; N decreases it).
    pub row: usize,
    /// 1-based column (1 = left; E increases it).
    pub col: usize,
}

impl Cell {
    /// `[row,col]`.
    pub const fn new(row: usize, col: usize) -> Self {
        Self { row, col }
    }
}

/// A jump `from -> to` with its reward (MATLAB's `GW.T(from,:,:) = 0; GW.T(from,to,:) = 1`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jump {
    /// The cell that jumps.
    pub from: Cell,
    /// Where every action from `from` lands.
    pub to: Cell,
    /// `R(from, to, :)`.
    pub reward: f32,
}

/// The move set (`createGridWorld(m, n, moves)`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Moves {
    /// N, S, E, W.
    #[default]
    Standard,
    /// N, S, E, W, NE, NW, SE, SW.
    Kings,
}

impl Moves {
    /// The action names, in MATLAB's order.
    pub const fn names(self) -> &'static [&'static str] {
        match self {
            Moves::Standard => &["N", "S", "E", "W"],
            Moves::Kings => &["N", "S", "E", "W", "NE", "NW", "SE", "SW"],
        }
    }

    /// `(d_row, d_col)` of each action, in the order of [`Moves::names`].
    const fn deltas(self) -> &'static [(isize, isize)] {
        match self {
            Moves::Standard => &[(-1, 0), (1, 0), (0, 1), (0, -1)],
            Moves::Kings => &[
                (-1, 0),
                (1, 0),
                (0, 1),
                (0, -1),
                (-1, 1),
                (-1, -1),
                (1, 1),
                (1, -1),
            ],
        }
    }
}

/// A grid world description; [`GridWorld::build`] turns it into an [`Mdp`].
#[derive(Clone, Copy, Debug)]
pub struct GridWorld<'a> {
    /// Rows `m`.
    pub rows: usize,
    /// Columns `n`.
    pub cols: usize,
    /// Move set.
    pub moves: Moves,
    /// Cells that can't be entered.
    pub obstacles: &'a [Cell],
    /// Terminal cells (`GW.TerminalStates`).
    pub terminals: &'a [Cell],
    /// Jumps with their rewards.
    pub jumps: &'a [Jump],
    /// Reward of every transition not set otherwise (MATLAB's default 0; its example uses -1).
    pub step_reward: f32,
    /// Reward for entering a terminal cell, if set (`R(:,terminal,:)`).
    pub terminal_reward: Option<f32>,
}

impl<'a> GridWorld<'a> {
    /// An empty `rows x cols` grid with standard moves and zero rewards.
    pub const fn new(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            moves: Moves::Standard,
            obstacles: &[],
            terminals: &[],
            jumps: &[],
            step_reward: 0.0,
            terminal_reward: None,
        }
    }

    /// The 0-based state index of a cell (column-major, MATLAB's numbering).
    pub fn state(&self, cell: Cell) -> Result<usize, MdpError> {
        if cell.row == 0 || cell.col == 0 || cell.row > self.rows || cell.col > self.cols {
            return Err(MdpError::CellOutOfGrid {
                row: cell.row,
                col: cell.col,
            });
        }
        Ok((cell.col - 1) * self.rows + (cell.row - 1))
    }

    /// The cell of a 0-based state index.
    pub fn cell(&self, state: usize) -> Cell {
        let rows = self.rows.max(1);
        Cell::new(state % rows + 1, state / rows + 1)
    }

    /// Builds the MDP into the storage `t` and `r` (each at least
    /// `model_len(rows * cols, n_moves)` long).
    pub fn build<const MAX_STATES: usize, const MAX_ACTIONS: usize, M>(
        &self,
        t: M,
        r: M,
    ) -> Result<Mdp<MAX_STATES, MAX_ACTIONS, M>, MdpError>
    where
        M: AsRef<[f32]> + AsMut<[f32]>,
    {
        let n_states = self.rows.saturating_mul(self.cols);
        let names = self.moves.names();
        let mut mdp = Mdp::new(n_states, names.len(), t, r)?;
        mdp.set_action_names(names)?;
        for s in 0..n_states {
            let cell = self.cell(s);
            let mut name = Name::new();
            write!(name, "[{},{}]", cell.row, cell.col).map_err(|_| MdpError::BadName {
                what: super::Item::State,
                index: s,
            })?;
            mdp.set_state_name(s, &name)?;
        }
        for &cell in self.obstacles {
            mdp.set_obstacle(self.state(cell)?, true)?;
        }
        for &cell in self.terminals {
            mdp.set_terminal(self.state(cell)?, true)?;
        }
        // Moves: to the neighbour, or stay when it is off the grid or an obstacle.
        for s in 0..n_states {
            if mdp.is_obstacle(s) {
                continue;
            }
            let cell = self.cell(s);
            for (a, &(dr, dc)) in self.moves.deltas().iter().enumerate() {
                let row = cell.row.checked_add_signed(dr).unwrap_or(0);
                let col = cell.col.checked_add_signed(dc).unwrap_or(0);
                let next = match self.state(Cell::new(row, col)) {
                    Ok(next) if !mdp.is_obstacle(next) => next,
                    _ => s,
                };
                mdp.set_t(s, next, a, 1.0)?;
            }
        }
        mdp.fill_r(self.step_reward);
        if let Some(reward) = self.terminal_reward {
            for &cell in self.terminals {
                mdp.set_r_into(self.state(cell)?, reward)?;
            }
        }
        for jump in self.jumps {
            let from = self.state(jump.from)?;
            let to = self.state(jump.to)?;
            for a in 0..names.len() {
                for next in 0..n_states {
                    mdp.set_t(from, next, a, 0.0)?;
                }
                mdp.set_t(from, to, a, 1.0)?;
                mdp.set_r(from, to, a, jump.reward)?;
            }
        }
        mdp.validate()?;
        Ok(mdp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tabular::mdp::{ArrayMdp, model_len};

    type Grid33 = ArrayMdp<9, 8, { model_len(9, 8) }>;

    fn build(grid: &GridWorld) -> Result<Grid33, MdpError> {
        grid.build([0.0; model_len(9, 8)], [0.0; model_len(9, 8)])
    }

    #[test]
    fn states_are_column_major_and_named_like_matlab() -> Result<(), MdpError> {
        let grid = GridWorld::new(3, 3);
        let mdp = build(&grid)?;
        assert_eq!(mdp.state_name(0), "[1,1]");
        assert_eq!(mdp.state_name(1), "[2,1]");
        assert_eq!(mdp.state_name(3), "[1,2]");
        assert_eq!(grid.state(Cell::new(2, 3))?, 7);
        assert_eq!(grid.cell(7), Cell::new(2, 3));
        assert_eq!(mdp.action_name(0), "N");
        assert_eq!(mdp.n_actions(), 4);
        Ok(())
    }

    #[test]
    fn moves_stay_at_walls_and_obstacles() -> Result<(), MdpError> {
        let obstacles = [Cell::new(2, 2)];
        let grid = GridWorld {
            obstacles: &obstacles,
            ..GridWorld::new(3, 3)
        };
        let mdp = build(&grid)?;
        let s = |r, c| grid.state(Cell::new(r, c));
        // [1,1] N: off the grid, stays. S: to [2,1]. E: to [1,2].
        assert_eq!(mdp.t(s(1, 1)?, s(1, 1)?, 0)?, 1.0);
        assert_eq!(mdp.t(s(1, 1)?, s(2, 1)?, 1)?, 1.0);
        assert_eq!(mdp.t(s(1, 1)?, s(1, 2)?, 2)?, 1.0);
        // [2,1] E: into the obstacle, stays.
        assert_eq!(mdp.t(s(2, 1)?, s(2, 1)?, 2)?, 1.0);
        // The obstacle's rows are zero and it is not a start state.
        assert!(!mdp.is_valid_action(s(2, 2)?, 0));
        assert!(!mdp.is_start_state(s(2, 2)?));
        Ok(())
    }

    #[test]
    fn kings_moves_go_diagonally() -> Result<(), MdpError> {
        let grid = GridWorld {
            moves: Moves::Kings,
            ..GridWorld::new(3, 3)
        };
        let mdp = build(&grid)?;
        let s = |r, c| grid.state(Cell::new(r, c));
        assert_eq!(mdp.n_actions(), 8);
        assert_eq!(mdp.action_name(6), "SE");
        assert_eq!(mdp.t(s(2, 2)?, s(1, 3)?, 4)?, 1.0, "NE");
        assert_eq!(mdp.t(s(2, 2)?, s(3, 1)?, 7)?, 1.0, "SW");
        Ok(())
    }

    #[test]
    fn rewards_terminals_and_jumps_follow_matlab_order() -> Result<(), MdpError> {
        let terminals = [Cell::new(3, 3)];
        let jumps = [Jump {
            from: Cell::new(1, 3),
            to: Cell::new(3, 1),
            reward: 5.0,
        }];
        let grid = GridWorld {
            terminals: &terminals,
            jumps: &jumps,
            step_reward: -1.0,
            terminal_reward: Some(10.0),
            ..GridWorld::new(3, 3)
        };
        let mdp = build(&grid)?;
        let s = |r, c| grid.state(Cell::new(r, c));
        assert!(mdp.is_terminal(s(3, 3)?));
        assert_eq!(mdp.r(s(2, 3)?, s(3, 3)?, 1)?, 10.0);
        assert_eq!(mdp.r(s(1, 1)?, s(2, 1)?, 1)?, -1.0);
        for a in 0..4 {
            assert_eq!(mdp.t(s(1, 3)?, s(3, 1)?, a)?, 1.0);
            assert_eq!(mdp.t(s(1, 3)?, s(1, 2)?, a)?, 0.0);
            assert_eq!(mdp.r(s(1, 3)?, s(3, 1)?, a)?, 5.0);
        }
        Ok(())
    }

    #[test]
    fn cells_off_the_grid_and_oversized_grids_are_errors() {
        let obstacles = [Cell::new(4, 1)];
        let grid = GridWorld {
            obstacles: &obstacles,
            ..GridWorld::new(3, 3)
        };
        assert_eq!(
            build(&grid).err(),
            Some(MdpError::CellOutOfGrid { row: 4, col: 1 })
        );
        assert_eq!(
            GridWorld::new(3, 3).state(Cell::new(0, 1)),
            Err(MdpError::CellOutOfGrid { row: 0, col: 1 })
        );
        assert!(matches!(
            build(&GridWorld::new(4, 3)),
            Err(MdpError::OverCapacity { .. })
        ));
    }
}
