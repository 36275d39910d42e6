//! The robot model: a box body and limbs of two segments (thigh, shank) with three joints each
//! (hip yaw, hip pitch, knee), their masses, joint limits and joint torque limits. SI units, body
//! frame per REP 103 (x forward, y left, z up).

use serde::{Deserialize, Serialize};

/// What a limb is for: legs walk and support; manipulators never support.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimbRole {
    Leg,
    Manipulator,
}

/// Equipment the robot carries; the robot-configuration filters read it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Equipment {
    pub wheels: bool,
    pub gripper: bool,
    pub camera: bool,
    pub laser: bool,
    pub solar_arrays: bool,
    pub radio: bool,
}

/// The body: a box centred on the body frame's origin.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyModel {
    /// Along x, metres.
    pub length: f64,
    /// Along y, metres.
    pub width: f64,
    /// Along z, metres.
    pub height: f64,
    /// Kilograms, manipulators excluded (they are limbs).
    pub mass: f64,
}

impl BodyModel {
    /// Half the box's diagonal: how far any point of the body is from its centre, metres.
    pub fn half_diagonal(&self) -> f64 {
        0.5 * (self.length.powi(2) + self.width.powi(2) + self.height.powi(2)).sqrt()
    }
}

/// One joint's range (radians) and torque limit (newton metres).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointModel {
    pub min: f64,
    pub max: f64,
    pub torque: f64,
}

/// How a leg's foot sphere meets its shank. The simulator keeps a standing foot's sphere where it
/// was placed while the shank turns, which is exact for `ball` and neglects the sphere's rolling
/// for `rigid`; the choice matters to the MuJoCo model (`selfplan export mjcf`) only.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Ankle {
    /// A passive ball joint at the sphere's centre, the sphere gripping the ground (it neither
    /// rolls nor spins on it): the shank pivots about the foot's centre, as the simulator has it.
    #[default]
    Ball,
    /// The sphere fixed to the shank: standing, it rolls `radius` times the shank's turn (about
    /// 0.74 mm per inch of body motion on the paper's robot), which the simulator does not model.
    Rigid,
}

/// The geometry and limits shared by every limb.
///
/// Joint conventions: hip yaw is the angle about body z from the limb's outward direction (+y for
/// a limb on the left, -y on the right) to the tip's horizontal direction; hip pitch is the
/// thigh's angle above the horizontal; knee is the flexion (0 = straight), the knee bending
/// upwards.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimbModel {
    pub thigh: f64,
    pub shank: f64,
    pub thigh_mass: f64,
    pub shank_mass: f64,
    /// Radius of the segments' capsules, metres.
    pub radius: f64,
    pub hip_yaw: JointModel,
    pub hip_pitch: JointModel,
    pub knee: JointModel,
    /// How a leg's foot meets its shank (default `ball`).
    #[serde(default)]
    pub ankle: Ankle,
}

impl LimbModel {
    /// The joints in order: hip yaw, hip pitch, knee.
    pub fn joints(&self) -> [&JointModel; 3] {
        [&self.hip_yaw, &self.hip_pitch, &self.knee]
    }

    /// Total mass of one limb.
    pub fn mass(&self) -> f64 {
        self.thigh_mass + self.shank_mass
    }
}

/// The names of the three joints, for messages.
pub const JOINT_NAMES: [&str; 3] = ["hip_yaw", "hip_pitch", "knee"];

/// Where a limb is mounted and where its tip rests.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimbMount {
    /// The paper's limb number N (1..=6) used by modules N01..N10.
    pub id: u8,
    pub role: LimbRole,
    /// The hip, in the body frame, metres.
    pub mount: [f64; 3],
    /// The tip's initial position relative to the hip in the body frame, metres. For a leg the
    /// z component is ignored: the foot is placed on the terrain below.
    pub home: [f64; 3],
    /// The horizontal direction (body frame x, y) from which hip yaw is measured; omitted, it
    /// points away from the body's centre line (+y for a limb on the left, -y on the right).
    #[serde(default)]
    pub outward: Option<[f64; 2]>,
}

impl LimbMount {
    /// The unit horizontal direction of zero hip yaw, body frame.
    pub fn outward_dir(&self) -> [f64; 2] {
        match self.outward {
            Some([x, y]) => {
                let n = (x * x + y * y).sqrt();
                if n > 0.0 { [x / n, y / n] } else { [0.0, 1.0] }
            }
            None if self.mount[1] < 0.0 => [0.0, -1.0],
            None => [0.0, 1.0],
        }
    }
}

/// A whole robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotModel {
    pub name: String,
    pub body: BodyModel,
    #[serde(default)]
    pub equipment: Equipment,
    pub limb_model: LimbModel,
    #[serde(rename = "limb")]
    pub limbs: Vec<LimbMount>,
}

impl RobotModel {
    /// Total mass, kilograms.
    pub fn mass(&self) -> f64 {
        self.body.mass + self.limb_model.mass() * self.limbs.len() as f64
    }

    /// The role of limb `id`, if the robot has it.
    pub fn role_of(&self, id: u8) -> Option<LimbRole> {
        self.limbs.iter().find(|l| l.id == id).map(|l| l.role)
    }

    /// Index into `limbs` of limb `id`.
    pub fn limb_index(&self, id: u8) -> Option<usize> {
        self.limbs.iter().position(|l| l.id == id)
    }

    /// The paper's robot: body 8 x 4 x 4 in, six limbs of 9 in (4.5 in thigh, 4.5 in shank),
    /// legs 1-4 (1 front left, 2 front right, 3 rear left, 4 rear right) and manipulators 5 and 6
    /// on top of the body's front, folded upright. Masses and limits are ours (the paper gives none).
    pub fn paper() -> RobotModel {
        const IN: f64 = crate::config::INCH;
        let joint = |min: f64, max: f64, torque: f64| JointModel { min, max, torque };
        let leg = |id: u8, x: f64, y: f64| LimbMount {
            id,
            role: LimbRole::Leg,
            mount: [x, y, 0.0],
            home: [0.0, y.signum() * 3.0 * IN, 0.0],
            outward: None,
        };
        let arm = |id: u8, y: f64| LimbMount {
            id,
            role: LimbRole::Manipulator,
            mount: [-IN, y, 2.0 * IN + 0.01],
            home: [0.08, 0.0, 0.0],
            outward: Some([1.0, 0.0]),
        };
        RobotModel {
            name: "paper-4-legs-2-manipulators".into(),
            body: BodyModel {
                length: 8.0 * IN,
                width: 4.0 * IN,
                height: 4.0 * IN,
                mass: 3.0,
            },
            equipment: Equipment {
                wheels: false,
                gripper: true,
                camera: true,
                laser: true,
                solar_arrays: false,
                radio: true,
            },
            limb_model: LimbModel {
                thigh: 4.5 * IN,
                shank: 4.5 * IN,
                thigh_mass: 0.15,
                shank_mass: 0.15,
                radius: 0.008,
                hip_yaw: joint(-1.2, 1.2, 3.0),
                hip_pitch: joint(-1.2, 1.5, 4.0),
                knee: joint(0.1, 2.8, 4.0),
                ankle: Ankle::Ball,
            },
            limbs: vec![
                leg(1, 4.0 * IN, 2.0 * IN),
                leg(2, 4.0 * IN, -2.0 * IN),
                leg(3, -4.0 * IN, 2.0 * IN),
                leg(4, -4.0 * IN, -2.0 * IN),
                arm(5, 1.0 * IN),
                arm(6, -IN),
            ],
        }
    }
}
