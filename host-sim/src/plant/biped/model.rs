//! The biped's geometry, masses and the rapier2d world built from them.
//!
//! Frames: the plane of motion is MATLAB's x-z plane. rapier's 2-D `x` is MATLAB's forward `X`,
//! rapier's `y` is MATLAB's vertical `Z` (metres). rapier measures angles counter-clockwise in
//! that picture; MATLAB rotates its joints and pitch about the lateral `+Y` axis, which points
//! into the picture, so every MATLAB angle is the negative of rapier's. The plant converts at its
//! edge: observations, actions and [`LegAngles`] use MATLAB's sign (hip positive = thigh swings
//! back, knee positive = flexion, ankle positive = toes down, pitch positive = leaning forward).
//!
//! Bodies (MATLAB `robotParametersRL.m`, lengths in cm there, metres here):
//! - torso: brick 5 (x) x 8 (lateral) x 8 (z) cm, density 500 kg/m^3; the hips sit 1 cm behind
//!   and 2 cm below its centre (`torso_offset_x`, `torso_offset_z`);
//! - thigh and shin: cylinders 10 cm long, radius 0.75 cm, density 500;
//! - foot: brick 5 x 4 x 1 cm, density 1000, with four 1 g contact spheres of radius 0.5 cm at its
//!   corners; the ankle sits on the top face, 1 cm behind the foot's centre (`foot_offset`).
//!
//! rapier derives mass from 2-D areas, which does not match a 3-D body, so every body gets the
//! 3-D mass and the 3-D moment of inertia about the lateral axis explicitly, and its colliders
//! have zero density.

use rapier2d::prelude::*;

use super::options::BipedOptions;

/// Forward width of the torso brick, m (`torso_x` = 5 cm).
pub const TORSO_X: f32 = 0.05;
/// Lateral depth of the torso brick, m (`torso_y` = 8 cm; enters only the mass).
pub const TORSO_Y: f32 = 0.08;
/// Height of the torso brick, m (`torso_z` = 8 cm).
pub const TORSO_Z: f32 = 0.08;
/// The hip joints in the torso frame, m (`torso_offset_x` = -1 cm, `torso_offset_z` = -2 cm).
pub const HIP_IN_TORSO: [f32; 2] = [-0.01, -0.02];
/// Thigh length, hip to knee, m (`upper_leg_length` = 10 cm).
pub const THIGH_LENGTH: f32 = 0.10;
/// Shin length, knee to ankle, m (`lower_leg_length` = 10 cm).
pub const SHIN_LENGTH: f32 = 0.10;
/// Radius of both leg cylinders, m (`leg_radius` = 0.75 cm).
pub const LEG_RADIUS: f32 = 0.0075;
/// Foot length along x, m (`foot_x` = 5 cm).
pub const FOOT_X: f32 = 0.05;
/// Foot width (lateral), m (`foot_y` = 4 cm; enters only the mass).
pub const FOOT_Y: f32 = 0.04;
/// Foot thickness, m (`foot_z` = 1 cm).
pub const FOOT_Z: f32 = 0.01;
/// The ankle joint in the foot frame (origin at the foot brick's centre), m: on the top face,
/// 1 cm behind the centre (`foot_offset` = [-1 0 0] cm).
pub const ANKLE_IN_FOOT: [f32; 2] = [-0.01, 0.5 * FOOT_Z];
/// Radius of MATLAB's foot contact spheres, m (`foot_z / 2`).
pub const CONTACT_RADIUS: f32 = 0.5 * FOOT_Z;
/// Mass of one contact sphere, kg (1 g, four per foot).
pub const CONTACT_SPHERE_MASS: f32 = 0.001;
/// Density of torso and legs, kg/m^3 (`density`).
pub const DENSITY: f32 = 500.0;
/// Density of the feet, kg/m^3 (`foot_density`).
pub const FOOT_DENSITY: f32 = 1000.0;
/// Vertical hip-to-ankle distance of the initial pose, m (`h` = 18 cm: the knees start bent).
pub const HIP_HEIGHT: f32 = 0.18;
/// Torso centre height of the initial pose on flat ground, m: the reference `z0` of the
/// observation and the reward. MATLAB's `init_height` = 21.0125 cm adds `height_plane/2` (a
/// metre value added to centimetres, 0.0125 cm); rapier's ground top is exactly at 0.
pub const Z0: f32 = FOOT_Z + HIP_HEIGHT - HIP_IN_TORSO[1];

