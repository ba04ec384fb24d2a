<?xml version="1.0"?>
<!--
  SOE reference robot: a Meyco-Potenza-class wet-mix shotcrete sprayer.

  Frame: the carrier's origin is on the ground between the axles, x to the right, y forward,
  z up (the simulator's tunnel frame when the carrier faces the face). Lengths in metres,
  angles in radians (URDF convention). Joint limits live here; joint speeds and accelerations,
  the nozzle, the lights, the pump range and the default controls live in the sidecar
  potenza.toml. docs/robot.md gives what each number is based on and the reach it adds up to
  (about 14.5 m vertical reach, about 16 m of width from one set-up).

  Collision shapes are convex primitives (boxes, cylinders). Visuals are meshes built at load
  from the size each gives (<mesh filename="soe:NAME" scale="x y z"/>, simulator/robot/visual.py:
  no mesh files), over the same envelope as the collision shapes, plus the details that make
  it read as a sprayer (wheels, cab glass, pump hopper, rams, hose); each has a material, whose
  specular strength the sidecar gives.
-->
<robot name="potenza">
  <material name="boom_yellow"><color rgba="0.95 0.72 0.10 1"/></material>
  <material name="chassis_grey"><color rgba="0.30 0.32 0.34 1"/></material>
  <material name="cab_glass"><color rgba="0.25 0.35 0.40 1"/></material>
  <material name="tyre_black"><color rgba="0.06 0.06 0.06 1"/></material>
  <material name="steel"><color rgba="0.62 0.63 0.65 1"/></material>
  <material name="chrome"><color rgba="0.80 0.81 0.83 1"/></material>
  <material name="hose_black"><color rgba="0.10 0.10 0.11 1"/></material>

  <link name="carrier">
    <visual>
      <origin xyz="0 -0.3 1.1"/>
      <geometry><mesh filename="soe:chassis" scale="2.4 7.0 1.0"/></geometry>
      <material name="chassis_grey"/>
    </visual>
    <visual>
      <origin xyz="-0.45 -2.7 2.25"/>
      <geometry><mesh filename="soe:cab" scale="1.4 1.6 1.3"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="-0.45 -2.7 2.25"/>
      <geometry><mesh filename="soe:cab_glass" scale="1.4 1.6 1.3"/></geometry>
      <material name="cab_glass"/>
    </visual>
    <visual>
      <origin xyz="0.55 -0.6 1.95"/>
      <geometry><mesh filename="soe:hood" scale="1.2 2.6 0.7"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="0.72 -2.9 1.95"/>
      <geometry><mesh filename="soe:hopper" scale="0.9 1.1 0.7"/></geometry>
      <material name="steel"/>
    </visual>
    <visual>
      <origin xyz="0 2.9 1.75"/>
      <geometry><mesh filename="soe:hood" scale="1.2 1.2 0.3"/></geometry>
      <material name="chassis_grey"/>
    </visual>
    <visual>
      <origin xyz="-1.2 2.3 0.6" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel" scale="1.2 1.2 0.45"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <visual>
      <origin xyz="-1.2 2.3 0.6" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel_rim" scale="1.2 1.2 0.45"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="-1.2 -2.3 0.6" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel" scale="1.2 1.2 0.45"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <visual>
      <origin xyz="-1.2 -2.3 0.6" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel_rim" scale="1.2 1.2 0.45"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="1.2 2.3 0.6" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel" scale="1.2 1.2 0.45"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <visual>
      <origin xyz="1.2 2.3 0.6" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel_rim" scale="1.2 1.2 0.45"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="1.2 -2.3 0.6" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel" scale="1.2 1.2 0.45"/></geometry>
      <material name="tyre_black"/>
    </visual>
    <visual>
      <origin xyz="1.2 -2.3 0.6" rpy="0 1.5708 0"/>
      <geometry><mesh filename="soe:wheel_rim" scale="1.2 1.2 0.45"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="-1.05 3.25 0.75"/>
      <geometry><box size="0.22 0.22 0.9"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="-1.05 3.25 0.28"/>
      <geometry><box size="0.45 0.45 0.06"/></geometry>
      <material name="chassis_grey"/>
    </visual>
    <visual>
      <origin xyz="1.05 3.25 0.75"/>
      <geometry><box size="0.22 0.22 0.9"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="1.05 3.25 0.28"/>
      <geometry><box size="0.45 0.45 0.06"/></geometry>
      <material name="chassis_grey"/>
    </visual>
    <collision>
      <origin xyz="0 -0.3 1.1"/>
      <geometry><box size="2.4 7.0 1.0"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.45 -2.7 2.25"/>
      <geometry><box size="1.4 1.6 1.3"/></geometry>
    </collision>
  </link>

  <link name="turret">
    <visual>
      <origin xyz="0 0 0.25"/>
      <geometry><mesh filename="soe:turret" scale="0.9 0.9 0.5"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.25"/>
      <geometry><cylinder radius="0.45" length="0.5"/></geometry>
    </collision>
  </link>
  <joint name="boom_slew" type="revolute">
    <parent link="carrier"/>
    <child link="turret"/>
    <origin xyz="0 2.9 1.9"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6981" upper="0.6981"/>
  </joint>

  <link name="boom1">
    <visual>
      <origin xyz="0 2.25 0"/>
      <geometry><mesh filename="soe:boom_section" scale="0.45 4.9 0.5"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="0 1.3 -0.36"/>
      <geometry><mesh filename="soe:lift_ram" scale="0.2 2.4 0.2"/></geometry>
      <material name="chrome"/>
    </visual>
    <visual>
      <origin xyz="-0.3 2.25 -0.1" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.06" length="4.6"/></geometry>
      <material name="hose_black"/>
    </visual>
    <visual>
      <origin xyz="-0.3 4.32 0.3"/>
      <geometry><box size="0.16 0.1 0.12"/></geometry>
      <material name="chassis_grey"/>
    </visual>
    <visual>
      <origin xyz="0.3 4.32 0.3"/>
      <geometry><box size="0.16 0.1 0.12"/></geometry>
      <material name="chassis_grey"/>
    </visual>
    <collision>
      <origin xyz="0 2.25 0"/>
      <geometry><box size="0.45 4.9 0.5"/></geometry>
    </collision>
  </link>
  <joint name="boom_lift" type="revolute">
    <parent link="turret"/>
    <child link="boom1"/>
    <origin xyz="0 0 0.5"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.3491" upper="1.1345"/>
  </joint>

  <link name="boom1_tele">
    <visual>
      <origin xyz="0 2.05 0"/>
      <geometry><mesh filename="soe:tele_section" scale="0.32 4.3 0.36"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0 2.05 0"/>
      <geometry><box size="0.32 4.3 0.36"/></geometry>
    </collision>
  </link>
  <joint name="boom_telescope" type="prismatic">
    <parent link="boom1"/>
    <child link="boom1_tele"/>
    <origin xyz="0 0.5 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="2.5"/>
  </joint>

  <link name="boom2">
    <visual>
      <origin xyz="0 1.25 0"/>
      <geometry><mesh filename="soe:boom_section" scale="0.32 2.9 0.36"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <visual>
      <origin xyz="-0.22 1.25 -0.05" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.05" length="2.7"/></geometry>
      <material name="hose_black"/>
    </visual>
    <collision>
      <origin xyz="0 1.25 0"/>
      <geometry><box size="0.32 2.9 0.36"/></geometry>
    </collision>
  </link>
  <joint name="boom2_fold" type="revolute">
    <parent link="boom1_tele"/>
    <child link="boom2"/>
    <origin xyz="0 4.2 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.0944" upper="1.5708"/>
  </joint>

  <link name="boom2_tele">
    <visual>
      <origin xyz="0 1.05 0"/>
      <geometry><mesh filename="soe:tele_section" scale="0.24 2.5 0.26"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0 1.05 0"/>
      <geometry><box size="0.24 2.5 0.26"/></geometry>
    </collision>
  </link>
  <joint name="boom2_telescope" type="prismatic">
    <parent link="boom2"/>
    <child link="boom2_tele"/>
    <origin xyz="0 0.4 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="2.0"/>
  </joint>

  <link name="nozzle_head">
    <visual>
      <origin xyz="0 0.15 0" rpy="-1.5708 0 0"/>
      <geometry><mesh filename="soe:rotator" scale="0.4 0.4 0.3"/></geometry>
      <material name="boom_yellow"/>
    </visual>
    <collision>
      <origin xyz="0 0.15 0" rpy="-1.5708 0 0"/>
      <geometry><cylinder radius="0.2" length="0.3"/></geometry>
    </collision>
  </link>
  <joint name="nozzle_rotation" type="continuous">
    <parent link="boom2_tele"/>
    <child link="nozzle_head"/>
    <origin xyz="0 2.3 0"/>
    <axis xyz="0 1 0"/>
  </joint>

  <link name="nozzle">
    <visual>
      <origin xyz="0 0.25 0"/>
      <geometry><mesh filename="soe:nozzle" scale="0.14 0.55 0.14"/></geometry>
      <material name="steel"/>
    </visual>
    <collision>
      <origin xyz="0 0.25 0"/>
      <geometry><box size="0.14 0.55 0.14"/></geometry>
    </collision>
  </link>
  <joint name="nozzle_tilt" type="revolute">
    <parent link="nozzle_head"/>
    <child link="nozzle"/>
    <origin xyz="0 0.3 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.0944" upper="2.0944"/>
  </joint>
</robot>
