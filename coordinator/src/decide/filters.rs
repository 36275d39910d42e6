//! The hierarchy of filters: task filters (what the task needs), then robot-configuration filters
//! (what this robot has), then physics filters derived from the scenario (a planar task drops
//! turning and sideways stepping). Pure: inventory, task and robot in, a report out.

use crate::formats::scenario::TaskSpec;
use selfplan_proto::{Axis, Inventory, ModuleId, ModuleKind, Need, TaskKind, Uses};
use selfplan_sim::{LimbRole, RobotModel};
use serde::Serialize;

/// The level of the hierarchy that removed a module.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterLevel {
    Task,
    Robot,
    Physics,
}

impl FilterLevel {
    /// Printed name.
    pub const fn name(self) -> &'static str {
        match self {
            FilterLevel::Task => "task",
            FilterLevel::Robot => "robot",
            FilterLevel::Physics => "physics",
        }
    }
}

/// One removed module and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Removal {
    pub id: ModuleId,
    pub description: String,
    pub level: FilterLevel,
    /// The filter's name, e.g. `no-manipulation`.
    pub filter: &'static str,
    pub reason: String,
}

/// What the hierarchy removed, and what is left for the GA.
#[derive(Clone, Debug)]
pub struct FilterReport {
    pub removed: Vec<Removal>,
    pub reduced: Inventory,
}

