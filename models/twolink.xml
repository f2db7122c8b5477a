<!--
  Planar two-link arm of Guechi, Bouzoualegh, Messikh, Blazic, "Model predictive control of a
  two-link robot arm", IC_ASET 2018, eq. 6: massless links of length L1 = L2 = 1 m, point masses
  M1 = M2 = 1 kg at the elbow and at the tip, no friction.

  Convention: z is up, both hinges turn about +y, and theta = 0 points the link straight up, so
  rotating (0, 0, L) by theta gives (L sin theta, 0, L cos theta): the paper's x = L sin theta,
  y = L cos theta.  This file is the one source of the plant's physical parameters; the
  controller reads M1, M2, L1, L2 and g from the compiled model.

  The point masses are explicit <inertial> elements with a negligible rotational inertia, and
  every geom is massless and collision-free, so MuJoCo's mass matrix equals the point-mass
  model to round-off.
-->
<mujoco model="twolink">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="1920" offheight="1080"/>
    <quality shadowsize="2048"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0" mass="0" density="0"/>
    <joint type="hinge" axis="0 1 0" damping="0" armature="0" frictionloss="0"/>
    <motor gear="1"/>
  </default>

  <asset>
    <material name="base" rgba="0.35 0.35 0.4 1"/>
    <material name="link" rgba="0.25 0.45 0.85 1"/>
    <material name="mass" rgba="0.9 0.45 0.15 1"/>
    <material name="tip" rgba="0.95 0.1 0.1 1"/>
  </asset>

  <worldbody>
    <!-- Visual only. The key light shines straight down, so the arm's shadow falls on the floor
         the video draws, as a thin streak, never on the backdrop beside the arm; the fill
         light, from the camera's side, casts none. The camera, square to the arm's plane at the
         shoulder's height (the paper's x-y view), frames the workspace (the 2 m reach, up and
         down) and, below it, the floor. -->
    <light name="key" pos="0 -1 6" dir="0 0 -1" type="directional" diffuse="0.6 0.6 0.6"/>
    <light name="fill" pos="0 -6 1" dir="0 1 0" type="directional" diffuse="0.35 0.35 0.35"
           castshadow="false"/>
    <camera name="front" pos="0 -6.04 0" xyaxes="1 0 0 0 0 1" fovy="45"/>
    <geom name="base" type="box" pos="0 0 -0.08" size="0.12 0.12 0.08" material="base"/>
    <body name="link1">
      <joint name="shoulder"/>
      <inertial pos="0 0 1" mass="1" diaginertia="1e-10 1e-10 1e-10"/>
      <geom name="link1" type="capsule" fromto="0 0 0 0 0 1" size="0.035" material="link"/>
      <geom name="mass1" type="sphere" pos="0 0 1" size="0.08" material="mass"/>
      <body name="link2" pos="0 0 1">
        <joint name="elbow"/>
        <inertial pos="0 0 1" mass="1" diaginertia="1e-10 1e-10 1e-10"/>
        <geom name="link2" type="capsule" fromto="0 0 0 0 0 1" size="0.035" material="link"/>
        <geom name="mass2" type="sphere" pos="0 0 1" size="0.08" material="tip"/>
        <site name="tip" pos="0 0 1" size="0.01"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder" joint="shoulder"/>
    <motor name="elbow" joint="elbow"/>
  </actuator>
</mujoco>
