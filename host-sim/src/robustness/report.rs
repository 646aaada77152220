//! A robustness study's files: the per-axis margins with their intervals, the push sizes
//! that halve the walk rate, the pairs' heat maps, the grid's pooled walk rate, CSV and JSON.

use std::fmt::Write as _;

use serde::Serialize;

use super::plan::Group;
use super::stats::{self, Margin, Rate, Side, WALK_RATE_FLOOR};
use super::{Outcome, PointResult};
use crate::plant::Axis;
use crate::plot::{Figure, HeatMap, HeatMaps, Legend, Panel, Series};
use crate::study::eval::WALK_DISTANCE_M;

/// The margins of one swept axis, policy by policy.
#[derive(Clone, Debug, Serialize)]
pub struct AxisMargins {
    /// The axis.
    pub axis: Axis,
    /// Its nominal value in the base plant (`None`: the push time, random by default).
    pub nominal: Option<f64>,
    /// Per policy, the margin on each swept side.
    pub margins: Vec<Vec<Margin>>,
    /// Per policy and side, the smallest deviation with a walk rate below 50 %.
    pub half: Vec<Vec<(Side, Option<f64>)>>,
}

/// The grid's result for one policy.
#[derive(Clone, Debug, Serialize)]
pub struct GridSummary {
    /// Every grid episode pooled.
    pub pooled: Rate,
    /// Grid points with a walk rate >= the floor.
    pub points_at_floor: usize,
    /// Grid points.
    pub points: usize,
    /// The point with the lowest walk rate, and that rate.
    pub worst: (String, Rate),
}

/// What the report states, computed from the outcome.
#[derive(Clone, Debug, Serialize)]
pub struct Analysis {
    /// The nominal plant's result, per policy.
    pub nominal: Vec<Option<PointSummary>>,
    /// One entry per swept axis.
    pub axes: Vec<AxisMargins>,
    /// Per policy, the grid (when the study has one).
    pub grid: Vec<GridSummary>,
}

/// A point's figures without its episodes.
#[derive(Clone, Debug, Serialize)]
pub struct PointSummary {
    /// Walks out of episodes.
    pub walk: Rate,
    /// Falls.
    pub falls: usize,
    /// Mean distance, m.
    pub mean_distance: f64,
    /// Mean return.
    pub mean_return: f64,
}

impl From<&PointResult> for PointSummary {
    fn from(r: &PointResult) -> Self {
        Self {
            walk: r.walk,
            falls: r.falls,
            mean_distance: r.mean_distance,
            mean_return: r.mean_return,
        }
    }
}

impl Outcome {
    /// The result of policy `policy` at point `point`.
    pub fn result(&self, policy: usize, point: usize) -> Option<&PointResult> {
        self.results
            .iter()
            .find(|r| r.policy == policy && r.point == point)
    }

