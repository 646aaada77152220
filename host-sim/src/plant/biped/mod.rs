//! The walking biped of Task 13: a planar rapier2d counterpart of MATLAB's Simscape robot
//! (`rlWalkingBipedRobot`), behind the [`Env`] interface.
//!
//! - Model: torso, and per leg a thigh, shin and foot; six actuated revolute joints with MATLAB's
//!   geometry, masses, limits and damping ([`model`]); options in [`BipedOptions`].
//! - Action (6, in `[-1, 1]`): `[R_ankle, R_knee, R_hip, L_ankle, L_knee, L_hip]`; torque
//!   `max_torque x action` (3 N m), through a first-order lag of 0.01 s.
//! - Observation: see [`obs`] (23 elements, 25 with the foot contact flags).
//! - Reward: `r = v_x - 50 zhat^2 + 25 Ts/Tf - 0.02 sum(u_{t-1}^2)`, `zhat = z - z0` in metres,
//!   `u_{t-1}` the action applied during the step (MATLAB's unit-delayed action).
//! - Termination ([`Termination`]): torso height < 0.1 m, `|pitch| >= pi/4`, or a physics fault.
//!   Truncation after `Tf / Ts` = 400 steps.
//! - Reset: MATLAB's `walkerResetFcn` ([`InitialState::walker_reset`]), seeded from
//!   [`Env::reset`]'s seed; restores a cloned pristine world, so it is cheap and exact.
//! - Disturbances ([`BipedOptions`]): a push (a horizontal impulse on the torso at a given or a
//!   seeded random time), sensor noise and bias, an actuator delay, besides the physical
//!   parameters; [`Env::vary`] rebuilds the plant with a variation of them
//!   ([`crate::plant::variation`]). The defaults have none.
//!
//! docs/biped.md has the parameter table next to MATLAB's and the reasons for the physics
//! settings.

use std::f32::consts::FRAC_PI_4;

use rand_core::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use rapier2d::prelude::*;
use serde::Serialize;

use crate::plant::{Axis, Env, EnvError, EnvSpec, Step, check_step_args};

pub mod controller;
pub mod draw;
pub mod flags;
pub mod model;
pub mod options;
pub mod reset;

pub use controller::{Controller, RandomController, StandingPd, ZeroTorque};
pub use flags::PlantFlags;
pub use model::LegAngles;
pub use options::{BipedOptions, PushTime};
pub use reset::InitialState;

use model::{
    ANKLE_IN_FOOT, CONTACT_RADIUS, FOOT_X, HIP_IN_TORSO, Handles, LEFT, RIGHT, SHIN_LENGTH,
    THIGH_LENGTH, World, Z0,
};

/// Control period Ts, s (MATLAB `Ts`).
pub const SAMPLE_TIME: f32 = 0.025;
/// The episode terminates when the torso centre is lower than this above the ground, m.
pub const HEIGHT_LIMIT: f32 = 0.1;
/// The episode terminates when `|pitch|` reaches this, rad.
pub const PITCH_LIMIT: f32 = FRAC_PI_4;
/// Scale of the height observation, m: `(z - z0) / 0.05`.
pub const HEIGHT_SCALE: f32 = 0.05;
/// Number of actuated joints (action elements).
pub const N_JOINTS: usize = 6;
/// Joint names in action order.
pub const JOINT_NAMES: [&str; N_JOINTS] = [
    "right_ankle",
    "right_knee",
    "right_hip",
    "left_ankle",
    "left_knee",
    "left_hip",
];

/// Positions of the observation elements. Angles in MATLAB's sign (see [`model`]), SI units.
///
/// | index | element | unit |
/// |---|---|---|
/// | 0 | torso height `(z - z0) / 0.05`, `z0` = 0.21 m | - |
/// | 1, 2 | torso velocity forward `v_x`, vertical `v_z` | m/s |
/// | 3, 4 | torso pitch (positive = leaning forward), pitch rate | rad, rad/s |
/// | 5 + 2j, 6 + 2j | angle and speed of joint j (action order) | rad, rad/s |
/// | 17..23 | the action applied during the last step | - |
/// | 23, 24 | right, left foot carried load during the last step (0/1), if enabled | - |
pub mod obs {
    /// Torso height, `(z - z0) / 0.05`.
    pub const HEIGHT: usize = 0;
    /// Torso forward velocity, m/s.
    pub const VX: usize = 1;
    /// Torso vertical velocity, m/s.
    pub const VZ: usize = 2;
    /// Torso pitch, rad.
    pub const PITCH: usize = 3;
    /// Torso pitch rate, rad/s.
    pub const PITCH_RATE: usize = 4;
    /// First of the previous action's six elements.
    pub const PREV_ACTION: usize = 17;
    /// First of the two foot contact flags (when enabled).
    pub const CONTACT: usize = 23;
    /// Length without the contact flags.
    pub const LEN: usize = 23;
    /// Length with the contact flags.
    pub const LEN_WITH_CONTACT: usize = 25;

    /// Index of joint `j`'s angle, rad.
    pub const fn joint_angle(j: usize) -> usize {
        5 + 2 * j
    }

