//! The terrain's solids beyond the profile: boxes (`[[terrain.box]]`: blocks, walls, boulders,
//! and ramps when pitched) and an elevation grid (`[terrain.map]`: a heightfield of two triangles
//! per cell, the diagonal from a cell's lower-left sample to its upper-right one, as MuJoCo's
//! `hfield` has it). Every query is exact in f64 against their faces ([`super::triangle`]); the
//! grid's are culled by each cell's highest sample, so a query touches only the cells under its
//! bounding box that could be within reach.

use super::triangle::{Tri, point_triangle_distance, segment_triangle_distance, sphere_drop};
use crate::geometry::{Obb, segment_obb_distance};
use crate::kinematics::V3;
use nalgebra::UnitQuaternion;
use serde::{Deserialize, Serialize};

/// A box as a scenario writes it: centre and size (metres), turned by `yaw` about z, then
/// `pitch` about its own y (radians; a pitched box is a ramp, nose down for positive pitch).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSpec {
    pub center: [f64; 3],
    pub size: [f64; 3],
    #[serde(default)]
    pub yaw: f64,
    #[serde(default)]
    pub pitch: f64,
}

impl BoxSpec {
    /// The box's orientation: yaw about z, then pitch about the turned y.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&V3::z_axis(), self.yaw)
            * UnitQuaternion::from_axis_angle(&V3::y_axis(), self.pitch)
    }
}

/// An elevation grid: `heights[row * cols + col]` is the height of the sample at the centre of
/// cell (`col`, `row`), at x = `origin[0] + (col + 0.5) cell`, y = `origin[1] + (row + 0.5) cell`
/// (row 0 the southmost, lowest y); NaN where the map has no data (a hole: nothing to stand on
/// or to hit).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridSpec {
    pub origin: [f64; 2],
    pub cell: f64,
    pub cols: usize,
    pub rows: usize,
    pub heights: Vec<f64>,
}

impl GridSpec {
    /// The height of sample (`col`, `row`).
    pub fn at(&self, col: usize, row: usize) -> f64 {
        self.heights[row * self.cols + col]
    }

    /// The highest and lowest sample with data.
    pub fn range(&self) -> (f64, f64) {
        self.heights
            .iter()
            .filter(|h| !h.is_nan())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &h| {
                (lo.min(h), hi.max(h))
            })
    }
}

/// An axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub lo: V3,
    pub hi: V3,
}

impl Aabb {
    /// Whether the x-y projections overlap, each grown by `grow`.
    pub fn overlaps_xy(&self, other: &Aabb, grow: f64) -> bool {
        self.lo.x <= other.hi.x + grow
            && other.lo.x <= self.hi.x + grow
            && self.lo.y <= other.hi.y + grow
            && other.lo.y <= self.hi.y + grow
    }

    /// The box around these points.
    pub fn of(points: &[V3]) -> Aabb {
        let mut lo = points[0];
        let mut hi = points[0];
        for p in &points[1..] {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        Aabb { lo, hi }
    }
}

/// A box of the terrain, ready for queries.
#[derive(Clone, Debug)]
pub struct Block {
    pub obb: Obb,
    /// Its orientation as the scenario gives it (exports write it as a quaternion).
    pub rotation: UnitQuaternion<f64>,
    /// Its faces, two triangles each, normals outward.
    pub tris: [Tri; 12],
    pub bounds: Aabb,
}

impl Block {
    pub fn new(spec: &BoxSpec) -> Block {
        let rotation = spec.rotation();
        let obb = Obb {
            centre: V3::from(spec.center),
            rot: rotation.to_rotation_matrix(),
            half: V3::from(spec.size) / 2.0,
        };
        let c = obb.corners();
        // Corner k has x, y, z high as bits 1, 2, 4 of k say; each face counter-clockwise seen
        // from outside.
        let quads = [
            [0, 2, 6, 4], // -x
            [1, 5, 7, 3], // +x
            [0, 4, 5, 1], // -y
            [2, 3, 7, 6], // +y
            [0, 1, 3, 2], // -z
            [4, 6, 7, 5], // +z
        ];
        let mut tris = Vec::with_capacity(12);
        for q in quads {
            for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                tris.push(Tri::new(c[t[0]], c[t[1]], c[t[2]]).expect("a box's face has an area"));
            }
        }
        Block {
            obb,
            rotation,
            tris: tris.try_into().expect("twelve triangles"),
            bounds: Aabb::of(&c),
        }
    }

