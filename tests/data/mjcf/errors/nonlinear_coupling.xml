<mujoco model="nonlinear_coupling">
  <!-- distal = 0.5 proximal + 0.2 proximal^2: a URDF mimic joint is linear -->
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.02 0.02 0.02"/>
      <body name="proximal" pos="0 0 0.03">
        <joint name="proximal" range="0 90"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/>
        <body name="distal" pos="0 0 0.04">
          <joint name="distal" range="0 90"/>
          <geom type="capsule" fromto="0 0 0 0 0 0.03" size="0.007"/>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint name="curl" joint1="distal" joint2="proximal" polycoef="0 0.5 0.2 0 0"/>
  </equality>
</mujoco>
