<mujoco>
  <compiler angle="degrees"/>
</mujoco>
