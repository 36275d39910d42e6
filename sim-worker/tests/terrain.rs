//! The terrain of boxes and elevation maps: its culled queries give the answers of brute force
//! over every triangle, a foot rests where a fine sampling says its sphere first touches, a
//! terrain of steps alone is the profile bit for bit, and acceptance on a map is monotonic in
//! the contact tolerance.

use proptest::prelude::*;
use selfplan_proto::{Inventory, ModuleId};
use selfplan_sim::geometry::segment_obb_distance;
use selfplan_sim::kinematics::V3;
use selfplan_sim::terrain::triangle::{
    point_triangle_distance, segment_triangle_distance, sphere_drop,
};
use selfplan_sim::terrain::{Grid, Terrain};
use selfplan_sim::{BoxSpec, GridSpec, RobotModel, SimConfig, Simulator, Step, TerrainSpec};

/// A rough 12 x 9 map of 5 cm cells with a hole, its heights from a fixed formula.
fn rough() -> GridSpec {
    let (cols, rows) = (12, 9);
    let mut heights = Vec::new();
    for j in 0..rows {
        for i in 0..cols {
            let (x, y) = (i as f64, j as f64);
            heights.push(
                0.03 * (0.7 * x).sin() * (0.5 * y).cos()
                    + 0.01 * ((i * 7 + j * 3) % 5) as f64 / 5.0,
            );
        }
    }
    heights[5 * cols + 4] = f64::NAN;
    GridSpec {
        origin: [-0.3, -0.2],
        cell: 0.05,
        cols,
        rows,
        heights,
    }
}

fn boxes() -> Vec<BoxSpec> {
    vec![
        BoxSpec {
            center: [0.1, 0.05, 0.04],
            size: [0.12, 0.08, 0.06],
            yaw: 0.4,
            pitch: -0.2,
        },
        BoxSpec {
            center: [-0.15, 0.1, 0.02],
            size: [0.05, 0.2, 0.1],
            yaw: 0.0,
            pitch: 0.0,
        },
    ]
}

fn v3() -> impl Strategy<Value = V3> {
    (-0.4f64..0.4, -0.3f64..0.3, -0.05f64..0.15).prop_map(|(x, y, z)| V3::new(x, y, z))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The culled segment query answers as brute force over every triangle and box, inside
    /// points included.
    #[test]
    fn segment_within_is_brute_force(a in v3(), b in v3(), least in 0.001f64..0.05) {
        let grid = Grid::new(rough());
        let t = Terrain::new(&TerrainSpec { steps: vec![], boxes: boxes(), map: Some(rough()) });
        let brute_grid = grid.contains(&a) || grid.contains(&b)
            || grid.all_tris().iter().any(|tr| segment_triangle_distance(&a, &b, tr) < least);
        let brute_boxes = t.blocks().iter().any(|blk| segment_obb_distance(&a, &b, &blk.obb) < least);
        prop_assert_eq!(t.segment_within(&a, &b, least), brute_grid || brute_boxes);
        prop_assert_eq!(grid.segment_within(&a, &b, least, 1e-9), brute_grid);
    }

    /// A foot's sphere rests where it first touches: the highest drop over every triangle, and
    /// no sampled point of the terrain is inside the sphere there.
    #[test]
    fn a_foot_rests_where_brute_force_says(x in -0.3f64..0.3, y in -0.15f64..0.15, r in 0.002f64..0.03) {
        let grid = Grid::new(rough());
        let brute = grid.all_tris().iter().filter_map(|tr| sphere_drop(x, y, r, tr).map(|h| h.0)).reduce(f64::max);
        let fast = grid.sphere_drop(x, y, r).map(|h| h.0);
        prop_assert_eq!(fast, brute);
        if let Some(z) = fast {
            let c = V3::new(x, y, z);
            let least = grid.all_tris().iter().map(|tr| point_triangle_distance(&c, tr)).fold(f64::INFINITY, f64::min);
            prop_assert!((least - r).abs() < 1e-9, "{least} vs {r}");
        }
    }

    /// The box's distance to the map is brute force's (up to the reach it measures).
    #[test]
    fn a_box_is_as_far_as_brute_force_says(c in v3(), yaw in -1.0f64..1.0) {
        let grid = Grid::new(rough());
        let obb = selfplan_sim::geometry::Obb {
            centre: c,
            rot: nalgebra::Rotation3::from_axis_angle(&V3::z_axis(), yaw),
            half: V3::new(0.05, 0.03, 0.02),
        };
        let corners = obb.corners();
        let edges = selfplan_sim::terrain::solids::box_edges(&corners);
        let brute = if corners.iter().any(|p| grid.contains(p)) {
            0.0
        } else {
            grid.all_tris().iter().map(|t| selfplan_sim::terrain::solids::box_triangle_distance(&obb, &edges, t)).fold(0.1f64, f64::min)
        };
        prop_assert_eq!(grid.box_distance(&obb, 0.1), brute);
    }

    /// The map's height is where a vertical line meets its surface: a point just above is
    /// outside the solid, just below inside.
    #[test]
    fn the_height_is_the_surface(x in -0.27f64..0.27, y in -0.17f64..0.22) {
        let grid = Grid::new(rough());
        if let Some(h) = grid.height_at(x, y) {
            prop_assert!(grid.contains(&V3::new(x, y, h - 1e-9)));
            prop_assert!(!grid.contains(&V3::new(x, y, h + 1e-9)));
            let d = grid.segment_distance(&V3::new(x, y, h + 0.01), &V3::new(x, y, h + 0.02), 0.25);
            prop_assert!(d <= 0.01 + 1e-12);
        }
    }
}

