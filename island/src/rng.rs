//! Random streams: one master seed, one ChaCha8 stream per (island, purpose), so that adding an
//! island or a purpose never shifts another stream.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// What a stream is used for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Purpose {
    /// Initial population.
    Init = 1,
    /// Selection, crossover and mutation.
    Evolve = 2,
    /// The baseline planners of `compare` (random plans, hill climbers), one stream per
    /// climber in place of the island.
    Baseline = 3,
    /// The mutants of warm-start plans ([`crate::Island::warm_start`]).
    Warm = 4,
}

/// The stream for `island` and `purpose` under `master`.
pub fn derive_rng(master: u64, island: u32, purpose: Purpose) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(master);
    rng.set_stream((u64::from(island) << 8) | purpose as u64);
    rng
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = derive_rng(7, 0, Purpose::Evolve).random();
        let b: u64 = derive_rng(7, 0, Purpose::Evolve).random();
        let c: u64 = derive_rng(7, 1, Purpose::Evolve).random();
        let d: u64 = derive_rng(7, 0, Purpose::Init).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }
}
