<mujoco>
  <option>
    <flag gravity="off"/>
  </option>
</mujoco>
