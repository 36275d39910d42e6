//! Limb kinematics: closed-form inverse kinematics of a hip-yaw, hip-pitch, knee limb with the knee
//! bending upwards, its forward kinematics, the limb's joint positions, and joint torques from
//! loads.

use crate::robot::{JOINT_NAMES, LimbModel, LimbMount};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// A 3-vector in metres (world or body frame as stated).
pub type V3 = Vector3<f64>;

/// A limb's solved pose, world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LimbPose {
    pub hip: V3,
    pub knee: V3,
    pub tip: V3,
    /// Hip yaw, hip pitch, knee, radians.
    pub q: [f64; 3],
    /// Unit axis of hip yaw (body z).
    pub yaw_axis: V3,
    /// Unit axis of hip pitch and knee (normal to the limb's plane).
    pub pitch_axis: V3,
}

/// Why a tip position is not reachable.
#[derive(Clone, Debug, PartialEq)]
pub enum IkError {
    OutOfReach {
        distance: f64,
        reach: f64,
    },
    JointLimit {
        joint: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
}

impl std::fmt::Display for IkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            IkError::OutOfReach { distance, reach } => {
                write!(f, "tip {distance:.4} m from the hip, reach {reach:.4} m")
            }
            IkError::JointLimit {
                joint,
                value,
                min,
                max,
            } => {
                write!(f, "{joint} {value:.3} rad outside [{min:.3}, {max:.3}]")
            }
        }
    }
}

