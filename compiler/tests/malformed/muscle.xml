<mujoco>
  <worldbody>
    <body><joint name="j"/><geom size="0.1"/></body>
  </worldbody>
  <actuator>
    <muscle joint="j"/>
  </actuator>
</mujoco>