    /// The `(value, rate)` of sweep `sweep` for policy `policy`, in increasing value.
    pub fn sweep_rates(&self, policy: usize, sweep: usize) -> Vec<(f64, Rate)> {
        self.points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.group == Group::Sweep(sweep))
            .filter_map(|(i, p)| {
                let value = f64::from(p.variation.first()?.1);
                Some((value, self.result(policy, i)?.walk))
            })
            .collect()
    }

    /// Margins, half-rate pushes, grid summaries and the nominal results.
    pub fn analysis(&self) -> Analysis {
        let study = &self.study;
        let policies = 0..study.policies.len();
        let nominal = policies
            .clone()
            .map(|p| {
                let i = self.points.iter().position(|pt| pt.variation.is_empty())?;
                self.result(p, i).map(PointSummary::from)
            })
            .collect();
        let axes = study
            .plan
            .sweeps
            .iter()
            .enumerate()
            .map(|(s, sweep)| {
                let axis = sweep.range.axis;
                let nominal = axis.value(&study.base, &study.base).map(f64::from);
                let per_policy = policies.clone().map(|p| self.sweep_rates(p, s));
                let (margins, half) = per_policy
                    .map(|rates| match nominal {
                        Some(n) => (
                            stats::margins(&rates, n, WALK_RATE_FLOOR),
                            [Side::Below, Side::Above]
                                .into_iter()
                                .filter(|side| {
                                    rates.iter().any(|(v, _)| match side {
                                        Side::Below => *v < n,
                                        Side::Above => *v > n,
                                    })
                                })
                                .map(|side| (side, stats::first_below(&rates, n, side, 0.5)))
                                .collect(),
                        ),
                        None => (Vec::new(), Vec::new()),
                    })
                    .unzip();
                AxisMargins {
                    axis,
                    nominal,
                    margins,
                    half,
                }
            })
            .collect();
        let grid = if study.plan.grid.is_empty() {
            Vec::new()
        } else {
            policies.map(|p| self.grid_summary(p)).collect()
        };
        Analysis {
            nominal,
            axes,
            grid,
        }
    }

    fn grid_summary(&self, policy: usize) -> GridSummary {
        let mut walks = 0;
        let mut episodes = 0;
        let mut at_floor = 0;
        let mut points = 0;
        let mut worst: Option<(String, Rate)> = None;
        for (i, p) in self.points.iter().enumerate() {
            if p.group != Group::Grid {
                continue;
            }
            let Some(r) = self.result(policy, i) else {
                continue;
            };
            points += 1;
            walks += r.walk.k;
            episodes += r.walk.n;
            if r.walk.rate >= WALK_RATE_FLOOR {
                at_floor += 1;
            }
            if worst.as_ref().is_none_or(|(_, w)| r.walk.rate < w.rate) {
                worst = Some((p.label(), r.walk));
            }
        }
        GridSummary {
            pooled: Rate::new(walks, episodes),
            points_at_floor: at_floor,
            points,
            worst: worst.unwrap_or_else(|| (String::new(), Rate::new(0, 0))),
        }
    }
}

/// A number for a table: up to 3 decimals, no trailing zeros.
pub fn num(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// A rate in whole percent, with as many decimals (up to 3) as it takes for a rate on one side
/// of the floor not to print on the other: 5176 of 5760 is "89.9 %", not "90 %".
fn pct(v: f64) -> String {
    let floor = 100.0 * WALK_RATE_FLOOR;
    let mut decimals = 0;
    while decimals < 3 {
        let shown: f64 = format!("{:.decimals$}", 100.0 * v)
            .parse()
            .unwrap_or(f64::NAN);
        if (100.0 * v >= floor) == (shown >= floor) {
            break;
        }
        decimals += 1;
    }
    format!("{:.decimals$} %", 100.0 * v)
}

fn rate_cell(r: &Rate) -> String {
    format!(
        "{} ({}/{}, {}-{})",
        pct(r.rate),
        r.k,
        r.n,
        pct(r.lo).trim_end_matches(" %"),
        pct(r.hi)
    )
}

/// `0.06 (to 0.86; 95 %: 0.04 to 0.08)`: the margin, the axis value it reaches from `nominal`,
/// and its interval; `>=` when it reaches the end of the sweep; `none` when the point nearest
/// the nominal is already short of the floor.
fn margin_cell(m: &Margin, nominal: f64) -> String {
    let bound = |v: Option<f64>| match v {
        None => "none".to_string(),
        Some(v) if v >= m.swept => format!(">= {}", num(v)),
        Some(v) => num(v),
    };
    match m.estimate {
        None => "none (short of 90 % next to the nominal)".into(),
        Some(d) => {
            let limit = match m.side {
                Side::Below => nominal - d,
                Side::Above => nominal + d,
            };
            format!(
                "{} (to {}; 95 %: {} to {})",
                bound(m.estimate),
                num(limit),
                bound(m.lower),
                bound(m.upper)
            )
        }
    }
}

fn side_name(axis: Axis, side: Side) -> &'static str {
    match (axis, side) {
        (Axis::Push, Side::Below) => "backward",
        (Axis::Push, Side::Above) => "forward",
        (Axis::Slope, Side::Below) => "downhill",
        (Axis::Slope, Side::Above) => "uphill",
        (_, Side::Below) => "lower",
        (_, Side::Above) => "higher",
    }
}