/// A robot on the map's flat part: the walk on a map of level ground is the walk on the
/// profile, but for the cost of the terrain (the same verdict, every foot on the ground).
#[test]
fn level_ground_as_a_map_walks_as_level_ground() {
    let flat = GridSpec {
        origin: [-0.5, -0.5],
        cell: 0.02,
        cols: 100,
        rows: 50,
        heights: vec![0.0; 5000],
    };
    let cfg = SimConfig::with_goal(0.3);
    let inv = Inventory::paper();
    let on_map = Simulator::with_terrain(
        RobotModel::paper(),
        cfg,
        &TerrainSpec {
            steps: vec![],
            boxes: vec![],
            map: Some(flat),
        },
        &inv,
    )
    .expect("a start on the map");
    let on_profile = Simulator::new(RobotModel::paper(), cfg, &[], &inv).expect("a start");
    let plan: Vec<ModuleId> = [1, 1, 301, 101, 1, 1, 401, 201, 1, 1]
        .map(ModuleId)
        .to_vec();
    let (a, b) = (on_map.evaluate(&plan), on_profile.evaluate(&plan));
    assert_eq!(a.executed, b.executed);
    assert_eq!(a.stop.map(|s| s.constraint), b.stop.map(|s| s.constraint));
    // The work is integrated over the poses checked, which the certificates choose by the
    // terrain's own tests (the profile's are exact for more motions): the energies differ in
    // the sixth digit. With every grid pose checked the two are the same poses.
    assert!(
        (a.fitness - b.fitness).abs() < 1e-4 * b.fitness.abs(),
        "{} vs {}",
        a.fitness,
        b.fitness
    );
    let (a, b) = (
        on_map.with_every_grid_pose().evaluate(&plan),
        on_profile.with_every_grid_pose().evaluate(&plan),
    );
    assert_eq!(a.executed, b.executed);
    assert!(
        (a.fitness - b.fitness).abs() < 1e-9,
        "every grid pose: {} vs {}",
        a.fitness,
        b.fitness
    );
}

/// Steps alone through `with_terrain` are `new` bit for bit.
#[test]
fn steps_alone_are_the_profile_bit_for_bit() {
    let steps = [Step {
        at: 0.508,
        rise: 0.127,
        run: None,
    }];
    let cfg = SimConfig::with_goal(0.65);
    let inv = Inventory::paper();
    let a = Simulator::new(RobotModel::paper(), cfg, &steps, &inv).expect("start");
    let b = Simulator::with_terrain(
        RobotModel::paper(),
        cfg,
        &TerrainSpec::of_steps(&steps),
        &inv,
    )
    .expect("start");
    let plan: Vec<ModuleId> = [1, 1, 1, 301, 101, 1, 401, 201, 5, 1, 1]
        .map(ModuleId)
        .to_vec();
    let (ea, eb) = (a.evaluate(&plan), b.evaluate(&plan));
    assert!(ea.same_bits(&eb));
}

