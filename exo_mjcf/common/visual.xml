<!-- Shared look of the mjexo models: materials, light, a floor-less backdrop. Included by each model. -->
<mujoco>
  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>
  <asset>
    <material name="frame" rgba="0.35 0.35 0.4 1"/>
    <material name="link" rgba="0.85 0.55 0.2 1"/>
    <material name="motor" rgba="0.15 0.15 0.18 1"/>
    <material name="limb" rgba="0.95 0.8 0.7 0.45"/>
  </asset>
</mujoco>
