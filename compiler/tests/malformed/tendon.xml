<mujoco>
  <worldbody>
    <site name="a"/>
    <site name="b" pos="1 0 0"/>
  </worldbody>
  <tendon>
    <spatial name="t">
      <site site="a"/>
      <site site="b"/>
    </spatial>
  </tendon>
</mujoco>
