//! Scene → initial particles and solver parameters. No time stepping here.
//!
//! Every particle sits on one square lattice of spacing l0, so fluid, wall and
//! dummy particles are continuous with each other. Lattice points are
//! classified by their signed distance s to the wall surfaces (positive on
//! the fluid side, MODEL.md §1.4):
//! - wall: −0.75 l0 < s ≤ 0.25 l0 and within 0.75 l0 of the surface (the
//!   layer half a spacing behind it),
//! - dummy: any other point with −(layers + 0.75) l0 < s ≤ 0.25 l0, where s
//!   has square corners behind convex solid vertices, so corners have no holes,
//! - fluid: inside a fluid block and s > 0.25 l0 (or no wall nearby).

use std::collections::BTreeSet;

use super::config::SceneFile;
use crate::sim::egashira::Mixture;
use crate::sim::geometry::{distance, signed_distance, Polyline};
use crate::sim::kernel::lattice_constants;
use crate::sim::neighbors::SearchMethod;
use crate::sim::params::SolverParams;
use crate::sim::particles::{Kind, Particles};

/// Wall polylines of a scene.
pub fn walls(file: &SceneFile) -> Vec<Polyline> {
    file.scene.walls.iter().map(|w| Polyline { points: w.points.clone(), fluid_side: w.fluid_side }).collect()
}

/// Depth H_ref (m) of the sound-speed floor: as configured, else the
/// tallest fluid block (static ones too) or the inflow's column height n_col l0.
pub fn reference_depth(file: &SceneFile) -> f64 {
    let s = &file.scene;
    let inflow = s.inflow.as_ref().map_or(0.0, |i| i.columns as f64 * s.spacing);
    file.solver.reference_depth.unwrap_or_else(|| s.fluid.iter().map(|b| b.max[1] - b.min[1]).fold(inflow, f64::max))
}

/// The scene's material as the constitutive law's [`Mixture`].
pub fn mixture(file: &SceneFile) -> Mixture {
    let m = &file.scene.material;
    Mixture {
        rho: m.density,
        sigma: m.sediment_density,
        tan_phi: m.friction_angle.to_radians().tan(),
        c_star: m.packed_concentration,
        e: m.restitution,
        d: m.grain_diameter,
        k_g: m.collision_coefficient,
        k_f: m.turbulence_coefficient,
        c_min: m.min_concentration,
    }
}

/// Resolves solver parameters in SI units.
pub fn solver_params(file: &SceneFile, search: SearchMethod) -> SolverParams {
    let s = &file.scene;
    let v = &file.solver;
    let l0 = s.spacing;
    let g = s.gravity[0].hypot(s.gravity[1]);
    // A slope-aligned frame turns gravity, keeping its magnitude.
    let slope = s.slope_deg.unwrap_or(0.0).to_radians();
    let gravity = match s.slope_deg {
        Some(_) => [g * slope.sin(), -g * slope.cos()],
        None => s.gravity,
    };
    let mixture = mixture(file);
    let u_floor = (2.0 * g * reference_depth(file)).sqrt();
    let re_n = v.radius_density * l0;
    let re_lap = v.radius_laplacian * l0;
    let base = SolverParams::water(l0, reference_depth(file));
    SolverParams {
        re_n,
        re_lap,
        lattice_n: lattice_constants(re_n, l0),
        lattice_lap: lattice_constants(re_lap, l0),
        gravity,
        nu: s.material.viscosity,
        courant: v.courant,
        mach: v.sound_speed_ratio,
        u_floor,
        acoustic_courant: v.acoustic_courant,
        viscous_number: v.viscous_number,
        body_force_number: v.body_force_number,
        dt_max: v.max_dt,
        beta: v.free_surface_beta,
        artificial_viscosity: v.artificial_viscosity,
        collision: v.collision,
        collision_distance: v.collision_distance * l0,
        collision_restitution: v.collision_restitution,
        skin: v.neighbor_skin * l0,
        search,
        reorder_interval: v.reorder_interval,
        settle_time: v.settle_time,
        settle_damping: v.settle_damping,
        max_speed: v.max_speed.unwrap_or_else(|| default_max_speed(file, u_floor)),
        domain_min: s.domain.min,
        domain_max: s.domain.max,
        period: if s.periodic { s.domain.max[0] - s.domain.min[0] } else { 0.0 },
        rheology: s.physics.rheology,
        transfer: s.physics.transfer,
        mixture,
        relaxation_k: v.relaxation_k,
        nu_max: v.max_viscosity,
        deposition_erosion: s.physics.deposition_erosion,
        stop_speed: v.stop_speed.unwrap_or(0.1 * (g * l0).sqrt()),
        erosion_hysteresis: v.erosion_hysteresis.unwrap_or(0.02),
        erosion_clock: v.erosion_clock.unwrap_or(true),
        outflow: s.outflow.as_ref().map(|o| crate::sim::params::OutflowRule { x_end: o.x_end, bed_y: o.bed_y }),
        inflow: s.inflow.as_ref().map(|i| inflow_rule(i, l0)),
        slope: if s.slope_deg.is_some() { slope } else { 0.0 },
        // Unset: on wherever a bed can be deep (a static block); it changes no bit.
        active_set: v.active_set.unwrap_or_else(|| s.fluid.iter().any(|b| b.is_static)),
        ..base
    }
}

