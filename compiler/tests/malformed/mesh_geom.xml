<mujoco>
  <worldbody>
    <geom type="mesh" size="0.1"/>
  </worldbody>
</mujoco>
