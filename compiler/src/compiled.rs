//! MuJoCo's compiled quantities computed from the scene: body mass, inertia, ipos, iquat; resolved geom frames; qpos0.