/// The inflow in solver terms: unit vectors from the bed angle, lengths in m.
pub(crate) fn inflow_rule(i: &crate::scene::config::Inflow, l0: f64) -> crate::sim::params::InflowRule {
    let a = i.bed_angle_deg.to_radians();
    crate::sim::params::InflowRule {
        start: i.start,
        tangent: [a.cos(), -a.sin()],
        normal: [a.sin(), a.cos()],
        columns: i.columns,
        buffer_length: i.buffer_length * l0,
        concentration: i.concentration,
        hydrograph: match i.discharge {
            Some(q) => vec![[0.0, q]],
            None => i.hydrograph.clone(),
        },
    }
}

/// Default divergence speed (m/s): 10 × the larger of √(2 g H_ref) and the
/// fastest initial block velocity; unlimited when both are zero.
pub fn default_max_speed(file: &SceneFile, u_floor: f64) -> f64 {
    let s = &file.scene;
    let inlet = s.inflow.as_ref().map_or(0.0, |i| {
        let q = i.discharge.unwrap_or_else(|| i.hydrograph.iter().map(|w| w[1]).fold(0.0, f64::max));
        q / (i.columns as f64 * s.spacing)
    });
    let initial = s.fluid.iter().map(|b| b.velocity[0].hypot(b.velocity[1])).fold(inlet, f64::max);
    let u = u_floor.max(initial);
    if u > 0.0 {
        10.0 * u
    } else {
        f64::INFINITY
    }
}

/// Lattice index range of points origin + (k + ½) l0 strictly inside (lo, hi).
fn inside(lo: f64, hi: f64, origin: f64, l0: f64) -> impl Iterator<Item = i64> {
    let first = ((lo - origin) / l0 - 0.5).floor() as i64 - 1;
    let last = ((hi - origin) / l0 - 0.5).ceil() as i64 + 1;
    (first..=last).filter(move |&k| {
        let c = origin + (k as f64 + 0.5) * l0;
        c > lo && c < hi
    })
}

/// Particle counts a scene's lattice gives, estimated without allocating:
/// the fluid blocks' lattice points (before walls clear their edges) and the
/// solid candidates [`particles`] collects around the walls (an upper bound).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SizeEstimate {
    /// FLUID particles (non-static blocks).
    pub mobile: f64,
    /// STATIC particles (static blocks).
    pub fixed: f64,
    /// Wall and dummy candidates.
    pub solid: f64,
}

/// Memory a particle takes while a run steps it (B): its fields, neighbour
/// lists and checkpoint buffers. Measured: dam break at l0 = 7.3 mm and 2 mm
/// (about 1 k and 13 k particles) differ by 8 MB of peak RSS, 700 B each.
pub const BYTES_PER_PARTICLE: f64 = 1024.0;

impl SizeEstimate {
    pub fn particles(&self) -> f64 {
        self.mobile + self.fixed + self.solid
    }

    /// Peak memory of a run (B), roughly.
    pub fn bytes(&self) -> f64 {
        self.particles() * BYTES_PER_PARTICLE
    }
}

/// How many lattice points origin + (k + ½) l0 lie strictly inside (lo, hi):
/// counted exactly when few, else the length over l0 (counting would take long).
fn lattice_count(lo: f64, hi: f64, origin: f64, l0: f64) -> f64 {
    let approx = ((hi - lo) / l0).max(0.0);
    if approx < 1e6 {
        inside(lo, hi, origin, l0).count() as f64
    } else {
        approx
    }
}

/// The particle counts of `file` (see [`SizeEstimate`]).
pub fn estimate(file: &SceneFile) -> SizeEstimate {
    let s = &file.scene;
    let l0 = s.spacing;
    let [ox, oy] = s.lattice_origin;
    let block = |b: &crate::scene::config::FluidBlock| {
        lattice_count(b.min[0], b.max[0], ox, l0) * lattice_count(b.min[1], b.max[1], oy, l0)
    };
    let reach = (s.dummy_layers as f64 + 1.0) * l0;
    let solid = s
        .walls
        .iter()
        .flat_map(|w| w.points.windows(2))
        .map(|seg| {
            let (x0, x1) = (seg[0][0].min(seg[1][0]) - reach, seg[0][0].max(seg[1][0]) + reach);
            let (y0, y1) = (seg[0][1].min(seg[1][1]) - reach, seg[0][1].max(seg[1][1]) + reach);
            lattice_count(x0, x1, ox, l0) * lattice_count(y0, y1, oy, l0)
        })
        .sum();
    SizeEstimate {
        mobile: s.fluid.iter().filter(|b| !b.is_static).map(block).sum(),
        fixed: s.fluid.iter().filter(|b| b.is_static).map(block).sum(),
        solid,
    }
}

