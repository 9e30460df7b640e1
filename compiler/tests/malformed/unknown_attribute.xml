<mujoco>
  <worldbody>
    <body>
      <geom size="0.1" colour="red"/>
    </body>
  </worldbody>
</mujoco>
