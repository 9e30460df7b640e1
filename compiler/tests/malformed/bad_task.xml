<mujoco>
  <custom>
    <text name="mxt_task" data="{&quot;family&quot;: 3"/>
  </custom>
</mujoco>
