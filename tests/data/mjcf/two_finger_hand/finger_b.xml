<mujoco>
  <!-- finger b of two_finger_hand.xml, included into its palm (so the palm's childclass holds) -->
  <body name="finger_b" pos="-0.02 0 0.08" axisangle="0 0 1 180">
    <!-- the flexion axis 3 mm below the body origin -->
    <joint name="b_flexion" pos="0 0 -0.003"/>
    <geom fromto="0 0 0 0 0 0.045"/>
    <body name="b_distal" pos="0 0 0.045">
      <joint name="b_pip"/>
      <geom fromto="0 0 0 0 0 0.03" size="0.007"/>
      <site name="b_tip" pos="0 0 0.038"/>
    </body>
  </body>
</mujoco>
