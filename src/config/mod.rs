//! Configuration: raw serde structs that mirror the TOML, validated into [`SceneDesc`].

mod desc;

pub use desc::*;
