<!-- The LWR 4+ with the table: the one scene of all four tasks (lepjax.envs.kuka).
     The table top is a collision plane on a mocap body, so its height is per-environment data
     (mjx.Data.mocap_pos), not model: at z = 0.10 m (robot base frame, the default here) in the contact
     tasks (2 force, 4 circle + force), moved far below the arm's reach in the free-space tasks
     (1 reach, 3 circle; lepjax/envs/kuka_constants.py TABLE_AWAY_Z), where the contact pair exists but
     never touches. The box under it is visual only. Only the tool tip collides with it, frictionless
     (condim 1): with friction 0.2 MJX contact chattered while the tip slid under force control
     (kuka_constants.py TABLE_FRICTION). A contact sensor reports the tip/table force. -->
<mujoco model="kuka_lwr4p_table">
  <!-- The table comes before the arm, so its geom id is lower than the tip's (as when it was a world
       geom): MJX's contact sensor orients its frame by geom id, MuJoCo C by the contact's geom order,
       and only this order makes the two agree (lepjax reads the sign robustly either way:
       lepjax/envs/arm.py contact_force_world). -->
  <worldbody>
    <body name="table" mocap="true" pos="0 0 0.10">
      <geom name="table_top" type="plane" size="0.6 0.6 0.01" contype="1" conaffinity="1"
            condim="1" rgba="0.55 0.4 0.25 1"/>
      <geom name="table_body" type="box" pos="0.55 0 -0.05" size="0.35 0.5 0.0495" contype="0" conaffinity="0"
            rgba="0.45 0.32 0.2 1"/>
    </body>
  </worldbody>
  <include file="lwr4p.xml"/>
  <sensor>
    <!-- force in the contact frame (normal, tangent1, tangent2) plus that frame's axes, so lepjax can
         rotate it to the world frame; one slot (the sphere/plane pair has at most one contact). -->
    <contact name="tip_table" geom1="tip" geom2="table_top" num="1" data="found force normal tangent"/>
  </sensor>
</mujoco>