    /// Index of joint `j`'s speed, rad/s.
    pub const fn joint_speed(j: usize) -> usize {
        6 + 2 * j
    }
}

/// Xored into a reset seed for the stream of the episode's disturbances (push time, bias
/// signs), so that they leave the reset draw and the sensor noise of that seed as they are.
pub const DISTURBANCE_STREAM: u64 = 0xD157_0A8B_A11C_E5ED;

/// A joint this far past its limit means the simulation broke down, rad.
pub const FAULT_LIMIT_EXCESS: f32 = 0.5;
/// A joint's two anchors this far apart means the simulation broke down, m.
pub const FAULT_SEPARATION: f32 = 0.01;
/// A speed above this (rad/s or m/s) means the simulation broke down.
pub const FAULT_SPEED: f32 = 1000.0;

/// Why an episode ended before its time limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Termination {
    /// The torso centre came lower than [`HEIGHT_LIMIT`] above the ground (a fall).
    Height,
    /// `|pitch|` reached [`PITCH_LIMIT`].
    Pitch,
    /// The simulation broke down; the observation is the last healthy one and the reward 0.
    PhysicsFault(Fault),
}

/// How the simulation broke down.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub enum Fault {
    /// rapier found a non-finite pose and quarantined (disabled) a body.
    Quarantined,
    /// A state element, a contact force or a metric is NaN or infinite.
    NonFinite,
    /// A state no healthy simulation reaches: a joint [`FAULT_LIMIT_EXCESS`] past its limit,
    /// anchors [`FAULT_SEPARATION`] apart or a speed above [`FAULT_SPEED`].
    Unphysical,
}

impl Termination {
    /// A short name for tables and CSV files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Height => "height",
            Self::Pitch => "pitch",
            Self::PhysicsFault(Fault::Quarantined) => "fault_quarantined",
            Self::PhysicsFault(Fault::NonFinite) => "fault_non_finite",
            Self::PhysicsFault(Fault::Unphysical) => "fault_unphysical",
        }
    }
}

/// The true (noise-free) state of the robot.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct BipedState {
    /// Torso centre, forward position, m.
    pub x: f32,
    /// Torso centre height above the ground under it, m.
    pub z: f32,
    /// Torso forward velocity, m/s.
    pub vx: f32,
    /// Torso vertical velocity, m/s.
    pub vz: f32,
    /// Torso pitch, rad (positive = leaning forward).
    pub pitch: f32,
    /// Torso pitch rate, rad/s.
    pub pitch_rate: f32,
    /// Joint angles in action order, rad (MATLAB sign).
    pub joint_angle: [f32; N_JOINTS],
    /// Joint speeds in action order, rad/s.
    pub joint_speed: [f32; N_JOINTS],
}

impl BipedState {
    fn is_finite(&self) -> bool {
        [
            self.x,
            self.z,
            self.vx,
            self.vz,
            self.pitch,
            self.pitch_rate,
        ]
        .iter()
        .chain(&self.joint_angle)
        .chain(&self.joint_speed)
        .all(|v| v.is_finite())
    }

    fn fastest(&self) -> f32 {
        [self.vx, self.vz, self.pitch_rate]
            .iter()
            .chain(&self.joint_speed)
            .fold(0.0, |m, v| m.max(v.abs()))
    }

    /// How far the joint furthest outside its limits is past them, rad (0 inside).
    pub fn limit_excess(&self) -> f32 {
        let limits = [model::ANKLE_LIMITS, model::KNEE_LIMITS, model::HIP_LIMITS];
        let mut worst = 0.0_f32;
        for (j, q) in self.joint_angle.iter().enumerate() {
            let [lo, hi] = limits[j % 3];
            worst = worst.max(lo - q).max(q - hi);
        }
        worst
    }
}

/// Where a body is: its centre and its angle (MATLAB sign: positive = rotated clockwise in the
/// side view, x forward to the right, z up).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct BodyPose {
    /// Centre, forward, m.
    pub x: f32,
    /// Centre, up, m (world frame, not above the local ground).
    pub z: f32,
    /// Angle, rad.
    pub angle: f32,
}

/// The pose of every body, `[right, left]` per leg.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Poses {
    /// Torso.
    pub torso: BodyPose,
    /// Thighs.
    pub thigh: [BodyPose; 2],
    /// Shins.
    pub shin: [BodyPose; 2],
    /// Feet.
    pub foot: [BodyPose; 2],
}

/// What the last control step measured, for rendering and evaluation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StepReport {
    /// Control steps since the reset.
    pub step: usize,
    /// Simulated time since the reset, s.
    pub time: f32,
    /// Forward distance of the torso since the reset, m.
    pub distance: f32,
    /// Reward of this step.
    pub reward: f32,
    /// Sum of rewards since the reset.
    pub episode_return: f32,
    /// Why the episode ended at this step, if it did.
    pub termination: Option<Termination>,
    /// The episode hit its time limit at this step.
    pub truncated: bool,
    /// Right and left foot carried load during this step.
    pub foot_contact: [bool; 2],
    /// Mean normal ground force on the right and left foot over this step, N.
    pub foot_force: [f32; 2],
    /// Largest gap between the two anchors of any joint over this step's physics steps, m.
    pub joint_separation: f32,
    /// Deepest penetration of a foot into the ground over this step's physics steps, m.
    pub foot_penetration: f32,
    /// Furthest any joint went past its limit at the end of this step, rad.
    pub joint_limit_excess: f32,
    /// The action applied (clamped to `[-1, 1]`).
    pub action: [f32; N_JOINTS],
    /// Joint torques at the end of the step (after the lag), N m, MATLAB sign.
    pub torque: [f32; N_JOINTS],
    /// Horizontal impulse of the push applied during this step, N s (0 without one).
    pub push: f32,
}

