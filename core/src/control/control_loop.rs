//! The control loop, independent of the board: read sensors, check the observation, run the
//! controller, saturate, write actuators, and account for time.

use serde::{Deserialize, Serialize};

use super::hal::{Actuators, Clock, SensorFault, Sensors};

/// A feedback controller: observation in, action out. The policy of a trained actor, a
/// linear state feedback, a test double.
pub trait Controller<const OBS: usize, const ACT: usize> {
    /// Computes the action for `obs` and writes every element of `action`.
    ///
    /// The loop calls it only with finite observations within [`LoopConfig::obs_limit`]. The
    /// output MAY leave `[-1, 1]` or be non-finite: the loop saturates it, and replaces a
    /// non-finite one by the safe action.
    fn act(&mut self, obs: &[f32; OBS], action: &mut [f32; ACT]);
}

impl<const OBS: usize, const ACT: usize, C: Controller<OBS, ACT> + ?Sized> Controller<OBS, ACT>
    for &mut C
{
    fn act(&mut self, obs: &[f32; OBS], action: &mut [f32; ACT]) {
        (**self).act(obs, action)
    }
}

/// What the loop writes when it cannot trust the policy's input or output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SafeAction {
    /// Zero: no torque. Right for a plant that is safe when unactuated.
    Zero,
    /// Hold the last good action for up to `max_steps` consecutive bad steps, then zero. Rides
    /// out a single lost frame without a torque step, and still stops a plant whose sensors
    /// are gone for good.
    HoldLast {
        /// Consecutive bad steps that hold the last action before the loop switches to zero.
        max_steps: u16,
    },
}

impl Default for SafeAction {
    /// Hold the last action for 4 steps (100 ms at the biped's Ts of 25 ms), then zero.
    fn default() -> Self {
        Self::HoldLast { max_steps: 4 }
    }
}

/// Why a step produced the safe action instead of the policy's.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SafeReason {
    /// No fresh measurement at the sample instant (frame lost, late or corrupted).
    MissingObservation,
    /// A sensor reported a failure.
    SensorDropout,
    /// An observation element was NaN or infinite.
    NonFiniteObservation,
    /// An observation element's magnitude exceeded [`LoopConfig::obs_limit`].
    ObservationOutOfRange,
    /// The controller returned a NaN or infinite action element.
    NonFiniteAction,
}

impl core::fmt::Display for SafeReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::MissingObservation => "no fresh observation",
            Self::SensorDropout => "sensor dropout",
            Self::NonFiniteObservation => "non-finite observation",
            Self::ObservationOutOfRange => "observation out of range",
            Self::NonFiniteAction => "non-finite action",
        })
    }
}

/// Settings of a [`ControlLoop`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoopConfig {
    /// What to write on a bad step.
    pub safe_action: SafeAction,
    /// Largest magnitude an observation element may have, in the plant's units; above it the
    /// step is bad ([`SafeReason::ObservationOutOfRange`]). Default `1e6`: only absurd values.
    pub obs_limit: f32,
    /// Deadline of a step after its release (sample instant), clock ticks; a step that ends
    /// later is an overrun. 0 turns overrun accounting off. Default 0.
    pub deadline_ticks: u64,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            safe_action: SafeAction::default(),
            obs_limit: 1e6,
            deadline_ticks: 0,
        }
    }
}

/// Counters and timing of a [`ControlLoop`]. Times are in ticks of the loop's [`Clock`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoopStats {
    /// Steps run.
    pub steps: u32,
    /// Steps whose action came from the controller.
    pub policy_steps: u32,
    /// Safe steps: no fresh observation.
    pub missing: u32,
    /// Safe steps: sensor dropout.
    pub dropout: u32,
    /// Safe steps: non-finite observation.
    pub nonfinite_obs: u32,
    /// Safe steps: observation out of range.
    pub out_of_range: u32,
    /// Safe steps: non-finite controller output.
    pub nonfinite_action: u32,
    /// Safe steps that held the last good action.
    pub held: u32,
    /// Safe steps that wrote zero.
    pub zeroed: u32,
    /// Action elements the loop clipped to `[-1, 1]`.
    pub saturated: u32,
    /// Steps that ended after their deadline.
    pub overruns: u32,
    /// Longest step, from reading the clock before the sensors to after the actuators.
    pub worst_ticks: u64,
    /// Longest step whose action came from the controller (the policy's worst case).
    pub worst_policy_ticks: u64,
    /// Sum of all step durations.
    pub total_ticks: u64,
    /// Sum of the durations of the steps whose action came from the controller.
    pub policy_ticks: u64,
    /// Longest delay from a release to the start of its step.
    pub worst_latency_ticks: u64,
}

