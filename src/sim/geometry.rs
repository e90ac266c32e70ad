//! Wall polylines and the signed distance to them.
//!
//! A polyline is a wall surface; the fluid lies on its left (seen walking from
//! the first point to the last) unless it says otherwise. Signed distance is
//! positive on the fluid side. Beyond an open end of a polyline the side is
//! undefined and `signed_distance` returns `None`.

use serde::{Deserialize, Serialize};

/// Which side of the walking direction the fluid is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    #[default]
    Left,
    Right,
}

/// A wall surface as a list of vertices (m).
#[derive(Clone, Debug, PartialEq)]
pub struct Polyline {
    pub points: Vec<[f64; 2]>,
    pub fluid_side: Side,
}

/// Nearest point on a polyline and the signed distance to it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Nearest {
    distance: f64,
    signed: Option<f64>,
}

impl Polyline {
    fn closed(&self) -> bool {
        self.points.len() > 2 && self.points.first() == self.points.last()
    }

    /// Unit normal of segment k pointing into the fluid.
    fn normal(&self, k: usize) -> [f64; 2] {
        let [ax, ay] = self.points[k];
        let [bx, by] = self.points[k + 1];
        let (dx, dy) = (bx - ax, by - ay);
        let len = dx.hypot(dy);
        let left = [-dy / len, dx / len];
        match self.fluid_side {
            Side::Left => left,
            Side::Right => [-left[0], -left[1]],
        }
    }

    /// Signed distance of `p` from the infinite line through segment k (positive on the fluid side).
    fn line_distance(&self, k: usize, p: [f64; 2]) -> f64 {
        let n = self.normal(k);
        let a = self.points[k];
        (p[0] - a[0]) * n[0] + (p[1] - a[1]) * n[1]
    }

    /// The offset (m) from the nearest point of segment k to `p`, and where
    /// that point is along the segment (0–1); `None` for a segment of no length.
    #[inline(always)]
    fn offset(&self, k: usize, p: [f64; 2]) -> Option<([f64; 2], f64)> {
        let [ax, ay] = self.points[k];
        let [bx, by] = self.points[k + 1];
        let (dx, dy) = (bx - ax, by - ay);
        let len2 = dx * dx + dy * dy;
        if len2 == 0.0 {
            return None;
        }
        let t = (((p[0] - ax) * dx + (p[1] - ay) * dy) / len2).clamp(0.0, 1.0);
        Some(([p[0] - ax - t * dx, p[1] - ay - t * dy], t))
    }

    /// The distance (m) from `p` to the polyline, the first segment at that
    /// distance and where its nearest point is along it (0–1); infinite
    /// when no segment has a length.
    fn nearest_segment(&self, p: [f64; 2]) -> (f64, usize, f64) {
        let segments = self.points.len() - 1;
        // The nearest segment is the first with the least `hypot` of its
        // offset. `hypot` is a libm call (half the cost of a wall distance),
        // so it is taken only of the segments whose squared offset is within
        // 1e-9 of the least square so far: `hypot` is within an ulp of the
        // exact distance and the square within 3 ulps of its exact square, so
        // a segment past that bound is farther than one already seen, and
        // every segment that could be first or tie gets its `hypot` (the
        // 1e-300 covers squares that underflow). The same segment and the
        // same bits as `hypot` of every segment, in one pass.
        let mut least = f64::INFINITY;
        let mut best = (f64::INFINITY, 0usize, 0.0f64);
        for k in 0..segments {
            let Some(([ex, ey], t)) = self.offset(k, p) else { continue };
            let squared = ex * ex + ey * ey;
            if squared <= least * (1.0 + 1e-9) + 1e-300 {
                least = least.min(squared);
                let d = ex.hypot(ey);
                if d < best.0 {
                    best = (d, k, t);
                }
            }
        }
        best
    }

    fn nearest(&self, p: [f64; 2]) -> Nearest {
        let segments = self.points.len() - 1;
        let (distance, k, t) = self.nearest_segment(p);
        if !distance.is_finite() {
            return Nearest { distance, signed: None };
        }
        let closed = self.closed();
        // Pseudo-normal: a segment's normal inside it, the sum of the two
        // adjacent normals at a shared vertex.
        let (vertex, normal, pair) = if t <= 0.0 {
            if k == 0 && !closed {
                return Nearest { distance, signed: None };
            }
            let prev = if k == 0 { segments - 1 } else { k - 1 };
            let (a, b) = (self.normal(prev), self.normal(k));
            (self.points[k], [a[0] + b[0], a[1] + b[1]], Some((prev, k)))
        } else if t >= 1.0 {
            if k + 1 == segments && !closed {
                return Nearest { distance, signed: None };
            }
            let next = if k + 1 == segments { 0 } else { k + 1 };
            let (a, b) = (self.normal(k), self.normal(next));
            (self.points[k + 1], [a[0] + b[0], a[1] + b[1]], Some((k, next)))
        } else {
            (self.points[k], self.normal(k), None)
        };
        let side = (p[0] - vertex[0]) * normal[0] + (p[1] - vertex[1]) * normal[1];
        if side >= 0.0 {
            return Nearest { distance, signed: Some(distance) };
        }
        // Behind a vertex on the solid side, measure with square (mitred)
        // corners: the solid layers then fill the corner without holes.
        let signed = match pair {
            Some((a, b)) => self.line_distance(a, p).max(self.line_distance(b, p)).min(0.0),
            None => -distance,
        };
        Nearest { distance, signed: Some(signed) }
    }
}