    /// Where the vertical line through (x, y) leaves the box at its top, if it meets it.
    pub fn top_at(&self, x: f64, y: f64) -> Option<f64> {
        let inv = self.obb.rot.inverse();
        let p = inv * (V3::new(x, y, 0.0) - self.obb.centre);
        let d = inv * V3::z();
        let h = self.obb.half;
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..3 {
            if d[k].abs() < 1e-15 {
                if p[k].abs() > h[k] {
                    return None;
                }
            } else {
                let (mut a, mut b) = ((-h[k] - p[k]) / d[k], (h[k] - p[k]) / d[k]);
                if a > b {
                    std::mem::swap(&mut a, &mut b);
                }
                t0 = t0.max(a);
                t1 = t1.min(b);
            }
        }
        (t0 <= t1).then_some(t1)
    }
}

/// How far below its lowest sample a grid's solid reaches, metres.
const GRID_DEPTH: f64 = 1.0;

/// An elevation grid, ready for queries: the solid under the heightfield within the samples'
/// extent, from its surface down to `GRID_DEPTH` below the lowest sample, walled at the border.
#[derive(Clone, Debug)]
pub struct Grid {
    pub spec: GridSpec,
    /// The highest sample of each cell between four samples (`(cols - 1) x (rows - 1)`, row
    /// major), NaN-free: a cell with a hole has no triangles and `-inf` here.
    cell_max: Vec<f64>,
    /// The lowest sample of each cell (`+inf` for a cell with a hole).
    cell_min: Vec<f64>,
    floor: f64,
    bounds: Aabb,
}

impl Grid {
    pub fn new(spec: GridSpec) -> Grid {
        let (lo, hi) = spec.range();
        let (nc, nr) = (spec.cols.saturating_sub(1), spec.rows.saturating_sub(1));
        let mut cell_max = vec![f64::NEG_INFINITY; nc * nr];
        let mut cell_min = vec![f64::INFINITY; nc * nr];
        for j in 0..nr {
            for i in 0..nc {
                let hs = [
                    spec.at(i, j),
                    spec.at(i + 1, j),
                    spec.at(i, j + 1),
                    spec.at(i + 1, j + 1),
                ];
                if hs.iter().all(|h| !h.is_nan()) {
                    cell_max[j * nc + i] = hs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    cell_min[j * nc + i] = hs.iter().copied().fold(f64::INFINITY, f64::min);
                }
            }
        }
        let floor = lo - GRID_DEPTH;
        let bounds = Aabb {
            lo: V3::new(
                spec.origin[0] + 0.5 * spec.cell,
                spec.origin[1] + 0.5 * spec.cell,
                floor,
            ),
            hi: V3::new(
                spec.origin[0] + (spec.cols as f64 - 0.5) * spec.cell,
                spec.origin[1] + (spec.rows as f64 - 0.5) * spec.cell,
                hi,
            ),
        };
        Grid {
            spec,
            cell_max,
            cell_min,
            floor,
            bounds,
        }
    }