impl LoopStats {
    /// All safe steps.
    pub fn safe_steps(&self) -> u32 {
        self.steps - self.policy_steps
    }

    /// The same counters with every field at its maximum: the longest encoding.
    #[cfg(test)]
    pub(crate) fn saturated_for_tests() -> Self {
        Self {
            steps: u32::MAX,
            policy_steps: u32::MAX,
            missing: u32::MAX,
            dropout: u32::MAX,
            nonfinite_obs: u32::MAX,
            out_of_range: u32::MAX,
            nonfinite_action: u32::MAX,
            held: u32::MAX,
            zeroed: u32::MAX,
            saturated: u32::MAX,
            overruns: u32::MAX,
            worst_ticks: u64::MAX,
            worst_policy_ticks: u64::MAX,
            total_ticks: u64::MAX,
            policy_ticks: u64::MAX,
            worst_latency_ticks: u64::MAX,
        }
    }

    fn count_safe(&mut self, reason: SafeReason) {
        let counter = match reason {
            SafeReason::MissingObservation => &mut self.missing,
            SafeReason::SensorDropout => &mut self.dropout,
            SafeReason::NonFiniteObservation => &mut self.nonfinite_obs,
            SafeReason::ObservationOutOfRange => &mut self.out_of_range,
            SafeReason::NonFiniteAction => &mut self.nonfinite_action,
        };
        *counter = counter.saturating_add(1);
    }
}

/// What one step did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepReport {
    /// `None`: the controller's action; `Some(reason)`: the safe action, and why.
    pub safe: Option<SafeReason>,
    /// Duration of the step, clock ticks.
    pub ticks: u64,
    /// The step ended after its deadline.
    pub overrun: bool,
}

/// A controller in a loop with safety checks and time accounting.
///
/// Each [`ControlLoop::step`]:
/// 1. reads the clock, then the sensors into the observation buffer;
/// 2. checks the observation: a sensor fault, a NaN/Inf element or one beyond
///    [`LoopConfig::obs_limit`] makes the step bad;
/// 3. otherwise runs the controller, rejects a non-finite output (bad step) and clips every
///    element to `[-1, 1]`;
/// 4. on a bad step writes the [`SafeAction`] instead;
/// 5. writes the actuators, reads the clock, and counts the duration, the latency after the
///    release and an overrun of the deadline.
///
/// The loop never stops on bad input: every step writes an action.
pub struct ControlLoop<C, const OBS: usize, const ACT: usize> {
    controller: C,
    config: LoopConfig,
    obs: [f32; OBS],
    action: [f32; ACT],
    last_good: [f32; ACT],
    bad_run: u32,
    stats: LoopStats,
}

impl<C: Controller<OBS, ACT>, const OBS: usize, const ACT: usize> ControlLoop<C, OBS, ACT> {
    /// A loop around `controller`; the last good action starts at zero.
    pub const fn new(controller: C, config: LoopConfig) -> Self {
        Self {
            controller,
            config,
            obs: [0.0; OBS],
            action: [0.0; ACT],
            last_good: [0.0; ACT],
            bad_run: 0,
            stats: LoopStats {
                steps: 0,
                policy_steps: 0,
                missing: 0,
                dropout: 0,
                nonfinite_obs: 0,
                out_of_range: 0,
                nonfinite_action: 0,
                held: 0,
                zeroed: 0,
                saturated: 0,
                overruns: 0,
                worst_ticks: 0,
                worst_policy_ticks: 0,
                total_ticks: 0,
                policy_ticks: 0,
                worst_latency_ticks: 0,
            },
        }
    }

