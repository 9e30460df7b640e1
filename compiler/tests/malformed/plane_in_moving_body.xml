<mujoco>
  <worldbody>
    <body>
      <joint/>
      <geom type="plane" size="1 1 0.1"/>
      <geom size="0.1"/>
    </body>
  </worldbody>
</mujoco>
