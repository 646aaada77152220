//! Dynamic programming on small grid worlds and MDPs against values computed by hand.

use rlfc_core::tabular::{
    ArrayMdp, Cell, DpOptions, DpSolution, GridWorld, Jump, MdpError, Moves, model_len,
    policy_iteration, value_iteration,
};

type Grid9 = ArrayMdp<9, 8, { model_len(9, 8) }>;

fn build(grid: &GridWorld) -> Result<Grid9, MdpError> {
    grid.build([0.0; model_len(9, 8)], [0.0; model_len(9, 8)])
}

/// Both solvers, with the value at each `(row, col)` checked against `expected`.
fn check(
    grid: &GridWorld,
    discount: f32,
    expected: &[((usize, usize), f32)],
) -> Result<(), MdpError> {
    let mdp = build(grid)?;
    let options = DpOptions::new(discount);
    let solutions: [DpSolution<9, 8>; 2] = [
        value_iteration(&mdp, &options)?,
        policy_iteration(&mdp, &options)?,
    ];
    for solution in &solutions {
        for &((row, col), value) in expected {
            let s = grid.state(Cell::new(row, col))?;
            assert!(
                (solution.v[s] - value).abs() < 1e-5,
                "V([{row},{col}]) = {} by hand {value}",
                solution.v[s]
            );
            let a = solution.policy[s];
            assert!(solution.is_optimal_action(s, a, 1e-5));
        }
    }
    Ok(())
}

#[test]
fn two_by_two_grid_with_discount_one() -> Result<(), MdpError> {
    // Terminal [2,2]; -1 per step, +10 for entering the terminal cell.
    let terminals = [Cell::new(2, 2)];
    let grid = GridWorld {
        terminals: &terminals,
        step_reward: -1.0,
        terminal_reward: Some(10.0),
        ..GridWorld::new(2, 2)
    };
    check(
        &grid,
        1.0,
        &[((1, 2), 10.0), ((2, 1), 10.0), ((1, 1), 9.0), ((2, 2), 0.0)],
    )?;
    // Q([1,1], N) bumps the wall: -1 + V([1,1]) = 8; the greedy action is S (lowest of S, E).
    let mdp = build(&grid)?;
    let sol = value_iteration(&mdp, &DpOptions::new(1.0))?;
    let s11 = grid.state(Cell::new(1, 1))?;
    assert_eq!(sol.q.get(s11, 0)?, 8.0);
    assert_eq!(sol.policy[s11], 1);
    Ok(())
}

#[test]
fn three_by_three_grid_with_an_obstacle_and_discount() -> Result<(), MdpError> {
    // Terminal [3,3] pays 10, every other step 0, gamma 0.9; [2,2] blocked.
    let terminals = [Cell::new(3, 3)];
    let obstacles = [Cell::new(2, 2)];
    let grid = GridWorld {
        terminals: &terminals,
        obstacles: &obstacles,
        terminal_reward: Some(10.0),
        ..GridWorld::new(3, 3)
    };
    check(
        &grid,
        0.9,
        &[
            ((2, 3), 10.0),
            ((3, 2), 10.0),
            ((1, 3), 9.0),
            ((3, 1), 9.0),
            ((1, 2), 8.1),
            ((2, 1), 8.1),
            ((1, 1), 7.29),
            ((2, 2), 0.0),
        ],
    )
}

#[test]
fn a_jump_overrides_the_moves_and_rewards_of_its_cell() -> Result<(), MdpError> {
    // 1 x 4: terminal [1,4] pays 10, steps -1; [1,2] jumps straight to [1,4] for 5.
    let terminals = [Cell::new(1, 4)];
    let jumps = [Jump {
        from: Cell::new(1, 2),
        to: Cell::new(1, 4),
        reward: 5.0,
    }];
    let grid = GridWorld {
        terminals: &terminals,
        jumps: &jumps,
        step_reward: -1.0,
        terminal_reward: Some(10.0),
        ..GridWorld::new(1, 4)
    };
    // V([1,3]) = 10 (E); V([1,2]) = 5 (the jump); V([1,1]) = -1 + 5 = 4.
    check(&grid, 1.0, &[((1, 3), 10.0), ((1, 2), 5.0), ((1, 1), 4.0)])
}

#[test]
fn kings_moves_cut_the_corner() -> Result<(), MdpError> {
    let terminals = [Cell::new(3, 3)];
    let grid = GridWorld {
        moves: Moves::Kings,
        terminals: &terminals,
        step_reward: -1.0,
        terminal_reward: Some(10.0),
        ..GridWorld::new(3, 3)
    };
    // [2,2] SE -> 10; [1,1] SE, SE -> -1 + 10 = 9; [1,2] S/SE then one more -> 9.
    check(
        &grid,
        1.0,
        &[((2, 2), 10.0), ((1, 1), 9.0), ((1, 2), 9.0), ((3, 1), 9.0)],
    )
}

#[test]
fn a_slippery_action_costs_its_expected_number_of_steps() -> Result<(), MdpError> {
    // s1 -> terminal s2 with probability 0.25, else stay; -1 per step: V = -1 / 0.25 = -4.
    // The other action reaches s2 surely but pays -10: V = max(-4, -10) = -4.
    let mut mdp = ArrayMdp::<2, 2, { model_len(2, 2) }>::new(2, 2, [0.0; 8], [0.0; 8])?;
    mdp.set_terminal(1, true)?;
    mdp.fill_r(-1.0);
    mdp.set_t(0, 1, 0, 0.25)?;
    mdp.set_t(0, 0, 0, 0.75)?;
    mdp.set_t(0, 1, 1, 1.0)?;
    mdp.set_r(0, 1, 1, -10.0)?;
    for solve in [value_iteration, policy_iteration] {
        let sol = solve(&mdp, &DpOptions::new(1.0))?;
        assert!((sol.v[0] + 4.0).abs() < 1e-5, "{}", sol.v[0]);
        assert_eq!(sol.policy[0], 0);
        assert!((sol.q.get(0, 1)? + 10.0).abs() < 1e-6);
    }
    Ok(())
}
