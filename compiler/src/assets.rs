//! The data files of `assets/`, embedded at build time so the `mxt` binary
//! works from any directory. `MXT_ASSETS` (a directory) overrides them, for
//! editing blueprints without rebuilding.
