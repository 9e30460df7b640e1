<mujoco>
  <worldbody>
    <joint name="j"/>
  </worldbody>
</mujoco>
