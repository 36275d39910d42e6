//! What the simulator reports of every checked pose to an observer (traces, pictures): the
//! phase, the pose, its figures and a swing's path.

use super::State;
use crate::kinematics::V3;
use selfplan_proto::ModuleId;
use serde::Serialize;

/// The figures of a checked pose, for traces: how far it is from each limit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Figures {
    /// Signed distance of the centre of mass inside the support polygon, metres.
    pub com_margin_m: f64,
    /// The least vertical contact force of the accepted distribution, newtons.
    pub min_contact_force_n: f64,
    /// The largest |torque| / limit over all joints.
    pub max_torque_ratio: f64,
    /// Distance between the body and the terrain, metres.
    pub body_clearance_m: f64,
}

impl Figures {
    pub(super) const UNKNOWN: Figures = Figures {
        com_margin_m: f64::NAN,
        min_contact_force_n: f64::NAN,
        max_torque_ratio: f64::NAN,
        body_clearance_m: f64::NAN,
    };

    /// The worse of two poses' figures, figure by figure.
    pub(super) fn worst(self, o: Figures) -> Figures {
        Figures {
            com_margin_m: self.com_margin_m.min(o.com_margin_m),
            min_contact_force_n: self.min_contact_force_n.min(o.min_contact_force_n),
            max_torque_ratio: self.max_torque_ratio.max(o.max_torque_ratio),
            body_clearance_m: self.body_clearance_m.min(o.body_clearance_m),
        }
    }
}

/// The phase of a module a checked pose belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// A standing foot unloads: the other legs hold the robot.
    Lift,
    /// A foot or tip travels.
    Swing,
    /// A foot touches its target, still unloaded.
    Place,
    /// The module's final pose.
    End,
}

impl Phase {
    /// The name used in traces.
    pub const fn name(self) -> &'static str {
        match self {
            Phase::Lift => "lift",
            Phase::Swing => "swing",
            Phase::Place => "place",
            Phase::End => "end",
        }
    }
}

/// A checked pose reported to an observer: the phase, the pose and its figures. For a swing the
/// pose is where the travel ends and the figures are the worst over every sub-step.
#[derive(Clone, Copy, Debug)]
pub struct Probe<'a> {
    pub phase: Phase,
    pub state: &'a State,
    pub figures: Figures,
    /// The primitive module this pose belongs to (a macro's constituent).
    pub module: ModuleId,
    /// Whether this pose violated a constraint (the last probe of a stopped plan).
    pub violated: bool,
    /// A swing's path: the swinging limb (index into the robot's limbs) and the waypoints its
    /// tip travelled through in straight lines from where it was, the last the tip's position
    /// at this pose. `None` on every other phase.
    pub path: Option<(usize, &'a [V3])>,
}
