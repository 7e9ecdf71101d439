<mujoco model="two_finger_hand">
  <!--
    A small two-finger hand for retarget's MJCF conversion tests (tests/model/test_mjcf.py),
    laid out as MuJoCo Menagerie models are: a meshdir, default classes with a childclass, an
    <include>d finger, a visual-only mesh beside collision primitives, fingertip sites, and
    couplings by a joint equality and by a fixed tendon held at its length.
    Angles are degrees (MuJoCo's default), lengths metres.
  -->
  <compiler angle="degree" meshdir="meshes" autolimits="true"/>

  <default>
    <default class="hand">
      <joint axis="0 1 0" range="-10 90" damping="0.05" actuatorfrcrange="-2 2"/>
      <geom type="capsule" size="0.008" rgba="0.8 0.6 0.4 1"/>
      <site size="0.004" rgba="1 0 0 1"/>
      <default class="visual">
        <geom type="mesh" contype="0" conaffinity="0" group="2" material="shell"/>
      </default>
      <default class="abduction">
        <joint axis="1 0 0" range="-20 20"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="shell" rgba="0.2 0.3 0.9 1"/>
    <mesh name="palm_shell" file="palm_shell.stl" scale="1 1.5 1"/>
  </asset>

  <worldbody>
    <light pos="0 0 1"/>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <!-- the root: its pose in the world and its free joint are not part of the URDF -->
    <body name="palm" childclass="hand" pos="0.1 0.2 0.3" euler="0 0 90">
      <freejoint name="float"/>
      <geom class="visual" mesh="palm_shell" pos="0 0 0.01" euler="10 20 30"/>
      <geom type="box" size="0.03 0.012 0.04" pos="0 0 0.04"/>
      <site name="palm_centre" pos="0 0 0.04" quat="0.9 0.1 0.2 0.3"/>
      <!-- two joints in one body; the second one's anchor is 4 mm up the finger -->
      <body name="finger_a" pos="0.02 0 0.08" xyaxes="0 1 0 -1 0 0">
        <joint name="a_abduction" class="abduction"/>
        <joint name="a_flexion" pos="0 0 0.004"/>
        <geom fromto="0 0 0 0 0 0.045"/>
        <body name="a_distal" pos="0 0 0.045">
          <joint name="a_pip" ref="10" range="0 100"/>
          <geom fromto="0 0 0 0 0 0.03" size="0.007"/>
          <site name="a_tip" pos="0 0 0.038"/>
        </body>
      </body>
      <include file="finger_b.xml"/>
      <body name="slider" pos="0 -0.02 0.06" zaxis="0 1 1">
        <joint name="slide" type="slide" axis="0 0 1" range="0 0.02"/>
        <geom type="cylinder" size="0.006 0.01"/>
        <geom type="ellipsoid" size="0.005 0.006 0.007" pos="0 0 0.012"/>
        <site name="slider_tip" pos="0 0 0.02"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <!-- a_flexion - a_pip held at its value in the reference pose: a_pip = a_flexion + 10 deg -->
    <fixed name="a_coupling">
      <joint joint="a_flexion" coef="1"/>
      <joint joint="a_pip" coef="-1"/>
    </fixed>
  </tendon>

  <equality>
    <!-- b_pip = 0.05 rad + 0.8 b_flexion -->
    <joint name="b_coupling" joint1="b_pip" joint2="b_flexion" polycoef="0.05 0.8 0 0 0"/>
    <tendon name="a_coupling" tendon1="a_coupling"/>
  </equality>
</mujoco>