/// The biped plant. Build with [`Biped::new`], then [`Env::reset`] and [`Env::step`].
pub struct Biped {
    /// The options the plant was built with: what [`Env::vary`] varies.
    base: BipedOptions,
    /// The options in force (`base` unless varied).
    options: BipedOptions,
    spec: EnvSpec,
    params: IntegrationParameters,
    gravity: Vector,
    handles: Handles,
    /// Multibody link id and generalized-velocity index of each joint, action order.
    link_id: [usize; N_JOINTS],
    dof: [usize; N_JOINTS],
    pristine: World,
    world: World,
    pipeline: PhysicsPipeline,
    rng: Pcg64Mcg,
    /// The control step (0-based) during which the push acts, when there is one.
    push_step: Option<usize>,
    /// The sensor bias of each measured observation element this episode.
    bias: [f32; obs::PREV_ACTION],
    /// Every torque command of the episode, N m, kept only with an actuator delay.
    commands: Vec<[f32; N_JOINTS]>,
    running: bool,
    steps: usize,
    x_start: f32,
    torque: [f32; N_JOINTS],
    prev_action: [f32; N_JOINTS],
    last_obs: Vec<f32>,
    report: StepReport,
}

impl Biped {
    /// Builds the robot and its world under `options` (refused with the offending field's name
    /// when out of range). Call [`Env::reset`] before stepping.
    pub fn new(options: BipedOptions) -> Result<Self, EnvError> {
        options.validate()?;
        let (world, handles) = model::build(&options);
        let mut link_id = [0; N_JOINTS];
        let mut dof = [0; N_JOINTS];
        for (j, handle) in handles.joints.iter().enumerate() {
            if let Some((mb, id)) = world.multibody_joints.get(*handle) {
                link_id[j] = id;
                dof[j] = mb.link(id).map_or(0, |l| l.assembly_id());
            }
        }
        let max_steps = (options.final_time / SAMPLE_TIME).round().max(1.0) as usize;
        let spec = EnvSpec {
            name: "biped".into(),
            observations: observation_names(options.contact_flags),
            actions: JOINT_NAMES.iter().map(|n| format!("{n}_torque")).collect(),
            sample_time: SAMPLE_TIME,
            max_steps,
        };
        let obs_len = spec.obs_dim();
        Ok(Self {
            params: model::integration_parameters(&options, SAMPLE_TIME),
            gravity: Vector::new(0.0, -options.gravity),
            base: options,
            options,
            spec,
            handles,
            link_id,
            dof,
            pristine: world.clone(),
            world,
            pipeline: PhysicsPipeline::new(),
            rng: Pcg64Mcg::seed_from_u64(0),
            push_step: None,
            bias: [0.0; obs::PREV_ACTION],
            commands: Vec::new(),
            running: false,
            steps: 0,
            x_start: 0.0,
            torque: [0.0; N_JOINTS],
            prev_action: [0.0; N_JOINTS],
            last_obs: vec![0.0; obs_len],
            report: StepReport::default(),
        })
    }

    /// The options in force: those the plant was built with, or their variation.
    pub fn options(&self) -> &BipedOptions {
        &self.options
    }

    /// The options the plant was built with (what [`Env::vary`] varies).
    pub fn base_options(&self) -> &BipedOptions {
        &self.base
    }

    /// Starts an episode from a chosen initial state (feet put on the ground) instead of the
    /// seeded MATLAB draw; `seed` drives the sensor noise. For tests and evaluations (a lean, a
    /// push). Refuses non-finite values and angles outside the joint limits.
    pub fn reset_to(
        &mut self,
        initial: &InitialState,
        seed: u64,
        obs: &mut [f32],
    ) -> Result<(), EnvError> {
        self.check_obs(obs)?;
        check_initial_state(initial)?;
        self.rng = Pcg64Mcg::seed_from_u64(seed);
        self.draw_disturbances(seed);
        self.start(initial, obs);
        Ok(())
    }

    /// Adds a velocity change to the torso (a push): `dvx`, `dvz` in m/s, `dpitch_rate` in
    /// rad/s; the joints keep their speeds. Takes effect in the next step. Non-finite values
    /// are refused.
    pub fn push(&mut self, dvx: f32, dvz: f32, dpitch_rate: f32) -> Result<(), EnvError> {
        for (name, v) in [("dvx", dvx), ("dvz", dvz), ("dpitch_rate", dpitch_rate)] {
            if !v.is_finite() {
                return Err(EnvError::InvalidOption {
                    name,
                    reason: format!("push of {v} is not finite"),
                });
            }
        }
        if self.options.fixed_torso {
            return Ok(());
        }
        if let Some((mb, _)) = self.world.multibody_joints.get_mut(self.handles.joints[0]) {
            let mut v = mb.generalized_velocity_mut();
            v[0] += dvx;
            v[1] += dvz;
            v[2] -= dpitch_rate;
        }
        Ok(())
    }