/// Torso mass from MATLAB's geometry, kg (0.16).
pub fn torso_mass_matlab() -> f32 {
    TORSO_X * TORSO_Y * TORSO_Z * DENSITY
}

/// Mass of one leg cylinder from MATLAB's geometry, kg (about 0.00884).
pub fn segment_mass_matlab() -> f32 {
    std::f32::consts::PI * LEG_RADIUS * LEG_RADIUS * THIGH_LENGTH * DENSITY
}

/// Foot mass from MATLAB's geometry: brick plus four contact spheres, kg (0.024).
pub fn foot_mass_matlab() -> f32 {
    FOOT_X * FOOT_Y * FOOT_Z * FOOT_DENSITY + 4.0 * CONTACT_SPHERE_MASS
}

/// Moment of inertia per unit mass about the lateral axis through the centre, m^2.
fn torso_gyration2() -> f32 {
    (TORSO_X * TORSO_X + TORSO_Z * TORSO_Z) / 12.0
}

fn segment_gyration2(length: f32) -> f32 {
    length * length / 12.0 + LEG_RADIUS * LEG_RADIUS / 4.0
}

/// The foot's inertia per unit of its MATLAB mass: brick plus spheres at x = +-foot_x/2.
fn foot_gyration2() -> f32 {
    let brick = FOOT_X * FOOT_Y * FOOT_Z * FOOT_DENSITY;
    let brick_i = brick * (FOOT_X * FOOT_X + FOOT_Z * FOOT_Z) / 12.0;
    let half = 0.5 * FOOT_X;
    let sphere_i =
        4.0 * CONTACT_SPHERE_MASS * (half * half + 0.4 * CONTACT_RADIUS * CONTACT_RADIUS);
    (brick_i + sphere_i) / foot_mass_matlab()
}

/// Mass and lateral-axis inertia of one body, for the docs and the tests.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassInertia {
    /// Mass, kg.
    pub mass: f32,
    /// Moment of inertia about the lateral axis through the centre of mass, kg m^2.
    pub inertia: f32,
}

/// The mass properties the plant uses for torso, thigh, shin and foot under `options`.
pub fn mass_properties(options: &BipedOptions) -> [MassInertia; 4] {
    [
        MassInertia {
            mass: options.torso_mass,
            inertia: options.torso_mass * torso_gyration2(),
        },
        MassInertia {
            mass: options.thigh_mass,
            inertia: options.thigh_mass * segment_gyration2(THIGH_LENGTH),
        },
        MassInertia {
            mass: options.shin_mass,
            inertia: options.shin_mass * segment_gyration2(SHIN_LENGTH),
        },
        MassInertia {
            mass: options.foot_mass,
            inertia: options.foot_mass * foot_gyration2(),
        },
    ]
}

/// Which leg: the index into per-leg arrays.
pub const RIGHT: usize = 0;
/// Which leg: the index into per-leg arrays.
pub const LEFT: usize = 1;

/// Joint angles of one leg in MATLAB's sign, rad.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LegAngles {
    /// Hip: thigh relative to torso, positive = thigh swings back.
    pub hip: f32,
    /// Knee: shin relative to thigh, positive = flexion (0 = straight).
    pub knee: f32,
    /// Ankle: foot relative to shin, positive = toes down.
    pub ankle: f32,
}

/// Joint limits in MATLAB's sign, rad: `[lower, upper]` for hip, knee, ankle.
pub const HIP_LIMITS: [f32; 2] = [-std::f32::consts::FRAC_PI_4, std::f32::consts::FRAC_PI_4];
/// Knee limits, rad: straight to fully folded.
pub const KNEE_LIMITS: [f32; 2] = [0.0, std::f32::consts::PI];
/// Ankle limits, rad.
pub const ANKLE_LIMITS: [f32; 2] = [-std::f32::consts::FRAC_PI_4, std::f32::consts::FRAC_PI_4];

