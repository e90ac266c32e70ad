//! Particle state as struct-of-arrays (one `Vec` per field).
//!
//! Invariant: every field vector has the same length. Removal happens only
//! through [`Particles::retain`], which the step calls at one point.

use serde::{Deserialize, Serialize};

/// What a particle is. Fluid particles move; wall and dummy particles are fixed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Kind {
    /// Water or mixture (MOBILE; STATIC comes with the deposition model).
    Fluid = 0,
    /// One layer on the wall surface: gets a pressure, enters every fluid sum.
    Wall = 1,
    /// Layers behind the wall: complete number density and the Laplacian; no pressure.
    Dummy = 2,
}

impl Kind {
    pub fn code(self) -> u8 {
        self as u8
    }
}

/// All particles of a simulation. Positions in m, velocities in m/s,
/// pressure in Pa, number density dimensionless, concentration a volume fraction.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Particles {
    pub kind: Vec<Kind>,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    /// Pressure (Pa), recomputed every step.
    pub p: Vec<f64>,
    /// Particle number density (–), recomputed every step.
    pub n: Vec<f64>,
    /// Sediment volume concentration c (–); 0 for water.
    pub c: Vec<f64>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.kind.len()
    }

    pub fn is_empty(&self) -> bool {
        self.kind.is_empty()
    }

    /// Appends one particle at rest.
    pub fn push(&mut self, kind: Kind, x: f64, y: f64) {
        self.kind.push(kind);
        self.x.push(x);
        self.y.push(y);
        self.vx.push(0.0);
        self.vy.push(0.0);
        self.p.push(0.0);
        self.n.push(0.0);
        self.c.push(0.0);
    }

    /// True when every field has the same length.
    pub fn is_consistent(&self) -> bool {
        let n = self.kind.len();
        [&self.x, &self.y, &self.vx, &self.vy, &self.p, &self.n, &self.c]
            .iter()
            .all(|v| v.len() == n)
    }

    pub fn count(&self, kind: Kind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// Keeps the particles whose mask entry is true, preserving their order.
    pub fn retain(&mut self, keep: &[bool]) {
        assert_eq!(keep.len(), self.len(), "removal mask length");
        fn compact<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = keep.iter();
            v.retain(|_| *k.next().unwrap_or(&false));
        }
        compact(&mut self.kind, keep);
        compact(&mut self.x, keep);
        compact(&mut self.y, keep);
        compact(&mut self.vx, keep);
        compact(&mut self.vy, keep);
        compact(&mut self.p, keep);
        compact(&mut self.n, keep);
        compact(&mut self.c, keep);
        debug_assert!(self.is_consistent());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retain_compacts_every_field_in_order() {
        let mut p = Particles::default();
        for i in 0..6 {
            p.push(if i % 2 == 0 { Kind::Fluid } else { Kind::Wall }, i as f64, -(i as f64));
            p.vx[i] = 10.0 + i as f64;
            p.c[i] = 0.1 * i as f64;
        }
        p.retain(&[true, false, true, true, false, true]);
        assert!(p.is_consistent());
        assert_eq!(p.x, vec![0.0, 2.0, 3.0, 5.0]);
        assert_eq!(p.y, vec![0.0, -2.0, -3.0, -5.0]);
        assert_eq!(p.vx, vec![10.0, 12.0, 13.0, 15.0]);
        assert_eq!(p.kind, vec![Kind::Fluid, Kind::Fluid, Kind::Wall, Kind::Wall]);
        assert_eq!(p.c[3], 0.5);
    }
}
