//! Semantic checks on a parsed scene: each failure names its dotted field.

use super::config::SceneFile;

type Invalid = (String, String);

fn positive(field: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err((field.to_string(), format!("must be a positive number (got {v})")))
    }
}

fn non_negative(field: &str, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err((field.to_string(), format!("must be zero or positive (got {v})")))
    }
}

fn finite(field: &str, v: &[f64]) -> Result<(), Invalid> {
    match v.iter().find(|x| !x.is_finite()) {
        None => Ok(()),
        Some(x) => Err((field.to_string(), format!("must be finite (got {x})"))),
    }
}

fn ordered_box(field: &str, min: [f64; 2], max: [f64; 2]) -> Result<(), Invalid> {
    finite(&format!("{field}.min"), &min)?;
    finite(&format!("{field}.max"), &max)?;
    if min[0] < max[0] && min[1] < max[1] {
        Ok(())
    } else {
        Err((field.to_string(), format!("min {min:?} must be below max {max:?} in both coordinates")))
    }
}

/// Refuses a scene whose particles would not fit in `memory` bytes (the
/// machine's), before any is allocated: a spacing of 1e-7 m allocated until
/// the process aborted. Returns the estimate otherwise.
pub fn size(f: &SceneFile, memory: f64) -> Result<super::build::SizeEstimate, Invalid> {
    let size = super::build::estimate(f);
    if !(size.bytes() <= memory) {
        return Err((
            "scene.spacing".into(),
            format!(
                "l0 = {} m gives about {:.3e} particles, {:.3e} bytes at {} B each, more than this machine's {:.3e} bytes of memory (--force tries anyway)",
                f.scene.spacing,
                size.particles(),
                size.bytes(),
                super::build::BYTES_PER_PARTICLE,
                memory
            ),
        ));
    }
    Ok(size)
}

