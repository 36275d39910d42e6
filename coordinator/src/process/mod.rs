//! The process side (feature `process`): one host's processes ([`host`]), the coordinator
//! process ([`cluster`]), the agent of another host ([`agent`]), the bridge between hosts
//! ([`bridge`]) and the Zenoh links it uses ([`hostlinks`]), the run's private directory
//! ([`rundir`]), the planning service ([`serve`], its viewer pages [`serve_view`]), the MuJoCo replay's process ([`replay`]) and its closed loop
//! ([`closed_loop`]), and a probe for
//! tests and benchmarks ([`probe`]). Everything here wires the pure decisions of
//! [`crate::decide`] to iceoryx2, Zenoh, processes and files.

pub mod agent;
pub mod bridge;
pub mod closed_loop;
pub mod cluster;
pub mod host;
pub mod hostlinks;
pub mod probe;
pub mod replay;
pub mod run_error;
pub mod rundir;
pub mod serve;
pub mod serve_view;
