<mujoco>
  <worldbody>
    <geom type="sphere" size="0.1" fromto="0 0 0 1 0 0"/>
  </worldbody>
</mujoco>
