<!--
  3-DOF shoulder-elbow-wrist upper-limb exoskeleton: the paper's 2-DOF arm (Table 2, see
  shoulder_elbow.xml) with a wrist flexion joint and a hand link, the paper's stated future work.

  The hand is not in the paper. Its values follow de Leva (1996, J. Biomech. 29:1223, Table 4,
  male): hand length 0.0862 m (wrist to the third metacarpale), mass 0.61 % of a 73 kg body
  (0.445 kg), CoM at 79.0 % of its length, radius of gyration about the flexion axis 51.3 % of its
  length; plus an exoskeleton hand link of 0.10 kg as a uniform rod over the same length
  (mjexo's choice, docs/fidelity.md). Combined: m3 = 0.5453 kg, Lc3 = 0.0635 m,
  I3 = 0.000984 kg m^2 about the CoM (src/mjexo/anthropometry.py computes the same numbers).

  Same conventions as the 2-DOF model: angles from the horizontal, vertical x-z plane, hinge axes
  -y, visual-only geoms, auto-reset disabled.
-->
<mujoco model="shoulder_elbow_wrist_exoskeleton">
  <include file="common/visual.xml"/>
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.001" gravity="0 0 -9.81" integrator="Euler">
    <flag autoreset="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="0 -1 0" damping="0" armature="0" frictionloss="0" limited="true"/>
    <geom contype="0" conaffinity="0" density="0" group="1"/>
    <motor gear="1" ctrllimited="true"/>
  </default>

  <worldbody>
    <light pos="0 -1.5 1.5" dir="0 1 -1"/>
    <geom name="frame_post" type="box" pos="-0.06 0 -0.25" size="0.02 0.04 0.30" material="frame"/>
    <geom name="shoulder_motor" type="cylinder" fromto="0 -0.07 0 0 -0.02 0" size="0.045" material="motor"/>

    <body name="upper_arm" pos="0 0 0">
      <joint name="shoulder" range="-90 150"/>
      <inertial pos="0.17 0 0" mass="2.25" diaginertia="0.01 0.2505 0.2505"/>
      <geom name="upper_arm_link" type="capsule" fromto="0 -0.05 0 0.34 -0.05 0" size="0.015" material="link"/>
      <geom name="upper_arm_limb" type="capsule" fromto="0.03 0 0 0.31 0 0" size="0.045" material="limb"/>
      <geom name="elbow_motor" type="cylinder" fromto="0.34 -0.07 0 0.34 -0.02 0" size="0.035" material="motor"/>

      <body name="forearm" pos="0.34 0 0">
        <joint name="elbow" range="-20 145"/>
        <inertial pos="0.125 0 0" mass="1.47" diaginertia="0.005 0.0925 0.0925"/>
        <geom name="forearm_link" type="capsule" fromto="0 -0.05 0 0.25 -0.05 0" size="0.012" material="link"/>
        <geom name="forearm_limb" type="capsule" fromto="0.02 0 0 0.23 0 0" size="0.035" material="limb"/>
        <geom name="wrist_motor" type="cylinder" fromto="0.25 -0.065 0 0.25 -0.02 0" size="0.025" material="motor"/>

        <body name="hand" pos="0.25 0 0">
          <joint name="wrist" range="-70 80"/>
          <inertial pos="0.06351 0 0" mass="0.5453" diaginertia="0.0002 0.000984 0.000984"/>
          <geom name="hand_link" type="capsule" fromto="0 -0.05 0 0.0862 -0.05 0" size="0.008" material="link"/>
          <geom name="hand_limb" type="box" pos="0.055 0 0" size="0.055 0.04 0.012" material="limb"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder_motor" joint="shoulder" ctrlrange="-60 60"/>
    <motor name="elbow_motor" joint="elbow" ctrlrange="-40 40"/>
    <motor name="wrist_motor" joint="wrist" ctrlrange="-15 15"/>
  </actuator>
</mujoco>
