//! URDF of an environment's agent.
