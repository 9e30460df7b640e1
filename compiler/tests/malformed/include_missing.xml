<mujoco>
  <include file="no_such_file.xml"/>
</mujoco>