    /// Overwrites the robot's generalized velocities with NaN: the next step must end the
    /// episode with [`Termination::PhysicsFault`]. Exists to test that path; a healthy run
    /// never needs it.
    pub fn inject_fault(&mut self) {
        if let Some((mb, _)) = self.world.multibody_joints.get_mut(self.handles.joints[0]) {
            mb.generalized_velocity_mut().fill(f32::NAN);
        }
    }

    /// The true state of the robot (no sensor noise).
    pub fn state(&self) -> BipedState {
        let bodies = &self.world.bodies;
        let torso = &bodies[self.handles.torso];
        let p = torso.translation();
        let mut state = BipedState {
            x: p.x,
            z: self.height_above_ground(p.x, p.y),
            pitch: -torso.rotation().angle(),
            ..BipedState::default()
        };
        if let Some((mb, _)) = self.world.multibody_joints.get(self.handles.joints[0]) {
            let v = mb.generalized_velocity();
            if !self.options.fixed_torso && v.len() >= 3 {
                state.vx = v[0];
                state.vz = v[1];
                state.pitch_rate = -v[2];
            }
            for j in 0..N_JOINTS {
                if let Some(link) = mb.link(self.link_id[j]) {
                    state.joint_angle[j] = -link.joint().coords()[2];
                }
                state.joint_speed[j] = -v[self.dof[j]];
            }
        }
        state
    }

    /// The pose of every body.
    pub fn poses(&self) -> Poses {
        let pose = |h: RigidBodyHandle| {
            let rb = &self.world.bodies[h];
            BodyPose {
                x: rb.translation().x,
                z: rb.translation().y,
                angle: -rb.rotation().angle(),
            }
        };
        let h = &self.handles;
        Poses {
            torso: pose(h.torso),
            thigh: h.thigh.map(pose),
            shin: h.shin.map(pose),
            foot: h.foot.map(pose),
        }
    }

    /// What the last step measured (or the reset, before the first step).
    pub fn report(&self) -> &StepReport {
        &self.report
    }

    /// Kinetic plus gravitational potential energy of the robot, J (potential measured from
    /// z = 0). Link velocities come from the multibody's Jacobians and generalized velocities,
    /// which are current after a step (rapier's rigid-body velocities of links lag one step).
    pub fn mechanical_energy(&self) -> f32 {
        let Some((mb, _)) = self.world.multibody_joints.get(self.handles.joints[0]) else {
            return 0.0;
        };
        let [torso, thigh, shin, foot] = model::mass_properties(&self.options);
        let kind = |h: RigidBodyHandle| {
            let hs = &self.handles;
            if h == hs.torso {
                torso
            } else if hs.thigh.contains(&h) {
                thigh
            } else if hs.shin.contains(&h) {
                shin
            } else {
                foot
            }
        };
        let v = mb.generalized_velocity();
        let mut energy = 0.0;
        for link in mb.links() {
            let h = link.rigid_body_handle();
            let mp = kind(h);
            let vel = mb.body_jacobian(link.link_id()) * v;
            let height = self.world.bodies[h].translation().y;
            energy += 0.5 * mp.mass * (vel[0] * vel[0] + vel[1] * vel[1])
                + 0.5 * mp.inertia * vel[2] * vel[2]
                + mp.mass * self.options.gravity * height;
        }
        energy
    }

    /// Ground height at forward position `x`, m.
    pub fn ground_height(&self, x: f32) -> f32 {
        x * self.options.slope.tan()
    }

    fn height_above_ground(&self, x: f32, y: f32) -> f32 {
        y - self.ground_height(x)
    }

    fn check_obs(&self, obs: &[f32]) -> Result<(), EnvError> {
        if obs.len() != self.spec.obs_dim() {
            return Err(EnvError::ObsDims {
                expected: self.spec.obs_dim(),
                got: obs.len(),
            });
        }
        Ok(())
    }

