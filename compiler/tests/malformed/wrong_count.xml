<mujoco>
  <worldbody>
    <body pos="0 0">
      <geom size="0.1"/>
    </body>
  </worldbody>
</mujoco>