/// Writes every file of the study into its output directory.
pub fn write(outcome: &Outcome) -> anyhow::Result<()> {
    let out = &outcome.study.out;
    let analysis = outcome.analysis();
    crate::io::write_atomic(&out.join("points.csv"), points_csv(outcome).as_bytes())?;
    crate::io::write_atomic(&out.join("episodes.csv"), episodes_csv(outcome).as_bytes())?;
    crate::io::write_json_atomic(&out.join("robustness.json"), &json(outcome, &analysis))?;
    let figures = figures(outcome)?;
    let md = markdown(outcome, &analysis, &figures);
    crate::io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(())
}

fn points_csv(outcome: &Outcome) -> String {
    let mut text = String::from(
        "policy,board,group,variation,episodes,walks,walk_rate,wilson_lo,wilson_hi,falls,mean_distance_m,mean_return\n",
    );
    let board = outcome.study.board.name();
    for r in &outcome.results {
        let p = &outcome.points[r.point];
        let _ = writeln!(
            text,
            "{},{board},{},{},{},{},{},{},{},{},{},{}",
            outcome.study.policies[r.policy].label,
            p.group.name(&outcome.study.plan),
            p.label(),
            r.walk.n,
            r.walk.k,
            r.walk.rate,
            r.walk.lo,
            r.walk.hi,
            r.falls,
            r.mean_distance,
            r.mean_return
        );
    }
    text
}

fn episodes_csv(outcome: &Outcome) -> String {
    let mut text =
        String::from("policy,group,variation,seed,distance_m,steps,fell,walked,return\n");
    for r in &outcome.results {
        let p = &outcome.points[r.point];
        let (label, group) = (
            &outcome.study.policies[r.policy].label,
            p.group.name(&outcome.study.plan),
        );
        for e in &r.episodes {
            let _ = writeln!(
                text,
                "{label},{group},{},{},{},{},{},{},{}",
                p.label(),
                e.seed,
                e.distance,
                e.steps,
                e.fell,
                e.walked(),
                e.ret
            );
        }
    }
    text
}

#[derive(Serialize)]
struct Json<'a> {
    study: &'a super::Study,
    seeds: &'a [u64],
    starts: super::Starts,
    wall_seconds: f64,
    analysis: &'a Analysis,
    points: Vec<JsonPoint<'a>>,
}

#[derive(Serialize)]
struct JsonPoint<'a> {
    group: String,
    variation: &'a [(Axis, f32)],
    /// Per policy, in the study's order.
    results: Vec<Option<PointSummary>>,
}

fn json<'a>(outcome: &'a Outcome, analysis: &'a Analysis) -> Json<'a> {
    let points = outcome
        .points
        .iter()
        .enumerate()
        .map(|(i, p)| JsonPoint {
            group: p.group.name(&outcome.study.plan),
            variation: &p.variation,
            results: (0..outcome.study.policies.len())
                .map(|k| outcome.result(k, i).map(PointSummary::from))
                .collect(),
        })
        .collect();
    Json {
        study: &outcome.study,
        seeds: &outcome.seeds,
        starts: outcome.starts,
        wall_seconds: outcome.wall_seconds,
        analysis,
        points,
    }
}

/// The figure files, relative to the output directory.
struct Figures {
    margins: Option<String>,
    pairs: Vec<String>,
}

fn axis_title(axis: Axis) -> String {
    format!("{axis} ({})", axis.unit())
}