    /// Restores the pristine world and poses it as `initial`, feet on the ground.
    fn start(&mut self, initial: &InitialState, obs: &mut [f32]) {
        self.world.clone_from(&self.pristine);
        self.pipeline = PhysicsPipeline::new();
        let torso_centre = self.place_on_ground(initial);
        let h = self.handles;
        self.world.bodies[h.torso].set_position(Pose::new(torso_centre, -initial.pitch), true);
        let fixed = self.options.fixed_torso;
        let World {
            bodies,
            multibody_joints,
            ..
        } = &mut self.world;
        if let Some((mb, _)) = multibody_joints.get_mut(h.joints[0]) {
            let mut disp = vec![0.0; mb.ndofs()];
            for j in 0..N_JOINTS {
                disp[self.dof[j]] = -joint_angle_of(initial, j);
            }
            mb.apply_displacements(&disp);
            if !fixed {
                let mut v = mb.generalized_velocity_mut();
                v[0] = initial.vx;
                v[2] = -initial.pitch_rate;
            }
            mb.forward_kinematics(bodies, true);
            mb.update_rigid_bodies(bodies, true);
        }
        self.running = true;
        self.steps = 0;
        self.torque = [0.0; N_JOINTS];
        self.prev_action = [0.0; N_JOINTS];
        self.commands.clear();
        self.x_start = torso_centre.x;
        let (contact, force) = ([false; 2], [0.0; 2]);
        let state = self.state();
        self.report = StepReport {
            foot_contact: contact,
            foot_force: force,
            joint_separation: self.joint_separation(),
            foot_penetration: self.foot_penetration(),
            joint_limit_excess: state.limit_excess(),
            ..StepReport::default()
        };
        self.write_obs(&state, contact, obs);
        self.last_obs.copy_from_slice(obs);
    }

    /// Draws the episode's disturbances from `seed`'s stream of its own (see
    /// [`DISTURBANCE_STREAM`]): the push time, then the sign of each element's sensor bias.
    fn draw_disturbances(&mut self, seed: u64) {
        let mut rng = Pcg64Mcg::seed_from_u64(seed ^ DISTURBANCE_STREAM);
        let u = reset::uniform01(&mut rng);
        let time = match self.options.push_time {
            PushTime::Random => {
                let [lo, hi] = options::PUSH_WINDOW;
                (lo + (hi - lo) * u) * self.options.final_time
            }
            PushTime::At(t) => t,
        };
        // The small excess keeps a time on a period boundary (1 s = 40 Ts) in its own period
        // despite the rounding of Ts in f32.
        self.push_step = (self.options.push_impulse != 0.0)
            .then(|| (time / SAMPLE_TIME + 1e-3).floor() as usize);
        let size = self.options.obs_bias;
        for b in &mut self.bias {
            *b = if rng.next_u32() & 1 == 0 { size } else { -size };
        }
    }

    /// The torque command that enters the lag during physics step `sub` of the current control
    /// step, with the actuator delay: the mean over that physics step of the commands issued
    /// `actuator_delay` earlier (0 before the first). The delay is counted in physics steps,
    /// rounded to 1e-4 of one, so that a whole number of them shifts the commands exactly.
    fn delayed_command(&self, sub: u32) -> [f32; N_JOINTS] {
        let per_control = f64::from(self.options.substeps);
        let delay = (f64::from(self.options.actuator_delay) / f64::from(self.params.dt) * 1e4)
            .round()
            / 1e4;
        let current = self.commands.len().saturating_sub(1) as f64;
        // The delayed physics step spans [start, start + 1) in physics steps since the reset;
        // command k holds over [k, k + 1) x per_control.
        let start = current * per_control + f64::from(sub) - delay;
        let k = (start / per_control).floor();
        let command = |k: f64| {
            if k < 0.0 {
                [0.0; N_JOINTS]
            } else {
                self.commands[k as usize]
            }
        };
        let first = command(k);
        let share = ((k + 1.0) * per_control - start).min(1.0);
        if share >= 1.0 {
            return first;
        }
        let second = command(k + 1.0);
        let share = share as f32;
        std::array::from_fn(|j| share * first[j] + (1.0 - share) * second[j])
    }

    /// Torso centre that puts the lowest foot point of `initial` on the ground (or the rig's
    /// height with a fixed torso: feet 5 cm above the ground).
    fn place_on_ground(&self, initial: &InitialState) -> Vector {
        let rest = self.pristine.bodies[self.handles.torso].translation();
        if self.options.fixed_torso {
            return Vector::new(rest.x, rest.y + 0.05);
        }
        // Body-frame chain from the torso centre (rapier angles: MATLAB's negated).
        let torso = Pose::new(Vector::ZERO, -initial.pitch);
        let mut lowest = f32::INFINITY;
        let normal = Vector::new(-self.options.slope.sin(), self.options.slope.cos());
        for leg in &initial.legs {
            let hip = torso * Pose::from_translation(Vector::new(HIP_IN_TORSO[0], HIP_IN_TORSO[1]));
            let thigh = hip
                * Pose::new(Vector::ZERO, -leg.hip)
                * Pose::from_translation(Vector::new(0.0, -THIGH_LENGTH));
            let ankle = thigh
                * Pose::new(Vector::ZERO, -leg.knee)
                * Pose::from_translation(Vector::new(0.0, -SHIN_LENGTH))
                * Pose::new(Vector::ZERO, -leg.ankle);
            let centre =
                ankle * Pose::from_translation(-Vector::new(ANKLE_IN_FOOT[0], ANKLE_IN_FOOT[1]));
            for end in [-0.5 * FOOT_X, 0.5 * FOOT_X] {
                let p = centre.transform_point(Vector::new(end, 0.0));
                lowest = lowest.min(p.dot(normal) - CONTACT_RADIUS);
            }
        }
        // Shift along the vertical so the lowest point touches the plane through the origin.
        let x = 0.0;
        let ground_at_x = self.ground_height(x);
        let shift = -lowest / self.options.slope.cos();
        Vector::new(x, ground_at_x + shift)
    }

