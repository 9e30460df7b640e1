<mujoco>
  <worldbody>
    <body><joint name="j"/><geom size="0.1"/></body>
  </worldbody>
  <actuator>
    <position joint="j" kp="10" dampratio="1"/>
  </actuator>
</mujoco>
