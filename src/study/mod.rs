//! The study: plots and comparison images written as PNGs (see [`plot`]).

pub mod plot;
