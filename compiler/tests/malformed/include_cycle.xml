<mujoco>
  <include file="include_cycle.xml"/>
</mujoco>
