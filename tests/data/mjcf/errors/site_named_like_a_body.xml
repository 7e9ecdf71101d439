<mujoco model="site_named_like_a_body">
  <!-- MuJoCo keeps sites and bodies apart; in the URDF both would be links named "tip" -->
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.02 0.02 0.02"/>
      <body name="tip" pos="0 0 0.03">
        <joint name="flex" range="0 90"/>
        <geom type="sphere" size="0.01"/>
        <site name="tip" pos="0 0 0.01"/>
      </body>
    </body>
  </worldbody>
</mujoco>
