#!/usr/bin/env python3
"""Writes an MJCF of N free boxes (half-size 0.1) resting 1 cm above a plane,
on a square grid 0.3 apart: the large-model case of `mxt bench step --model`
(docs/bench.md). Usage: scripts/boxes_mjcf.py [N [MEMORY]] > boxes.xml, where
MEMORY (e.g. 1G) becomes <size memory>: MuJoCo's default arena is too small
for about 10,000 boxes."""
import math
import sys

n = int(sys.argv[1]) if len(sys.argv) > 1 else 3000
side = math.ceil(math.sqrt(n))
print(f'<mujoco model="boxes_{n}">')
if len(sys.argv) > 2:
    print(f'  <size memory="{sys.argv[2]}"/>')
print('  <worldbody>')
print('    <geom name="floor" type="plane" size="50 50 0.1"/>')
for i in range(n):
    x, y = (i % side) * 0.3, (i // side) * 0.3
    print(f'    <body name="b{i}" pos="{x:.1f} {y:.1f} 0.11"><freejoint name="j{i}"/>'
          f'<geom type="box" size="0.1 0.1 0.1"/></body>')
print('  </worldbody>')
print('</mujoco>')