/// Signed distance (m) from `p` to the nearest of `walls`: positive on the
/// fluid side (Euclidean), negative inside the solid (with square corners
/// behind convex solid vertices), `None` where the nearest point is
/// an open end (no side defined) or there are no walls.
pub fn signed_distance(walls: &[Polyline], p: [f64; 2]) -> Option<f64> {
    let mut best: Option<Nearest> = None;
    for w in walls.iter().filter(|w| w.points.len() >= 2) {
        let n = w.nearest(p);
        if best.is_none_or(|b| n.distance < b.distance) {
            best = Some(n);
        }
    }
    best.and_then(|b| b.signed)
}

/// Euclidean distance (m) from `p` to the nearest wall surface (infinite if none).
pub fn distance(walls: &[Polyline], p: [f64; 2]) -> f64 {
    walls.iter().filter(|w| w.points.len() >= 2).map(|w| w.nearest(p).distance).fold(f64::INFINITY, f64::min)
}

/// The bed surfaces of a scene: wall segments that face upward (fluid side
/// normal within 60° of vertical), for the local slope θ_i of the column
/// analysis (MODEL.md §4.5: the fixed bed segment vertically below a particle).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BedProfile {
    /// (x_lo, x_hi, height at x_lo, height at x_hi, angle); angle in rad,
    /// positive where the bed descends toward +x.
    segments: Vec<(f64, f64, f64, f64, f64)>,
}

/// The bed below a point: its angle β (rad) and (sin β, cos β).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BedBelow {
    pub angle: f64,
    pub normal: [f64; 2],
}

impl BedBelow {
    /// A flat bed (also where there is none).
    pub const FLAT: BedBelow = BedBelow { angle: 0.0, normal: [0.0, 1.0] };
}

impl BedProfile {
    pub fn new(walls: &[Polyline]) -> Self {
        let mut segments = Vec::new();
        for w in walls {
            for k in 0..w.points.len().saturating_sub(1) {
                let ([ax, ay], [bx, by]) = (w.points[k], w.points[k + 1]);
                if ax == bx || w.normal(k)[1] < 0.5 {
                    continue;
                }
                let (lo, hi) = if ax < bx { ([ax, ay], [bx, by]) } else { ([bx, by], [ax, ay]) };
                segments.push((lo[0], hi[0], lo[1], hi[1], ((lo[1] - hi[1]) / (hi[0] - lo[0])).atan()));
            }
        }
        BedProfile { segments }
    }

    /// Angle (rad) of the highest bed segment vertically below (x, y); 0 where
    /// there is none (a flat frame).
    pub fn angle_below(&self, x: f64, y: f64) -> f64 {
        let mut best = (f64::NEG_INFINITY, 0.0);
        for &(x0, x1, y0, y1, angle) in &self.segments {
            if x < x0 || x > x1 {
                continue;
            }
            let h = y0 + (y1 - y0) * (x - x0) / (x1 - x0);
            if h <= y && h > best.0 {
                best = (h, angle);
            }
        }
        best.1
    }

