//! Composition: agent + task + ground, objects and goal markers -> environment scene.