    fn write_obs(&mut self, state: &BipedState, contact: [bool; 2], obs: &mut [f32]) {
        obs[obs::HEIGHT] = (state.z - Z0) / HEIGHT_SCALE;
        obs[obs::VX] = state.vx;
        obs[obs::VZ] = state.vz;
        obs[obs::PITCH] = state.pitch;
        obs[obs::PITCH_RATE] = state.pitch_rate;
        for j in 0..N_JOINTS {
            obs[obs::joint_angle(j)] = state.joint_angle[j];
            obs[obs::joint_speed(j)] = state.joint_speed[j];
        }
        let std = self.options.obs_noise_std;
        if std > 0.0 {
            for o in &mut obs[..obs::PREV_ACTION] {
                let n: f32 = StandardNormal.sample(&mut self.rng);
                *o += std * n;
            }
        }
        if self.options.obs_bias > 0.0 {
            for (o, b) in obs[..obs::PREV_ACTION].iter_mut().zip(&self.bias) {
                *o += b;
            }
        }
        obs[obs::PREV_ACTION..obs::PREV_ACTION + N_JOINTS].copy_from_slice(&self.prev_action);
        if self.options.contact_flags {
            obs[obs::CONTACT] = f32::from(u8::from(contact[RIGHT]));
            obs[obs::CONTACT + 1] = f32::from(u8::from(contact[LEFT]));
        }
    }

    /// Largest gap between the parent's and the child's anchor over the six joints, m.
    fn joint_separation(&self) -> f32 {
        let bodies = &self.world.bodies;
        let h = &self.handles;
        let mut worst = 0.0_f32;
        for leg in [RIGHT, LEFT] {
            let pairs = [
                (
                    h.torso,
                    HIP_IN_TORSO,
                    h.thigh[leg],
                    [0.0, 0.5 * THIGH_LENGTH],
                ),
                (
                    h.thigh[leg],
                    [0.0, -0.5 * THIGH_LENGTH],
                    h.shin[leg],
                    [0.0, 0.5 * SHIN_LENGTH],
                ),
                (
                    h.shin[leg],
                    [0.0, -0.5 * SHIN_LENGTH],
                    h.foot[leg],
                    ANKLE_IN_FOOT,
                ),
            ];
            for (parent, a1, child, a2) in pairs {
                let p1 = bodies[parent]
                    .position()
                    .transform_point(Vector::new(a1[0], a1[1]));
                let p2 = bodies[child]
                    .position()
                    .transform_point(Vector::new(a2[0], a2[1]));
                worst = worst.max((p1 - p2).length());
            }
        }
        worst
    }

    /// Deepest penetration of either foot's contact shape below the ground plane, m (0 when
    /// both are above it).
    fn foot_penetration(&self) -> f32 {
        let normal = Vector::new(-self.options.slope.sin(), self.options.slope.cos());
        let mut worst = 0.0_f32;
        for foot in self.handles.foot {
            let pose = self.world.bodies[foot].position();
            for end in [-0.5 * FOOT_X, 0.5 * FOOT_X] {
                let p = pose.transform_point(Vector::new(end, 0.0));
                worst = worst.max(CONTACT_RADIUS - p.dot(normal));
            }
        }
        worst
    }

    /// One physics step with the joint torques `torque` (MATLAB sign, N m) and the horizontal
    /// force `push` on the torso (N); false when rapier quarantined a body.
    fn physics_step(&mut self, torque: &[f32; N_JOINTS], push: f32) -> bool {
        let h = self.handles;
        let World {
            bodies,
            colliders,
            impulse_joints,
            multibody_joints,
            islands,
            broad_phase,
            narrow_phase,
            ccd_solver,
            soft_bodies,
        } = &mut self.world;
        let robot = [
            h.torso, h.thigh[0], h.thigh[1], h.shin[0], h.shin[1], h.foot[0], h.foot[1],
        ];
        for body in robot {
            bodies[body].reset_torques(false);
        }
        // rapier keeps user forces between steps: the push force lasts exactly its steps.
        bodies[h.torso].reset_forces(false);
        if push != 0.0 {
            bodies[h.torso].add_force(Vector::new(push, 0.0), false);
        }
        for leg in [RIGHT, LEFT] {
            let links = [
                (h.shin[leg], h.foot[leg]),
                (h.thigh[leg], h.shin[leg]),
                (h.torso, h.thigh[leg]),
            ];
            for (part, (parent, child)) in links.into_iter().enumerate() {
                // MATLAB's positive torque turns the child clockwise: rapier's negative.
                let t = torque[model::joint_index(leg, part)];
                bodies[child].add_torque(-t, false);
                bodies[parent].add_torque(t, false);
            }
        }
        self.pipeline.step(
            self.gravity,
            &self.params,
            islands,
            broad_phase,
            narrow_phase,
            bodies,
            colliders,
            impulse_joints,
            multibody_joints,
            soft_bodies,
            ccd_solver,
            &(),
            &(),
        );
        self.pipeline.quarantine().bodies().is_empty()
    }

