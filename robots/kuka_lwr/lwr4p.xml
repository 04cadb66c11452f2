<!-- KUKA LWR 4+ with a short tool ending in a spherical tip, torque-controlled, free space.
     Kinematics, limits, masses and inertias and their sources: README.md in this folder.
     Frames: world = robot base frame, z up; at q = 0 the arm points straight up.
     Only the tool tip ("tip") takes part in collisions (contype/conaffinity 1); all links are 0. -->
<mujoco model="kuka_lwr4p">
  <compiler angle="radian" autolimits="true"/>
  <!-- 2 ms physics step, implicit-fast integrator, Newton solver with ONE iteration (warm-started):
       with more, MJX wraps the solver in a while_loop, 2.5x slower per step on a GPU; the scripted
       contact controllers score the same (README.md here, "Solver"; BENCHMARKS.md). -->
  <option timestep="0.002" integrator="implicitfast" solver="Newton" iterations="1" ls_iterations="8"
          gravity="0 0 -9.81">
    <flag energy="disable"/>
  </option>

  <default>
    <default class="lwr">
      <geom type="capsule" contype="0" conaffinity="0" group="1" rgba="1 0.45 0.1 1" density="0"/>
      <joint type="hinge" limited="true" actuatorgravcomp="true" actuatorfrclimited="true"/>
      <motor ctrllimited="true" gear="1"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 2.5" dir="0 0 -1" directional="true"/>
    <body name="base" childclass="lwr">
      <geom name="base_geom" type="cylinder" size="0.07 0.055" pos="0 0 0.055" rgba="0.3 0.3 0.3 1"/>
      <body name="link1" gravcomp="1" pos="0 0 0.11">
        <joint name="j1" axis="0 0 1" range="-2.96706 2.96706" damping="18.3" armature="0.3" actuatorfrcrange="-176 176"/>
        <inertial pos="0 0 0.1" mass="2.35" diaginertia="0.00995 0.00995 0.00423"/>
        <geom name="link1_geom" fromto="0 0 0.02 0 0 0.2" size="0.06"/>
        <body name="link2" gravcomp="1" pos="0 0 0.2">
          <joint name="j2" axis="0 1 0" range="-2.0944 2.0944" damping="18.3" armature="0.3" actuatorfrcrange="-176 176"/>
          <inertial pos="0 0 0.1" mass="2.35" diaginertia="0.00995 0.00995 0.00423"/>
          <geom name="link2_geom" fromto="0 0 0 0 0 0.2" size="0.06"/>
          <body name="link3" gravcomp="1" pos="0 0 0.2">
            <joint name="j3" axis="0 0 1" range="-2.96706 2.96706" damping="9.0" armature="0.2" actuatorfrcrange="-100 100"/>
            <inertial pos="0 0 0.1" mass="2.35" diaginertia="0.00995 0.00995 0.00423"/>
            <geom name="link3_geom" fromto="0 0 0 0 0 0.2" size="0.06"/>
            <body name="link4" gravcomp="1" pos="0 0 0.2">
              <joint name="j4" axis="0 1 0" range="-2.0944 2.0944" damping="9.0" armature="0.2" actuatorfrcrange="-100 100"/>
              <inertial pos="0 0 0.1" mass="2.35" diaginertia="0.00995 0.00995 0.00423"/>
              <geom name="link4_geom" fromto="0 0 0 0 0 0.2" size="0.06"/>
              <body name="link5" gravcomp="1" pos="0 0 0.2">
                <joint name="j5" axis="0 0 1" range="-2.96706 2.96706" damping="5.6" armature="0.1" actuatorfrcrange="-100 100"/>
                <inertial pos="0 0 0.095" mass="1.6" diaginertia="0.00602 0.00602 0.00242"/>
                <geom name="link5_geom" fromto="0 0 0 0 0 0.19" size="0.055"/>
                <body name="link6" gravcomp="1" pos="0 0 0.19">
                  <joint name="j6" axis="0 1 0" range="-2.0944 2.0944" damping="2.4" armature="0.05" actuatorfrcrange="-38 38"/>
                  <inertial pos="0 0 0.0" mass="1.5" diaginertia="0.00219 0.00219 0.00188"/>
                  <geom name="link6_geom" type="sphere" size="0.055"/>
                  <body name="link7" gravcomp="1" pos="0 0 0">
                    <joint name="j7" axis="0 0 1" range="-2.96706 2.96706" damping="2.4" armature="0.05" actuatorfrcrange="-38 38"/>
                    <inertial pos="0 0 0.063" mass="0.1" diaginertia="0.00005 0.00005 0.00008"/>
                    <geom name="flange_geom" type="cylinder" size="0.04 0.0075" pos="0 0 0.0705" rgba="0.3 0.3 0.3 1"/>
                    <site name="flange" pos="0 0 0.078" size="0.005"/>
                    <body name="tool" gravcomp="1" pos="0 0 0.078">
                      <inertial pos="0 0 0.05" mass="0.2" diaginertia="0.00017 0.00017 0.00001"/>
                      <geom name="tool_geom" type="cylinder" size="0.012 0.0425" pos="0 0 0.0425" rgba="0.6 0.6 0.6 1"/>
                      <geom name="tip" type="sphere" size="0.015" pos="0 0 0.1" contype="1" conaffinity="1"
                            condim="1" rgba="0.1 0.1 0.9 1"/>
                      <site name="ee" pos="0 0 0.1" size="0.004"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Joint torque motors; ctrl is the policy torque [N m]. MuJoCo adds the gravity compensation
       g(q) of every moving body (gravcomp="1") through the actuators (actuatorgravcomp) at each
       physics step, and clamps the total at the KUKA torque limits (actuatorfrcrange), so the joint
       receives clip(ctrl + g(q), +-limits). ctrlrange repeats the limits as a guard. -->
  <actuator>
    <motor name="m1" joint="j1" class="lwr" ctrlrange="-176 176"/>
    <motor name="m2" joint="j2" class="lwr" ctrlrange="-176 176"/>
    <motor name="m3" joint="j3" class="lwr" ctrlrange="-100 100"/>
    <motor name="m4" joint="j4" class="lwr" ctrlrange="-100 100"/>
    <motor name="m5" joint="j5" class="lwr" ctrlrange="-100 100"/>
    <motor name="m6" joint="j6" class="lwr" ctrlrange="-38 38"/>
    <motor name="m7" joint="j7" class="lwr" ctrlrange="-38 38"/>
  </actuator>
</mujoco>
