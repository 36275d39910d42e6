//! The terrain: a union of solids. The profile of `[[terrain.step]]` (flat ground at z = 0 with
//! steps along +x, uniform in y: [`profile`]), boxes (`[[terrain.box]]`) and an elevation grid
//! (`[terrain.map]`) ([`solids`]). Every query is exact in f64 and closed form: the union's
//! distance is the least of its solids', a foot rests where its sphere first touches any of them.
//!
//! A terrain of steps alone is answered by the profile alone, by the same expressions as before
//! boxes and maps existed, so its plans keep their bits. With a map and no steps there is no
//! ground beyond the map: a foot there finds nothing to stand on.

pub mod profile;
pub mod solids;
pub mod triangle;

use crate::geometry::{Obb, V2, segment_obb_distance, segment_obb_within};
use crate::kinematics::V3;
pub use profile::{CULL_MARGIN, MovingSegment, Profile, Segment, Step, Tread};
use serde::{Deserialize, Serialize};
pub use solids::{Aabb, Block, BoxSpec, Grid, GridSpec};

/// Where a query against a box or a map stops measuring: a distance at least this is reported
/// as this, metres (clearances are asked for within a few centimetres).
pub const SOLID_REACH: f64 = 0.25;
/// A foothold is refused within a foot radius of a face whose normal differs from the
/// contact's by more than this (a crease or an edge of the terrain), radians (25 degrees).
pub const CREASE_ANGLE: f64 = 25.0 * std::f64::consts::PI / 180.0;

/// What a terrain is built from, as the scenario gives it.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct TerrainSpec {
    pub steps: Vec<Step>,
    pub boxes: Vec<BoxSpec>,
    pub map: Option<GridSpec>,
}

impl TerrainSpec {
    /// Steps alone.
    pub fn of_steps(steps: &[Step]) -> TerrainSpec {
        TerrainSpec {
            steps: steps.to_vec(),
            ..TerrainSpec::default()
        }
    }

    /// Whether the terrain is a profile uniform in y (steps alone).
    pub fn is_profile(&self) -> bool {
        self.boxes.is_empty() && self.map.is_none()
    }
}

/// Where a foot's sphere comes to rest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rest {
    /// The height of the sphere's centre.
    pub z: f64,
    /// The contact's normal (unit, pointing out of the terrain).
    pub normal: V3,
    /// Whether it rests on the profile (rather than on a box or the map).
    pub on_profile: bool,
}

/// The terrain, ready for queries.
#[derive(Clone, Debug)]
pub struct Terrain {
    profile: Option<Profile>,
    blocks: Vec<Block>,
    grid: Option<Grid>,
}

impl Terrain {
    pub fn new(spec: &TerrainSpec) -> Terrain {
        let profile =
            (!spec.steps.is_empty() || spec.map.is_none()).then(|| Profile::new(&spec.steps));
        Terrain {
            profile,
            blocks: spec.boxes.iter().map(Block::new).collect(),
            grid: spec.map.clone().map(Grid::new),
        }
    }

    /// The profile of the steps (with no map, always: flat ground at least).
    pub fn profile(&self) -> Option<&Profile> {
        self.profile.as_ref()
    }

    /// The boxes.
    pub fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    /// The elevation grid.
    pub fn grid(&self) -> Option<&Grid> {
        self.grid.as_ref()
    }

    /// Whether the terrain has solids beyond the profile (boxes or a map); without, every
    /// query is the profile's.
    pub fn has_solids(&self) -> bool {
        !self.blocks.is_empty() || self.grid.is_some()
    }

    /// The height of the highest surface on the vertical line through (x, y), if any.
    pub fn surface_at(&self, x: f64, y: f64) -> Option<f64> {
        let mut top = self.profile.as_ref().map(|p| p.height_at(x));
        let mut take = |h: Option<f64>| {
            if let Some(h) = h
                && top.is_none_or(|t| h > t)
            {
                top = Some(h);
            }
        };
        for b in &self.blocks {
            take(b.top_at(x, y));
        }
        if let Some(g) = &self.grid {
            take(g.height_at(x, y));
        }
        top
    }

    /// Where a sphere of radius `r` falling through (x, y) first touches the terrain (an exact
    /// sphere cast), if it does.
    pub fn rest(&self, x: f64, y: f64, r: f64) -> Option<Rest> {
        let mut best = self.profile.as_ref().map(|p| Rest {
            z: p.height_at(x) + r,
            normal: V3::z(),
            on_profile: true,
        });
        if !self.has_solids() {
            return best;
        }
        let mut take = |hit: Option<(f64, V3)>| {
            if let Some((z, at)) = hit
                && best.is_none_or(|b| z > b.z)
            {
                let n = V3::new(x, y, z) - at;
                let len = n.norm();
                best = Some(Rest {
                    z,
                    normal: if len > 0.0 { n / len } else { V3::z() },
                    on_profile: false,
                });
            }
        };
        let here = Aabb {
            lo: V3::new(x, y, 0.0),
            hi: V3::new(x, y, 0.0),
        };
        for b in &self.blocks {
            if !b.bounds.overlaps_xy(&here, r) {
                continue;
            }
            for t in &b.tris {
                take(triangle::sphere_drop(x, y, r, t));
            }
        }
        if let Some(g) = &self.grid {
            take(g.sphere_drop(x, y, r));
        }
        best
    }

