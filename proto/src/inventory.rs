//! The paper's Table 1: 66 action modules, each with what it needs to be usable on a robot and
//! which kinds of task use it. The filter hierarchy (coordinator) prunes this list.

use crate::module::{Axis, ModuleId, ModuleKind, Sign};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// Something a robot must have for a module to be usable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Need {
    /// A leg or a manipulator at limb N.
    Limb(u8),
    Wheels,
    Gripper,
    Camera,
    Laser,
    SolarArrays,
    Radio,
}

impl fmt::Display for Need {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Need::Limb(n) => write!(f, "limb {n}"),
            Need::Wheels => f.write_str("wheels"),
            Need::Gripper => f.write_str("gripper"),
            Need::Camera => f.write_str("camera"),
            Need::Laser => f.write_str("laser"),
            Need::SolarArrays => f.write_str("solar arrays"),
            Need::Radio => f.write_str("radio"),
        }
    }
}

/// A kind of task; a task declares the kinds it needs and keeps the modules that serve one of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    Locomotion,
    Manipulation,
    Video,
    LaserScanning,
    LongDuration,
    GroundCommunication,
}

impl TaskKind {
    /// Every kind, in declaration order.
    pub const ALL: [TaskKind; 6] = [
        TaskKind::Locomotion,
        TaskKind::Manipulation,
        TaskKind::Video,
        TaskKind::LaserScanning,
        TaskKind::LongDuration,
        TaskKind::GroundCommunication,
    ];

    /// The name used in scenario files.
    pub const fn name(self) -> &'static str {
        match self {
            TaskKind::Locomotion => "locomotion",
            TaskKind::Manipulation => "manipulation",
            TaskKind::Video => "video",
            TaskKind::LaserScanning => "laser_scanning",
            TaskKind::LongDuration => "long_duration",
            TaskKind::GroundCommunication => "ground_communication",
        }
    }
}

impl fmt::Display for TaskKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Which kinds of task use a module.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Uses {
    /// A fixed set of task kinds.
    Tasks(Vec<TaskKind>),
    /// A limb module: locomotion when limb N is a leg, manipulation when it is a manipulator.
    LimbRole(u8),
}

/// One entry of the inventory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModuleSpec {
    pub id: ModuleId,
    pub kind: ModuleKind,
    pub description: String,
    pub needs: Vec<Need>,
    pub uses: Uses,
}

/// An inventory of action modules, ordered by id: primitive modules and macro modules.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Inventory {
    modules: BTreeMap<ModuleId, ModuleSpec>,
    #[serde(default)]
    macros: BTreeMap<ModuleId, Macro>,
}

/// The lowest id a macro module may have: above every range of the paper's Table 1 (its ids end
/// at 9xx).
pub const FIRST_MACRO_ID: u16 = 1000;

/// A macro module: a learned sequence of primitive modules that a plan uses as one gene.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Macro {
    pub id: ModuleId,
    pub name: String,
    /// The primitive modules it stands for, in order.
    pub modules: Vec<ModuleId>,
}

/// A macro that cannot join an inventory.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MacroError {
    #[error("macro {id}: ids of macros start at {FIRST_MACRO_ID}")]
    IdRange { id: ModuleId },
    #[error("macro {id}: the id is taken")]
    Taken { id: ModuleId },
    #[error("macro {id}: it has no modules")]
    Empty { id: ModuleId },
    #[error(
        "macro {id}: module {module} at position {index} is not a primitive module of the inventory"
    )]
    Unknown {
        id: ModuleId,
        index: usize,
        module: ModuleId,
    },
}

/// The number of limbs the paper's inventory provides modules for.
pub const PAPER_LIMBS: u8 = 6;

