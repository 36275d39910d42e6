//! Seeded generators of synthetic elevation maps for scenarios and studies: a field of rocks on
//! flat ground (`selfplan terrain rocks`) and a digital elevation model with craters on rough
//! ground (`selfplan terrain dem`). Pure: one ChaCha8 stream per seed, the same seed the same
//! map, bit for bit.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use selfplan_sim::GridSpec;

/// Which map to make.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum World {
    /// Flat ground, 2 m x 1.2 m of 2 cm cells around the start, strewn with rocks 1-3 cm high
    /// (smooth mounds), none under the start's footprint.
    Rocks,
    /// 4 m x 4 m of 4 cm cells: rough ground (a sum of gentle waves, up to about 2 cm) with
    /// craters 0.25-0.6 m across and 3-7 cm deep with raised rims, none under the start.
    Dem,
}

/// `selfplan terrain`: which map, its seed, where to write it.
#[derive(Clone, Debug, clap::Args)]
pub struct TerrainArgs {
    /// The kind of map.
    #[arg(value_enum)]
    pub world: World,
    /// Its seed: the same seed writes the same map.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Where to write it (an ESRI ASCII grid, `.asc`).
    #[arg(long, value_name = "FILE.asc")]
    pub out: std::path::PathBuf,
}

/// Writes the map `args` asks for; the file written.
pub fn write_world(args: &TerrainArgs) -> Result<(), crate::formats::files::OutputError> {
    let text = crate::formats::elevation::write_ascii_grid(&make_world(args.world, args.seed));
    crate::formats::files::check_output(&args.out)?;
    crate::formats::files::write_file(&args.out, text.as_bytes())
}

/// The map of `world` for `seed`, its samples around the origin (where scenarios start).
pub fn make_world(world: World, seed: u64) -> GridSpec {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7365_6c66_706c_616e);
    match world {
        World::Rocks => rocks(&mut rng),
        World::Dem => dem(&mut rng),
    }
}

/// Whether (x, y) is within `r` of the start's footprint (the body at the origin, feet at
/// +-0.1 m, +-0.13 m).
fn near_start(x: f64, y: f64, r: f64) -> bool {
    x.abs() < 0.15 + r && y.abs() < 0.17 + r
}

fn grid(
    origin: [f64; 2],
    cell: f64,
    cols: usize,
    rows: usize,
    h: impl Fn(f64, f64) -> f64,
) -> GridSpec {
    let mut heights = Vec::with_capacity(cols * rows);
    for j in 0..rows {
        for i in 0..cols {
            let x = origin[0] + (i as f64 + 0.5) * cell;
            let y = origin[1] + (j as f64 + 0.5) * cell;
            // Heights to 0.1 mm, as the ASCII grid writes them: the map read back is this one.
            heights.push((h(x, y) * 1e4).round() / 1e4);
        }
    }
    GridSpec {
        origin,
        cell,
        cols,
        rows,
        heights,
    }
}

fn rocks(rng: &mut ChaCha8Rng) -> GridSpec {
    let mut mounds: Vec<(f64, f64, f64, f64)> = Vec::new();
    while mounds.len() < 24 {
        let x = rng.random_range(-0.3..1.4);
        let y = rng.random_range(-0.5..0.5);
        let sigma = rng.random_range(0.02..0.045);
        let h = rng.random_range(0.01..0.03);
        if !near_start(x, y, 3.0 * sigma) {
            mounds.push((x, y, sigma, h));
        }
    }
    grid([-0.5, -0.6], 0.02, 100, 60, |x, y| {
        mounds
            .iter()
            .map(|&(cx, cy, s, h)| {
                h * (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * s * s)).exp()
            })
            .fold(0.0, f64::max)
    })
}

fn dem(rng: &mut ChaCha8Rng) -> GridSpec {
    let waves: Vec<(f64, f64, f64, f64)> = (0..6)
        .map(|_| {
            let angle = rng.random_range(0.0..std::f64::consts::TAU);
            let length = rng.random_range(0.6..2.0);
            let k = std::f64::consts::TAU / length;
            (
                k * angle.cos(),
                k * angle.sin(),
                rng.random_range(0.0..std::f64::consts::TAU),
                rng.random_range(0.002..0.004),
            )
        })
        .collect();
    let mut craters: Vec<(f64, f64, f64, f64)> = Vec::new();
    while craters.len() < 9 {
        let x = rng.random_range(-1.8..1.8);
        let y = rng.random_range(-1.8..1.8);
        let r = rng.random_range(0.12..0.3);
        let d = rng.random_range(0.03..0.07);
        if !near_start(x, y, 1.4 * r) {
            craters.push((x, y, r, d));
        }
    }
    grid([-2.0, -2.0], 0.04, 100, 100, |x, y| {
        let rough: f64 = waves
            .iter()
            .map(|&(kx, ky, ph, a)| a * (kx * x + ky * y + ph).sin())
            .sum();
        let crater: f64 = craters
            .iter()
            .map(|&(cx, cy, r, d)| {
                let q = ((x - cx).powi(2) + (y - cy).powi(2)).sqrt() / r;
                // A bowl (a smooth dip to -d at the centre) and a rim of d/4 at its edge.
                -d * (-(q * q) * 2.5).exp() + 0.25 * d * (-((q - 1.0) * 3.0).powi(2)).exp()
            })
            .sum();
        rough + crater
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_map_and_another_seed_another() {
        for w in [World::Rocks, World::Dem] {
            let a = make_world(w, 1);
            assert_eq!(a, make_world(w, 1));
            assert_ne!(a.heights, make_world(w, 2).heights);
            // The start's footprint is clear ground.
            let g = selfplan_sim::terrain::Grid::new(a);
            for (x, y) in [(0.1, 0.13), (-0.1, -0.13), (0.0, 0.0)] {
                let h = g.height_at(x, y).expect("the map covers the start");
                assert!(h.abs() < 0.02, "{w:?} at ({x}, {y}): {h}");
            }
        }
    }
}
