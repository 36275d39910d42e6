//! The ground floor: the vocabulary every layer of the coordinator shares. The flags of a search
//! ([`flags`]) and the plain settings they resolve to ([`plan`]), a scenario prepared for search
//! ([`prepared`]), what a search found ([`outcome`]), why it could not run ([`error`]) and what
//! the user sees while it runs ([`view`]). Nothing here runs a search or a process; every other
//! module may import it, and it imports only the file formats and the filters.

pub mod error;
pub mod flags;
pub mod outcome;
pub mod plan;
pub mod prepared;
pub mod view;
