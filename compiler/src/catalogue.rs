//! The environment catalogue and divisions (data in `assets/catalogue/`).