impl Inventory {
    /// The paper's Table 1, exactly: 12 body modules, 7 modules for each of 6 limbs, 4 wheel
    /// modules and 8 task modules; 66 in all.
    pub fn paper() -> Inventory {
        let mut inv = Inventory::default();
        let loco = || Uses::Tasks(vec![TaskKind::Locomotion]);
        let signs = [Sign::Pos, Sign::Neg];
        let axes = [Axis::X, Axis::Y, Axis::Z];
        for (i, (axis, sign)) in axes.iter().flat_map(|a| signs.map(|s| (*a, s))).enumerate() {
            let off = u16::try_from(i).unwrap_or(0);
            inv.insert_kind(
                ModuleId(1 + off),
                ModuleKind::BodyTranslate { axis, sign },
                vec![],
                loco(),
            );
            inv.insert_kind(
                ModuleId(11 + off),
                ModuleKind::BodyRotate { axis, sign },
                vec![],
                loco(),
            );
        }
        for limb in 1..=PAPER_LIMBS {
            let base = u16::from(limb) * 100;
            for (i, (axis, sign)) in axes.iter().flat_map(|a| signs.map(|s| (*a, s))).enumerate() {
                let off = u16::try_from(i).unwrap_or(0);
                inv.insert_kind(
                    ModuleId(base + 1 + off),
                    ModuleKind::LimbTranslate { limb, axis, sign },
                    vec![Need::Limb(limb)],
                    Uses::LimbRole(limb),
                );
            }
            inv.insert_kind(
                ModuleId(base + 10),
                ModuleKind::LimbHome { limb },
                vec![Need::Limb(limb)],
                Uses::LimbRole(limb),
            );
        }
        let task = |k: &[TaskKind]| Uses::Tasks(k.to_vec());
        let rows: [(u16, ModuleKind, Vec<Need>, Uses); 12] = [
            (
                51,
                ModuleKind::Drive { sign: Sign::Pos },
                vec![Need::Wheels],
                loco(),
            ),
            (
                52,
                ModuleKind::Drive { sign: Sign::Neg },
                vec![Need::Wheels],
                loco(),
            ),
            (
                55,
                ModuleKind::Turn { sign: Sign::Pos },
                vec![Need::Wheels],
                loco(),
            ),
            (
                56,
                ModuleKind::Turn { sign: Sign::Neg },
                vec![Need::Wheels],
                loco(),
            ),
            (
                901,
                ModuleKind::Grasp,
                vec![Need::Gripper],
                task(&[TaskKind::Manipulation]),
            ),
            (
                902,
                ModuleKind::Release,
                vec![Need::Gripper],
                task(&[TaskKind::Manipulation]),
            ),
            (
                910,
                ModuleKind::TransmitVideo,
                vec![Need::Camera, Need::Radio],
                task(&[TaskKind::Video]),
            ),
            (
                911,
                ModuleKind::EndVideo,
                vec![Need::Camera, Need::Radio],
                task(&[TaskKind::Video]),
            ),
            (
                912,
                ModuleKind::LaserScan,
                vec![Need::Laser],
                task(&[TaskKind::LaserScanning]),
            ),
            (
                921,
                ModuleKind::Recharge,
                vec![Need::SolarArrays],
                task(&[TaskKind::LongDuration]),
            ),
            (
                922,
                ModuleKind::Communicate,
                vec![Need::Radio],
                task(&[TaskKind::GroundCommunication, TaskKind::LongDuration]),
            ),
            (
                923,
                ModuleKind::Sleep,
                vec![],
                task(&[TaskKind::LongDuration]),
            ),
        ];
        for (id, kind, needs, uses) in rows {
            inv.insert_kind(ModuleId(id), kind, needs, uses);
        }
        inv
    }

    fn insert_kind(&mut self, id: ModuleId, kind: ModuleKind, needs: Vec<Need>, uses: Uses) {
        let description = kind.describe();
        self.insert(ModuleSpec {
            id,
            kind,
            description,
            needs,
            uses,
        });
    }

    /// The paper's inventory augmented with `macros`, checked in order: the one builder of an
    /// augmented inventory (scenarios and sim-workers both use it).
    pub fn with_macros(macros: &[Macro]) -> Result<Inventory, MacroError> {
        let mut inv = Inventory::paper();
        for m in macros {
            inv.add_macro(m.clone())?;
        }
        Ok(inv)
    }

