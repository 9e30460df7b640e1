<mujoco>
  <worldbody>
    <body name="a">
      <joint name="hinge" type="hinge"/>
      <joint name="ball" type="ball"/>
      <geom type="sphere" size="0.1"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="t" springlength="0.5 0.1">
      <joint joint="hinge" coef="1"/>
    </fixed>
  </tendon>
</mujoco>