    /// Runs one step released at `release` (clock ticks: the sample instant it belongs to).
    pub fn step(
        &mut self,
        release: u64,
        clock: &impl Clock,
        sensors: &mut impl Sensors<OBS>,
        actuators: &mut impl Actuators<ACT>,
    ) -> StepReport {
        let start = clock.now();
        let safe = match sensors.read(&mut self.obs) {
            Err(SensorFault::Missing) => Some(SafeReason::MissingObservation),
            Err(SensorFault::Dropout) => Some(SafeReason::SensorDropout),
            Ok(()) => self.check_observation().or_else(|| self.run_controller()),
        };
        match safe {
            None => {
                self.last_good = self.action;
                self.bad_run = 0;
            }
            Some(reason) => self.write_safe_action(reason),
        }
        actuators.write(&self.action);
        let end = clock.now();
        self.account(release, start, end, safe)
    }

    fn check_observation(&self) -> Option<SafeReason> {
        // One pass when all is well: with a finite limit, `|x| <= limit` fails for every NaN,
        // infinity and value out of range. Compared as bits (for floats of the same sign, and
        // NaN above infinity, their order), one instruction a value fewer than a float compare.
        let limit = self.config.obs_limit;
        if limit.is_finite() && limit >= 0.0 {
            // `abs`: -0.0 is a limit too, whose bits have the sign set.
            let limit_bits = limit.abs().to_bits();
            if self
                .obs
                .iter()
                .all(|x| x.to_bits() & 0x7FFF_FFFF <= limit_bits)
            {
                return None;
            }
        }
        if self.obs.iter().any(|x| !x.is_finite()) {
            Some(SafeReason::NonFiniteObservation)
        } else if self.obs.iter().any(|x| x.abs() > self.config.obs_limit) {
            Some(SafeReason::ObservationOutOfRange)
        } else {
            None
        }
    }

    fn run_controller(&mut self) -> Option<SafeReason> {
        self.controller.act(&self.obs, &mut self.action);
        if self.action.iter().any(|a| !a.is_finite()) {
            return Some(SafeReason::NonFiniteAction);
        }
        for a in &mut self.action {
            if a.abs() > 1.0 {
                *a = a.clamp(-1.0, 1.0);
                self.stats.saturated = self.stats.saturated.saturating_add(1);
            }
        }
        None
    }

    fn write_safe_action(&mut self, reason: SafeReason) {
        self.stats.count_safe(reason);
        self.bad_run = self.bad_run.saturating_add(1);
        let hold = match self.config.safe_action {
            SafeAction::Zero => false,
            SafeAction::HoldLast { max_steps } => self.bad_run <= u32::from(max_steps),
        };
        if hold {
            self.action = self.last_good;
            self.stats.held = self.stats.held.saturating_add(1);
        } else {
            self.action = [0.0; ACT];
            self.stats.zeroed = self.stats.zeroed.saturating_add(1);
        }
    }

    fn account(
        &mut self,
        release: u64,
        start: u64,
        end: u64,
        safe: Option<SafeReason>,
    ) -> StepReport {
        let ticks = end.saturating_sub(start);
        let deadline = self.config.deadline_ticks;
        let overrun = deadline > 0 && end.saturating_sub(release) > deadline;
        let s = &mut self.stats;
        s.steps = s.steps.saturating_add(1);
        s.total_ticks = s.total_ticks.saturating_add(ticks);
        s.worst_ticks = s.worst_ticks.max(ticks);
        s.worst_latency_ticks = s.worst_latency_ticks.max(start.saturating_sub(release));
        if safe.is_none() {
            s.policy_steps = s.policy_steps.saturating_add(1);
            s.policy_ticks = s.policy_ticks.saturating_add(ticks);
            s.worst_policy_ticks = s.worst_policy_ticks.max(ticks);
        }
        if overrun {
            s.overruns = s.overruns.saturating_add(1);
        }
        StepReport {
            safe,
            ticks,
            overrun,
        }
    }

    /// The action written by the last step (zero before the first).
    pub fn action(&self) -> &[f32; ACT] {
        &self.action
    }

    /// Counters since creation or the last [`ControlLoop::reset`].
    pub fn stats(&self) -> &LoopStats {
        &self.stats
    }

    /// The settings.
    pub fn config(&self) -> &LoopConfig {
        &self.config
    }

    /// Replaces the settings, zeroes the counters and the last good action: a fresh session.
    pub fn reset(&mut self, config: LoopConfig) {
        self.config = config;
        self.action = [0.0; ACT];
        self.last_good = [0.0; ACT];
        self.bad_run = 0;
        self.stats = LoopStats::default();
    }

