<mujoco>
  <worldbody>
    <body quat="0 0 0 0"><geom size="0.1"/></body>
  </worldbody>
</mujoco>
