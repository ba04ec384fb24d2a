<?xml version="1.0"?>
<!--
  SOE second robot: a Mamba-class compact wet-mix sprayer (small tunnels and mines).

  Same frame and conventions as potenza.urdf: carrier origin on the ground between the axles,
  x right, y forward, z up; metres and radians. One telescopic boom on a 270-degree slew, a
  rotating, tilting nozzle head, no second boom. Speeds, nozzle, lights, pump range and
  controls are in mamba.toml; docs/robot.md gives the basis of the numbers (arm reach up to
  about 7.8 m from the slew pivot, 20 m3/h pump). Visuals are meshes built at load from the
  size each gives (soe: meshes, see potenza.urdf); collisions are convex primitives.
-->
<robot name="mamba">
  <material name="boom_yellow"><color rgba="0.95 0.72 0.10 1"/></material>
  <material name="chassis_grey"><color rgba="0.30 0.32 0.34 1"/></material>
  <material name="cab_glass"><color rgba="0.25 0.35 0.40 1"/></material>
  <material name="tyre_black"><color rgba="0.06 0.06 0.06 1"/></material>
  <material name="steel"><color rgba="0.62 0.63 0.65 1"/></material>
  <material name="chrome"><color rgba="0.80 0.81 0.83 1"/></material>
  <material name="hose_black"><color rgba="0.10 0.10 0.11 1"/></material>

  <link name="carrier">
    <visual>
      <origin xyz="0 -0.2 0.95"/>
      <geometry><mesh filename="soe:chassis" scale="2.0 5.4 0.9"/></geometry>
      <material name="chassis_grey"/>
    </visual>
    <visual>
      <origin xyz="-0.4 -2.0 1.95"/>
      <geometry><mesh filename="soe:cab" scale="1.1 1.3 1.1"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="-0.4 -2.0 1.95"/>
      <geometry><mesh filename="soe:cab_glass" scale="1.1 1.3 1.1"/></geometry>
      <material name="cab_glass"/>
    </visual>
    <visual>
      <origin xyz="0.45 -0.3 1.7"/>
      <geometry><mesh filename="soe:hood" scale="1.0 2.0 0.6"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="0.58 -2.05 1.7"/>
      <geometry><mesh filename="soe:hopper" scale="0.75 0.9 0.6"/></geometry>
      <material name="steel"/>
    </visual>
    <visual>
      <origin xyz="-1.0 1.7 0.5" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel" scale="1.0 1.0 0.4"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <visual>
      <origin xyz="-1.0 1.7 0.5" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel_rim" scale="1.0 1.0 0.4"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="-1.0 -1.7 0.5" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel" scale="1.0 1.0 0.4"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <visual>
      <origin xyz="-1.0 -1.7 0.5" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel_rim" scale="1.0 1.0 0.4"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="1.0 1.7 0.5" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel" scale="1.0 1.0 0.4"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <visual>
      <origin xyz="1.0 1.7 0.5" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel_rim" scale="1.0 1.0 0.4"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="1.0 -1.7 0.5" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel" scale="1.0 1.0 0.4"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <visual>
      <origin xyz="1.0 -1.7 0.5" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel_rim" scale="1.0 1.0 0.4"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="-0.85 2.6 0.65"/>
      <geometry><box size="0.18 0.18 0.75"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="-0.85 2.6 0.25"/>
      <geometry><box size="0.36 0.36 0.05"/></geometry>
      <material name="chassis_grey"/>
    </visual>
    <visual>
      <origin xyz="0.85 2.6 0.65"/>
      <geometry><box size="0.18 0.18 0.75"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="0.85 2.6 0.25"/>
      <geometry><box size="0.36 0.36 0.05"/></geometry>
      <material name="chassis_grey"/>
    </visual>
    <collision>
      <origin xyz="0 -0.2 0.95"/>
      <geometry><box size="2.0 5.4 0.9"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.4 -2.0 1.95"/>
      <geometry><box size="1.1 1.3 1.1"/></geometry>
    </collision>
  </link>

  <link name="turret">
    <visual>
      <origin xyz="0 0 0.2"/>
      <geometry><mesh filename="soe:turret" scale="0.7 0.7 0.4"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.2"/>
      <geometry><cylinder radius="0.35" length="0.4"/></geometry>
    </collision>
  </link>
  <joint name="boom_slew" type="revolute">
    <parent link="carrier"/>
    <child link="turret"/>
    <origin xyz="0 2.1 1.4"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.3562" upper="2.3562"/>
  </joint>

  <link name="boom1">
    <visual>
      <origin xyz="0 1.9 0"/>
      <geometry><mesh filename="soe:boom_section" scale="0.36 4.2 0.4"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="0 1.1 -0.29"/>
      <geometry><mesh filename="soe:lift_ram" scale="0.16 2.0 0.16"/></geometry>
      <material name="chrome"/>
    </visual>
    <visual>
      <origin xyz="-0.25 1.9 -0.08" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.05" length="3.9"/></geometry>
      <material name="hose_black"/>
    </visual>
    <visual>
      <origin xyz="0 3.72 0.28"/>
      <geometry><box size="0.16 0.1 0.12"/></geometry>
      <material name="chassis_grey"/>
    </visual>
    <collision>
      <origin xyz="0 1.9 0"/>
      <geometry><box size="0.36 4.2 0.4"/></geometry>
    </collision>
  </link>
  <joint name="boom_lift" type="revolute">
    <parent link="turret"/>
    <child link="boom1"/>
    <origin xyz="0 0 0.4"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.5236" upper="1.3090"/>
  </joint>

  <link name="boom1_tele">
    <visual>
      <origin xyz="0 1.7 0"/>
      <geometry><mesh filename="soe:tele_section" scale="0.26 3.6 0.28"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0 1.7 0"/>
      <geometry><box size="0.26 3.6 0.28"/></geometry>
    </collision>
  </link>
  <joint name="boom_telescope" type="prismatic">
    <parent link="boom1"/>
    <child link="boom1_tele"/>
    <origin xyz="0 0.4 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="3.3"/>
  </joint>

  <link name="nozzle_head">
    <visual>
      <origin xyz="0 0.12 0" rpy="-1.5708 0 0"/>
      <geometry><mesh filename="soe:rotator" scale="0.32 0.32 0.25"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0.12 0" rpy="-1.5708 0 0"/>
      <geometry><cylinder radius="0.16" length="0.25"/></geometry>
    </collision>
  </link>
  <joint name="nozzle_rotation" type="continuous">
    <parent link="boom1_tele"/>
    <child link="nozzle_head"/>
    <origin xyz="0 3.4 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="nozzle">
    <visual>
      <origin xyz="0 0.22 0"/>
      <geometry><mesh filename="soe:nozzle" scale="0.12 0.5 0.12"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0 0.22 0"/>
      <geometry><box size="0.12 0.5 0.12"/></geometry>
    </collision>
  </link>
  <joint name="nozzle_tilt" type="revolute">
    <parent link="nozzle_head"/>
    <child link="nozzle"/>
    <origin xyz="0 0.25 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.0944" upper="2.0944"/>
  </joint>
</robot>