    /// The controller.
    pub fn controller(&self) -> &C {
        &self.controller
    }

    /// The controller, mutably (e.g. to reset its internal state between episodes).
    pub fn controller_mut(&mut self) -> &mut C {
        &mut self.controller
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::cell::Cell;

    /// `action = gain * obs[0]` on every element.
    struct Gain(f32);
    impl Controller<2, 2> for Gain {
        fn act(&mut self, obs: &[f32; 2], action: &mut [f32; 2]) {
            *action = [self.0 * obs[0]; 2];
        }
    }

    /// A clock that moves `per_read` ticks every time it is read.
    struct StepClock {
        now: Cell<u64>,
        per_read: u64,
    }
    impl Clock for StepClock {
        fn hz(&self) -> u32 {
            1_000_000
        }
        fn now(&self) -> u64 {
            let t = self.now.get();
            self.now.set(t + self.per_read);
            t
        }
    }

    struct Script(std::vec::Vec<Result<[f32; 2], SensorFault>>);
    impl Sensors<2> for Script {
        fn read(&mut self, obs: &mut [f32; 2]) -> Result<(), SensorFault> {
            *obs = self.0.remove(0)?;
            Ok(())
        }
    }

    #[derive(Default)]
    struct Log(std::vec::Vec<[f32; 2]>);
    impl Actuators<2> for Log {
        fn write(&mut self, action: &[f32; 2]) {
            self.0.push(*action);
        }
    }

    #[test]
    fn the_observation_check_names_the_same_reason_for_any_limit() {
        // The reason the two plain checks give (any non-finite element first, then any beyond
        // the limit), against what the step reports, for limits the bit compare handles and
        // those it leaves to the plain checks.
        let values = [
            0.0,
            -0.0,
            10.0,
            -10.0,
            f32::from_bits(10.0f32.to_bits() + 1),
            1e30,
            f32::MIN_POSITIVE,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
        ];
        let limits = [10.0, 0.0, -0.0, -1.0, f32::MAX, f32::INFINITY, f32::NAN];
        for &limit in &limits {
            for &a in &values {
                for &b in &values {
                    let obs = [a, b];
                    let expected = if obs.iter().any(|x| !x.is_finite()) {
                        Some(SafeReason::NonFiniteObservation)
                    } else if obs.iter().any(|x| x.abs() > limit) {
                        Some(SafeReason::ObservationOutOfRange)
                    } else {
                        None
                    };
                    let config = LoopConfig {
                        obs_limit: limit,
                        ..LoopConfig::default()
                    };
                    let (_, reports, _) = run(config, Gain(0.0), vec![Ok(obs)]);
                    assert_eq!(reports[0].safe, expected, "limit {limit}, obs {obs:?}");
                }
            }
        }
    }

    fn run(
        config: LoopConfig,
        controller: Gain,
        inputs: std::vec::Vec<Result<[f32; 2], SensorFault>>,
    ) -> (
        std::vec::Vec<[f32; 2]>,
        std::vec::Vec<StepReport>,
        LoopStats,
    ) {
        let clock = StepClock {
            now: Cell::new(0),
            per_read: 10,
        };
        let mut l = ControlLoop::<_, 2, 2>::new(controller, config);
        let mut sensors = Script(inputs);
        let mut log = Log::default();
        let n = sensors.0.len();
        let reports = (0..n)
            .map(|k| l.step(100 * k as u64, &clock, &mut sensors, &mut log))
            .collect();
        (log.0, reports, *l.stats())
    }

    #[test]
    fn good_steps_run_the_controller_and_saturate() {
        let (out, reports, stats) = run(
            LoopConfig::default(),
            Gain(2.0),
            vec![Ok([0.25, 0.0]), Ok([3.0, 0.0]), Ok([-1.0, 0.0])],
        );
        assert_eq!(out, [[0.5, 0.5], [1.0, 1.0], [-1.0, -1.0]]);
        assert!(reports.iter().all(|r| r.safe.is_none()));
        assert_eq!((stats.policy_steps, stats.saturated), (3, 4));
    }

    #[test]
    fn bad_input_holds_the_last_action_then_zeroes_and_the_loop_recovers() {
        let config = LoopConfig {
            safe_action: SafeAction::HoldLast { max_steps: 2 },
            ..LoopConfig::default()
        };
        let (out, reports, stats) = run(
            config,
            Gain(1.0),
            vec![
                Ok([0.5, 0.0]),
                Ok([f32::NAN, 0.0]),
                Err(SensorFault::Missing),
                Err(SensorFault::Dropout),
                Ok([0.0, f32::INFINITY]),
                Ok([-0.25, 0.0]),
            ],
        );
        assert_eq!(
            out,
            [
                [0.5, 0.5],
                [0.5, 0.5],
                [0.5, 0.5],
                [0.0, 0.0],
                [0.0, 0.0],
                [-0.25, -0.25]
            ]
        );
        let reasons: std::vec::Vec<_> = reports.iter().map(|r| r.safe).collect();
        assert_eq!(
            reasons,
            [
                None,
                Some(SafeReason::NonFiniteObservation),
                Some(SafeReason::MissingObservation),
                Some(SafeReason::SensorDropout),
                Some(SafeReason::NonFiniteObservation),
                None
            ]
        );
        assert_eq!(
            (stats.nonfinite_obs, stats.missing, stats.dropout),
            (2, 1, 1)
        );
        assert_eq!((stats.held, stats.zeroed, stats.safe_steps()), (2, 2, 4));
    }

    #[test]
    fn zero_safe_action_writes_zero_at_once() {
        let config = LoopConfig {
            safe_action: SafeAction::Zero,
            ..LoopConfig::default()
        };
        let (out, _, _) = run(
            config,
            Gain(1.0),
            vec![Ok([0.5, 0.0]), Err(SensorFault::Missing)],
        );
        assert_eq!(out[1], [0.0, 0.0]);
    }

    #[test]
    fn non_finite_or_out_of_range_values_never_reach_the_actuators() {
        let config = LoopConfig {
            obs_limit: 10.0,
            ..LoopConfig::default()
        };
        let (out, reports, stats) = run(
            config,
            Gain(f32::INFINITY),
            vec![Ok([1.0, 0.0]), Ok([0.0, 11.0])],
        );
        assert!(out.iter().flatten().all(|a| a.is_finite()));
        assert_eq!(reports[0].safe, Some(SafeReason::NonFiniteAction));
        assert_eq!(reports[1].safe, Some(SafeReason::ObservationOutOfRange));
        assert_eq!((stats.nonfinite_action, stats.out_of_range), (1, 1));
    }

    #[test]
    fn time_is_accounted_and_late_steps_are_overruns() {
        // Each step reads the clock twice, 10 ticks apart, and step k is released at 100 k:
        // step 0 ends 10 ticks after its release, within a 15 tick deadline...
        let config = LoopConfig {
            deadline_ticks: 15,
            ..LoopConfig::default()
        };
        let (_, reports, stats) = run(config, Gain(1.0), vec![Ok([0.0, 0.0]); 3]);
        assert!(reports.iter().all(|r| r.ticks == 10 && !r.overrun));
        assert_eq!((stats.worst_ticks, stats.total_ticks), (10, 30));
        // ...and beyond a 5 tick one.
        let config = LoopConfig {
            deadline_ticks: 5,
            ..LoopConfig::default()
        };
        let (_, reports, stats) = run(config, Gain(1.0), vec![Ok([0.0, 0.0]); 1]);
        assert!(reports[0].overrun);
        assert_eq!(stats.overruns, 1);
    }

    #[test]
    fn reset_starts_a_fresh_session() {
        let clock = StepClock {
            now: Cell::new(0),
            per_read: 1,
        };
        let mut l = ControlLoop::<_, 2, 2>::new(Gain(1.0), LoopConfig::default());
        let mut log = Log::default();
        l.step(0, &clock, &mut Script(vec![Ok([0.5, 0.0])]), &mut log);
        l.reset(LoopConfig::default());
        l.step(
            0,
            &clock,
            &mut Script(vec![Err(SensorFault::Missing)]),
            &mut log,
        );
        assert_eq!(log.0[1], [0.0, 0.0], "no action held across sessions");
        assert_eq!(l.stats().steps, 1);
    }
}
