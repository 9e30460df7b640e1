<mujoco>
  <worldbody>
    <body name="a">
      <joint name="hinge" type="hinge"/>
      <joint name="ball" type="ball"/>
      <geom type="sphere" size="0.1"/>
      <site name="tip"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="m" joint="hinge"/>
  </actuator>
  <sensor>
    <framepos objtype="site" objname="tip" reftype="body"/>
  </sensor>
</mujoco>
