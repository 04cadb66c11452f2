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

# --- scene (ours; MJCF robots/kuka_lwr/scene_table.xml, the one model of all four tasks) ----------
TABLE_Z = 0.10  # m, height of the table plane in the robot base frame (the MJCF's default mocap pos)
# The table is a mocap body, so its height is per-environment data. Tasks without a table (reach,
# circle) move it here, far below anything the tip can reach (shoulder 0.31 m, shoulder-to-tip reach
# 0.97 m with the tool down: the tip never gets below -0.7 m): the contact pair exists, its force is 0.
TABLE_AWAY_Z = -2.0  # m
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
# Over the start-noise box (every corner + 20 000 uniform draws, plain MuJoCo FK, 2026-12-15): the tip
# moves at most 0.079 m from the home tip and stays >= 0.129 m above the table surface (no contact at a
# reset: the start force is 0 without a contact pass). tests/test_envs.py checks both bounds.
START_TIP_MAX_DISPLACEMENT = 0.08  # m
START_TIP_MIN_CLEARANCE = 0.12  # m, tip-sphere bottom to table surface
HOME_TIP = np.array([0.5284, 0.0, 0.2861])  # m, tip centre at HOME_QPOS (forward kinematics; tested)

# --- episodes (spec section 2 suggestion: 3 s for tasks 1-2, 5 s for tasks 3-4) --------------------
EPISODE_STEPS = {"reach": 300, "force": 300, "circle": 500, "circle_force": 500}
MAX_EPISODE_STEPS = max(EPISODE_STEPS.values())  # the multi-task env's static episode length
# Safety stop (ours, like the KUKA controller's): the episode terminates if a joint exceeds this
# multiple of its velocity limit, or the state stops being finite.
SAFETY_VELOCITY_FACTOR = 1.5

# --- task instance ranges (ours) -------------------------------------------------------------------
# All inside the arm's dexterous workspace with the tool pointing down (issue 14, 2026-12-15). With
# the tool down the wrist centre sits 0.18 m above the tip, and the shoulder-to-wrist reach is 0.79 m
# (upper arm 0.40 + forearm 0.39). The scripted full reach (245-goal grid over the old box, CPU,
# 2026-12-15) scored >= 0.82 wherever the wrist was 0.40-0.75 m from the shoulder, and fell to
# 0.40-0.74 beyond 0.78 m (the far, high corner: the tool-down pose is out of reach there, the tip
# settled 1.3-2 cm off with a 3-5 deg tilt) and to 0.51-0.73 below 0.36 m (goals close to the base).
# Old ranges, until 2026-12-15: REACH_BOX x 0.35-0.70, y +-0.30, z 0.20-0.55 (wrist up to 0.87 m);
# CIRCLE_CENTER_BOX x 0.45-0.60, y +-0.15, z 0.25-0.45; TABLE_CIRCLE_CENTER_BOX x 0.48-0.60;
# RADIUS_RANGE 0.05-0.10; SPEED_RANGE 0.06-0.12.
# Now every reach goal has its wrist 0.38-0.74 m from the shoulder.
REACH_BOX = (np.array([0.38, -0.24, 0.18]), np.array([0.62, 0.24, 0.45]))  # goal box, m
# Reach goals are never drawn within this distance of the home tip: holding the start pose must not
# score like a solution (issue 14: "stay" scored 0.752 with a goal 4 cm from the start tip). "stay"
# keeps the (noisy) start tip, at most START_TIP_MAX_DISPLACEMENT from the home tip, so it stays
# >= 0.04 m from the goal, and its score is at most 0.3 + 0.7 k(0.04 / POS_SCALE) = 0.734 (ori term
# 1 at best), below the reach threshold minus the margin (tests/test_envs.py).
REACH_MIN_START_DIST = 0.12  # m
REACH_CANDIDATES = 32  # uniform draws per goal; the first outside the ball is the goal (all 32
# inside: probability < 0.25^32); then the fallback, the box corner farthest from the home tip.
TABLE_GOAL_BOX = (np.array([0.40, -0.25]), np.array([0.70, 0.25]))  # x, y of points on the table, m
FORCE_RANGE = (5.0, 15.0)  # N, desired normal force
# Circles (free space): the old box put circle points up to 0.82 m (wrist) from the shoulder and
# 0.55 m high, and small fast circles turned at up to 2.4 rad/s. 256 circles over a wider box (CPU,
# 2026-12-15): the full solution's score fell with the farthest wrist distance (-0.33 per m), the
# height of the centre (a longer approach) and the angular rate v*/r (a jittery velocity); worst
# 0.66 (r 0.05 m, v* 0.116 m/s, centre 0.46 m high). Now: wrist <= 0.71 m, centre <= 0.38 m high,
# v*/r <= 1.67 rad/s; circle_force shares the radius and speed ranges (its points <= 0.69 m away).
CIRCLE_CENTER_BOX = (np.array([0.45, -0.12, 0.22]), np.array([0.55, 0.12, 0.38]))  # free-space centre
TABLE_CIRCLE_CENTER_BOX = (np.array([0.48, -0.12]), np.array([0.58, 0.12]))  # x, y on the table
RADIUS_RANGE = (0.06, 0.10)  # m
SPEED_RANGE = (0.06, 0.10)  # m/s, desired tangential speed (a 0.08 m circle at 0.1 m/s: 5 s a turn)
# Workspace guard used to validate user-given instances: the tip must stay within this distance of
# the shoulder (0, 0, 0.31) and above the table/floor; the arm reaches 0.97 m with the tool down.
SHOULDER = np.array([0.0, 0.0, 0.31])
MAX_REACH = 0.85
_corners = np.array([[REACH_BOX[b][i] for i, b in enumerate(bits)] for bits in np.ndindex(2, 2, 2)])
REACH_FALLBACK_GOAL = _corners[np.argmax(np.linalg.norm(_corners - HOME_TIP, axis=1))]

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
TASKS = tuple(EPISODE_STEPS)  # TaskParams.task_id indexes this tuple
TASK_IDS = {task: i for i, task in enumerate(TASKS)}
TABLE_TASKS = ("force", "circle_force")  # the table at TABLE_Z; elsewhere at TABLE_AWAY_Z
CIRCLE_TASKS = ("circle", "circle_force")
