//! The exit codes of every selfplan process, one type for all: the coordinator reads its
//! children's codes by the same table the user reads the coordinator's.

/// How a selfplan process ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Exit {
    /// A verified plan reached the goal, a listing succeeded, or a child was shut down.
    Success = 0,
    /// The search or the verified plan did not reach the goal.
    NotReached = 1,
    /// Bad input: a scenario, robot, plan, spec or run file, a flag, an output path.
    BadInput = 2,
    /// An internal error (iceoryx2, Zenoh, a process that could not start).
    Internal = 3,
}

impl Exit {
    /// The process exit code.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The exit of a process that returned `code`, if it is one of ours.
    pub const fn from_code(code: i32) -> Option<Exit> {
        Some(match code {
            0 => Exit::Success,
            1 => Exit::NotReached,
            2 => Exit::BadInput,
            3 => Exit::Internal,
            _ => return None,
        })
    }
}

impl From<Exit> for std::process::ExitCode {
    fn from(e: Exit) -> Self {
        std::process::ExitCode::from(e.code())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for e in [
            Exit::Success,
            Exit::NotReached,
            Exit::BadInput,
            Exit::Internal,
        ] {
            assert_eq!(Exit::from_code(i32::from(e.code())), Some(e));
        }
        assert_eq!(Exit::from_code(101), None);
    }
}