    /// Adds a macro module whose constituents are primitive modules of this inventory.
    pub fn add_macro(&mut self, m: Macro) -> Result<(), MacroError> {
        if m.id.get() < FIRST_MACRO_ID {
            return Err(MacroError::IdRange { id: m.id });
        }
        if self.contains(m.id) {
            return Err(MacroError::Taken { id: m.id });
        }
        if m.modules.is_empty() {
            return Err(MacroError::Empty { id: m.id });
        }
        if let Some((index, &module)) = m
            .modules
            .iter()
            .enumerate()
            .find(|(_, x)| !self.modules.contains_key(x))
        {
            return Err(MacroError::Unknown {
                id: m.id,
                index,
                module,
            });
        }
        self.macros.insert(m.id, m);
        Ok(())
    }

    /// The macro modules, ordered by id.
    pub fn macros(&self) -> impl Iterator<Item = &Macro> {
        self.macros.values()
    }

    /// The macro with this id.
    pub fn get_macro(&self, id: ModuleId) -> Option<&Macro> {
        self.macros.get(&id)
    }

    /// A plan with every macro replaced by its primitive modules.
    pub fn expand(&self, plan: &[ModuleId]) -> Vec<ModuleId> {
        let mut out = Vec::with_capacity(plan.len());
        for id in plan {
            match self.macros.get(id) {
                Some(m) => out.extend_from_slice(&m.modules),
                None => out.push(*id),
            }
        }
        out
    }

    /// Keeps only the macros whose constituents all remain (after filters removed modules).
    pub fn retain_usable_macros(&mut self) {
        let modules = &self.modules;
        self.macros
            .retain(|_, m| m.modules.iter().all(|x| modules.contains_key(x)));
    }

    /// Adds or replaces a module.
    pub fn insert(&mut self, spec: ModuleSpec) {
        self.modules.insert(spec.id, spec);
    }

    /// Removes a module, returning it.
    pub fn remove(&mut self, id: ModuleId) -> Option<ModuleSpec> {
        self.modules.remove(&id)
    }

    /// The module with this id.
    pub fn get(&self, id: ModuleId) -> Option<&ModuleSpec> {
        self.modules.get(&id)
    }

    /// Whether the inventory holds this id.
    pub fn contains(&self, id: ModuleId) -> bool {
        self.modules.contains_key(&id) || self.macros.contains_key(&id)
    }

    /// The number of modules.
    pub fn len(&self) -> usize {
        self.modules.len() + self.macros.len()
    }

    /// Whether the inventory is empty.
    pub fn is_empty(&self) -> bool {
        self.modules.is_empty() && self.macros.is_empty()
    }

    /// Modules in id order.
    pub fn iter(&self) -> impl Iterator<Item = &ModuleSpec> {
        self.modules.values()
    }

    /// Ids in ascending order.
    pub fn ids(&self) -> Vec<ModuleId> {
        self.modules
            .keys()
            .chain(self.macros.keys())
            .copied()
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_inventory_has_table_one_ids() {
        let inv = Inventory::paper();
        assert_eq!(inv.len(), 66);
        let mut expected: Vec<u16> = (1..=6).chain(11..=16).collect();
        for n in 1..=6u16 {
            expected.extend((1..=6).map(|k| n * 100 + k));
            expected.push(n * 100 + 10);
        }
        expected.extend([51, 52, 55, 56, 901, 902, 910, 911, 912, 921, 922, 923]);
        expected.sort_unstable();
        let ids: Vec<u16> = inv.ids().into_iter().map(ModuleId::get).collect();
        assert_eq!(ids, expected);
    }

    #[test]
    fn descriptions_follow_table_one() {
        let inv = Inventory::paper();
        let d = |id: u16| inv.get(ModuleId(id)).map(|m| m.description.clone());
        assert_eq!(d(1).as_deref(), Some("body +x"));
        assert_eq!(d(14).as_deref(), Some("body -pitch"));
        assert_eq!(d(403).as_deref(), Some("limb 4 +y"));
        assert_eq!(d(610).as_deref(), Some("limb 6 to initial position"));
        assert_eq!(
            d(921).as_deref(),
            Some("recharge batteries with solar arrays")
        );
    }
}