/// Everything rapier keeps about the world; `Clone` so a reset restores a pristine copy.
#[derive(Clone)]
pub(crate) struct World {
    pub bodies: RigidBodySet,
    pub colliders: ColliderSet,
    pub impulse_joints: ImpulseJointSet,
    pub multibody_joints: MultibodyJointSet,
    pub islands: IslandManager,
    pub broad_phase: DefaultBroadPhase,
    pub narrow_phase: NarrowPhase,
    pub ccd_solver: CCDSolver,
    pub soft_bodies: SoftBodySet,
}

/// Handles into a [`World`]; valid in every clone of the world they were built with.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Handles {
    pub torso: RigidBodyHandle,
    pub thigh: [RigidBodyHandle; 2],
    pub shin: [RigidBodyHandle; 2],
    pub foot: [RigidBodyHandle; 2],
    /// In action order: right ankle, knee, hip, left ankle, knee, hip.
    pub joints: [MultibodyJointHandle; 6],
    pub foot_collider: [ColliderHandle; 2],
    pub ground_collider: ColliderHandle,
}

/// Index of a joint in action order for `leg` (0 right, 1 left) and `part` (0 ankle, 1 knee,
/// 2 hip), as in MATLAB's action vector `[R_ankle R_knee R_hip L_ankle L_knee L_hip]`.
pub const fn joint_index(leg: usize, part: usize) -> usize {
    leg * 3 + part
}

/// A revolute joint with its anchors (parent frame, child frame) and MATLAB-sign limits.
struct JointDef {
    parent_anchor: [f32; 2],
    child_anchor: [f32; 2],
    limits_matlab: [f32; 2],
}

impl JointDef {
    /// rapier's joint: angles counter-clockwise, so MATLAB's `[lo, hi]` becomes `[-hi, -lo]`.
    fn build(&self) -> RevoluteJointBuilder {
        RevoluteJointBuilder::new()
            .local_anchor1(Vector::new(self.parent_anchor[0], self.parent_anchor[1]))
            .local_anchor2(Vector::new(self.child_anchor[0], self.child_anchor[1]))
            .limits([-self.limits_matlab[1], -self.limits_matlab[0]])
            .contacts_enabled(false)
    }
}

/// Collision groups: the ground is group 1; robot colliders are group 2 and meet only group 1,
/// so the legs never touch each other (MATLAB's feet also meet only the plane).
fn robot_groups() -> InteractionGroups {
    InteractionGroups::new(Group::GROUP_2, Group::GROUP_1, InteractionTestMode::And)
}

fn ground_groups() -> InteractionGroups {
    InteractionGroups::new(Group::GROUP_1, Group::ALL, InteractionTestMode::And)
}

/// The ground: a fixed box whose top face passes through the origin, tilted by the slope
/// (positive slope = uphill in +x).
fn insert_ground(
    options: &BipedOptions,
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
) -> ColliderHandle {
    let ground_half = [50.0_f32, 1.0_f32];
    let slope = options.slope;
    let ground_centre = Vector::new(ground_half[1] * slope.sin(), -ground_half[1] * slope.cos());
    let ground = bodies.insert(RigidBodyBuilder::fixed().pose(Pose::new(ground_centre, slope)));
    colliders.insert_with_parent(
        ColliderBuilder::cuboid(ground_half[0], ground_half[1])
            .friction(options.friction)
            .friction_combine_rule(CoefficientCombineRule::Average)
            .restitution(0.0)
            .collision_groups(ground_groups()),
        ground,
        bodies,
    )
}