    /// Normal impulse of the ground on each foot during the last physics step, N s.
    fn foot_impulses(&self) -> [f32; 2] {
        self.handles.foot_collider.map(|foot| {
            self.world
                .narrow_phase
                .contact_pair(foot, self.handles.ground_collider)
                .map_or(0.0, |p| p.total_impulse().length())
        })
    }

    /// Ends the episode on a physics fault: the last healthy observation stands, reward 0.
    fn fault(&mut self, fault: Fault, obs: &mut [f32]) -> Step {
        self.running = false;
        self.steps += 1;
        obs.copy_from_slice(&self.last_obs);
        self.report.step = self.steps;
        self.report.time = self.steps as f32 * SAMPLE_TIME;
        self.report.reward = 0.0;
        self.report.truncated = false;
        self.report.termination = Some(Termination::PhysicsFault(fault));
        Step {
            reward: 0.0,
            terminated: true,
            truncated: false,
        }
    }
}

fn joint_angle_of(initial: &InitialState, j: usize) -> f32 {
    let leg = &initial.legs[j / 3];
    match j % 3 {
        0 => leg.ankle,
        1 => leg.knee,
        _ => leg.hip,
    }
}

fn check_initial_state(initial: &InitialState) -> Result<(), EnvError> {
    let limits = [model::ANKLE_LIMITS, model::KNEE_LIMITS, model::HIP_LIMITS];
    for j in 0..N_JOINTS {
        let q = joint_angle_of(initial, j);
        let [lo, hi] = limits[j % 3];
        if !(q.is_finite() && (lo..=hi).contains(&q)) {
            return Err(EnvError::InvalidOption {
                name: "initial joint angle",
                reason: format!("{} = {q} rad is outside [{lo}, {hi}]", JOINT_NAMES[j]),
            });
        }
    }
    for (name, v) in [
        ("initial pitch", initial.pitch),
        ("initial vx", initial.vx),
        ("initial pitch_rate", initial.pitch_rate),
    ] {
        if !v.is_finite() {
            return Err(EnvError::InvalidOption {
                name,
                reason: format!("{v} is not finite"),
            });
        }
    }
    if initial.pitch.abs() >= PITCH_LIMIT {
        return Err(EnvError::InvalidOption {
            name: "initial pitch",
            reason: format!("{} rad is past the termination limit", initial.pitch),
        });
    }
    Ok(())
}

/// Observation names with units, in [`obs`] order.
fn observation_names(contact_flags: bool) -> Vec<String> {
    let mut names = vec![
        "torso_height (z-z0)/0.05 [-]".to_string(),
        "torso_vx [m/s]".into(),
        "torso_vz [m/s]".into(),
        "torso_pitch [rad]".into(),
        "torso_pitch_rate [rad/s]".into(),
    ];
    for joint in JOINT_NAMES {
        names.push(format!("{joint}_angle [rad]"));
        names.push(format!("{joint}_speed [rad/s]"));
    }
    for joint in JOINT_NAMES {
        names.push(format!("prev_action_{joint} [-]"));
    }
    if contact_flags {
        names.push("right_foot_contact [0/1]".into());
        names.push("left_foot_contact [0/1]".into());
    }
    names
}

