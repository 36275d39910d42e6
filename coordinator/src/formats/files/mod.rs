//! The one way selfplan reads the files it is given ([`input`]: regular files only, read
//! without blocking up to a bound per kind) and the one way it writes every output
//! ([`output`]: never over a device, a FIFO or an input, never through a planted link, whole
//! or not at all).

pub mod input;
pub mod output;

pub use input::{FileKind, InputError, read_input, read_input_text};
pub use output::{
    OutputError, check_distinct, check_output, make_out_dir, open_stream, write_file,
    write_or_save, write_with,
};