/// Builds the world: ground, torso, two legs, joints, with straight legs and flat feet
/// (all joint coordinates 0), the torso upright above x = 0. One function for the bodies,
/// colliders and joints, because their insertion order fixes rapier's handles and the
/// multibody's root, and the world must be the same bytes for the same options.
pub(crate) fn build(options: &BipedOptions) -> (World, Handles) {
    let mut bodies = RigidBodySet::new();
    let mut colliders = ColliderSet::new();
    let mut multibody_joints = MultibodyJointSet::new();
    let [torso_mp, thigh_mp, shin_mp, foot_mp] = mass_properties(options);
    let mprops = |m: MassInertia| MassProperties::new(Vector::ZERO, m.mass, m.inertia);

    let ground_collider = insert_ground(options, &mut bodies, &mut colliders);

    // Straight pose: ankle 1 cm above the ground, hip 20 cm above the ankle.
    let hip = Vector::new(0.0, FOOT_Z + THIGH_LENGTH + SHIN_LENGTH);
    let torso_centre = hip - Vector::new(HIP_IN_TORSO[0], HIP_IN_TORSO[1]);
    let dynamic = if options.fixed_torso {
        RigidBodyBuilder::fixed()
    } else {
        RigidBodyBuilder::dynamic()
    };
    let torso = bodies.insert(
        dynamic
            .translation(torso_centre)
            .additional_mass_properties(mprops(torso_mp))
            .can_sleep(false)
            .ccd_enabled(false),
    );

    let link = |centre: Vector, mp: MassInertia, bodies: &mut RigidBodySet| {
        bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(centre)
                .additional_mass_properties(mprops(mp))
                .can_sleep(false)
                .ccd_enabled(false),
        )
    };
    let mut thigh = [torso; 2];
    let mut shin = [torso; 2];
    let mut foot = [torso; 2];
    let mut foot_collider = [ground_collider; 2];
    for leg in [RIGHT, LEFT] {
        thigh[leg] = link(
            hip - Vector::new(0.0, 0.5 * THIGH_LENGTH),
            thigh_mp,
            &mut bodies,
        );
        shin[leg] = link(
            hip - Vector::new(0.0, THIGH_LENGTH + 0.5 * SHIN_LENGTH),
            shin_mp,
            &mut bodies,
        );
        let ankle = hip - Vector::new(0.0, THIGH_LENGTH + SHIN_LENGTH);
        foot[leg] = link(
            ankle - Vector::new(ANKLE_IN_FOOT[0], ANKLE_IN_FOOT[1]),
            foot_mp,
            &mut bodies,
        );
        // MATLAB's foot touches the plane only through four spheres of radius foot_z/2 centred
        // at mid-height on the corners: in the plane, a capsule through both sphere centres.
        foot_collider[leg] = colliders.insert_with_parent(
            ColliderBuilder::capsule_x(0.5 * FOOT_X, CONTACT_RADIUS)
                .density(0.0)
                .friction(options.friction)
                .friction_combine_rule(CoefficientCombineRule::Average)
                .restitution(0.0)
                .collision_groups(robot_groups()),
            foot[leg],
            &mut bodies,
        );
    }

    let hip_def = JointDef {
        parent_anchor: HIP_IN_TORSO,
        child_anchor: [0.0, 0.5 * THIGH_LENGTH],
        limits_matlab: HIP_LIMITS,
    };
    let knee_def = JointDef {
        parent_anchor: [0.0, -0.5 * THIGH_LENGTH],
        child_anchor: [0.0, 0.5 * SHIN_LENGTH],
        limits_matlab: KNEE_LIMITS,
    };
    let ankle_def = JointDef {
        parent_anchor: [0.0, -0.5 * SHIN_LENGTH],
        child_anchor: ANKLE_IN_FOOT,
        limits_matlab: ANKLE_LIMITS,
    };
    let mut joints = Vec::with_capacity(6);
    for leg in [RIGHT, LEFT] {
        let pairs = [
            (shin[leg], foot[leg], &ankle_def),
            (thigh[leg], shin[leg], &knee_def),
            (torso, thigh[leg], &hip_def),
        ];
        for (parent, child, def) in pairs {
            joints.push((parent, child, def.build()));
        }
    }
    // Insert from the root outwards (hip, knee, ankle) so the torso is the multibody root, then
    // keep the handles in action order.
    let mut handles_in_order = [None; 6];
    for leg in [RIGHT, LEFT] {
        for part in [2, 1, 0] {
            let (parent, child, joint) = joints[joint_index(leg, part)];
            handles_in_order[joint_index(leg, part)] =
                multibody_joints.insert(parent, child, joint, true);
        }
    }
    let joints = handles_in_order.map(|h| h.expect("the biped is a tree: every joint inserts"));

    let mut world = World {
        bodies,
        colliders,
        impulse_joints: ImpulseJointSet::new(),
        multibody_joints,
        islands: IslandManager::new(),
        broad_phase: DefaultBroadPhase::default(),
        narrow_phase: NarrowPhase::new(),
        ccd_solver: CCDSolver::new(),
        soft_bodies: SoftBodySet::new(),
    };
    let handles = Handles {
        torso,
        thigh,
        shin,
        foot,
        joints,
        foot_collider,
        ground_collider,
    };
    // Settle the multibody's root type (free or fixed) so the DOF layout is final.
    if let Some((mb, _)) = world.multibody_joints.get_mut(handles.joints[0]) {
        mb.forward_kinematics(&world.bodies, true);
        mb.update_rigid_bodies(&mut world.bodies, true);
    }
    set_damping(&mut world, &handles, options);
    (world, handles)
}

