//! What selfplan reads and writes: scenario and robot files, the run file of a multi-host run,
//! plan files, checkpoints, traces, the library of learned gaits, and the one way every output is written. Pure formats:
//! parsing, validation and encoding; the only I/O is reading the files named and writing
//! outputs whole ([`files`]).

pub mod checkpoint;
pub mod elevation;
pub mod files;
pub mod library;
pub mod mjcf;
pub mod physics;
pub mod planfile;
pub mod runfile;
pub mod runkey;
pub mod scenario;
pub mod trace;