/// Solves limb `mount` for a tip at `tip` (world) with the body at `body_pos`, turned `body_rot`
/// (a rotation matrix: a pose's limbs each turn five vectors with it).
pub fn solve_limb(
    model: &LimbModel,
    mount: &LimbMount,
    body_pos: &V3,
    body_rot: &Rotation3<f64>,
    tip: &V3,
) -> Result<LimbPose, IkError> {
    let hip = body_pos + body_rot * V3::from(mount.mount);
    let p = body_rot.inverse_transform_vector(&(tip - hip));
    let [ox, oy] = mount.outward_dir();
    let rho = (p.x * p.x + p.y * p.y).sqrt();
    let (yaw, u) = if rho < 1e-9 {
        (0.0, V3::new(ox, oy, 0.0))
    } else {
        (
            (ox * p.y - oy * p.x).atan2(ox * p.x + oy * p.y),
            V3::new(p.x / rho, p.y / rho, 0.0),
        )
    };
    let (l1, l2) = (model.thigh, model.shank);
    let d = (rho * rho + p.z * p.z).sqrt();
    if d > l1 + l2 {
        return Err(IkError::OutOfReach {
            distance: d,
            reach: l1 + l2,
        });
    }
    // The knee's flexion is pi less the triangle's inner angle at the knee: its cosine is minus
    // the inner angle's, its sine the same (no sine or cosine computed).
    let cos_inner = ((l1 * l1 + l2 * l2 - d * d) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
    let knee = std::f64::consts::PI - cos_inner.acos();
    let (sk, ck) = ((1.0 - cos_inner * cos_inner).max(0.0).sqrt(), -cos_inner);
    // Pitch: the elevation of the hip-to-tip line plus the thigh's angle above that line, summed
    // as one angle (its sine and cosine by the sum identities, one arctangent).
    let (ex, ey) = (l1 + l2 * ck, l2 * sk);
    let (x, y) = (rho * ex - p.z * ey, p.z * ex + rho * ey);
    let pitch = y.atan2(x);
    let h = (x * x + y * y).sqrt();
    let (sp, cp) = if h > 1e-12 {
        (y / h, x / h)
    } else {
        pitch.sin_cos()
    };
    let q = [yaw, pitch, knee];
    for (i, joint) in model.joints().iter().enumerate() {
        if q[i] < joint.min || q[i] > joint.max || !q[i].is_finite() {
            return Err(IkError::JointLimit {
                joint: JOINT_NAMES[i],
                value: q[i],
                min: joint.min,
                max: joint.max,
            });
        }
    }
    let z = V3::z();
    let knee_body = (u * cp + z * sp) * l1;
    Ok(LimbPose {
        hip,
        knee: hip + body_rot * knee_body,
        tip: *tip,
        q,
        yaw_axis: body_rot * z,
        pitch_axis: body_rot * u.cross(&z),
    })
}

/// Forward kinematics: limb `mount`'s pose for joint angles `q` (hip yaw, hip pitch, knee, the
/// conventions of [`LimbModel`]) with the body at `body_pos`, `body_rot`. Joint limits are not
/// checked. The inverse of [`solve_limb`]: `forward_limb(.., solve_limb(.., tip)?.q).tip` is
/// `tip` to rounding.
pub fn forward_limb(
    model: &LimbModel,
    mount: &LimbMount,
    body_pos: &V3,
    body_rot: &UnitQuaternion<f64>,
    q: [f64; 3],
) -> LimbPose {
    let [yaw, pitch, knee] = q;
    let [ox, oy] = mount.outward_dir();
    let (s, c) = yaw.sin_cos();
    let u = V3::new(ox * c - oy * s, ox * s + oy * c, 0.0);
    let z = V3::z();
    let hip = body_pos + body_rot * V3::from(mount.mount);
    let knee_body = (u * pitch.cos() + z * pitch.sin()) * model.thigh;
    let shank = pitch - knee;
    let tip_body = knee_body + (u * shank.cos() + z * shank.sin()) * model.shank;
    LimbPose {
        hip,
        knee: hip + body_rot * knee_body,
        tip: hip + body_rot * tip_body,
        q,
        yaw_axis: body_rot * z,
        pitch_axis: body_rot * u.cross(&z),
    }
}

impl LimbPose {
    /// Joint torques (hip yaw, hip pitch, knee) that hold the limb against a force `force` applied
    /// to its tip and the weight of its own segments, newton metres (signed).
    pub fn torques(&self, model: &LimbModel, force: &V3, gravity: f64) -> [f64; 3] {
        let thigh_mid = (self.hip + self.knee) / 2.0;
        let shank_mid = (self.knee + self.tip) / 2.0;
        let g_thigh = V3::new(0.0, 0.0, -model.thigh_mass * gravity);
        let g_shank = V3::new(0.0, 0.0, -model.shank_mass * gravity);
        let about_hip = (self.tip - self.hip).cross(force)
            + (thigh_mid - self.hip).cross(&g_thigh)
            + (shank_mid - self.hip).cross(&g_shank);
        let about_knee =
            (self.tip - self.knee).cross(force) + (shank_mid - self.knee).cross(&g_shank);
        [
            self.yaw_axis.dot(&about_hip),
            self.pitch_axis.dot(&about_hip),
            self.pitch_axis.dot(&about_knee),
        ]
    }

    /// [`LimbPose::torques`] with no force at the tip: what holds the limb's own segments (the
    /// force terms, zero, left out).
    fn gravity_torques(&self, model: &LimbModel, gravity: f64) -> [f64; 3] {
        let thigh_mid = (self.hip + self.knee) / 2.0;
        let shank_mid = (self.knee + self.tip) / 2.0;
        let g_thigh = V3::new(0.0, 0.0, -model.thigh_mass * gravity);
        let g_shank = V3::new(0.0, 0.0, -model.shank_mass * gravity);
        let about_hip =
            (thigh_mid - self.hip).cross(&g_thigh) + (shank_mid - self.hip).cross(&g_shank);
        let about_knee = (shank_mid - self.knee).cross(&g_shank);
        [
            self.yaw_axis.dot(&about_hip),
            self.pitch_axis.dot(&about_hip),
            self.pitch_axis.dot(&about_knee),
        ]
    }

    /// How the joint torques depend on a force at `at` (world): torque `j` is `w[j] . F + g[j]`,
    /// where `g` holds the limb's own segments. Exact for the quasi-static limb (the torques are
    /// linear in the force).
    pub fn load_map(&self, model: &LimbModel, at: &V3, gravity: f64) -> ([V3; 3], [f64; 3]) {
        let g = self.gravity_torques(model, gravity);
        let w = [
            self.yaw_axis.cross(&(at - self.hip)),
            self.pitch_axis.cross(&(at - self.hip)),
            self.pitch_axis.cross(&(at - self.knee)),
        ];
        (w, g)
    }

    /// The limb's centre of mass weighted sum (mass times position) and mass.
    pub fn mass_moment(&self, model: &LimbModel) -> (V3, f64) {
        let thigh_mid = (self.hip + self.knee) / 2.0;
        let shank_mid = (self.knee + self.tip) / 2.0;
        (
            thigh_mid * model.thigh_mass + shank_mid * model.shank_mass,
            model.mass(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotModel;

    #[test]
    fn solved_pose_reaches_the_tip_with_segment_lengths() {
        let robot = RobotModel::paper();
        let mount = &robot.limbs[0];
        let body = V3::new(0.0, 0.0, 0.15);
        let rot = Rotation3::identity();
        let tip = V3::new(0.09, 0.13, 0.0);
        let pose = solve_limb(&robot.limb_model, mount, &body, &rot, &tip).expect("reachable");
        assert!(((pose.knee - pose.hip).norm() - robot.limb_model.thigh).abs() < 1e-9);
        assert!(((pose.tip - pose.knee).norm() - robot.limb_model.shank).abs() < 1e-9);
        assert!(pose.knee.z > pose.hip.z.min(tip.z), "knee bends upwards");
    }

    proptest::proptest! {
        /// Inverse kinematics of the tip that forward kinematics gives for angles within the
        /// paper robot's ranges returns those angles and that knee (the tip kept in front of
        /// the hip's vertical axis, where the yaw is unique), on every limb, the body rotated.
        #[test]
        fn inverse_kinematics_inverts_forward_kinematics(
            limb in 0usize..6,
            yaw in -1.2f64..1.2, pitch in -1.2f64..1.5, knee in 0.1f64..2.8,
            roll in -0.2f64..0.2, body_pitch in -0.2f64..0.2, body_yaw in -0.3f64..0.3,
        ) {
            let robot = RobotModel::paper();
            let model = &robot.limb_model;
            let mount = &robot.limbs[limb];
            let rho = model.thigh * pitch.cos() + model.shank * (pitch - knee).cos();
            proptest::prop_assume!(rho > 0.01);
            let body = V3::new(0.1, -0.05, 0.15);
            let rot = UnitQuaternion::from_euler_angles(roll, body_pitch, body_yaw);
            let fk = forward_limb(model, mount, &body, &rot, [yaw, pitch, knee]);
            let ik = solve_limb(model, mount, &body, &rot.to_rotation_matrix(), &fk.tip).expect("within reach and range");
            for (a, b) in ik.q.iter().zip([yaw, pitch, knee]) {
                proptest::prop_assert!((a - b).abs() < 1e-7, "{:?} against {:?}", ik.q, [yaw, pitch, knee]);
            }
            proptest::prop_assert!((ik.knee - fk.knee).norm() < 1e-7);
            proptest::prop_assert!((ik.pitch_axis - fk.pitch_axis).norm() < 1e-9);
        }
    }

    #[test]
    fn a_tip_beyond_reach_is_refused() {
        let robot = RobotModel::paper();
        let body = V3::new(0.0, 0.0, 0.15);
        let rot = Rotation3::identity();
        let tip = V3::new(0.0762, 0.5, 0.0);
        let err = solve_limb(&robot.limb_model, &robot.limbs[0], &body, &rot, &tip);
        assert!(matches!(err, Err(IkError::OutOfReach { .. })));
    }

    #[test]
    fn a_tip_behind_the_yaw_range_hits_the_joint_limit() {
        let robot = RobotModel::paper();
        let body = V3::new(0.0, 0.0, 0.15);
        let rot = Rotation3::identity();
        // Limb 1 (front left) reaching far forward along the body: yaw near -90 degrees.
        let tip = V3::new(0.0762 + 0.15, 0.0508 + 0.01, 0.0);
        let err = solve_limb(&robot.limb_model, &robot.limbs[0], &body, &rot, &tip);
        assert!(
            matches!(
                err,
                Err(IkError::JointLimit {
                    joint: "hip_yaw",
                    ..
                })
            ),
            "{err:?}"
        );
    }
}
