//! Integration tests of `paracal serve`: a real server on 127.0.0.1 with a temporary database
//! file (never `:memory:`), driven over HTTP with reqwest. The acceptance list: the
//! whole path (its result equal to the command line's), bad input, concurrency, restart,
//! the OpenAPI document and access.

mod server {
    mod access;
    mod archive;
    mod backup;
    mod bad_input;
    mod browser;
    mod cluster;
    mod common;
    mod concurrency;
    mod dashboard;
    mod dashboard_measure;
    mod engine;
    mod events;
    mod exports;
    mod measure_jobs;
    mod openapi;
    mod report;
    mod restart;
    mod robots;
    mod schema;
    mod selfcal;
    mod stiffness;
    mod uploads;
    mod whole_path;
    mod workflows;
}
