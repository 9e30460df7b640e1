<mujoco>
  <worldbody>
    <body>
      <joint limited="true" range="30 -30"/>
      <geom size="0.1"/>
    </body>
  </worldbody>
</mujoco>
