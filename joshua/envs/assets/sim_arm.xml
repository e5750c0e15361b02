<!--
  sim_arm: a 6-DoF arm with a parallel gripper on a table, a graspable box and a goal marker.

  Written for this project (not copied from any robot package). The kinematic layout follows the
  common "UR-style" published pattern (pan about z, then lift/elbow/wrist_1 about y, wrist_2 about the
  link axis, wrist_3 about y), with round link lengths chosen so that the end effector covers the
  table area in front of the base. Why it looks like this:
    * primitive geoms only (capsules, boxes, spheres, one plane) so MJX can collide it cheaply;
    * every geom has contype/conaffinity 0 and the few contacts that matter are explicit <pair>s
      (object-table, object-fingers, fingers-table): MJX cost grows with contact candidates;
    * one position actuator per named joint (same name as the joint), ctrlrange = joint range, so
      a joint-position command is the action for MJX training and for the real-time ROS sim robot;
    * the second finger mirrors `gripper` through a joint equality, so the gripper is one DoF;
    * cameras `front` (fixed) and `wrist` (on the hand, looking along the fingers);
    * site `end_effector` sits between the finger pads (the grasp point);
    * the arm's bodies are gravity-compensated (gravcomp="1"), as a real arm's joint controllers
      are: without it the position actuators sag ~2 cm under the arm's weight, so a commanded
      pose is not where the gripper ends up;
    * the finger pads are 4 cm wide and 6 cm long, so a 5 cm box held between them cannot pivot
      about the grip axis under its own weight.
  Coordinates: the table top is the plane z = 0, the arm base stands on it at the origin, +x is in
  front of the robot. Joint limits agree with conf/robot/sim_arm.yaml.
