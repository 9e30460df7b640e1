<mujoco>
  <worldbody>
    <body name="a"><joint/><geom size="0.1"/></body>
  </worldbody>
  <contact>
    <exclude body1="a" body2="ghost"/>
  </contact>
</mujoco>