impl Env for Biped {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError> {
        self.check_obs(obs)?;
        self.rng = Pcg64Mcg::seed_from_u64(seed);
        let initial = if self.options.randomize_reset {
            InitialState::walker_reset(&mut self.rng)
        } else {
            InitialState::rest()
        };
        self.draw_disturbances(seed);
        self.start(&initial, obs);
        Ok(())
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Result<Step, EnvError> {
        check_step_args(&self.spec, action, obs)?;
        if !self.running {
            return Err(EnvError::NotRunning);
        }
        let mut u = [0.0; N_JOINTS];
        for (u, a) in u.iter_mut().zip(action) {
            *u = a.clamp(-1.0, 1.0);
        }
        let command = u.map(|u| u * self.options.max_torque);
        // First-order lag, exact over each physics step: tau -> command with time constant T;
        // the physics step applies the lag's mean over the step, and the state moves to its end.
        let dt = self.params.dt;
        let tc = self.options.torque_time_constant;
        let decay = if tc > 0.0 { (-dt / tc).exp() } else { 0.0 };
        let mean_weight = if tc > 0.0 {
            tc / dt * (1.0 - decay)
        } else {
            0.0
        };
        let delayed = self.options.actuator_delay > 0.0;
        if delayed {
            self.commands.push(command);
        }
        let push = if self.push_step == Some(self.steps) {
            self.options.push_impulse
        } else {
            0.0
        };
        let mut impulse = [0.0_f32; 2];
        let mut separation = 0.0_f32;
        let mut penetration = 0.0_f32;
        for sub in 0..self.options.substeps {
            let target = if delayed {
                self.delayed_command(sub)
            } else {
                command
            };
            let mut mean = [0.0; N_JOINTS];
            for j in 0..N_JOINTS {
                let start = self.torque[j];
                mean[j] = target[j] + (start - target[j]) * mean_weight;
                self.torque[j] = target[j] + (start - target[j]) * decay;
            }
            if !self.physics_step(&mean, push / SAMPLE_TIME) {
                return Ok(self.fault(Fault::Quarantined, obs));
            }
            let step_impulse = self.foot_impulses();
            impulse[0] += step_impulse[0];
            impulse[1] += step_impulse[1];
            separation = separation.max(self.joint_separation());
            penetration = penetration.max(self.foot_penetration());
        }
        let state = self.state();
        let metrics = [impulse[0], impulse[1], separation, penetration];
        if !state.is_finite() || !metrics.iter().all(|m| m.is_finite()) {
            return Ok(self.fault(Fault::NonFinite, obs));
        }
        let limit_excess = state.limit_excess();
        if limit_excess > FAULT_LIMIT_EXCESS
            || separation > FAULT_SEPARATION
            || state.fastest() > FAULT_SPEED
        {
            return Ok(self.fault(Fault::Unphysical, obs));
        }
        self.steps += 1;
        self.prev_action = u;
        let contact = impulse.map(|i| i > 0.0);
        self.write_obs(&state, contact, obs);
        self.last_obs.copy_from_slice(obs);

        let zhat = state.z - Z0;
        let effort: f32 = u.iter().map(|u| u * u).sum();
        let reward = state.vx - 50.0 * zhat * zhat + 25.0 * SAMPLE_TIME / self.options.final_time
            - 0.02 * effort;
        let termination = if self.options.fixed_torso {
            None
        } else if state.z < HEIGHT_LIMIT {
            Some(Termination::Height)
        } else if state.pitch.abs() >= PITCH_LIMIT {
            Some(Termination::Pitch)
        } else {
            None
        };
        let truncated = termination.is_none() && self.steps >= self.spec.max_steps;
        if termination.is_some() || truncated {
            self.running = false;
        }
        self.report = StepReport {
            step: self.steps,
            time: self.steps as f32 * SAMPLE_TIME,
            distance: state.x - self.x_start,
            reward,
            episode_return: self.report.episode_return + reward,
            termination,
            truncated,
            foot_contact: contact,
            foot_force: impulse.map(|i| i / SAMPLE_TIME),
            joint_separation: separation,
            foot_penetration: penetration,
            joint_limit_excess: limit_excess,
            action: u,
            torque: self.torque,
            push,
        };
        Ok(Step {
            reward,
            terminated: termination.is_some(),
            truncated,
        })
    }

    fn distance(&self) -> f32 {
        self.report.distance
    }

    /// Rebuilds the world with the varied options (a rebuild costs about 5 resets, see
    /// docs/biped.md), so that every axis takes effect, masses and slope included.
    fn vary(&mut self, variation: &[(Axis, f32)]) -> Result<(), EnvError> {
        for &(axis, value) in variation {
            axis.check(value, &self.base)?;
        }
        let options = crate::plant::variation::apply(&self.base, variation);
        let base = self.base;
        *self = Biped::new(options)?;
        self.base = base;
        Ok(())
    }
}

/// How fast the plant steps: the numbers behind `rlfc bench` and `benches/biped.rs`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Throughput {
    /// Control steps taken.
    pub steps: u64,
    /// Episodes started (one reset each).
    pub episodes: u64,
    /// Wall-clock time, s.
    pub seconds: f64,
}

impl Throughput {
    /// Control steps per wall-clock second.
    pub fn steps_per_second(&self) -> f64 {
        self.steps as f64 / self.seconds.max(f64::MIN_POSITIVE)
    }

    /// Simulated seconds per wall-clock second.
    pub fn real_time_factor(&self) -> f64 {
        self.steps_per_second() * f64::from(SAMPLE_TIME)
    }
}

/// Steps the plant `steps` times with uniform random actions on one thread, resetting with
/// seeds `seed, seed + 1, ...` whenever an episode ends (resets are included in the time).
pub fn measure_throughput(
    options: BipedOptions,
    steps: u64,
    seed: u64,
) -> Result<Throughput, EnvError> {
    let mut biped = Biped::new(options)?;
    let mut random = RandomController::new(seed);
    let mut obs = vec![0.0; biped.spec().obs_dim()];
    let mut action = [0.0; N_JOINTS];
    let start = std::time::Instant::now();
    biped.reset(seed, &mut obs)?;
    let mut episodes = 1;
    for _ in 0..steps {
        random.act(&obs, &mut action);
        if biped.step(&action, &mut obs)?.done() {
            biped.reset(seed.wrapping_add(episodes), &mut obs)?;
            episodes += 1;
        }
    }
    Ok(Throughput {
        steps,
        episodes,
        seconds: start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_can_move_to_a_training_thread() {
        fn is_send<T: Send>() {}
        is_send::<Biped>();
        let env: Box<dyn Env + Send> =
            Box::new(Biped::new(BipedOptions::default()).expect("build"));
        assert_eq!(env.spec().obs_dim(), obs::LEN_WITH_CONTACT);
        assert_eq!(env.spec().act_dim(), N_JOINTS);
        assert_eq!(env.spec().max_steps, 400);
    }
}
