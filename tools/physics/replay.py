"""Replays a selfplan plan in MuJoCo (`selfplan physics` runs this; it writes its input).

    python replay.py INPUT.json OUT.json            # the replay: OUT.json holds the verdict
    python replay.py --check-fk INPUT.json          # MuJoCo's kinematics of the traced joints

INPUT.json (written by `selfplan physics`): the model file, the plan's traced poses (body pose,
every limb's joints, which limbs stand, where the feet are), the goal, the thresholds. The robot
settles in its start pose, then the servos' targets go through the poses in order, each reached
in `seconds_per_pose` on a minimum-jerk clock along the motion the simulator checked (the pose's
`targets`: inverse kinematics of the body's line and turn, standing feet fixed, a swinging foot
through its path's waypoints); the body is never driven. At the end of every
pose the replay measures the body's position and orientation error against the plan, each
standing foot's slip (how far the material point at its sphere's sole has slid horizontally
since it was put down; rolling moves the sphere's centre, reported apart as its travel), the
contacts of body, thighs, shanks and swinging feet with the terrain over the pose's motion, and
the actuator forces against their limits. Verdict `held` when nothing left the plan and the goal
is reached; otherwise the first pose where physics left the plan and why: `fell`, `tipped`,
`collision`, `slip`, `saturated`, `departed`, `goal missed` (README, `selfplan physics`).
Exit 0 held, 1 not held, 2 bad input.

A closed loop (`selfplan physics --replan-every K`) replays a plan in segments: a segment's input
names `resume_state`, the state file the last segment saved (relative to OUT.json's directory),
to go on from instead of settling the key frame, `save_state`, where to save MuJoCo's state and
the measured body pose and footholds at its end, and `check_goal` false before the last segment.
"""
import json
import math
import os
import sys

import mujoco
import numpy as np

# Control updates: the servos' targets change every CONTROL_STEPS integration steps; contacts
# and forces are read at the same rate.
CONTROL_STEPS = 4
# How far from its foothold (in foot radii, horizontally) a foot may touch the terrain while it is
# put down or lifted.
LANDING_RADII = 2.0
# A foot the plan moves by more than this within a pose is moving, metres.
MOVED_M = 1e-6


