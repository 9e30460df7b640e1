<mujoco>
  <worldbody>
    <geom type="blob" size="0.1"/>
  </worldbody>
</mujoco>
