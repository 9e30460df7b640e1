//! The morphology-task graph (MTG) schema of an environment.