def quat_of_euler(roll, pitch, yaw):
    """w, x, y, z of R = Rz(yaw) Ry(pitch) Rx(roll) (REP 103; nalgebra's from_euler_angles)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ])


def rot_angle(qa, qb):
    """The angle of the rotation between two unit quaternions, radians."""
    dot = abs(float(np.dot(qa, qb)))
    return 2.0 * math.acos(min(1.0, dot))


def euler_of_quat(q):
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


class Robot:
    """Indices into the model: joints, actuators, sites and geoms by limb."""

    def __init__(self, m, limbs):
        self.m = m
        self.limbs = limbs
        nid = lambda kind, name: mujoco.mj_name2id(m, kind, name)
        self.qadr, self.act = [], []
        for n in limbs:
            for j in ("hip_yaw", "hip_pitch", "knee"):
                jid = nid(mujoco.mjtObj.mjOBJ_JOINT, f"limb{n}_{j}")
                aid = nid(mujoco.mjtObj.mjOBJ_ACTUATOR, f"limb{n}_{j}")
                if jid < 0 or aid < 0:
                    raise ValueError(f"the model has no joint or actuator limb{n}_{j}")
                self.qadr.append(m.jnt_qposadr[jid])
                self.act.append(aid)
        self.qadr = np.array(self.qadr)
        self.act = np.array(self.act)
        self.limit = np.array([m.actuator_forcerange[a][1] for a in self.act])
        # kv / kp of each position servo (gainprm[0] = kp, biasprm[2] = -kv).
        self.lead = np.array([-m.actuator_biasprm[a][2] / m.actuator_gainprm[a][0] for a in self.act])
        self.tip_site = [nid(mujoco.mjtObj.mjOBJ_SITE, f"limb{n}_tip") for n in limbs]
        # The body each foot sphere belongs to: its own on a ball ankle, else the shank.
        self.sole_body = []
        for n in limbs:
            foot = nid(mujoco.mjtObj.mjOBJ_BODY, f"limb{n}_foot")
            self.sole_body.append(foot if foot >= 0 else nid(mujoco.mjtObj.mjOBJ_BODY, f"limb{n}_shank"))
        self.body = nid(mujoco.mjtObj.mjOBJ_BODY, "body")
        # What each geom is: ("terrain",), ("body",), (part, limb index).
        self.kind = {}
        for g in range(m.ngeom):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            if name.startswith("terrain"):
                self.kind[g] = ("terrain", None)
            elif name == "body":
                self.kind[g] = ("body", None)
            elif name.startswith("limb"):
                head, part = name[4:].split("_", 1)
                self.kind[g] = ("foot" if part in ("foot", "tip") else part, limbs.index(int(head)))

    def pose(self, d):
        return d.qpos[0:3].copy(), d.qpos[3:7].copy()

    def tips(self, d):
        return np.array([d.site_xpos[s].copy() for s in self.tip_site])

    def soles(self, d, r):
        """Each foot sphere's lowest point, and that material point in its sphere's frame."""
        out = []
        for k, s in enumerate(self.tip_site):
            low = d.site_xpos[s] - np.array([0.0, 0.0, r])
            b = self.sole_body[k]
            out.append((low, d.xmat[b].reshape(3, 3).T @ (low - d.xpos[b])))
        return out

    def moved_points(self, d, soles):
        """Where the material points `soles` gave are now, world frame."""
        return [d.xpos[b] + d.xmat[b].reshape(3, 3) @ local for b, (_, local) in zip(self.sole_body, soles)]


def load_input(path):
    with open(path) as f:
        spec = json.load(f)
    base = os.path.dirname(os.path.abspath(path))
    model = os.path.join(base, spec["model"])
    return spec, mujoco.MjModel.from_xml_path(model)


def check_fk(spec, m):
    """Puts every traced pose into the model (body pose, joints) and compares MuJoCo's tips
    with the trace's feet; prints the worst error; exit 1 above 1e-6 m."""
    robot = Robot(m, spec["limbs"])
    d = mujoco.MjData(m)
    r = spec["foot_radius"]
    legs = set(spec["legs"])
    worst = 0.0
    for p in spec["poses"]:
        b = p["body"]
        d.qpos[0:3] = [b[0], b[1], b[2]]
        d.qpos[3:7] = quat_of_euler(b[3], b[4], b[5])
        d.qpos[robot.qadr] = np.array(p["joints"]).reshape(-1)
        mujoco.mj_kinematics(m, d)
        for k, n in enumerate(spec["limbs"]):
            tip = d.site_xpos[robot.tip_site[k]].copy()
            if n in legs:
                tip[2] -= r
            worst = max(worst, float(np.linalg.norm(tip - np.array(p["feet"][k]))))
    print(f"{len(spec['poses'])} poses: worst distance between MuJoCo's tips and the trace's {worst:.2e} m")
    return 0 if worst <= 1e-6 else 1


