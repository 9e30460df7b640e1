//! Procedural morphology blueprints (data in `assets/blueprints/`) and their expansion into an [`crate::agent::Agent`].
