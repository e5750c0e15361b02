<!-- Trileg: a three-legged walker designed for JOSHUA (no public Trileg asset exists).
     A 0.25 m sphere torso (as the ant's) with three legs at 60°, 180° and 300° around z, so +x (the
     walk direction) points between the two front legs. Each leg: a fixed 0.28 m strut, a hip with
     yaw (z) and pitch (leg-frame y, + lowers the thigh), a 0.28 m thigh, a knee (y, + bends the
     shin down) and a 0.56 m shin ending in a foot sphere. Capsule radius 0.08 m, density 5 kg/m³
     (the ant's): 0.33 kg torso, 0.76 kg in all. Motors: 7.5 N·m per unit action, ±4 (30 N·m, the
     Isaac ant's effort limit); the task sets the same from its params. Only the feet touch the
     ground (as in Brax's ant), so MJX checks three sphere-plane contacts. Limits: hip yaw ±40°,
     hip pitch −5°…60°, knee 40°…110°: like the ant's ankle stops, the lower stops carry the robot
     unpowered (it settles at a 0.38 m torso height, above the 0.31 m termination), and the upper
     ones let stance legs push the torso up while the swing leg folds to its stop. Joint armature 0.1
     (the reflected rotor inertia of small geared motors; damping 0.1 as the Isaac ant's): with the
     Isaac ant's armature 0.01 these light legs diverge under MuJoCo's Euler step at 1/120 s when torques
     saturate. The task steps with RK4 (joshua/envs/tasks/trileg.py). -->
<mujoco model="trileg">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.008333333333333333"/>
  <default>
    <joint armature="0.1" damping="0.1" limited="true"/>
    <geom contype="0" conaffinity="0" condim="3" density="5.0" friction="1 0.5 0.5" rgba="0.3 0.45 0.7 1"/>
    <motor ctrllimited="true" ctrlrange="-4 4" gear="7.5"/>
  </default>
  <asset>
    <texture builtin="gradient" height="100" rgb1="1 1 1" rgb2="0 0 0" type="skybox" width="100"/>
    <texture builtin="checker" height="100" name="texplane" rgb1="0 0 0" rgb2="0.8 0.8 0.8" type="2d" width="100"/>
    <material name="MatPlane" reflectance="0.5" shininess="1" specular="1" texrepeat="60 60" texture="texplane"/>
  </asset>
  <worldbody>
    <light cutoff="100" diffuse="1 1 1" dir="0 0 -1.3" directional="true" exponent="1" pos="0 0 1.3" specular=".1 .1 .1"/>
    <geom conaffinity="1" condim="3" material="MatPlane" name="floor" pos="0 0 0" size="40 40 40" type="plane" rgba="0.5 0.5 0.5 1"/>
    <body name="torso" pos="0 0 0.5">
      <camera name="track" mode="trackcom" pos="0 -3 0.3" xyaxes="1 0 0 0 0 1"/>
      <freejoint name="root"/>
      <geom name="torso_geom" type="sphere" size="0.25"/>
      <geom name="nose" type="sphere" size="0.05" pos="0.24 0 0.05" rgba="0.9 0.2 0.2 1" mass="0"/>
      <body name="leg_1" euler="0 0 60">
        <geom name="strut_1" type="capsule" fromto="0 0 0 0.28 0 0" size="0.08"/>
        <body name="thigh_1" pos="0.28 0 0">
          <joint name="hip_yaw_1" axis="0 0 1" range="-40 40"/>
          <joint name="hip_pitch_1" axis="0 1 0" range="-5 60"/>
          <geom name="thigh_1_geom" type="capsule" fromto="0 0 0 0.28 0 0" size="0.08"/>
          <body name="shin_1" pos="0.28 0 0">
            <joint name="knee_1" axis="0 1 0" range="40 110"/>
            <geom name="shin_1_geom" type="capsule" fromto="0 0 0 0.56 0 0" size="0.08"/>
            <geom name="foot_1" type="sphere" pos="0.56 0 0" size="0.08" contype="1" mass="0"/>
          </body>
        </body>
      </body>
      <body name="leg_2" euler="0 0 180">
        <geom name="strut_2" type="capsule" fromto="0 0 0 0.28 0 0" size="0.08"/>
        <body name="thigh_2" pos="0.28 0 0">
          <joint name="hip_yaw_2" axis="0 0 1" range="-40 40"/>
          <joint name="hip_pitch_2" axis="0 1 0" range="-5 60"/>
          <geom name="thigh_2_geom" type="capsule" fromto="0 0 0 0.28 0 0" size="0.08"/>
          <body name="shin_2" pos="0.28 0 0">
            <joint name="knee_2" axis="0 1 0" range="40 110"/>
            <geom name="shin_2_geom" type="capsule" fromto="0 0 0 0.56 0 0" size="0.08"/>
            <geom name="foot_2" type="sphere" pos="0.56 0 0" size="0.08" contype="1" mass="0"/>
          </body>
        </body>
      </body>
      <body name="leg_3" euler="0 0 300">
        <geom name="strut_3" type="capsule" fromto="0 0 0 0.28 0 0" size="0.08"/>
        <body name="thigh_3" pos="0.28 0 0">
          <joint name="hip_yaw_3" axis="0 0 1" range="-40 40"/>
          <joint name="hip_pitch_3" axis="0 1 0" range="-5 60"/>
          <geom name="thigh_3_geom" type="capsule" fromto="0 0 0 0.28 0 0" size="0.08"/>
          <body name="shin_3" pos="0.28 0 0">
            <joint name="knee_3" axis="0 1 0" range="40 110"/>
            <geom name="shin_3_geom" type="capsule" fromto="0 0 0 0.56 0 0" size="0.08"/>
            <geom name="foot_3" type="sphere" pos="0.56 0 0" size="0.08" contype="1" mass="0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="hip_yaw_1" joint="hip_yaw_1"/>
    <motor name="hip_pitch_1" joint="hip_pitch_1"/>
    <motor name="knee_1" joint="knee_1"/>
    <motor name="hip_yaw_2" joint="hip_yaw_2"/>
    <motor name="hip_pitch_2" joint="hip_pitch_2"/>
    <motor name="knee_2" joint="knee_2"/>
    <motor name="hip_yaw_3" joint="hip_yaw_3"/>
    <motor name="hip_pitch_3" joint="hip_pitch_3"/>
    <motor name="knee_3" joint="knee_3"/>
  </actuator>
</mujoco>
