//! The kinematics crate's one integration test binary; one module per area.

mod core;
mod diagnose;
mod export;
mod matrix;
mod measure;
mod requests;
mod robots;
mod selfcal;
mod setups;
mod stiffness;
mod unseen;
mod world;