fn figures(outcome: &Outcome) -> anyhow::Result<Figures> {
    let study = &outcome.study;
    let out = &study.out;
    let mut panels = Vec::new();
    for (s, sweep) in study.plan.sweeps.iter().enumerate() {
        let axis = sweep.range.axis;
        let series = study
            .policies
            .iter()
            .enumerate()
            .map(|(p, policy)| {
                let rates = outcome.sweep_rates(p, s);
                Series {
                    label: policy.label.clone(),
                    points: rates.iter().map(|(v, r)| (*v, 100.0 * r.rate)).collect(),
                    band: rates
                        .iter()
                        .map(|(v, r)| (*v, 100.0 * r.lo, 100.0 * r.hi))
                        .collect(),
                    markers: false,
                }
            })
            .collect();
        panels.push(Panel {
            title: format!("walk rate vs {axis}"),
            x_label: axis_title(axis),
            y_label: "walk rate, % (95 % Wilson band)".into(),
            series,
            hlines: vec![("90 %".into(), 100.0 * WALK_RATE_FLOOR)],
            y_range: Some(0.0..104.0),
            legend: if panels.is_empty() {
                Legend::LowerMiddle
            } else {
                Legend::Hidden
            },
        });
    }
    let margins = if panels.is_empty() {
        None
    } else {
        let columns = if panels.len() > 1 { 2 } else { 1 };
        let figure = Figure::grid(panels, columns);
        figure.save(&out.join("margins.png"))?;
        figure.save(&out.join("margins.svg"))?;
        Some("margins.png".to_string())
    };
    let mut pairs = Vec::new();
    for (k, pair) in study.plan.pairs.iter().enumerate() {
        let xs: Vec<f32> = pair.x.values(&study.base);
        let ys: Vec<f32> = pair.y.values(&study.base);
        let maps = study
            .policies
            .iter()
            .enumerate()
            .map(|(p, policy)| {
                let mut values = vec![vec![f64::NAN; xs.len()]; ys.len()];
                for (i, point) in outcome.points.iter().enumerate() {
                    if point.group != Group::Pair(k) {
                        continue;
                    }
                    let (Some(r), [(_, x), (_, y)]) =
                        (outcome.result(p, i), point.variation.as_slice())
                    else {
                        continue;
                    };
                    let (Some(col), Some(row)) = (
                        xs.iter().position(|v| v == x),
                        ys.iter().position(|v| v == y),
                    ) else {
                        continue;
                    };
                    values[row][col] = r.walk.rate;
                }
                HeatMap {
                    title: format!("{}: walk rate, %", policy.label),
                    x_label: axis_title(pair.x.range.axis),
                    y_label: axis_title(pair.y.range.axis),
                    xs: xs.iter().map(|v| f64::from(*v)).collect(),
                    ys: ys.iter().map(|v| f64::from(*v)).collect(),
                    values,
                }
            })
            .collect();
        let maps = HeatMaps { maps };
        let stem = format!("pair-{}-{}", pair.x.range.axis, pair.y.range.axis);
        maps.save(&out.join(format!("{stem}.png")))?;
        maps.save(&out.join(format!("{stem}.svg")))?;
        pairs.push(format!("{stem}.png"));
    }
    Ok(Figures { margins, pairs })
}

