<!--
  2-DOF shoulder-elbow upper-limb exoskeleton of Abdullahi, Haruna & Chaichaowarat (JSAN 2024),
  Table 2. Angles are measured from the horizontal (Eq. 4): at q = 0 both links point along +x, and
  a positive angle lifts the link (+x towards +z). Gravity is -z, so the arm moves in the vertical
  x-z plane and both hinge axes are -y.

  Inertias: Table 2's I1, I2 enter Eq. 2 with m*Lc^2 added on top, so they are centre-of-mass
  inertias about the joint-axis direction (here the body y axis). The other two principal moments
  only have to make a valid inertia: they never act in this planar chain. With these, MuJoCo's mass
  matrix equals the corrected Eq. 2 (tests/test_model.py checks it to 1e-12).

  Geoms are visual only (no mass, no collisions): the mass properties come from <inertial>.
  Device limits not in the paper are chosen and justified in docs/fidelity.md: joint ranges
  (mechanical stops) and motor torque limits.
-->
<mujoco model="shoulder_elbow_exoskeleton">
  <include file="common/visual.xml"/>
  <compiler angle="degree" autolimits="true"/>
  <!-- 1 kHz, the paper's fixed step. Auto-reset is disabled: a diverged state is reported, never
       silently reset to qpos0 (see docs/fidelity.md, "Divergence"). -->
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
    <!-- the device's frame at the shoulder -->
    <geom name="frame_post" type="box" pos="-0.06 0 -0.25" size="0.02 0.04 0.30" material="frame"/>
    <geom name="shoulder_motor" type="cylinder" fromto="0 -0.07 0 0 -0.02 0" size="0.045" material="motor"/>

    <body name="upper_arm" pos="0 0 0">
      <joint name="shoulder" range="-90 150"/>
      <!-- m1 = 2.25 kg, Lc1 = 0.17 m, I1 = 0.2505 kg m^2 about the CoM (Table 2) -->
      <inertial pos="0.17 0 0" mass="2.25" diaginertia="0.01 0.2505 0.2505"/>
      <geom name="upper_arm_link" type="capsule" fromto="0 -0.05 0 0.34 -0.05 0" size="0.015" material="link"/>
      <geom name="upper_arm_limb" type="capsule" fromto="0.03 0 0 0.31 0 0" size="0.045" material="limb"/>
      <geom name="elbow_motor" type="cylinder" fromto="0.34 -0.07 0 0.34 -0.02 0" size="0.035" material="motor"/>

      <!-- L1 = 0.34 m -->
      <body name="forearm" pos="0.34 0 0">
        <joint name="elbow" range="-20 145"/>
        <!-- m2 = 1.47 kg, Lc2 = 0.125 m, I2 = 0.0925 kg m^2 about the CoM (Table 2) -->
        <inertial pos="0.125 0 0" mass="1.47" diaginertia="0.005 0.0925 0.0925"/>
        <geom name="forearm_link" type="capsule" fromto="0 -0.05 0 0.25 -0.05 0" size="0.012" material="link"/>
        <geom name="forearm_limb" type="capsule" fromto="0.02 0 0 0.23 0 0" size="0.035" material="limb"/>
        <!-- L2 = 0.25 m: the wrist -->
        <geom name="hand" type="sphere" pos="0.25 0 0" size="0.04" material="limb"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Direct-drive torque motors (gear 1, ctrl in Nm). Limits: docs/fidelity.md. -->
    <motor name="shoulder_motor" joint="shoulder" ctrlrange="-60 60"/>
    <motor name="elbow_motor" joint="elbow" ctrlrange="-40 40"/>
  </actuator>
</mujoco>
