<mujoco>
  <worldbody>
    <body>
      <joint name="hip"/>
      <geom size="0.1"/>
    </body>
  </worldbody>
  <actuator>
    <motor gear="10"/>
  </actuator>
</mujoco>