-->
<mujoco model="sim_arm">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004" integrator="implicitfast" iterations="4" ls_iterations="8">
    <flag eulerdamp="disable"/>
  </option>

  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="1024"/>
  </visual>

  <default>
    <geom contype="0" conaffinity="0" condim="3" friction="1.0 0.005 0.0001" density="800"/>
    <joint damping="1.0" armature="0.05"/>
    <default class="link">
      <geom type="capsule" rgba="0.75 0.77 0.80 1"/>
    </default>
    <default class="joint_cap">
      <geom type="capsule" rgba="0.20 0.35 0.65 1"/>
    </default>
    <default class="finger">
      <geom type="box" size="0.02 0.006 0.03" rgba="0.15 0.15 0.15 1" friction="1.5 0.01 0.001"
            density="600"/>
      <joint type="slide" damping="2.0" armature="0.01"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1" density="0"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.55 0.45 0.35" rgb2="0.50 0.40 0.30"
             width="256" height="256"/>
    <material name="table" texture="grid" texrepeat="6 6" reflectance="0.05"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.6 0.7 0.8" rgb2="0.1 0.1 0.15"
             width="256" height="256"/>
  </asset>

  <worldbody>
    <light name="top" pos="0.3 0 1.5" dir="0 0 -1" diffuse="0.8 0.8 0.8" castshadow="true"/>
    <light name="side" pos="1.2 -1.0 1.0" dir="-1 1 -0.8" diffuse="0.3 0.3 0.3" castshadow="false"/>

    <!-- Table: the top is a collision plane at z = 0 (cheap in MJX); the rest is visual only. -->
    <geom name="table" type="plane" pos="0.3 0 0" size="0.6 0.6 0.02" material="table"/>
    <geom name="table_slab" class="visual" type="box" pos="0.3 0 -0.0205" size="0.6 0.6 0.02"
          rgba="0.45 0.35 0.25 1"/>
    <geom name="table_leg_fl" class="visual" type="box" pos="0.85 0.55 -0.4" size="0.03 0.03 0.36"
          rgba="0.3 0.25 0.2 1"/>
    <geom name="table_leg_fr" class="visual" type="box" pos="0.85 -0.55 -0.4" size="0.03 0.03 0.36"
          rgba="0.3 0.25 0.2 1"/>
    <geom name="table_leg_bl" class="visual" type="box" pos="-0.25 0.55 -0.4" size="0.03 0.03 0.36"
          rgba="0.3 0.25 0.2 1"/>
    <geom name="table_leg_br" class="visual" type="box" pos="-0.25 -0.55 -0.4" size="0.03 0.03 0.36"
          rgba="0.3 0.25 0.2 1"/>

    <camera name="front" pos="1.0 -0.75 0.75" xyaxes="0.731 0.682 0 -0.365 0.391 0.845" fovy="45"/>

    <!-- Arm -->
    <body name="base" pos="0 0 0">
      <geom name="base_geom" class="joint_cap" type="cylinder" size="0.07 0.05" pos="0 0 0.05"/>
      <body name="shoulder" pos="0 0 0.1" gravcomp="1">
        <joint name="shoulder_pan" type="hinge" axis="0 0 1" range="-3.1416 3.1416"/>
        <geom name="shoulder_geom" class="joint_cap" fromto="0 0 0 0 0 0.1" size="0.055"/>
        <body name="upper_arm" pos="0 0 0.1" gravcomp="1">
          <joint name="shoulder_lift" type="hinge" axis="0 1 0" range="-1.5708 1.5708"/>
          <geom name="shoulder_lift_cap" class="joint_cap" fromto="0 -0.06 0 0 0.06 0" size="0.05"/>
          <geom name="upper_arm_geom" class="link" fromto="0 0 0 0 0 0.3" size="0.04"/>
          <body name="forearm" pos="0 0 0.3" gravcomp="1">
            <joint name="elbow" type="hinge" axis="0 1 0" range="-2.6180 2.6180"/>
            <geom name="elbow_cap" class="joint_cap" fromto="0 -0.05 0 0 0.05 0" size="0.042"/>
            <geom name="forearm_geom" class="link" fromto="0 0 0 0 0 0.28" size="0.033"/>
            <body name="wrist_1_link" pos="0 0 0.28" gravcomp="1">
              <joint name="wrist_1" type="hinge" axis="0 1 0" range="-3.1416 3.1416"/>
              <geom name="wrist_1_geom" class="joint_cap" fromto="0 0 0 0 0 0.07" size="0.032"/>
              <body name="wrist_2_link" pos="0 0 0.07" gravcomp="1">
                <joint name="wrist_2" type="hinge" axis="0 0 1" range="-1.5708 1.5708"/>
                <geom name="wrist_2_geom" class="joint_cap" fromto="0 -0.035 0.03 0 0.035 0.03"
                      size="0.03"/>
                <body name="hand" pos="0 0 0.06" gravcomp="1">
                  <joint name="wrist_3" type="hinge" axis="0 1 0" range="-3.1416 3.1416"/>
                  <geom name="palm" type="box" size="0.03 0.055 0.015" pos="0 0 0.015"
                        rgba="0.25 0.25 0.28 1"/>
                  <camera name="wrist" pos="0.045 0 0.0" xyaxes="0 1 0 1 0 0" fovy="75"/>
                  <site name="end_effector" pos="0 0 0.075" size="0.008" rgba="1 0.2 0.2 1"/>
                  <body name="left_finger" pos="0 0 0.06" gravcomp="1">
                    <joint name="gripper" class="finger" axis="0 1 0" range="0 0.04"/>
                    <geom name="left_pad" class="finger" pos="0 0.008 0.0"/>
                  </body>
                  <body name="right_finger" pos="0 0 0.06" gravcomp="1">
                    <joint name="gripper_mirror" class="finger" axis="0 -1 0" range="0 0.04"/>
                    <geom name="right_pad" class="finger" pos="0 -0.008 0.0"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- Graspable object: a 5 cm box on the table. -->
    <body name="object" pos="0.45 0 0.025">
      <freejoint name="object_free"/>
      <geom name="object_geom" type="box" size="0.025 0.025 0.025" mass="0.1" rgba="0.85 0.3 0.2 1"
            friction="1.5 0.01 0.001"/>
    </body>

    <!-- Goal / target marker (mocap: moved by tasks, never collides). -->
    <body name="target" mocap="true" pos="0.45 0.2 0.2">
      <geom name="target_geom" class="visual" type="sphere" size="0.02" rgba="0.1 0.9 0.2 0.5"/>
    </body>
  </worldbody>

  <contact>
    <pair name="object_table" geom1="object_geom" geom2="table"/>
    <!-- Stiffer than MuJoCo's default soft contact (solref 0.02, solimp 0.9 0.95): a held box creeps
         down through soft friction; these halve the creep of a box held still for 4 s. -->
    <pair name="object_left" geom1="object_geom" geom2="left_pad" solref="0.01 1" solimp="0.95 0.99 0.001 0.5 2"/>
    <pair name="object_right" geom1="object_geom" geom2="right_pad" solref="0.01 1" solimp="0.95 0.99 0.001 0.5 2"/>
    <pair name="left_table" geom1="left_pad" geom2="table"/>
    <pair name="right_table" geom1="right_pad" geom2="table"/>
  </contact>

  <equality>
    <!-- The second finger mirrors the first: one gripper DoF. -->
    <joint name="finger_mirror" joint1="gripper_mirror" joint2="gripper" polycoef="0 1 0 0 0"
           solref="0.005 1"/>
  </equality>

  <actuator>
    <position name="shoulder_pan" joint="shoulder_pan" kp="300" kv="30" ctrlrange="-3.1416 3.1416"
              forcerange="-150 150"/>
    <position name="shoulder_lift" joint="shoulder_lift" kp="400" kv="40" ctrlrange="-1.5708 1.5708"
              forcerange="-150 150"/>
    <position name="elbow" joint="elbow" kp="300" kv="30" ctrlrange="-2.6180 2.6180"
              forcerange="-150 150"/>
    <position name="wrist_1" joint="wrist_1" kp="100" kv="10" ctrlrange="-3.1416 3.1416"
              forcerange="-28 28"/>
    <position name="wrist_2" joint="wrist_2" kp="100" kv="10" ctrlrange="-1.5708 1.5708"
              forcerange="-28 28"/>
    <position name="wrist_3" joint="wrist_3" kp="100" kv="10" ctrlrange="-3.1416 3.1416"
              forcerange="-28 28"/>
    <position name="gripper" joint="gripper" kp="500" kv="20" ctrlrange="0 0.04" forcerange="-20 20"/>
  </actuator>

  <sensor>
    <framepos name="end_effector_pos" objtype="site" objname="end_effector"/>
  </sensor>

  <keyframe>
    <!-- home: hand above the table in front of the base, fingers pointing down, gripper open. -->
    <key name="home"
         qpos="0 0.3 1.7 1.14 0 0 0.04 0.04  0.45 0 0.025 1 0 0 0"
         ctrl="0 0.3 1.7 1.14 0 0 0.04"
         mpos="0.45 0.2 0.2" mquat="1 0 0 0"/>
  </keyframe>
</mujoco>