    /// The highest terrain under the x-y band a sphere of radius `r` sweeps going from `a` to
    /// `b` (the profile's over the x range; a box's or the map's cells' highest point where they
    /// come within the band's bounding box), if any.
    pub fn swing_top(&self, a: &V3, b: &V3, r: f64) -> Option<f64> {
        let mut top = self
            .profile
            .as_ref()
            .map(|p| p.max_height(a.x.min(b.x) - r, a.x.max(b.x) + r));
        if !self.has_solids() {
            return top;
        }
        let band = Aabb::of(&[*a, *b]);
        let mut take = |h: f64| {
            if top.is_none_or(|t| h > t) {
                top = Some(h);
            }
        };
        for blk in &self.blocks {
            if blk.bounds.overlaps_xy(&band, r) {
                take(blk.bounds.hi.z);
            }
        }
        if let Some(h) = self.grid.as_ref().and_then(|g| g.max_height(&band, r)) {
            take(h);
        }
        top
    }

    /// Whether the segment `a`-`b` comes closer than `least` (> 0) to the terrain: the same
    /// answer as `segment_distance(a, b) < least` wherever that is below [`SOLID_REACH`].
    pub fn segment_within(&self, a: &V3, b: &V3, least: f64) -> bool {
        if let Some(p) = &self.profile
            && p.segment_within(V2::new(a.x, a.z), V2::new(b.x, b.z), least)
        {
            return true;
        }
        self.blocks
            .iter()
            .any(|blk| segment_obb_within(a, b, &blk.obb, least))
            || self
                .grid
                .as_ref()
                .is_some_and(|g| g.segment_within(a, b, least, CULL_MARGIN))
    }

    /// Distance from the segment `a`-`b` to the terrain (exact; a box's or the map's part at
    /// most [`SOLID_REACH`]).
    pub fn segment_distance(&self, a: &V3, b: &V3) -> f64 {
        let mut d = self.profile.as_ref().map_or(f64::INFINITY, |p| {
            p.segment_distance(V2::new(a.x, a.z), V2::new(b.x, b.z))
        });
        if !self.has_solids() {
            return d;
        }
        for blk in &self.blocks {
            d = d.min(segment_obb_distance(a, b, &blk.obb));
        }
        if let Some(g) = &self.grid {
            d = d.min(g.segment_distance(a, b, SOLID_REACH));
        }
        d
    }

    /// The body's clearance from the terrain: the profile's signed distance to the box's
    /// outline in the x-z plane (`outline`, its convex hull there: negative by the depth it
    /// reaches in), and the least distance of the box to the boxes and the map (0 when it
    /// meets them; measured up to `reach`, at least that reported as `reach`).
    pub fn body_clearance(&self, body: &Obb, outline: &[V2], reach: f64) -> f64 {
        let mut d = self
            .profile
            .as_ref()
            .map_or(f64::INFINITY, |p| p.polygon_distance(outline));
        if !self.has_solids() {
            return d;
        }
        let corners = body.corners();
        let bb = Aabb::of(&corners);
        for blk in &self.blocks {
            let gap = (0..3)
                .map(|k| (blk.bounds.lo[k] - bb.hi[k]).max(bb.lo[k] - blk.bounds.hi[k]))
                .fold(0.0f64, f64::max);
            if gap < reach.min(d) {
                d = d.min(solids::box_box_distance(body, &blk.obb).min(reach));
            }
        }
        if let Some(g) = &self.grid {
            d = d.min(g.box_distance(body, reach));
        }
        d
    }

    /// Why a foot may not stand where its sphere rests (its centre `tip`, `rest` from
    /// [`Terrain::rest`]), if it may not: on the profile, within its radius of a change of level
    /// (the riser's edge); anywhere, on a face steeper than friction `mu` holds, or within its
    /// radius of a face turned more than [`CREASE_ANGLE`] but at most 90 degrees from the
    /// contact (a crease, an edge, a wall; a face turned further away lies under the surface).
    pub fn foothold_fault(
        &self,
        tip: &V3,
        rest: &Rest,
        r: f64,
        mu: f64,
        eps: f64,
    ) -> Option<String> {
        if rest.on_profile
            && let Some(edge) = self.profile.as_ref().and_then(|p| p.nearest_edge(tip.x))
            && (tip.x - edge).abs() < r - eps
        {
            return Some(format!(
                "{:.4} m from the tread's edge at x = {edge:.4} m, needs its radius {r:.4} m",
                (tip.x - edge).abs()
            ));
        }
        if !self.has_solids() {
            return None;
        }
        let n = rest.normal;
        let steepest = 1.0 / (1.0 + mu * mu).sqrt();
        if n.z < steepest - 1e-12 {
            return Some(format!(
                "on a face {:.1} degrees steep, friction {mu} holds at most {:.1}",
                n.z.clamp(-1.0, 1.0).acos().to_degrees(),
                steepest.acos().to_degrees()
            ));
        }
        let contact = tip - n * r;
        let mut normals = Vec::new();
        for blk in &self.blocks {
            let here = Aabb {
                lo: contact,
                hi: contact,
            };
            if blk.bounds.overlaps_xy(&here, r) {
                normals.extend(
                    blk.tris
                        .iter()
                        .filter(|t| triangle::point_triangle_distance(&contact, t) < r - eps)
                        .map(|t| t.n),
                );
            }
        }
        if let Some(g) = &self.grid {
            g.normals_near(&contact, r - eps, &mut normals);
        }
        let least = CREASE_ANGLE.cos();
        // A face turned away from the contact (a box's bottom on the ground) is under or behind
        // the surface the foot stands on: not an edge it can meet.
        normals
            .iter()
            .map(|m| m.dot(&n))
            .filter(|c| *c < least && *c > -1e-9)
            .reduce(f64::min)
            .map(|c| {
                format!(
                    "within its radius {r:.4} m of an edge: a face {:.0} degrees from the one it stands on (at most {:.0})",
                    c.clamp(-1.0, 1.0).acos().to_degrees(),
                    CREASE_ANGLE.to_degrees()
                )
            })
    }
}