/// The report: the study, the per-axis margins, the push sizes, the pairs and the grid, in
/// the order they print (each section a few lines of table code).
fn markdown(outcome: &Outcome, analysis: &Analysis, figures: &Figures) -> String {
    let study = &outcome.study;
    let labels: Vec<&str> = study.policies.iter().map(|p| p.label.as_str()).collect();
    let mut md = String::new();
    let _ = writeln!(md, "# Robustness: {}\n", labels.join(", "));
    let _ = writeln!(md, "Produced by:\n\n```\n{}\n```\n", study.command);
    let _ = writeln!(md, "| policy | file |\n|---|---|");
    for p in &study.policies {
        let _ = writeln!(md, "| {} | `{}` |", p.label, p.path.display());
    }
    let s = outcome.starts;
    let _ = writeln!(
        md,
        "\nEvery point runs {} episodes from {} distinct initial states (MATLAB's reset draws the \
         rest pose for half the seeds; the study keeps the first evaluation seeds whose draws \
         differ: {} rest pose, {} with the feet apart, {} of those also with an initial speed). \
         Every point uses the same seeds; a random push time is drawn per seed, the same at \
         every push size. An episode walks when it covers at least {WALK_DISTANCE_M} m in the \
         10 s without falling. The policies run {}. {} points ({} distinct plants: the nominal \
         value of every sweep is the nominal plant, run once), {} episodes per policy; wall time \
         {:.0} s on {}{}.\n",
        study.episodes,
        s.distinct,
        s.rest,
        s.split_feet + s.moving,
        s.moving,
        match study.board {
            super::Board::Host => "on the host (the core kernels, as on the device; no board)",
            super::Board::Sim => {
                "on the simulated MCU board (12-bit ADC, 4096-count encoders, 10-bit PWM, the \
                 link; the command lands in the period of its sample)"
            }
            super::Board::SimDelayed => {
                "on the simulated MCU board (12-bit ADC, 4096-count encoders, 10-bit PWM, the \
                 link) with a one-sample compute delay (every command lands 25 ms after its \
                 sample)"
            }
        },
        outcome.points.len(),
        outcome.distinct_plants,
        outcome.distinct_plants * study.episodes,
        outcome.wall_seconds,
        crate::machine::summary(),
        load_average().map_or(String::new(), |l| format!(", load average {l} at the end"))
    );
    if outcome.cached_plants > 0 {
        let _ = writeln!(
            md,
            "{} of the {} (policy, plant) runs were read from `cache/`, measured by an earlier \
             invocation with the same `--out` (the same policy bytes, board, plant and seeds give \
             the same episodes).\n",
            outcome.cached_plants,
            outcome.distinct_plants * study.policies.len()
        );
    }

    let _ = writeln!(md, "## Nominal plant\n");
    let _ = writeln!(
        md,
        "| policy | walk rate (95 % interval) | mean distance, m |\n|---|---|---|"
    );
    for (p, n) in analysis.nominal.iter().enumerate() {
        if let Some(n) = n {
            let _ = writeln!(
                md,
                "| {} | {} | {:.2} |",
                labels[p],
                rate_cell(&n.walk),
                n.mean_distance
            );
        }
    }

    if !analysis.axes.is_empty() {
        let _ = writeln!(md, "\n## Margins\n");
        md.push_str(&margins_markdown(outcome, analysis));
    }
    if let Some(f) = &figures.margins {
        let _ = writeln!(md, "\n![walk rate against each axis]({f})");
    }

    if !study.plan.pairs.is_empty() {
        let _ = writeln!(md, "\n## Pairs\n");
        for (k, pair) in study.plan.pairs.iter().enumerate() {
            let _ = write!(
                md,
                "{} x {}: points with a walk rate >= 90 %:",
                pair.x.range.axis, pair.y.range.axis
            );
            for (p, l) in labels.iter().enumerate() {
                let (at, all) = outcome
                    .points
                    .iter()
                    .enumerate()
                    .filter(|(_, pt)| pt.group == Group::Pair(k))
                    .filter_map(|(i, _)| outcome.result(p, i))
                    .fold((0, 0), |(a, n), r| {
                        (a + usize::from(r.walk.rate >= WALK_RATE_FLOOR), n + 1)
                    });
                let _ = write!(md, "{} {l} {at} of {all}", if p == 0 { "" } else { ";" });
            }
            let _ = writeln!(md, ".\n");
            if let Some(f) = figures.pairs.get(k) {
                let _ = writeln!(
                    md,
                    "![{} x {}]({f})\n",
                    pair.x.range.axis, pair.y.range.axis
                );
            }
        }
    }

    if !study.plan.grid.is_empty() {
        let axes: Vec<String> = study
            .plan
            .grid
            .iter()
            .map(|g| {
                format!(
                    "{} {}..{} ({} points)",
                    axis_title(g.range.axis),
                    num(f64::from(g.range.lo)),
                    num(f64::from(g.range.hi)),
                    g.points
                )
            })
            .collect();
        let _ = writeln!(md, "\n## Grid\n");
        let _ = writeln!(
            md,
            "Every combination of {}.\n\n| policy | walks over the whole grid (95 % interval) | \
             points >= 90 % | worst point |\n|---|---|---|---|",
            axes.join(" x ")
        );
        for (p, g) in analysis.grid.iter().enumerate() {
            let _ = writeln!(
                md,
                "| {} | {} | {} of {} | `{}`: {} |",
                labels[p],
                rate_cell(&g.pooled),
                g.points_at_floor,
                g.points,
                g.worst.0,
                rate_cell(&g.worst.1)
            );
        }
    }
    let _ = writeln!(
        md,
        "\nData: `points.csv` (one line per policy and point, with the interval), `episodes.csv` \
         (every episode), `robustness.json` (the request, the seeds, every figure above)."
    );
    md
}