    /// The extent of the samples and the solid's depth.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    fn sample(&self, i: usize, j: usize) -> V3 {
        let s = &self.spec;
        V3::new(
            s.origin[0] + (i as f64 + 0.5) * s.cell,
            s.origin[1] + (j as f64 + 0.5) * s.cell,
            s.at(i, j),
        )
    }

    /// The cells (i, j) whose x-y extent comes within `grow` of the box's.
    fn cells(&self, b: &Aabb, grow: f64) -> impl Iterator<Item = (usize, usize)> + use<> {
        let s = &self.spec;
        let (nc, nr) = (s.cols.saturating_sub(1), s.rows.saturating_sub(1));
        let first = |v: f64, o: f64| ((v - o) / s.cell - 0.5).floor().max(0.0);
        let last = |v: f64, o: f64, n: usize| ((v - o) / s.cell - 0.5).floor().min(n as f64 - 1.0);
        let (i0, i1) = (
            first(b.lo.x - grow, s.origin[0]),
            last(b.hi.x + grow, s.origin[0], nc),
        );
        let (j0, j1) = (
            first(b.lo.y - grow, s.origin[1]),
            last(b.hi.y + grow, s.origin[1], nr),
        );
        let ok = nc > 0 && nr > 0 && i0 <= i1 && j0 <= j1 && i1.is_finite() && j1.is_finite();
        let (i0, i1, j0, j1) = if ok {
            (i0 as usize, i1 as usize, j0 as usize, j1 as usize)
        } else {
            (1, 0, 1, 0)
        };
        (j0..=j1).flat_map(move |j| (i0..=i1).map(move |i| (i, j)))
    }

    /// The highest sample of cell (i, j), `-inf` for a cell with a hole.
    fn top_of(&self, i: usize, j: usize) -> f64 {
        self.cell_max[j * self.spec.cols.saturating_sub(1) + i]
    }

    /// The triangles of cell (i, j): its two surface triangles and the walls it has at the
    /// grid's border (none for a cell with a hole).
    fn tris_of(&self, i: usize, j: usize, out: &mut smallvec::SmallVec<[Tri; 10]>) {
        out.clear();
        if self.top_of(i, j) == f64::NEG_INFINITY {
            return;
        }
        let (p00, p10, p01, p11) = (
            self.sample(i, j),
            self.sample(i + 1, j),
            self.sample(i, j + 1),
            self.sample(i + 1, j + 1),
        );
        out.extend(Tri::new(p00, p10, p11));
        out.extend(Tri::new(p00, p11, p01));
        let (nc, nr) = (self.spec.cols - 1, self.spec.rows - 1);
        let down = |p: V3| V3::new(p.x, p.y, self.floor);
        let mut wall = |a: V3, b: V3| {
            out.extend(Tri::new(a, down(a), down(b)));
            out.extend(Tri::new(a, down(b), b));
        };
        if j == 0 {
            wall(p00, p10);
        }
        if j + 1 == nr {
            wall(p11, p01);
        }
        if i == 0 {
            wall(p01, p00);
        }
        if i + 1 == nc {
            wall(p10, p11);
        }
    }

    /// The surface's height at (x, y), if the grid has data there.
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        let s = &self.spec;
        let u = (x - s.origin[0]) / s.cell - 0.5;
        let v = (y - s.origin[1]) / s.cell - 0.5;
        let (nc, nr) = (s.cols.saturating_sub(1), s.rows.saturating_sub(1));
        if !(u >= 0.0 && v >= 0.0 && u <= nc as f64 && v <= nr as f64) || nc == 0 || nr == 0 {
            return None;
        }
        let i = (u.floor() as usize).min(nc - 1);
        let j = (v.floor() as usize).min(nr - 1);
        if self.top_of(i, j) == f64::NEG_INFINITY {
            return None; // a cell with a hole
        }
        let (fu, fv) = (u - i as f64, v - j as f64);
        let (h00, h10, h01, h11) = (
            s.at(i, j),
            s.at(i + 1, j),
            s.at(i, j + 1),
            s.at(i + 1, j + 1),
        );
        let h = if fu >= fv {
            h00 + fu * (h10 - h00) + fv * (h11 - h10)
        } else {
            h00 + fv * (h01 - h00) + fu * (h11 - h01)
        };
        (!h.is_nan()).then_some(h)
    }

    /// Whether `p` is inside the solid.
    pub fn contains(&self, p: &V3) -> bool {
        p.z >= self.floor
            && p.z <= self.bounds.hi.z
            && self.height_at(p.x, p.y).is_some_and(|h| p.z <= h)
    }

    /// Whether the segment comes closer than `least` (> 0) to the grid's solid; cells whose
    /// highest sample lies `least` and `margin` below the segment are passed without measuring.
    pub fn segment_within(&self, a: &V3, b: &V3, least: f64, margin: f64) -> bool {
        let finite = a.iter().chain(b.iter()).all(|v| v.is_finite());
        if !finite || self.contains(a) || self.contains(b) {
            return true;
        }
        let bb = Aabb::of(&[*a, *b]);
        let clear = least + margin;
        let mut tris = smallvec::SmallVec::new();
        for (i, j) in self.cells(&bb, clear) {
            // Written so that a NaN is measured, not passed.
            if bb.lo.z - self.top_of(i, j) >= clear {
                continue;
            }
            self.tris_of(i, j, &mut tris);
            if tris
                .iter()
                .any(|t| segment_triangle_distance(a, b, t) < least)
            {
                return true;
            }
        }
        false
    }

    /// Distance from the segment to the grid's solid, or `cap` when at least that.
    pub fn segment_distance(&self, a: &V3, b: &V3, cap: f64) -> f64 {
        if self.contains(a) || self.contains(b) {
            return 0.0;
        }
        let bb = Aabb::of(&[*a, *b]);
        let mut d = cap;
        let mut tris = smallvec::SmallVec::new();
        for (i, j) in self.cells(&bb, cap) {
            if bb.lo.z - self.top_of(i, j) >= d {
                continue;
            }
            self.tris_of(i, j, &mut tris);
            for t in &tris {
                d = d.min(segment_triangle_distance(a, b, t));
            }
        }
        d
    }

    /// Distance from the box to the grid's solid, or `cap` when at least that.
    pub fn box_distance(&self, obb: &Obb, cap: f64) -> f64 {
        let corners = obb.corners();
        if corners.iter().any(|c| self.contains(c)) {
            return 0.0;
        }
        let bb = Aabb::of(&corners);
        let edges = box_edges(&corners);
        let mut d = cap;
        let mut tris = smallvec::SmallVec::new();
        let inv = obb.rot.inverse();
        for (i, j) in self.cells(&bb, cap) {
            if bb.lo.z - self.top_of(i, j) >= d {
                continue;
            }
            // A lower bound of the distance to the cell's solid part near the surface (its
            // samples' box, walls down to the floor included at the border): in the box's own
            // frame, the gap between its extent and the cell's corners' extent.
            let (x0, y0) = (
                self.spec.origin[0] + (i as f64 + 0.5) * self.spec.cell,
                self.spec.origin[1] + (j as f64 + 0.5) * self.spec.cell,
            );
            let border = i == 0 || j == 0 || i + 2 == self.spec.cols || j + 2 == self.spec.rows;
            let zlo = if border {
                self.floor
            } else {
                self.cell_min[j * (self.spec.cols - 1) + i]
            };
            let (mut lo, mut hi) = (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY));
            for k in 0..8 {
                let p = V3::new(
                    x0 + if k & 1 == 0 { 0.0 } else { self.spec.cell },
                    y0 + if k & 2 == 0 { 0.0 } else { self.spec.cell },
                    if k & 4 == 0 { zlo } else { self.top_of(i, j) },
                );
                let q = inv * (p - obb.centre);
                lo = lo.inf(&q);
                hi = hi.sup(&q);
            }
            let gap2: f64 = (0..3)
                .map(|k| {
                    let g = (lo[k] - obb.half[k]).max(-obb.half[k] - hi[k]).max(0.0);
                    g * g
                })
                .sum();
            if gap2 >= d * d {
                continue;
            }
            self.tris_of(i, j, &mut tris);
            for t in &tris {
                d = d.min(box_triangle_distance(obb, &edges, t));
            }
        }
        d
    }

    /// The first touch of a sphere of radius `r` falling through (x, y): centre height and the
    /// touching point.
    pub fn sphere_drop(&self, x: f64, y: f64, r: f64) -> Option<(f64, V3)> {
        let p = V3::new(x, y, 0.0);
        let bb = Aabb { lo: p, hi: p };
        let mut best: Option<(f64, V3)> = None;
        let mut tris = smallvec::SmallVec::new();
        for (i, j) in self.cells(&bb, r) {
            if best.is_some_and(|(z, _)| self.top_of(i, j) + r <= z) {
                continue;
            }
            self.tris_of(i, j, &mut tris);
            for t in &tris {
                if let Some(hit) = sphere_drop(x, y, r, t)
                    && best.is_none_or(|(z, _)| hit.0 > z)
                {
                    best = Some(hit);
                }
            }
        }
        best
    }

    /// The highest sample of the cells under the x-y box (grown by `grow`), if any.
    pub fn max_height(&self, b: &Aabb, grow: f64) -> Option<f64> {
        self.cells(b, grow)
            .map(|(i, j)| self.top_of(i, j))
            .filter(|h| *h > f64::NEG_INFINITY)
            .reduce(f64::max)
    }

    /// The normals of the grid's triangles within `r` of `p`.
    pub fn normals_near(&self, p: &V3, r: f64, out: &mut Vec<V3>) {
        let bb = Aabb { lo: *p, hi: *p };
        let mut tris = smallvec::SmallVec::new();
        for (i, j) in self.cells(&bb, r) {
            self.tris_of(i, j, &mut tris);
            out.extend(
                tris.iter()
                    .filter(|t| point_triangle_distance(p, t) < r)
                    .map(|t| t.n),
            );
        }
    }

    /// Every triangle of the grid (tests and pictures).
    pub fn all_tris(&self) -> Vec<Tri> {
        let mut all = Vec::new();
        let mut tris = smallvec::SmallVec::new();
        for j in 0..self.spec.rows.saturating_sub(1) {
            for i in 0..self.spec.cols.saturating_sub(1) {
                self.tris_of(i, j, &mut tris);
                all.extend(tris.iter().copied());
            }
        }
        all
    }
}