/// Returns the first invalid field and why.
pub fn validate(f: &SceneFile) -> Result<(), Invalid> {
    let s = &f.scene;
    if s.name.trim().is_empty() {
        return Err(("scene.name".into(), "must not be empty".into()));
    }
    positive("scene.spacing", s.spacing)?;
    finite("scene.gravity", &s.gravity)?;
    finite("scene.lattice_origin", &s.lattice_origin)?;
    ordered_box("scene.domain", s.domain.min, s.domain.max)?;
    positive("scene.material.density", s.material.density)?;
    non_negative("scene.material.viscosity", s.material.viscosity)?;
    // With the strict cut-off r < r_e^L the first fluid row sees ⌈r_e^L/l0⌉ − 1
    // rows below it: the wall row and this many dummy rows (MODEL.md §1.4).
    let needed = (f.solver.radius_laplacian.ceil() as u32).saturating_sub(2);
    if s.dummy_layers < needed || s.dummy_layers > 8 {
        return Err((
            "scene.dummy_layers".into(),
            format!(
                "must be in [{needed}, 8] for solver.radius_laplacian = {} (got {})",
                f.solver.radius_laplacian, s.dummy_layers
            ),
        ));
    }
    for (k, w) in s.walls.iter().enumerate() {
        let field = format!("scene.walls.{k}.points");
        if w.points.len() < 2 {
            return Err((field, "a wall needs at least two points".into()));
        }
        for p in &w.points {
            finite(&field, p)?;
        }
        if w.points.windows(2).any(|p| p[0] == p[1]) {
            return Err((field, "two consecutive points coincide".into()));
        }
    }
    if s.fluid.is_empty() && s.inflow.is_none() {
        return Err(("scene.fluid".into(), "the scene has no fluid block and no inflow".into()));
    }
    for (k, b) in s.fluid.iter().enumerate() {
        let field = format!("scene.fluid.{k}");
        ordered_box(&field, b.min, b.max)?;
        finite(&format!("{field}.velocity"), &b.velocity)?;
        let d = &s.domain;
        if b.min[0] < d.min[0] || b.min[1] < d.min[1] || b.max[0] > d.max[0] || b.max[1] > d.max[1] {
            return Err((field, "the block must lie inside scene.domain".into()));
        }
    }
    // A lattice too coarse for every block leaves nothing to move: the run
    // would end "done" with no particle (a spacing of 1e308 m did).
    let size = super::build::estimate(f);
    if s.inflow.is_none() && !(size.mobile >= 1.0) {
        let field = if s.fluid.iter().any(|b| !b.is_static) { "scene.spacing" } else { "scene.fluid" };
        return Err((
            field.into(),
            format!("l0 = {} m puts no mobile particle in any fluid block, and there is no inflow", s.spacing),
        ));
    }
    if let Some(g) = &s.gauges.front {
        finite("scene.gauges.front.origin_x", &[g.origin_x])?;
        finite("scene.gauges.front.floor_y", &[g.floor_y])?;
        positive("scene.gauges.front.band", g.band)?;
    }

    let v = &f.solver;
    if !(v.courant > 0.0 && v.courant <= 1.0) {
        return Err(("solver.courant".into(), format!("must be in (0, 1] (got {})", v.courant)));
    }
    positive("solver.end_time", v.end_time)?;
    positive("solver.output_interval", v.output_interval)?;
    if !(v.sound_speed_ratio > 0.0 && v.sound_speed_ratio < 1.0) {
        return Err(("solver.sound_speed_ratio".into(), format!("must be in (0, 1) (got {})", v.sound_speed_ratio)));
    }
    if let Some(h) = v.reference_depth {
        positive("solver.reference_depth", h)?;
    }
    positive("solver.acoustic_courant", v.acoustic_courant)?;
    positive("solver.viscous_number", v.viscous_number)?;
    positive("solver.body_force_number", v.body_force_number)?;
    positive("solver.max_dt", v.max_dt)?;
    if !(v.free_surface_beta > 0.0 && v.free_surface_beta <= 1.0) {
        return Err(("solver.free_surface_beta".into(), format!("must be in (0, 1] (got {})", v.free_surface_beta)));
    }
    non_negative("solver.artificial_viscosity", v.artificial_viscosity)?;
    if !(v.radius_density >= 1.0 && v.radius_density <= v.radius_laplacian) {
        return Err((
            "solver.radius_density".into(),
            format!("must be at least 1 and at most solver.radius_laplacian (got {})", v.radius_density),
        ));
    }
    if v.radius_laplacian > 8.0 {
        return Err(("solver.radius_laplacian".into(), format!("must be at most 8 (got {})", v.radius_laplacian)));
    }
    if !(v.collision_distance > 0.0 && v.collision_distance <= v.radius_density) {
        return Err((
            "solver.collision_distance".into(),
            format!("must be in (0, solver.radius_density] (got {})", v.collision_distance),
        ));
    }
    if !(0.0..=1.0).contains(&v.collision_restitution) {
        return Err((
            "solver.collision_restitution".into(),
            format!("must be in [0, 1] (got {})", v.collision_restitution),
        ));
    }
    non_negative("solver.neighbor_skin", v.neighbor_skin)?;
    if v.neighbor_skin > 2.0 {
        return Err(("solver.neighbor_skin".into(), format!("must be at most 2 (got {})", v.neighbor_skin)));
    }
    non_negative("solver.settle_time", v.settle_time)?;
    if !(v.settle_damping > 0.0 && v.settle_damping <= 1.0) {
        return Err(("solver.settle_damping".into(), format!("must be in (0, 1] (got {})", v.settle_damping)));
    }
    if let Some(u) = v.max_speed {
        positive("solver.max_speed", u)?;
    }
    debris(f)?;
    if f.scene.model == super::config::Model::OneD {
        super::one_d::validate(f)?;
    }
    Ok(())
}

