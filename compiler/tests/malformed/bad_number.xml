<mujoco>
  <worldbody>
    <geom size="0.1x"/>
  </worldbody>
</mujoco>