/// A foot is refused on a face steeper than friction holds and beside a box's edge, and takes
/// a face's normal where it stands.
#[test]
fn footholds_on_slopes_and_edges() {
    let ramp = BoxSpec {
        center: [0.5, 0.0, -0.05],
        size: [0.6, 0.6, 0.2],
        yaw: 0.0,
        pitch: -0.6,
    };
    let t = Terrain::new(&TerrainSpec {
        steps: vec![],
        boxes: vec![ramp],
        map: None,
    });
    let r = 0.008;
    let rest = t.rest(0.5, 0.0, r).expect("on the ramp");
    assert!(!rest.on_profile);
    assert!(
        (rest.normal.z - 0.6f64.cos()).abs() < 1e-9,
        "{:?}",
        rest.normal
    );
    let tip = V3::new(0.5, 0.0, rest.z);
    let why = t
        .foothold_fault(&tip, &rest, r, 0.5, 1e-9)
        .expect("34 degrees is too steep for mu 0.5");
    assert!(why.contains("steep"), "{why}");
    assert!(
        t.foothold_fault(&tip, &rest, r, 0.8, 1e-9).is_none(),
        "mu 0.8 holds 34 degrees"
    );
    let block = BoxSpec {
        center: [0.3, 0.0, 0.05],
        size: [0.2, 0.4, 0.1],
        yaw: 0.0,
        pitch: 0.0,
    };
    let t = Terrain::new(&TerrainSpec {
        steps: vec![],
        boxes: vec![block],
        map: None,
    });
    // On the block's top, 5 mm from its edge at x = 0.4.
    let rest = t.rest(0.395, 0.0, r).expect("on the block");
    let why = t
        .foothold_fault(&V3::new(0.395, 0.0, rest.z), &rest, r, 0.5, 1e-9)
        .expect("at the edge");
    assert!(why.contains("edge"), "{why}");
    // On the ground beside it, 2 cm away: free; its bottom face on the ground is no edge.
    let rest = t.rest(0.42, 0.0, r).expect("on the ground");
    assert!(rest.on_profile && rest.z == r);
    assert!(
        t.foothold_fault(&V3::new(0.42, 0.0, rest.z), &rest, r, 0.5, 1e-9)
            .is_none()
    );
    // The far side of a block 30 cm away falls on the ground.
    assert_eq!(t.surface_at(0.3, 0.0), Some(0.1));
    assert_eq!(t.surface_at(0.45, 0.0), Some(0.0));
}

/// A gentle map under the robot: small waves of 1 cm, 2 cm cells.
fn gentle() -> GridSpec {
    let (cols, rows) = (80, 40);
    let mut heights = Vec::new();
    for j in 0..rows {
        for i in 0..cols {
            let (x, y) = (i as f64 * 0.02, j as f64 * 0.02);
            heights.push(0.01 * (3.0 * x).sin() * (2.0 * y).cos());
        }
    }
    GridSpec {
        origin: [-0.4, -0.4],
        cell: 0.02,
        cols,
        rows,
        heights,
    }
}

fn on_gentle(tolerance: f64) -> Simulator {
    let mut cfg = SimConfig::with_goal(0.5);
    cfg.contact_tolerance = tolerance;
    let block = BoxSpec {
        center: [0.45, 0.0, 0.03],
        size: [0.1, 0.4, 0.06],
        yaw: 0.2,
        pitch: 0.0,
    };
    Simulator::with_terrain(
        RobotModel::paper(),
        cfg,
        &TerrainSpec {
            steps: vec![],
            boxes: vec![block],
            map: Some(gentle()),
        },
        &Inventory::paper(),
    )
    .expect("a start on the gentle map")
}

const GENES: [u16; 22] = [
    1, 1, 1, 2, 3, 4, 5, 6, 13, 14, 101, 201, 301, 401, 103, 204, 105, 106, 110, 210, 310, 410,
];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// On boxes and a map as on steps, a larger contact tolerance never stops a plan earlier.
    #[test]
    fn acceptance_on_a_map_is_monotonic_in_the_contact_tolerance(
        ids in proptest::collection::vec(prop::sample::select(&GENES[..]), 1..60),
        a in 0.0f64..0.004,
        b in 0.0f64..0.004,
    ) {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let p: Vec<ModuleId> = ids.iter().copied().map(ModuleId).collect();
        let at_lo = on_gentle(lo).evaluate(&p);
        let at_hi = on_gentle(hi).evaluate(&p);
        prop_assert!(at_hi.executed >= at_lo.executed, "{} < {}", at_hi.executed, at_lo.executed);
    }
}
