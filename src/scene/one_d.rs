//! Scene → the 1D model (MODEL.md §9): the same scene file a particle run
//! reads, mapped onto cells of Δx along the frame x.
//!
//! - the fixed bed b(x): the upward-facing wall segments (fluid side up),
//!   one height per x; a bed that folds back over itself, or x without a
//!   bed, cannot be mapped;
//! - the erodible thickness η(x): the STATIC blocks over each cell centre;
//! - the initial depth h(x) and sediment c̄h(x): the mobile blocks above
//!   the bed surface b + η (their velocity along x on the faces inside them);
//! - the upstream end: the first bed vertex (the inflow enters through its
//!   face); the downstream end: `scene.outflow.x_end` (free outflow) or the
//!   last bed vertex (a closed end);
//! - θ0: `scene.slope_deg` (a slope-aligned frame) or 0, with gravity along
//!   −y in a vertical frame.
//!
//! Errors name the field that cannot be mapped.

use super::config::{ErosionSlope, FluidBlock, SceneFile};
use crate::oned::{Params, State};
use crate::sim::geometry::Side;

/// Why a scene cannot run as a 1D case: (dotted field, message).
pub type Unmappable = (String, String);

/// Default C_1D (MODEL.md §9.5).
pub const DEFAULT_COURANT: f64 = 0.2;
/// Default dry depth (m) of a water scene (no rheology): small against any
/// flow depth, so a dam-break front is not held back.
pub const WATER_DRY_DEPTH: f64 = 1e-9;

/// One upward-facing bed segment: x range and heights at its ends.
#[derive(Clone, Copy, Debug)]
struct BedSegment {
    wall: usize,
    x: [f64; 2],
    y: [f64; 2],
}

fn bed_segments(f: &SceneFile) -> Vec<BedSegment> {
    let mut out = Vec::new();
    for (w, wall) in f.scene.walls.iter().enumerate() {
        for p in wall.points.windows(2) {
            let ([ax, ay], [bx, by]) = (p[0], p[1]);
            // The fluid-side normal: left of the walking direction, or right.
            let normal_y = match wall.fluid_side {
                Side::Left => bx - ax,
                Side::Right => ax - bx,
            };
            if normal_y <= 0.0 {
                continue; // vertical faces and overhangs are not bed
            }
            let (x, y) = if ax < bx { ([ax, bx], [ay, by]) } else { ([bx, ax], [by, ay]) };
            out.push(BedSegment { wall: w, x, y });
        }
    }
    out.sort_by(|a, b| a.x[0].total_cmp(&b.x[0]));
    out
}

