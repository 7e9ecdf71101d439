<mujoco model="closed_loop">
  <!-- a connect equality closes a kinematic loop, which a URDF tree cannot hold -->
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.02 0.02 0.02"/>
      <body name="left" pos="0.02 0 0.03">
        <joint name="left" range="-45 45"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.005"/>
      </body>
      <body name="right" pos="-0.02 0 0.03">
        <joint name="right" range="-45 45"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.005"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <connect name="bar" body1="left" body2="right" anchor="0 0 0.04"/>
  </equality>
</mujoco>
