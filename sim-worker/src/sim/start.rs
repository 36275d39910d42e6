//! A start given as measured (`plan --start-state`, the closed loop of `physics --replan-every`):
//! the body's pose and every leg's foothold where a robot finds itself, checked like the
//! scenario's start.

use super::Simulator;
use crate::kinematics::V3;
use crate::robot::LimbRole;
use crate::sim::SimError;
use nalgebra::UnitQuaternion;
use serde::{Deserialize, Serialize};

/// Where a robot stands: the body's pose and the legs' footholds, every leg on the terrain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartState {
    /// The body's centre, metres (world frame, REP 103).
    pub body_position: [f64; 3],
    /// The body's roll, pitch and yaw, radians (the trace's `body[3..6]`: rotation
    /// Rz(yaw) Ry(pitch) Rx(roll)).
    pub body_rpy: [f64; 3],
    /// Every leg's contact point (its foot sphere's lowest point), metres, in the robot file's
    /// order of legs. Each must lie within the scenario's `contact_tolerance` of the terrain
    /// below it, and is put on it.
    pub feet: Vec<[f64; 3]>,
    /// Energy spent before this start, joules (counted against the energy budget).
    #[serde(default)]
    pub energy: f64,
}

impl Simulator {
    /// This simulator with the robot standing as `s` says (manipulators at their home), checked
    /// as the scenario's start is: every foothold clear of tread edges, every constraint of the
    /// pose. The distance and the goal stay those of the scenario's start, so a plan's fitness
    /// from here is comparable with one's from there.
    pub fn started_from(mut self, s: &StartState) -> Result<Simulator, SimError> {
        let bad = |detail: String| SimError::BadStartState { detail };
        let numbers = s
            .body_position
            .iter()
            .chain(&s.body_rpy)
            .chain(s.feet.iter().flatten())
            .chain([&s.energy]);
        if let Some(v) = numbers.into_iter().find(|v| !v.is_finite()) {
            return Err(bad(format!("{v} is not a finite number")));
        }
        if s.energy < 0.0 {
            return Err(bad(format!("energy {} J spent is negative", s.energy)));
        }
        let legs = self
            .robot
            .limbs
            .iter()
            .filter(|m| m.role == LimbRole::Leg)
            .count();
        if s.feet.len() != legs {
            return Err(bad(format!(
                "{} feet given, the robot has {legs} legs",
                s.feet.len()
            )));
        }
        let tolerance = self.cfg.contact_tolerance;
        let r = self.robot.limb_model.radius;
        let [roll, pitch, yaw] = s.body_rpy;
        let body_rot = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        let mut feet = s.feet.iter();
        let state = self.checked_start(V3::from(s.body_position), body_rot, s.energy, |m, _| {
            let &[x, y, z] = feet.next().expect("one foot per leg, counted above");
            let Some(rest) = self.terrain.rest(x, y, r) else {
                return Err(bad(format!(
                    "limb {}'s foot at ({x:.4}, {y:.4}) m: no terrain under it",
                    m.id
                )));
            };
            // The foot's lowest point where its sphere would rest.
            let ground = rest.z - r;
            if (z - ground).abs() > tolerance {
                return Err(bad(format!(
                    "limb {}'s foot at z = {z:.4} m, the terrain at ({x:.4}, {y:.4}) m is at {ground:.4} m (contact_tolerance {tolerance} m)",
                    m.id
                )));
            }
            Ok((V3::new(x, y, rest.z), rest.normal))
        })?;
        self.start = state;
        Ok(self)
    }
}