/// The 1D parameters and initial state of a scene, or the field that cannot be mapped.
pub fn build(f: &SceneFile) -> Result<(Params, State), Unmappable> {
    let s = &f.scene;
    let err = |field: &str, message: String| Err((field.to_string(), message));
    if s.periodic {
        return err(
            "scene.periodic",
            "the 1D model has no periodic frame; use an inflow and an outflow instead".into(),
        );
    }
    let g = s.gravity[0].hypot(s.gravity[1]);
    if s.slope_deg.is_none() && s.gravity[0].abs() > 1e-12 * g {
        return err(
            "scene.gravity",
            "the 1D model needs gravity along −y in a vertical frame (or scene.slope_deg for a slope-aligned one)"
                .into(),
        );
    }
    let theta0 = s.slope_deg.unwrap_or(0.0).to_radians();
    let one_d = s.one_d.clone().unwrap_or_default();
    let dx = one_d.dx.unwrap_or(s.spacing);

    let segments = bed_segments(f);
    if segments.is_empty() {
        return err("scene.walls", "no upward-facing wall segment: the 1D model needs a bed".into());
    }
    let tol = 1e-9 * (segments.last().map_or(1.0, |b| b.x[1]).abs() + dx);
    for pair in segments.windows(2) {
        if pair[1].x[0] < pair[0].x[1] - tol {
            return err(
                &format!("scene.walls.{}.points", pair[1].wall),
                format!("the bed folds back over itself at x = {} m (two bed surfaces above one x); the 1D model needs one bed height per x", pair[1].x[0]),
            );
        }
    }
    let x_start = segments[0].x[0];
    let x_end = match &s.outflow {
        Some(o) => o.x_end,
        None => segments.last().map_or(x_start, |b| b.x[1]),
    };
    let cells = ((x_end - x_start) / dx).round();
    if cells.is_nan() || cells < 2.0 {
        return err("scene.one_d.dx", format!("{dx} m leaves fewer than 2 cells between x = {x_start} and {x_end} m"));
    }
    let n = cells as usize;
    let centre = |i: usize| x_start + (i as f64 + 0.5) * dx;
    let mut bed = Vec::with_capacity(n);
    for i in 0..n {
        let x = centre(i);
        let Some(b) = segments.iter().find(|b| x >= b.x[0] - tol && x <= b.x[1] + tol) else {
            return err(
                "scene.walls",
                format!("no bed under x = {x} m (cell {i}); the bed must run from the upstream end to the outflow"),
            );
        };
        bed.push(b.y[0] + (b.y[1] - b.y[0]) * (x - b.x[0]) / (b.x[1] - b.x[0]));
    }
    if let Some(i) = &s.inflow {
        if (i.start[0] - x_start).abs() > dx {
            return err(
                "scene.inflow.start",
                format!(
                    "the 1D inflow enters at the upstream end of the bed, x = {x_start} m; start is at x = {} m",
                    i.start[0]
                ),
            );
        }
    }

    let covers = |b: &FluidBlock, x: f64| x > b.min[0] && x < b.max[0];
    let mut eta = vec![0.0; n];
    for (k, b) in s.fluid.iter().enumerate().filter(|(_, b)| b.is_static) {
        for i in (0..n).filter(|&i| covers(b, centre(i))) {
            if b.min[1] > bed[i] + eta[i] + 1e-9 {
                return err(
                    &format!("scene.fluid.{k}.min"),
                    format!(
                        "the static block floats {} m above the bed at x = {} m",
                        b.min[1] - bed[i] - eta[i],
                        centre(i)
                    ),
                );
            }
            eta[i] += (b.max[1] - (bed[i] + eta[i])).max(0.0);
        }
    }
    let (mut h, mut ch) = (vec![0.0; n], vec![0.0; n]);
    let mut u = vec![0.0; n + 1];
    for b in s.fluid.iter().filter(|b| !b.is_static) {
        for i in (0..n).filter(|&i| covers(b, centre(i))) {
            // The block's part above the bed surface (a block placed lower
            // overlaps the bed, which the particle model fills with wall).
            let top = bed[i] + eta[i] + h[i];
            let depth = (b.max[1] - b.min[1].max(top)).max(0.0);
            h[i] += depth;
            ch[i] += b.concentration * depth;
            if i > 0 && covers(b, centre(i - 1)) {
                u[i] = b.velocity[0];
            }
        }
    }

    let m = super::build::mixture(f);
    let rheology = s.physics.rheology;
    let u_floor = (2.0 * g * super::build::reference_depth(f)).sqrt();
    let params = Params {
        dx,
        x0: x_start,
        bed,
        theta0,
        g,
        dry_depth: one_d.dry_depth.unwrap_or(if rheology { m.d } else { WATER_DRY_DEPTH }),
        mixture: m,
        rheology,
        friction: one_d.friction.unwrap_or(true),
        erosion: s.physics.deposition_erosion,
        bed_slope_erosion: one_d.erosion_slope.unwrap_or(ErosionSlope::Bed) == ErosionSlope::Bed,
        courant: one_d.courant.unwrap_or(DEFAULT_COURANT),
        max_dt: f.solver.max_dt,
        max_speed: f.solver.max_speed.unwrap_or_else(|| super::build::default_max_speed(f, u_floor)),
        inflow: s.inflow.as_ref().map(|i| super::build::inflow_rule(i, s.spacing)),
        outflow: s.outflow.is_some(),
    };
    let mut state = State::at_rest(h, ch, eta);
    state.u = u;
    Ok((params, state))
}

/// The checks of a 1D scene that validation runs (so `mpsdf run` and
/// `submit` refuse it before writing anything).
pub fn validate(f: &SceneFile) -> Result<(), Unmappable> {
    if let Some(c) = &f.scene.one_d {
        for (field, v) in [("scene.one_d.dx", c.dx), ("scene.one_d.dry_depth", c.dry_depth)] {
            if let Some(v) = v {
                if !(v > 0.0 && v.is_finite()) {
                    return Err((field.into(), format!("must be positive and finite (got {v})")));
                }
            }
        }
        if let Some(v) = c.courant {
            if !(v > 0.0 && v <= 1.0) {
                return Err(("scene.one_d.courant".into(), format!("must be in (0, 1] (got {v})")));
            }
        }
    }
    build(f)?;
    if f.solver.snapshot_interval.is_some() {
        return Err((
            "solver.snapshot_interval".into(),
            "particle frames need scene.model = \"mps\"; the 1D model writes /profiles/one_d".into(),
        ));
    }
    if f.scene.gauges.profile.is_some() {
        return Err((
            "scene.gauges.profile".into(),
            "the steady profile across the flow needs scene.model = \"mps\"".into(),
        ));
    }
    Ok(())
}