/// The margins table (axes by side, policies side by side) with its explanation, and the
/// table of the push sizes that halve the walk rate: the core of the report, also quoted by
/// the Task 13 report.
pub fn margins_markdown(outcome: &Outcome, analysis: &Analysis) -> String {
    let study = &outcome.study;
    let labels: Vec<&str> = study.policies.iter().map(|p| p.label.as_str()).collect();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "The margin on one side of an axis is the largest swept deviation from the nominal \
             value up to which every swept point walks in at least 90 % of its episodes (so it is \
             known to the sweep's step: the next point falls short); in brackets the same rule on \
             the lower and upper ends of each point's 95 % Wilson interval. {} `>=` marks a \
             margin that reaches the end of the sweep.\n",
        match min_walks_for_floor(study.episodes) {
            Some(k) => format!(
                "With {} episodes a point's lower end reaches 90 % from {k} walks on.",
                study.episodes
            ),
            None => format!(
                "With {n} episodes even {n} walks of {n} leave the lower end at {}, so the \
                     lower margins are `none` (at least 35 episodes lift it to 90 %).",
                pct(Rate::new(study.episodes, study.episodes).lo),
                n = study.episodes
            ),
        }
    );
    let _ = write!(md, "| axis | nominal | side |");
    for l in &labels {
        let _ = write!(md, " {l} |");
    }
    let _ = writeln!(md, "\n|---|---|---|{}", "---|".repeat(labels.len()));
    for a in &analysis.axes {
        let Some(nominal) = a.nominal else { continue };
        for side in [Side::Below, Side::Above] {
            let cells: Vec<String> = a
                .margins
                .iter()
                .map(|ms| {
                    ms.iter()
                        .find(|m| m.side == side)
                        .map_or("-".to_string(), |m| margin_cell(m, nominal))
                })
                .collect();
            if cells.iter().all(|c| c == "-") {
                continue;
            }
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} |",
                axis_title(a.axis),
                num(nominal),
                side_name(a.axis, side),
                cells.join(" | ")
            );
        }
    }
    let half: Vec<&AxisMargins> = analysis
        .axes
        .iter()
        .filter(|a| a.axis == Axis::Push)
        .collect();
    for a in half {
        let _ = writeln!(
            md,
            "\nThe smallest push that brings the walk rate below 50 % (none: not within the \
                 sweep):\n"
        );
        let _ = write!(md, "| direction |");
        for l in &labels {
            let _ = write!(md, " {l} |");
        }
        let _ = writeln!(md, "\n|---|{}", "---|".repeat(labels.len()));
        for side in [Side::Below, Side::Above] {
            let cells: Vec<String> = a
                .half
                .iter()
                .map(|h| {
                    h.iter()
                        .find(|(s, _)| *s == side)
                        .map_or("-".into(), |(_, v)| {
                            v.map_or("none".into(), |v| format!("{} N s", num(v)))
                        })
                })
                .collect();
            let _ = writeln!(
                md,
                "| {} | {} |",
                side_name(Axis::Push, side),
                cells.join(" | ")
            );
        }
    }
    md
}

/// The 1-minute load average (`/proc/loadavg`), when the system has one.
fn load_average() -> Option<String> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    text.split_whitespace().next().map(str::to_string)
}

/// The fewest walks out of `n` whose Wilson lower end reaches the floor; `None` if even `n`
/// of `n` does not.
fn min_walks_for_floor(n: usize) -> Option<usize> {
    (0..=n).find(|&k| Rate::new(k, n).lo >= WALK_RATE_FLOOR)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_never_print_across_the_floor() {
        assert_eq!(pct(5176.0 / 5760.0), "89.9 %");
        assert_eq!(pct(0.9), "90 %");
        assert_eq!(pct(0.904), "90 %");
        assert_eq!(pct(0.8996), "89.96 %");
        assert_eq!(pct(0.89999), "89.999 %");
        assert_eq!(pct(37.0 / 40.0), "92 %");
        assert_eq!(pct(0.0), "0 %");
    }

    #[test]
    fn cells_say_what_the_margin_is() {
        let m = Margin {
            side: Side::Above,
            estimate: Some(0.2),
            lower: None,
            upper: Some(0.4),
            swept: 0.4,
        };
        assert_eq!(margin_cell(&m, 1.0), "0.2 (to 1.2; 95 %: none to >= 0.4)");
        assert_eq!(min_walks_for_floor(20), None);
        assert_eq!(min_walks_for_floor(50), Some(50));
        assert_eq!(min_walks_for_floor(100), Some(96));
        assert_eq!(num(0.0500001), "0.05");
    }
}
