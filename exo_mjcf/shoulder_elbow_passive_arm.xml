<!--
  The paper's shoulder-elbow exoskeleton (shoulder_elbow.xml) as two bodies of its own strapped to a
  passive two-link human arm: the model with more degrees of freedom (4) than motors (2) that the
  one-loop design must run. The exoskeleton's links carry only their own mass (uniform rods of
  0.25 and 0.20 kg over 0.34 and 0.25 m); the human segments carry the rest, so that link and
  segment together have exactly Table 2's masses, centres of mass and inertias. Each segment is
  welded to its link (MuJoCo's soft weld with the stiffest time constant it allows at 1 ms, 2 ms); the
  human joints have no motor, so the controller never acts on them.

  The controller's own model of this arm is the plant's by default, in which its joints move only
  the light exoskeleton links (the human arm is another kinematic tree): give it the lumped arm
  with `--controller-model exo_mjcf/shoulder_elbow.xml` to compensate the human arm's weight too.
-->
<mujoco model="shoulder_elbow_with_passive_arm">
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

    <body name="upper_arm" pos="0 0 0">
      <joint name="shoulder" range="-90 150"/>
      <inertial pos="0.17 0 0" mass="0.25" diaginertia="0.0001 0.0024083 0.0024083"/>
      <geom name="upper_arm_link" type="capsule" fromto="0 -0.05 0 0.34 -0.05 0" size="0.015" material="link"/>
      <body name="forearm" pos="0.34 0 0">
        <joint name="elbow" range="-20 145"/>
        <inertial pos="0.125 0 0" mass="0.20" diaginertia="0.0001 0.0010417 0.0010417"/>
        <geom name="forearm_link" type="capsule" fromto="0 -0.05 0 0.25 -0.05 0" size="0.012" material="link"/>
      </body>
    </body>

    <body name="human_upper_arm" pos="0 0 0">
      <joint name="human_shoulder" range="-90 150"/>
      <inertial pos="0.17 0 0" mass="2.0" diaginertia="0.009 0.2480917 0.2480917"/>
      <geom name="upper_arm_limb" type="capsule" fromto="0.03 0 0 0.31 0 0" size="0.045" material="limb"/>
      <body name="human_forearm" pos="0.34 0 0">
        <joint name="human_elbow" range="-20 145"/>
        <inertial pos="0.125 0 0" mass="1.27" diaginertia="0.004 0.0914583 0.0914583"/>
        <geom name="forearm_limb" type="capsule" fromto="0.02 0 0 0.23 0 0" size="0.035" material="limb"/>
      </body>
    </body>
  </worldbody>

  <equality>
    <weld name="upper_arm_strap" body1="upper_arm" body2="human_upper_arm" solref="0.002 1"/>
    <weld name="forearm_strap" body1="forearm" body2="human_forearm" solref="0.002 1"/>
  </equality>

  <actuator>
    <motor name="shoulder_motor" joint="shoulder" ctrlrange="-60 60"/>
    <motor name="elbow_motor" joint="elbow" ctrlrange="-40 40"/>
  </actuator>
</mujoco>