    /// [`BedProfile::angle_below`] with its sine and cosine; a flat bed
    /// gives exactly (0, 1) without evaluating them.
    pub fn below(&self, x: f64, y: f64) -> BedBelow {
        let angle = self.angle_below(x, y);
        if angle == 0.0 {
            BedBelow::FLAT
        } else {
            BedBelow { angle, normal: [angle.sin(), angle.cos()] }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tank() -> Vec<Polyline> {
        vec![Polyline { points: vec![[0.0, 1.0], [0.0, 0.0], [2.0, 0.0], [2.0, 1.0]], fluid_side: Side::Left }]
    }

    #[test]
    fn signed_distance_is_positive_inside_the_tank() {
        let w = tank();
        assert_eq!(signed_distance(&w, [1.0, 0.25]), Some(0.25));
        assert_eq!(signed_distance(&w, [0.1, 0.5]), Some(0.1));
        assert_eq!(signed_distance(&w, [1.0, -0.3]), Some(-0.3));
        assert_eq!(signed_distance(&w, [2.2, 0.5]).map(|d| (d * 1e9).round()), Some(-0.2e9));
        // Behind the corner: nearest is the vertex, the pseudo-normal decides
        // the side, and the distance is mitred (square corners).
        assert_eq!(signed_distance(&w, [-0.1, -0.1]), Some(-0.1));
        assert_eq!(signed_distance(&w, [-0.1, -0.3]), Some(-0.1));
        // Above the open top ends the side is undefined.
        assert_eq!(signed_distance(&w, [-0.1, 1.2]), None);
    }

    #[test]
    fn bed_angle_is_the_segment_below_and_ignores_step_faces() {
        // 18° down to x = 1, then 4°; a raised bed with a vertical step face at x = 2.
        let t18 = 18f64.to_radians().tan();
        let t4 = 4f64.to_radians().tan();
        let y1 = -t18;
        let y2 = y1 - t4;
        let bed = vec![Polyline {
            points: vec![[0.0, 0.0], [1.0, y1], [2.0, y2], [2.0, y2 + 0.1], [3.0, y2 + 0.1]],
            fluid_side: Side::Left,
        }];
        let b = BedProfile::new(&bed);
        assert!((b.angle_below(0.5, 0.0) - 18f64.to_radians()).abs() < 1e-12);
        assert!((b.angle_below(1.5, 0.0) - 4f64.to_radians()).abs() < 1e-12);
        assert_eq!(b.angle_below(2.5, y2 + 0.2), 0.0);
        // A steep face (79°) is not a bed: above it, but below the raised
        // bed's level, there is no bed segment.
        let steep =
            vec![Polyline { points: vec![[0.0, 0.0], [1.0, 0.0], [1.02, 0.1], [2.0, 0.1]], fluid_side: Side::Left }];
        let s = BedProfile::new(&steep);
        assert_eq!(s.angle_below(1.01, 0.09), 0.0);
        assert_eq!(s.segments.len(), 2);
        // Below the bed there is no bed segment under the point.
        assert_eq!(b.angle_below(0.5, -1.0), 0.0);
    }

    /// `nearest` takes `hypot` only of the segments near the least squared
    /// offset: it must pick the segment, and give the bits, of `hypot` taken
    /// of every segment (the first least wins), on ties too. Points on a
    /// grid of 1/64 m put many exactly equidistant from two segments (the
    /// tank's corners, the zigzag's bisectors), and far ones test the
    /// rounding of large squares.
    #[test]
    fn nearest_is_the_first_least_hypot_of_all_segments() {
        fn every_hypot(w: &Polyline, p: [f64; 2]) -> (f64, usize, f64) {
            let mut best = (f64::INFINITY, 0usize, 0.0f64);
            for k in 0..w.points.len() - 1 {
                if let Some(([ex, ey], t)) = w.offset(k, p) {
                    let d = ex.hypot(ey);
                    if d < best.0 {
                        best = (d, k, t);
                    }
                }
            }
            best
        }
        let zigzag: Vec<[f64; 2]> = (0..40).map(|k| [0.25 * k as f64, if k % 2 == 0 { 0.0 } else { 0.25 }]).collect();
        let mut walls = tank();
        walls.push(Polyline { points: zigzag, fluid_side: Side::Left });
        walls.push(Polyline { points: vec![[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [0.0, 0.0]], fluid_side: Side::Right });
        let (mut ties, mut points) = (0, 0);
        for w in &walls {
            for (gx, gy) in (-64..704).flat_map(|gx| (-64..128).map(move |gy| (gx, gy))) {
                for scale in [1.0, 1e-160, 1e150] {
                    let p = [scale * gx as f64 / 64.0, scale * gy as f64 / 64.0];
                    let (d, k, t) = every_hypot(w, p);
                    let (nd, nk, nt) = w.nearest_segment(p);
                    assert_eq!((nd.to_bits(), nk, nt.to_bits()), (d.to_bits(), k, t.to_bits()), "{p:?}");
                    let equal = (0..w.points.len() - 1)
                        .filter_map(|j| w.offset(j, p))
                        .filter(|&([ex, ey], _)| ex.hypot(ey) == d)
                        .count();
                    ties += usize::from(equal > 1);
                    points += 1;
                }
            }
        }
        assert!(ties > 1000, "{ties} ties among {points} points: the test must see ties");
    }

    #[test]
    fn right_side_flips_the_sign() {
        let mut w = tank();
        w[0].fluid_side = Side::Right;
        assert_eq!(signed_distance(&w, [1.0, 0.25]), Some(-0.25));
    }
}