/// Builds the initial particles: solid (wall, dummy) first, then fluid, each
/// in row-major lattice order.
pub fn particles(file: &SceneFile) -> Particles {
    let s = &file.scene;
    let l0 = s.spacing;
    let [ox, oy] = s.lattice_origin;
    let walls = walls(file);
    let point = |i: i64, j: i64| [ox + (i as f64 + 0.5) * l0, oy + (j as f64 + 0.5) * l0];
    let mut p = Particles::default();

    // Candidate solid points: the lattice around every segment, deduplicated
    // and sorted (row, column) so the order is fixed.
    let reach = (s.dummy_layers as f64 + 1.0) * l0;
    let mut solid = BTreeSet::new();
    for w in &s.walls {
        for seg in w.points.windows(2) {
            let (x0, x1) = (seg[0][0].min(seg[1][0]) - reach, seg[0][0].max(seg[1][0]) + reach);
            let (y0, y1) = (seg[0][1].min(seg[1][1]) - reach, seg[0][1].max(seg[1][1]) + reach);
            for j in inside(y0, y1, oy, l0) {
                for i in inside(x0, x1, ox, l0) {
                    solid.insert((j, i));
                }
            }
        }
    }
    let deepest = -(s.dummy_layers as f64 + 0.75) * l0;
    // In a periodic domain each lattice column exists once, inside [min, max).
    let in_period = |q: [f64; 2]| !s.periodic || (s.domain.min[0]..s.domain.max[0]).contains(&q[0]);
    for &(j, i) in &solid {
        let q = point(i, j);
        if !in_period(q) {
            continue;
        }
        if let Some(d) = signed_distance(&walls, q) {
            if d > 0.25 * l0 || d <= deepest {
                continue;
            }
            if d > -0.75 * l0 && distance(&walls, q) < 0.75 * l0 {
                p.push(Kind::Wall, q[0], q[1]);
            } else {
                p.push(Kind::Dummy, q[0], q[1]);
            }
        }
    }

    let mut taken = BTreeSet::new();
    for b in &s.fluid {
        for j in inside(b.min[1], b.max[1], oy, l0) {
            for i in inside(b.min[0], b.max[0], ox, l0) {
                let q = point(i, j);
                let clear = signed_distance(&walls, q).is_none_or(|d| d > 0.25 * l0);
                if clear && in_period(q) && taken.insert((j, i)) {
                    p.push(if b.is_static { Kind::Static } else { Kind::Fluid }, q[0], q[1]);
                    let k = p.len() - 1;
                    p.c[k] = b.concentration;
                    if !b.is_static {
                        p.vx[k] = b.velocity[0];
                        p.vy[k] = b.velocity[1];
                    }
                }
            }
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    const TANK: &str = r#"
[scene]
name = "tank"
spacing = 0.01
domain = { min = [-0.1, -0.1], max = [0.3, 0.3] }
[scene.material]
[[scene.walls]]
points = [[0.0, 0.2], [0.0, 0.0], [0.2, 0.0], [0.2, 0.2]]
[[scene.fluid]]
min = [0.0, 0.0]
max = [0.2, 0.1]
[solver]
courant = 0.05
end_time = 0.1
output_interval = 0.01
"#;

    #[test]
    fn tank_lattice_has_full_wall_and_dummy_layers_without_corner_holes() {
        let file = crate::scene::load::parse(TANK, "tank", &[]).unwrap();
        let p = particles(&file);
        let at = |x: f64, y: f64| {
            (0..p.len()).find(|&i| (p.x[i] - x).abs() < 1e-9 && (p.y[i] - y).abs() < 1e-9).map(|i| p.kind[i])
        };
        assert_eq!(p.count(Kind::Fluid), 20 * 10);
        // Floor: wall layer at y = −l0/2, dummies at −3/2 l0 and −5/2 l0.
        assert_eq!(at(0.105, -0.005), Some(Kind::Wall));
        assert_eq!(at(0.105, -0.015), Some(Kind::Dummy));
        assert_eq!(at(0.105, -0.025), Some(Kind::Dummy));
        assert_eq!(at(0.105, -0.035), None);
        // The outer corner block behind (0, 0) is filled: one wall particle, the rest dummies.
        assert_eq!(at(-0.005, -0.005), Some(Kind::Wall));
        for (x, y) in
            [(-0.015, -0.005), (-0.005, -0.015), (-0.015, -0.015), (-0.025, -0.025), (-0.025, -0.005), (-0.005, -0.025)]
        {
            assert_eq!(at(x, y), Some(Kind::Dummy), "({x}, {y})");
        }
        // No two particles closer than l0/2.
        for i in 0..p.len() {
            for j in 0..i {
                assert!((p.x[i] - p.x[j]).hypot(p.y[i] - p.y[j]) > 0.005, "particles {i} and {j} overlap");
            }
        }
    }
}
