<mujoco>
  <worldbody>
    <blob name="b"/>
  </worldbody>
</mujoco>
