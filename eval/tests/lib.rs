//! Integration tests of `eval` (one binary; one submodule per area).

mod explore;
mod mapserver;
mod mrclam;
mod params;
mod record;
mod sim;
mod tfg_office;
mod world;
mod worldgen;
