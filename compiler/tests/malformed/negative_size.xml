<mujoco>
  <worldbody>
    <geom type="box" size="0.1 -0.2 0.3"/>
  </worldbody>
</mujoco>
