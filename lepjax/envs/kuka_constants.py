"""Every constant of the simulated KUKA LWR 4+ and its tasks, defined once, with its source.

"paper" = Bogdanovic & Righetti 2019; "spec" = ../shared/SPEC.md; "ours" = our assumption (the paper
is silent); "KUKA" = the LWR 4+ data sheet values quoted in the spec. Units: SI (m, s, N, N m, rad).
"""
import math

import numpy as np

# --- robot (spec section 1; kinematics, masses: robots/kuka_lwr/README.md) -------------------------
N_JOINTS = 7
TORQUE_LIMITS = np.array([176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0])  # N m, KUKA
VELOCITY_LIMITS = np.deg2rad([110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0])  # rad/s, KUKA
JOINT_LIMITS = np.deg2rad([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0])  # +- rad, KUKA
# Action -> torque: tau = ACTION_TORQUE_SCALE * a + g(q), a in [-1, 1]^7 (spec section 1).
# ours: a fifth of the torque limits. With the joint friction of the MJCF (b = scale / v_max,
# robots/kuka_lwr/README.md "Joint friction") a saturated action settles near the velocity limits.
ACTION_TORQUE_FRACTION = 0.2
ACTION_TORQUE_SCALE = ACTION_TORQUE_FRACTION * TORQUE_LIMITS

# --- simulation (spec section 1 "suggested start"; MJCF option element) ---------------------------
PHYSICS_DT = 0.002  # s, MJCF <option timestep>
CONTROL_SUBSTEPS = 5  # physics steps per action: 100 Hz control
CONTROL_DT = PHYSICS_DT * CONTROL_SUBSTEPS  # 0.01 s

# --- scene (ours; MJCF robots/kuka_lwr/scene_table.xml) --------------------------------------------
TABLE_Z = 0.10  # m, height of the table plane in the robot base frame
TIP_RADIUS = 0.015  # m, radius of the spherical tool tip (MJCF geom "tip")
SURFACE_Z = TABLE_Z + TIP_RADIUS  # m, tip-centre height when it touches the table
# Tip/table contact is frictionless (MJCF condim="1"; ours). With Coulomb friction 0.2 (pyramidal or
# elliptic cone, 4 or 20 solver iterations, solref 0.01-0.04) the contact chattered while the tip slid
# under force control: in contact on only 16-48 % of steps at the same mean force (measured with the
# scripted circle_force controller, CPU, 2026-12-13). The paper (Bullet) gives no friction value.
TABLE_FRICTION = 0.0
# Home pose: tool pointing straight down, tip 0.17 m above the table at x = 0.53 m (ours).
HOME_QPOS = np.array([0.0, 0.5, 0.0, 1.6, 0.0, math.pi - 2.1, 0.0])
START_NOISE = 0.05  # rad, uniform joint perturbation of the start pose each episode (ours)

# --- episodes (spec section 2 suggestion: 3 s for tasks 1-2, 5 s for tasks 3-4) --------------------
EPISODE_STEPS = {"reach": 300, "force": 300, "circle": 500, "circle_force": 500}
# Safety stop (ours, like the KUKA controller's): the episode terminates if a joint exceeds this
# multiple of its velocity limit, or the state stops being finite.
SAFETY_VELOCITY_FACTOR = 1.5

# --- task instance ranges (ours; all inside the workspace reachable with the tool down) ------------
REACH_BOX = (np.array([0.35, -0.30, 0.20]), np.array([0.70, 0.30, 0.55]))  # goal box, m
TABLE_GOAL_BOX = (np.array([0.40, -0.25]), np.array([0.70, 0.25]))  # x, y of points on the table, m
FORCE_RANGE = (5.0, 15.0)  # N, desired normal force
CIRCLE_CENTER_BOX = (np.array([0.45, -0.15, 0.25]), np.array([0.60, 0.15, 0.45]))  # free-space centre
TABLE_CIRCLE_CENTER_BOX = (np.array([0.48, -0.12]), np.array([0.60, 0.12]))  # x, y on the table
RADIUS_RANGE = (0.05, 0.10)  # m
SPEED_RANGE = (0.06, 0.12)  # m/s, desired tangential speed (a 0.08 m circle at 0.1 m/s: 5 s a turn)
# Workspace guard used to validate user-given instances: the tip must stay within this distance of
# the shoulder (0, 0, 0.31) and above the table/floor; the arm reaches 0.97 m with the tool down.
SHOULDER = np.array([0.0, 0.0, 0.31])
MAX_REACH = 0.85

# --- rewards (spec section 2 "suggested shape": k(x) = 1 - tanh(x), weights summing to 1) ---------
POS_SCALE = 0.10  # m: k(d / POS_SCALE); 2 cm -> 0.80, 10 cm -> 0.24
ORI_SCALE = 0.50  # rad: tilt of the tool axis from straight down
VEL_SCALE = 0.5  # x v*: velocity error |v - v* t| relative to the desired speed (0.3 v* scores < 0.12)
FORCE_SCALE = 3.0  # N: |F_n - F*|; without contact k(F*/3) < 0.07
REWARD_WEIGHTS = {
    "reach": {"pos": 0.7, "ori": 0.3},
    "force": {"pos": 0.3, "ori": 0.25, "force": 0.3, "contact": 0.15},
    "circle": {"pos": 0.4, "vel": 0.4, "ori": 0.2},
    "circle_force": {"pos": 0.25, "vel": 0.25, "ori": 0.15, "force": 0.25, "contact": 0.1},
}
TASKS = tuple(EPISODE_STEPS)
TABLE_TASKS = ("force", "circle_force")