/// The debris-flow material, physics and frame settings (MODEL.md §0, §4–6).
fn debris(f: &SceneFile) -> Result<(), Invalid> {
    let s = &f.scene;
    let m = &s.material;
    positive("scene.material.sediment_density", m.sediment_density)?;
    if m.sediment_density <= m.density {
        return Err((
            "scene.material.sediment_density".into(),
            format!("must exceed the water density {} (got {})", m.density, m.sediment_density),
        ));
    }
    if !(m.friction_angle > 0.0 && m.friction_angle < 90.0) {
        return Err((
            "scene.material.friction_angle".into(),
            format!("must be in (0, 90) degrees (got {})", m.friction_angle),
        ));
    }
    if !(m.packed_concentration > 0.0 && m.packed_concentration < 1.0) {
        return Err((
            "scene.material.packed_concentration".into(),
            format!("must be in (0, 1) (got {})", m.packed_concentration),
        ));
    }
    if !(m.restitution > 0.0 && m.restitution < 1.0) {
        return Err(("scene.material.restitution".into(), format!("must be in (0, 1) (got {})", m.restitution)));
    }
    positive("scene.material.grain_diameter", m.grain_diameter)?;
    positive("scene.material.collision_coefficient", m.collision_coefficient)?;
    non_negative("scene.material.turbulence_coefficient", m.turbulence_coefficient)?;
    if !(m.min_concentration > 0.0 && m.min_concentration < m.packed_concentration) {
        return Err((
            "scene.material.min_concentration".into(),
            format!("must be in (0, packed_concentration) (got {})", m.min_concentration),
        ));
    }
    for (k, b) in s.fluid.iter().enumerate() {
        if !(0.0..=m.packed_concentration).contains(&b.concentration) {
            return Err((
                format!("scene.fluid.{k}.concentration"),
                format!("must be in [0, {}] (got {})", m.packed_concentration, b.concentration),
            ));
        }
    }
    if let Some(theta) = s.slope_deg {
        if !(theta > -90.0 && theta < 90.0) {
            return Err(("scene.slope_deg".into(), format!("must be in (-90, 90) degrees (got {theta})")));
        }
    }
    if s.periodic {
        let width = s.domain.max[0] - s.domain.min[0];
        let reach = 2.0 * (f.solver.radius_laplacian + f.solver.neighbor_skin) * s.spacing;
        if width <= reach {
            return Err((
                "scene.periodic".into(),
                format!(
                    "the domain is {width} m wide; a periodic domain must be wider than {reach} m (2 (r_e^L + skin))"
                ),
            ));
        }
        let cells = width / s.spacing;
        let offset = (s.domain.min[0] - s.lattice_origin[0]) / s.spacing;
        if (cells - cells.round()).abs() > 1e-9 || (offset - offset.round()).abs() > 1e-9 {
            return Err((
                "scene.periodic".into(),
                "domain.min[0] and the domain width must be whole multiples of scene.spacing from the lattice origin"
                    .into(),
            ));
        }
    }
    // K < 2 is unstable (MODEL.md §6.2: rows flip between 0 and c*).
    if f.scene.physics.transfer && !(f.solver.relaxation_k >= 2.0 && f.solver.relaxation_k.is_finite()) {
        return Err((
            "solver.relaxation_k".into(),
            format!("must be a finite number of at least 2 (got {})", f.solver.relaxation_k),
        ));
    }
    if let Some(nu) = f.solver.max_viscosity {
        positive("solver.max_viscosity", nu)?;
    }
    // Stopping compares the yield stress with the capped viscosity (MODEL.md §7.2).
    if f.scene.physics.deposition_erosion && !f.scene.physics.rheology {
        return Err((
            "scene.physics.deposition_erosion".into(),
            "needs scene.physics.rheology = true (the stopping rule uses the yield stress and the viscosity cap)"
                .into(),
        ));
    }
    if let Some(o) = &f.scene.outflow {
        // Particles must be removed before they leave the domain (which stops the run).
        let (l0, d) = (s.spacing, &s.domain);
        if !(o.x_end.is_finite() && o.bed_y.is_finite()) {
            return Err(("scene.outflow".into(), "x_end and bed_y must be finite".into()));
        }
        if o.x_end + 3.0 * l0 >= d.max[0] {
            return Err((
                "scene.outflow.x_end".into(),
                format!("x_end + 3 l0 = {} m must lie inside scene.domain.max[0] = {} m", o.x_end + 3.0 * l0, d.max[0]),
            ));
        }
        if o.bed_y - 10.0 * l0 <= d.min[1] {
            return Err((
                "scene.outflow.bed_y".into(),
                format!(
                    "bed_y − 10 l0 = {} m must lie above scene.domain.min[1] = {} m",
                    o.bed_y - 10.0 * l0,
                    d.min[1]
                ),
            ));
        }
        if s.periodic {
            return Err(("scene.outflow".into(), "a periodic scene has no downstream end".into()));
        }
    }
    if let Some(i) = &s.inflow {
        inflow(i, s)?;
    }
    gauges(s)?;
    if let Some(u) = f.solver.stop_speed {
        non_negative("solver.stop_speed", u)?;
    }
    if let Some(d) = f.solver.erosion_hysteresis {
        non_negative("solver.erosion_hysteresis", d)?;
    }
    if let Some(dt) = f.solver.snapshot_interval {
        positive("solver.snapshot_interval", dt)?;
    }
    Ok(())
}

