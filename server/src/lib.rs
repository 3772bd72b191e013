//! The `paracal` library: the HTTP server of `paracal serve` (the binary is the command line).
//! A library so that the integration tests and benchmarks build the router without a socket.

pub mod backup;
pub mod http;
pub mod parallel;
pub mod report;
pub mod robots;
pub mod users;
