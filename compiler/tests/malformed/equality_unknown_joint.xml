<mujoco>
  <worldbody>
    <body name="a">
      <joint name="hinge" type="hinge"/>
      <joint name="ball" type="ball"/>
      <geom type="sphere" size="0.1"/>
    </body>
  </worldbody>
  <equality>
    <joint joint1="hinge" joint2="knee"/>
  </equality>
</mujoco>