class Frames:
    """`--render`: a side view following the body every `every_poses` poses (and at the start and
    a fall), saved as DIR/frames/NNNN.png, an animated GIF DIR/replay.gif and a sheet of twelve
    frames DIR/sheet.png. Rendered offscreen (MUJOCO_GL=egl)."""

    def __init__(self, m, spec, out_path):
        self.spec = spec
        self.shots = []
        if not spec:
            return
        from PIL import Image  # noqa: F401 (fail early when the package is missing)
        self.dir = os.path.join(os.path.dirname(os.path.abspath(out_path)), "frames")
        os.makedirs(self.dir, exist_ok=True)
        self.renderer = mujoco.Renderer(m, spec["height"], spec["width"])
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.cam.distance = spec.get("distance", 0.75)
        self.cam.azimuth = SIDE_AZIMUTH
        self.cam.elevation = -6.0

    def shoot(self, d, pose, force=False):
        if not self.spec or not (force or pose < 0 or (pose + 1) % self.spec["every_poses"] == 0):
            return
        from PIL import Image
        self.cam.lookat[:] = [d.qpos[0], d.qpos[1], max(0.08, d.qpos[2] * 0.6)]
        self.renderer.update_scene(d, self.cam)
        path = os.path.join(self.dir, f"{len(self.shots):04d}.png")
        Image.fromarray(self.renderer.render()).save(path)
        self.shots.append(path)

    def finish(self):
        if not self.spec or not self.shots:
            return None
        from PIL import Image
        base = os.path.dirname(self.dir)
        imgs = [Image.open(p).convert("RGB") for p in self.shots]
        gif = os.path.join(base, "replay.gif")
        imgs[0].save(gif, save_all=True, append_images=imgs[1:], duration=80, loop=0, optimize=True)
        pick = [imgs[round(k * (len(imgs) - 1) / 11)] for k in range(12)] if len(imgs) >= 12 else imgs
        w, h = imgs[0].size
        cols = 4
        sheet = Image.new("RGB", (cols * w, ((len(pick) + cols - 1) // cols) * h), "white")
        for k, im in enumerate(pick):
            sheet.paste(im, ((k % cols) * w, (k // cols) * h))
        sheet.save(os.path.join(base, "sheet.png"))
        self.renderer.close()
        return {"frames": len(self.shots), "gif": "replay.gif", "sheet": "sheet.png"}


# The free camera's azimuth that looks along +y (x to the right, as our side view draws it).
SIDE_AZIMUTH = 90.0


def min_jerk(s):
    return s * s * s * (10 - 15 * s + 6 * s * s)


def replay(spec, m, out_path):
    th = spec["thresholds"]
    T = spec["seconds_per_pose"]
    robot = Robot(m, spec["limbs"])
    d = mujoco.MjData(m)
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "start")
    mujoco.mj_resetDataKeyframe(m, d, key)
    legs = [k for k, n in enumerate(spec["limbs"]) if n in set(spec["legs"])]
    poses = spec["poses"]
    dt = m.opt.timestep * CONTROL_STEPS
    sat_chunks = max(1, int(round(th["saturation_seconds"] / dt)))

    def targets(p):
        return np.array(p["joints"]).reshape(-1)

    q_start = np.array(spec["start_joints"]).reshape(-1)
    base = os.path.dirname(os.path.abspath(out_path))
    if spec.get("resume_state"):
        # A closed loop's next segment: MuJoCo's state where the last one left it (no settling:
        # the robot goes on from where it is; its first move starts from the servos' targets).
        with open(os.path.join(base, spec["resume_state"])) as f:
            saved = json.load(f)
        d.time = saved["time"]
        d.qpos[:] = saved["qpos"]
        d.qvel[:] = saved["qvel"]
        d.ctrl[:] = saved["ctrl"]
        mujoco.mj_forward(m, d)
        q_start = np.array(saved["ctrl"])[robot.act]
    else:
        d.ctrl[robot.act] = q_start
        # Settle: the start pose held.
        for _ in range(max(1, int(round(spec["settle_seconds"] / dt)))):
            mujoco.mj_step(m, d, CONTROL_STEPS)
    standing = list(spec["start_contact"])
    tips = robot.tips(d)
    anchor = [tips[k][:2].copy() if standing[k] else None for k in range(len(spec["limbs"]))]
    # How far each standing foot has slid since it was put down: the horizontal displacements of
    # the sphere's material point at its sole over the control steps, added as vectors (rolling
    # moves the sphere's centre, not that point; contact jitter cancels out).
    slid = [np.zeros(2) if standing[k] else None for k in range(len(spec["limbs"]))]

    frames = Frames(m, spec.get("render"), out_path)
    frames.shoot(d, -1)
    per_pose, events = [], []
    worst = {"body_error_m": 0.0, "tilt_error_deg": 0.0, "slip_m": 0.0, "travel_m": 0.0, "torque_ratio": 0.0}
    body_errors, tilt_errors = [], []
    prev = q_start
    over = np.zeros(len(robot.act), dtype=int)
    r = spec["foot_radius"]
    start_feet = spec["start_feet"]
    start_grounded = spec["start_contact"]
    for i, p in enumerate(poses):
        goal_q = targets(p)
        contact_end = p["contact"]
        begin_tips = robot.tips(d)
        moving = [math.dist(a, b) > MOVED_M for a, b in zip(start_feet, p["feet"])]
        touched = set()
        ratio = 0.0
        hardest = None
        saturated = None
        chunks = max(1, int(round(T / dt)))
        path = np.array([prev] + [np.array(t).reshape(-1) for t in p["targets"]])

        def target(c):
            # The motion's parameter along the pose's joint targets, on a minimum-jerk clock.
            x = min_jerk(min(1.0, max(0.0, c / chunks))) * (len(path) - 1)
            j = min(int(x), len(path) - 2)
            return path[j] + (path[j + 1] - path[j]) * (x - j)

        for c in range(1, chunks + 1):
            # A tracking servo: force kp (q* - q) + kv (q*' - q'), the position actuator's
            # kp (ctrl - q) - kv q' with ctrl = q* + (kv / kp) q*'.
            q_ref = target(c)
            v_ref = (target(c + 0.5) - target(c - 0.5)) / dt
            d.ctrl[robot.act] = q_ref + robot.lead * v_ref
            soles = robot.soles(d, r)
            mujoco.mj_step(m, d, CONTROL_STEPS)
            for k, now in enumerate(robot.moved_points(d, soles)):
                if standing[k] and contact_end[k] and slid[k] is not None:
                    slid[k] += now[:2] - soles[k][0][:2]
            f = np.abs(d.actuator_force[robot.act]) / robot.limit
            if float(f.max()) > ratio:
                ratio = float(f.max())
                a = int(f.argmax())
                hardest = f"limb {spec['limbs'][a // 3]} {('hip_yaw', 'hip_pitch', 'knee')[a % 3]}"
            at = f >= 0.999
            over = np.where(at, over + 1, 0)
            if saturated is None and over.max() >= sat_chunks:
                a = int(over.argmax())
                saturated = f"limb {spec['limbs'][a // 3]} {('hip_yaw', 'hip_pitch', 'knee')[a % 3]} at its torque limit for {th['saturation_seconds']:.3f} s"
            for n in range(d.ncon):
                g1, g2 = d.contact[n].geom
                k1, k2 = robot.kind.get(g1), robot.kind.get(g2)
                if k1 is None or k2 is None:
                    continue
                other = k2 if k1[0] == "terrain" else k1 if k2[0] == "terrain" else None
                if other is None:
                    continue
                part, limb = other
                if part == "foot":
                    # A foot the pose does not move may touch the terrain (it stands: its slip is
                    # measured apart). A foot the pose moves may touch it only where it lifts off
                    # (within LANDING_RADII foot radii of where it was when the pose began) and
                    # where it is put down (as near its planned foothold); anywhere else, or a
                    # foot that neither starts nor ends on the terrain, collides.
                    if not moving[limb]:
                        continue
                    at = d.contact[n].pos
                    near = [f for f, g in ((begin_tips[limb], start_grounded[limb]), (p["feet"][limb], p["grounded"][limb])) if g]
                    if any(math.hypot(at[0] - f[0], at[1] - f[1]) <= LANDING_RADII * r for f in near):
                        continue
                touched.add(("body" if part == "body" else f"limb {spec['limbs'][limb]} {part}"))
        prev = goal_q
        # Measured at the pose's end.
        pos, quat = robot.pose(d)
        b = p["body"]
        want_q = quat_of_euler(b[3], b[4], b[5])
        body_err = float(np.linalg.norm(pos - np.array(b[:3])))
        tilt_err = math.degrees(rot_angle(quat, want_q))
        # The body's z axis from the world's vertical.
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1 - 2 * (quat[1] ** 2 + quat[2] ** 2)))))
        tips = robot.tips(d)
        slips = [None] * len(spec["limbs"])
        travels = [None] * len(spec["limbs"])
        for k in range(len(spec["limbs"])):
            if contact_end[k] and standing[k] and anchor[k] is not None:
                travels[k] = float(np.linalg.norm(tips[k][:2] - anchor[k]))
                slips[k] = float(np.linalg.norm(slid[k]))
            elif contact_end[k]:
                anchor[k] = tips[k][:2].copy()
                slid[k] = np.zeros(2)
                travels[k] = slips[k] = 0.0
            else:
                anchor[k] = None
                slid[k] = None
        standing = list(contact_end)
        start_feet, start_grounded = p["feet"], p["grounded"]
        slip = max([s for s in slips if s is not None], default=0.0)
        body_errors.append(body_err)
        tilt_errors.append(tilt_err)
        worst["body_error_m"] = max(worst["body_error_m"], body_err)
        worst["tilt_error_deg"] = max(worst["tilt_error_deg"], tilt_err)
        worst["slip_m"] = max(worst["slip_m"], slip)
        worst["travel_m"] = max([worst["travel_m"]] + [t for t in travels if t is not None])
        worst["torque_ratio"] = max(worst["torque_ratio"], ratio)
        found = []
        if tilt_err > th["fall_tilt_deg"] or pos[2] < b[2] - th["fall_drop_m"]:
            found.append(("fell", f"the body turned {tilt_err:.1f} degrees from the plan (upright {tilt:.1f}), {b[2] - pos[2]:.4f} m below it"))
        if tilt_err > th["max_tilt_error_deg"]:
            found.append(("tipped", f"the body turned {tilt_err:.2f} degrees from the plan (at most {th['max_tilt_error_deg']})"))
        if touched:
            found.append(("collision", "touched the terrain: " + ", ".join(sorted(touched))))
        if slip > th["max_slip_m"]:
            k = max((k for k in range(len(slips)) if slips[k] is not None), key=lambda k: slips[k])
            found.append(("slip", f"limb {spec['limbs'][k]}'s standing foot slid {slip:.4f} m (at most {th['max_slip_m']})"))
        if saturated:
            found.append(("saturated", saturated))
        if body_err > th["max_body_error_m"]:
            found.append(("departed", f"the body is {body_err:.4f} m from the plan (at most {th['max_body_error_m']})"))
        for cause, detail in found:
            events.append({"pose": i, "index": p["index"], "module": p["module"], "phase": p["phase"], "cause": cause, "detail": detail})
        per_pose.append({
            "pose": i, "index": p["index"], "module": p["module"], "phase": p["phase"],
            "body": [float(v) for v in pos] + list(euler_of_quat(quat)),
            "body_error_m": body_err, "tilt_error_deg": tilt_err,
            "slip_m": slips, "foot_travel_m": travels, "max_torque_ratio": ratio, "hardest_joint": hardest,
            "touched": sorted(touched),
        })
        frames.shoot(d, i)
        if any(c == "fell" for c, _ in found):
            frames.shoot(d, i, force=True)
            break
    # The goal: the body past it and every leg's foot resting on the tread the plan ends on.
    pos, _ = robot.pose(d)
    tips = robot.tips(d)
    missed = []
    if len(per_pose) < len(poses):
        missed.append("the replay stopped at a fall")
    if not spec.get("check_goal", True):
        pass
    elif spec.get("goal_disk"):
        gx, gy, gr = spec["goal_disk"]
        off = ((pos[0] - gx) ** 2 + (pos[1] - gy) ** 2) ** 0.5
        if off > gr + th["max_body_error_m"]:
            missed.append(f"the body {off:.4f} m from the goal's centre ({gx:.4f}, {gy:.4f}), its radius {gr:.4f} m")
    elif pos[0] < spec["goal_x"] - th["max_body_error_m"]:
        missed.append(f"the body at x = {pos[0]:.4f} m, the goal {spec['goal_x']:.4f} m")
    for t in spec["final_treads"] if spec.get("check_goal", True) else []:
        k = spec["limbs"].index(t["limb"])
        x, z = tips[k][0], tips[k][2] - r
        if not (t["x0"] <= x <= t["x1"]) or abs(z - t["z"]) > th["max_body_error_m"]:
            missed.append(f"limb {t['limb']}'s foot at x = {x:.4f}, z = {z:.4f} m, not on the tread [{t['x0']:.4f}, {t['x1']:.4f}] at z = {t['z']:.4f}")
    goal = not missed
    if not goal:
        events.append({"pose": len(per_pose) - 1, "index": poses[-1]["index"], "module": poses[-1]["module"],
                       "phase": poses[-1]["phase"], "cause": "goal missed", "detail": "; ".join(missed)})
    first = events[0] if events else None
    report = {
        "verdict": "held" if first is None else "not held",
        "cause": first["cause"] if first else None,
        "first": first,
        "events": events,
        "seconds_per_pose": T,
        "poses": len(poses),
        "poses_replayed": len(per_pose),
        "goal_reached": goal,
        "body_error_m": {"median": float(np.median(body_errors)) if body_errors else 0.0, "max": worst["body_error_m"]},
        "tilt_error_deg": {"median": float(np.median(tilt_errors)) if tilt_errors else 0.0, "max": worst["tilt_error_deg"]},
        "max_slip_m": worst["slip_m"],
        "max_foot_travel_m": worst["travel_m"],
        "max_torque_ratio": worst["torque_ratio"],
        "thresholds": th,
        "mujoco": mujoco.__version__,
        "per_pose": per_pose,
    }
    report["render"] = frames.finish()
    if spec.get("save_state"):
        # Where the robot is, as the closed loop reads it: the body's pose, every leg's contact
        # point (its sphere's lowest point), and MuJoCo's whole state to go on from.
        pos, quat = robot.pose(d)
        tips = robot.tips(d)
        state = {
            "time": float(d.time), "qpos": d.qpos.tolist(), "qvel": d.qvel.tolist(), "ctrl": d.ctrl.tolist(),
            "body_position": [float(v) for v in pos], "body_rpy": list(euler_of_quat(quat)),
            "feet": [[float(tips[k][0]), float(tips[k][1]), float(tips[k][2] - r)] for k in legs],
        }
        tmp = os.path.join(base, spec["save_state"]) + ".tmp"
        with open(tmp, "w") as f:
            json.dump(state, f)
        os.replace(tmp, os.path.join(base, spec["save_state"]))
    tmp = out_path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(report, f, indent=1)
    os.replace(tmp, out_path)
    print(f"replayed {len(per_pose)} of {len(poses)} poses at {T} s each (MuJoCo {mujoco.__version__})")
    print(f"body error median {report['body_error_m']['median'] * 1000:.1f} mm, worst {worst['body_error_m'] * 1000:.1f} mm; "
          f"orientation worst {worst['tilt_error_deg']:.2f} deg; worst slip {worst['slip_m'] * 1000:.1f} mm "
          f"(a standing foot's centre travels up to {worst['travel_m'] * 1000:.1f} mm); "
          f"worst torque ratio {worst['torque_ratio']:.2f}")
    if first is None:
        print("verdict: held")
        return 0
    print(f"verdict: not held: {first['cause']} at pose {first['pose']} (module {first['index']}, {first['module']:03d} {first['phase']}): {first['detail']}")
    return 1


def main(argv):
    try:
        if len(argv) == 3 and argv[1] == "--check-fk":
            spec, m = load_input(argv[2])
            return check_fk(spec, m)
        if len(argv) == 3:
            spec, m = load_input(argv[1])
            return replay(spec, m, argv[2])
    except (OSError, ValueError, KeyError) as e:
        print(f"replay: {e}", file=sys.stderr)
        return 2
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
