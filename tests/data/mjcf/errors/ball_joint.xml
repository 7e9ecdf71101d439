<mujoco model="ball_joint">
  <!-- a ball joint has three DOFs: URDF joints have one -->
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.02 0.02 0.02"/>
      <body name="finger" pos="0 0 0.03">
        <joint name="knuckle" type="ball"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/>
      </body>
    </body>
  </worldbody>
</mujoco>
