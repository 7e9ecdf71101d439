<mujoco model="moving_root">
  <!--
    A root body with joints of its own (a wrist on a rail), an unlimited hinge, unnamed
    elements, a tendon equality between two one-joint tendons, a scene's second body (welded
    to the world) and the world's own geom and site: the URDF gets a fixed root link "world"
    (the world frame), the unlimited hinge [-pi, pi], generated names, a mimic joint, and
    nothing of the scene.
  -->
  <compiler angle="radian"/>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <site name="world_marker" pos="0 0 0.5"/>
    <body name="wrist" pos="0.1 0 0.2" axisangle="0 1 0 0.3">
      <joint name="rail" type="slide" axis="1 0 0" range="-0.1 0.1" ref="0.02"/>
      <joint name="spin" axis="0 0 1" pos="0.01 0 0"/>
      <geom type="box" size="0.02 0.02 0.02"/>
      <body pos="0 0 0.03" euler="0.1 0.2 0.3">
        <joint axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/>
        <site pos="0 0 0.04"/>
        <body name="tip" pos="0 0 0.04">
          <joint name="tip_flex" axis="1 0 0" range="-1 1" ref="0.1"/>
          <geom type="sphere" size="0.01"/>
        </body>
      </body>
    </body>
    <body name="cube" pos="0.5 0 0">
      <freejoint/>
      <geom type="box" size="0.02 0.02 0.02"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="unnamed_joint_term"><joint joint="tip_flex" coef="2"/></fixed>
    <fixed name="spin_term"><joint joint="spin" coef="-0.5"/></fixed>
  </tendon>
  <equality>
    <tendon tendon1="unnamed_joint_term" tendon2="spin_term" polycoef="0.01 3 0 0 0"/>
    <weld name="cube_on_the_floor" body1="cube"/>
  </equality>
</mujoco>