/// Applies the task, robot and physics filters to `inventory`, in that order.
pub fn apply_filters(inventory: &Inventory, task: &TaskSpec, robot: &RobotModel) -> FilterReport {
    let mut reduced = inventory.clone();
    let mut removed = Vec::new();
    let mut drop = |reduced: &mut Inventory, id: ModuleId, level, filter, reason: String| {
        if let Some(m) = reduced.remove(id) {
            removed.push(Removal {
                id,
                description: m.description,
                level,
                filter,
                reason,
            });
        }
    };
    // 1. Task filters: a module stays if it serves a kind of task the task needs.
    for m in inventory.iter() {
        let kinds: Vec<TaskKind> = match &m.uses {
            Uses::Tasks(k) => k.clone(),
            Uses::LimbRole(n) => match robot.role_of(*n) {
                Some(LimbRole::Leg) => vec![TaskKind::Locomotion],
                Some(LimbRole::Manipulator) => vec![TaskKind::Manipulation],
                // No such limb: the robot filter removes it.
                None => continue,
            },
        };
        if !kinds.iter().any(|k| task.needs.contains(k)) {
            let names: Vec<&str> = kinds.iter().map(|k| k.name()).collect();
            let filter = match kinds.first() {
                Some(TaskKind::Manipulation) => "no-manipulation",
                Some(TaskKind::Video) => "no-video",
                Some(TaskKind::LaserScanning) => "no-laser-scanning",
                Some(TaskKind::LongDuration) | Some(TaskKind::GroundCommunication) => {
                    "short-duration"
                }
                _ => "task-kind",
            };
            let why = match m.uses {
                Uses::LimbRole(n) => {
                    format!("limb {n} is a manipulator and the task needs no manipulation")
                }
                Uses::Tasks(_) => {
                    format!("serves {} and the task needs none of it", names.join(", "))
                }
            };
            drop(&mut reduced, m.id, FilterLevel::Task, filter, why);
        }
    }
    // 2. Robot-configuration filters: a module stays if the robot has what it needs.
    let eq = &robot.equipment;
    for m in inventory.iter() {
        for need in &m.needs {
            let has = match need {
                Need::Limb(n) => robot.role_of(*n).is_some(),
                Need::Wheels => eq.wheels,
                Need::Gripper => eq.gripper,
                Need::Camera => eq.camera,
                Need::Laser => eq.laser,
                Need::SolarArrays => eq.solar_arrays,
                Need::Radio => eq.radio,
            };
            if !has {
                let filter = match need {
                    Need::Limb(_) => "no-such-limb",
                    Need::Wheels => "no-wheels",
                    _ => "no-equipment",
                };
                drop(
                    &mut reduced,
                    m.id,
                    FilterLevel::Robot,
                    filter,
                    format!("the robot has no {need}"),
                );
                break;
            }
        }
    }
    // 3. Physics filters: a planar task (no lateral goal or goal region, terrain uniform in y:
    //    no boxes, no map) needs no turning,
    //    rolling or sideways stepping. Body sway along y stays: static walking needs it to move
    //    the centre of mass off the support polygon's diagonals.
    if task.is_planar() {
        for m in inventory.iter() {
            let why = match m.kind {
                ModuleKind::BodyRotate { axis: Axis::Z, .. } => {
                    Some("yaw turns the robot off a planar course")
                }
                ModuleKind::BodyRotate { axis: Axis::X, .. } => {
                    Some("roll does not serve a task uniform in y")
                }
                ModuleKind::LimbTranslate { axis: Axis::Y, .. } => {
                    Some("sideways steps do not serve a planar task")
                }
                ModuleKind::Turn { .. } => Some("turning takes the robot off a planar course"),
                _ => None,
            };
            if let Some(why) = why {
                drop(
                    &mut reduced,
                    m.id,
                    FilterLevel::Physics,
                    "planar-task",
                    why.to_string(),
                );
            }
        }
    }
    // A macro serves the task when every module it stands for does.
    reduced.retain_usable_macros();
    FilterReport { removed, reduced }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step_task() -> TaskSpec {
        TaskSpec {
            goal_x: Some(1.0),
            goal: None,
            needs: vec![TaskKind::Locomotion],
            goal_y: None,
            feet_past_x: None,
            feet_on_top_tread: None,
            uniform_terrain: true,
        }
    }

    #[test]
    fn step_task_on_the_paper_robot_leaves_28_modules() {
        let r = apply_filters(&Inventory::paper(), &step_task(), &RobotModel::paper());
        let count = |l| r.removed.iter().filter(|x| x.level == l).count();
        // 14 manipulator modules, 901-902, 910-912, 921-923.
        assert_eq!(count(FilterLevel::Task), 22);
        // 051, 052, 055, 056.
        assert_eq!(count(FilterLevel::Robot), 4);
        // 011, 012, 015, 016 and N03, N04 for legs 1-4.
        assert_eq!(count(FilterLevel::Physics), 12);
        assert_eq!(r.reduced.len(), 28);
        for id in [101, 201, 301, 401, 110, 410, 1, 2, 3, 4, 5, 6, 13, 14] {
            assert!(r.reduced.contains(ModuleId(id)), "{id} kept");
        }
        for id in [501, 610, 901, 910, 922, 51, 56, 15, 103] {
            assert!(!r.reduced.contains(ModuleId(id)), "{id} removed");
        }
    }

    #[test]
    fn a_terrain_with_boxes_or_a_map_keeps_sideways_modules() {
        let task = TaskSpec {
            uniform_terrain: false,
            ..step_task()
        };
        let r = apply_filters(&Inventory::paper(), &task, &RobotModel::paper());
        assert!(r.reduced.contains(ModuleId(103)) && r.reduced.contains(ModuleId(15)));
    }

    #[test]
    fn a_lateral_goal_keeps_sideways_modules_and_manipulation_keeps_arms() {
        let task = TaskSpec {
            goal_x: Some(1.0),
            goal: None,
            needs: vec![TaskKind::Locomotion, TaskKind::Manipulation],
            goal_y: Some(0.2),
            feet_past_x: None,
            feet_on_top_tread: None,
            uniform_terrain: true,
        };
        let r = apply_filters(&Inventory::paper(), &task, &RobotModel::paper());
        assert!(r.reduced.contains(ModuleId(503)));
        assert!(r.reduced.contains(ModuleId(901)));
        assert!(r.reduced.contains(ModuleId(15)));
        assert!(!r.removed.iter().any(|x| x.level == FilterLevel::Physics));
    }
}
