//! Fall paths: every flake's `world_from_flake` transform as a pure function of
//! (seed, flake id, time).
