<mujoco model="unlimited_slide">
  <!-- a slide joint without range: a URDF prismatic joint needs limits -->
  <worldbody>
    <body name="palm">
      <geom type="box" size="0.02 0.02 0.02"/>
      <body name="jaw" pos="0 0 0.03">
        <joint name="jaw_slide" type="slide" axis="1 0 0"/>
        <geom type="box" size="0.005 0.01 0.02"/>
      </body>
    </body>
  </worldbody>
</mujoco>
