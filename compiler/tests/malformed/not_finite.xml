<mujoco>
  <worldbody>
    <body>
      <joint/>
      <geom size="0.1" mass="nan"/>
    </body>
  </worldbody>
</mujoco>