/// Writes the multibody's damping vector: MATLAB's world damping on the free root's DOFs
/// (`world_damping` on x and z, `world_rot_damping` on pitch) and `joint_damping` on every joint.
/// rapier adds `dt * damping` to the mass matrix diagonal: the damping is implicit and stays
/// stable however light the link (an explicit `-b * omega` torque would need microsecond steps at
/// the ankle, see docs/biped.md). This also replaces rapier's hidden default of 0.1 N m s/rad.
fn set_damping(world: &mut World, handles: &Handles, options: &BipedOptions) {
    let Some((mb, _)) = world.multibody_joints.get_mut(handles.joints[0]) else {
        return;
    };
    let joint_dofs: Vec<usize> = mb.links().skip(1).map(|l| l.assembly_id()).collect();
    let damping = mb.damping_mut();
    damping.fill(0.0);
    if !options.fixed_torso && damping.len() >= 3 {
        damping[0] = options.world_damping;
        damping[1] = options.world_damping;
        damping[2] = options.world_rot_damping;
    }
    for dof in joint_dofs {
        damping[dof] = options.joint_damping;
    }
}

/// The physics settings of the world (see docs/biped.md for the reasons).
pub(crate) fn integration_parameters(
    options: &BipedOptions,
    sample_time: f32,
) -> IntegrationParameters {
    IntegrationParameters {
        dt: sample_time / options.substeps as f32,
        num_solver_iterations: options.solver_iterations as usize,
        // Automatic CCD clamps multibody links one by one and pulls the joints apart.
        max_ccd_substeps: 0,
        // Fresh contact points every step: the foot contact data and penetration stay accurate.
        contact_recycling: false,
        // The robot is 0.25 m tall: scale rapier's tolerances (allowed penetration, prediction
        // distance, corrective velocity) from metre-sized objects to it.
        length_unit: options.length_unit,
        ..IntegrationParameters::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matlab_masses_match_the_geometry() {
        assert!((torso_mass_matlab() - 0.16).abs() < 1e-6);
        assert!((segment_mass_matlab() - 0.008_836).abs() < 1e-5);
        assert!((foot_mass_matlab() - 0.024).abs() < 1e-6);
    }

    #[test]
    fn initial_torso_height_is_21_cm() {
        assert!((Z0 - 0.21).abs() < 1e-6);
    }

    #[test]
    fn inertias_are_the_3d_values() {
        let [torso, thigh, _, foot] = mass_properties(&BipedOptions::default());
        // m (a^2 + b^2) / 12 for the torso brick: 0.16 (0.05^2 + 0.08^2) / 12.
        assert!((torso.inertia - 1.1867e-4).abs() < 1e-8);
        // m (L^2/12 + r^2/4) for a cylinder about a diameter.
        assert!((thigh.inertia - 7.487e-6).abs() < 1e-8);
        // brick 0.02 (0.05^2 + 0.01^2)/12 plus 4 g at 2.5 cm.
        assert!((foot.inertia - (4.333e-6 + 2.5e-6 + 4.0e-8)).abs() < 1e-8);
    }
}
