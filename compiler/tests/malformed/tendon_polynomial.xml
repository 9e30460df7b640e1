<mujoco>
  <worldbody>
    <body name="a">
      <joint name="hinge" type="hinge"/>
      <joint name="ball" type="ball"/>
      <geom type="sphere" size="0.1"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="t" stiffness="1 2">
      <joint joint="hinge" coef="1"/>
    </fixed>
  </tendon>
</mujoco>
