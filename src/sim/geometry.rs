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

    fn nearest(&self, p: [f64; 2]) -> Nearest {
        let segments = self.points.len() - 1;
        let mut best = (f64::INFINITY, 0usize, 0.0f64);
        for k in 0..segments {
            let [ax, ay] = self.points[k];
            let [bx, by] = self.points[k + 1];
            let (dx, dy) = (bx - ax, by - ay);
            let len2 = dx * dx + dy * dy;
            if len2 == 0.0 {
                continue;
            }
            let t = (((p[0] - ax) * dx + (p[1] - ay) * dy) / len2).clamp(0.0, 1.0);
            let d = (p[0] - ax - t * dx).hypot(p[1] - ay - t * dy);
            if d < best.0 {
                best = (d, k, t);
            }
        }
        let (distance, k, t) = best;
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
    fn right_side_flips_the_sign() {
        let mut w = tank();
        w[0].fluid_side = Side::Right;
        assert_eq!(signed_distance(&w, [1.0, 0.25]), Some(-0.25));
    }
}
