//! End-to-end tests of the piaf workspace: one test binary over the public library APIs
//! and the `piaf` command line (see ARCHITECTURE.md, "Tests"). Fixtures are tiny and
//! deterministic; nothing here asserts on time.

mod archive;
mod badinput;
mod cli;
mod export;
mod filter;
mod format;
mod gltf;
mod longrun;
mod mitsuba;
mod outputs;
mod scenes;
mod stability;
mod stability_scenes;
mod support;
mod tracer;
