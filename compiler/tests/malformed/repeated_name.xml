<mujoco>
  <worldbody>
    <body name="leg"><geom size="0.1"/></body>
    <body name="leg"><geom size="0.1"/></body>
  </worldbody>
</mujoco>