/// The twelve edges of a box from its corners (as [`Obb::corners`] numbers them).
pub fn box_edges(c: &[V3; 8]) -> [(V3, V3); 12] {
    let pairs = [
        (0, 1),
        (2, 3),
        (4, 5),
        (6, 7),
        (0, 2),
        (1, 3),
        (4, 6),
        (5, 7),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
    ];
    pairs.map(|(a, b)| (c[a], c[b]))
}

/// Distance between a box and a triangle: 0 when they meet, else the least of the box's edges
/// to the triangle and of the triangle's edges to the box (two convex polytopes apart have their
/// closest pair on an edge of one of them).
pub fn box_triangle_distance(obb: &Obb, edges: &[(V3, V3); 12], t: &Tri) -> f64 {
    let mut d = f64::INFINITY;
    let [a, b, c] = t.v;
    for (p, q) in [(a, b), (b, c), (c, a)] {
        d = d.min(segment_obb_distance(&p, &q, obb));
        if d == 0.0 {
            return 0.0;
        }
    }
    for (p, q) in edges {
        d = d.min(segment_triangle_distance(p, q, t));
        if d == 0.0 {
            return 0.0;
        }
    }
    d
}

/// Distance between two boxes (0 when they meet): the least over each one's edges to the other.
pub fn box_box_distance(a: &Obb, b: &Obb) -> f64 {
    let mut d = f64::INFINITY;
    for (x, y) in [(a, b), (b, a)] {
        for (p, q) in box_edges(&x.corners()) {
            d = d.min(segment_obb_distance(&p, &q, y));
            if d == 0.0 {
                return 0.0;
            }
        }
    }
    d
}
