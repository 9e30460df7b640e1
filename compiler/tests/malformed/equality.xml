<mujoco>
  <worldbody>
    <body name="a"><joint/><geom size="0.1"/></body>
  </worldbody>
  <equality>
    <weld body1="a"/>
  </equality>
</mujoco>
