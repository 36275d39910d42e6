//! Action-module ids (the paper's numbering) and what each kind of module commands.

use serde::{Deserialize, Serialize};
use std::fmt;

/// An action module's id in the paper's numbering: `1` is "001 body +x", `101` is "limb 1 +x",
/// `910` is "transmit video". Printed zero-padded to three digits as in the paper's tables.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ModuleId(pub u16);

impl ModuleId {
    /// The raw number.
    pub const fn get(self) -> u16 {
        self.0
    }
}

impl fmt::Display for ModuleId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:03}", self.0)
    }
}

/// A plan (the GA's chromosome): module ids in the order the robot executes them.
pub type Plan = Vec<ModuleId>;

/// A Cartesian axis in the robot's body frame (REP 103: x forward, y left, z up). For rotations,
/// X is roll, Y is pitch and Z is yaw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    /// Index 0, 1, 2 for x, y, z.
    pub const fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// The direction of an increment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Sign {
    Pos,
    Neg,
}

impl Sign {
    /// +1.0 or -1.0.
    pub const fn factor(self) -> f64 {
        match self {
            Sign::Pos => 1.0,
            Sign::Neg => -1.0,
        }
    }

    const fn symbol(self) -> char {
        match self {
            Sign::Pos => '+',
            Sign::Neg => '-',
        }
    }
}

/// What a module commands. The simulator gives each kind its meaning (see `selfplan_sim`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ModuleKind {
    /// Body translation by one increment; supporting feet stay put.
    BodyTranslate {
        axis: Axis,
        sign: Sign,
    },
    /// Body rotation by one increment about a body axis (X roll, Y pitch, Z yaw).
    BodyRotate {
        axis: Axis,
        sign: Sign,
    },
    /// Move limb `limb`'s foot (or tool tip) by one increment.
    LimbTranslate {
        limb: u8,
        axis: Axis,
        sign: Sign,
    },
    /// Put limb `limb` back to its initial (nominal) position.
    LimbHome {
        limb: u8,
    },
    /// Drive on wheels along body x.
    Drive {
        sign: Sign,
    },
    /// Turn on wheels: `Pos` is left (+yaw), `Neg` is right.
    Turn {
        sign: Sign,
    },
    Grasp,
    Release,
    TransmitVideo,
    EndVideo,
    LaserScan,
    Recharge,
    Communicate,
    Sleep,
}

impl ModuleKind {
    /// A short description in the words of the paper's Table 1.
    pub fn describe(&self) -> String {
        let axis = |a: Axis| match a {
            Axis::X => "x",
            Axis::Y => "y",
            Axis::Z => "z",
        };
        let rot = |a: Axis| match a {
            Axis::X => "roll",
            Axis::Y => "pitch",
            Axis::Z => "yaw",
        };
        match *self {
            ModuleKind::BodyTranslate { axis: a, sign } => {
                format!("body {}{}", sign.symbol(), axis(a))
            }
            ModuleKind::BodyRotate { axis: a, sign } => format!("body {}{}", sign.symbol(), rot(a)),
            ModuleKind::LimbTranslate {
                limb,
                axis: a,
                sign,
            } => {
                format!("limb {limb} {}{}", sign.symbol(), axis(a))
            }
            ModuleKind::LimbHome { limb } => format!("limb {limb} to initial position"),
            ModuleKind::Drive { sign } => format!("drive {}x", sign.symbol()),
            ModuleKind::Turn { sign: Sign::Pos } => "turn left".into(),
            ModuleKind::Turn { sign: Sign::Neg } => "turn right".into(),
            ModuleKind::Grasp => "grasp object".into(),
            ModuleKind::Release => "release object".into(),
            ModuleKind::TransmitVideo => "transmit video".into(),
            ModuleKind::EndVideo => "end video".into(),
            ModuleKind::LaserScan => "perform laser scan".into(),
            ModuleKind::Recharge => "recharge batteries with solar arrays".into(),
            ModuleKind::Communicate => "communicate with ground station".into(),
            ModuleKind::Sleep => "sleep".into(),
        }
    }

    /// The limb this module moves, if any.
    pub const fn limb(&self) -> Option<u8> {
        match *self {
            ModuleKind::LimbTranslate { limb, .. } | ModuleKind::LimbHome { limb } => Some(limb),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_pads_to_three_digits_like_the_paper() {
        assert_eq!(ModuleId(1).to_string(), "001");
        assert_eq!(ModuleId(51).to_string(), "051");
        assert_eq!(ModuleId(410).to_string(), "410");
    }
}