fn inflow(i: &crate::scene::config::Inflow, s: &crate::scene::config::Scene) -> Result<(), (String, String)> {
    let d = &s.domain;
    if !(d.min[0]..=d.max[0]).contains(&i.start[0]) || !(d.min[1]..=d.max[1]).contains(&i.start[1]) {
        return Err(("scene.inflow.start".into(), format!("{:?} m lies outside scene.domain", i.start)));
    }
    if s.periodic {
        return Err(("scene.inflow".into(), "a periodic scene has no upstream end".into()));
    }
    if !i.bed_angle_deg.is_finite() || i.bed_angle_deg.abs() >= 90.0 {
        return Err(("scene.inflow.bed_angle_deg".into(), format!("must lie in (−90°, 90°), got {}", i.bed_angle_deg)));
    }
    match (i.discharge, i.hydrograph.is_empty()) {
        (Some(q), true) => non_negative("scene.inflow.discharge", q)?,
        (None, false) => {
            for (k, w) in i.hydrograph.iter().enumerate() {
                non_negative(&format!("scene.inflow.hydrograph.{k}"), w[1])?;
                if k > 0 && w[0].partial_cmp(&i.hydrograph[k - 1][0]) != Some(std::cmp::Ordering::Greater) {
                    return Err((
                        format!("scene.inflow.hydrograph.{k}"),
                        format!("times must increase: {} s after {} s", w[0], i.hydrograph[k - 1][0]),
                    ));
                }
            }
        }
        _ => {
            return Err((
                "scene.inflow".into(),
                "give exactly one of discharge (m²/s) and hydrograph ([t s, q m²/s] pairs)".into(),
            ))
        }
    }
    let c_star = s.material.packed_concentration;
    if !(0.0..=c_star).contains(&i.concentration) {
        return Err((
            "scene.inflow.concentration".into(),
            format!("must lie in [0, c* = {c_star}], got {}", i.concentration),
        ));
    }
    if i.columns == 0 {
        return Err(("scene.inflow.columns".into(), "needs at least one particle per column".into()));
    }
    if !(i.buffer_length >= 1.0 && i.buffer_length.is_finite()) {
        return Err(("scene.inflow.buffer_length".into(), format!("must be at least 1 (l0), got {}", i.buffer_length)));
    }
    Ok(())
}

/// A gauge name becomes an HDF5 group name and a CLI argument.
fn gauge_name(field: &str, name: &str, seen: &mut Vec<String>) -> Result<(), (String, String)> {
    if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
        return Err((field.into(), format!("{name:?}: use letters, digits, '_' and '-' only")));
    }
    if ["budget", "profiles"].contains(&name) || seen.iter().any(|n| n == name) {
        return Err((field.into(), format!("{name:?} is taken (names must be unique, and not budget or profiles)")));
    }
    seen.push(name.to_string());
    Ok(())
}

fn gauges(s: &crate::scene::config::Scene) -> Result<(), (String, String)> {
    let mut seen = Vec::new();
    for (k, w) in s.gauges.window.iter().enumerate() {
        gauge_name(&format!("scene.gauges.window.{k}.name"), &w.name, &mut seen)?;
        match (w.x_end, &s.outflow) {
            (Some(x), _) if x.is_finite() => {}
            (None, Some(_)) => {}
            _ => {
                return Err((
                    format!("scene.gauges.window.{k}.x_end"),
                    "needs a finite x_end (m), or a scene.outflow whose end it defaults to".into(),
                ))
            }
        }
        if let Some(len) = w.length {
            if !(len > 0.0 && len.is_finite()) {
                return Err((format!("scene.gauges.window.{k}.length"), format!("must be positive (m), got {len}")));
            }
        }
    }
    for (k, d) in s.gauges.deposit.iter().enumerate() {
        gauge_name(&format!("scene.gauges.deposit.{k}.name"), &d.name, &mut seen)?;
        if let Some((j, t)) = d.times.iter().enumerate().find(|(_, t)| !(**t >= 0.0 && t.is_finite())) {
            return Err((format!("scene.gauges.deposit.{k}.times.{j}"), format!("must be a time ≥ 0 s, got {t}")));
        }
        if d.x_range[1].partial_cmp(&d.x_range[0]) != Some(std::cmp::Ordering::Greater)
            || !(d.x_range[1] - d.x_range[0]).is_finite()
        {
            return Err((
                format!("scene.gauges.deposit.{k}.x_range"),
                format!("must be [lo, hi] with lo < hi (m), got {:?}", d.x_range),
            ));
        }
    }
    Ok(())
}
