//! Adaptive time step and the stability limits of the explicit scheme
//! (MODEL.md §2.4–2.5, seed eqs. S2–S3).

use serde::Serialize;

use crate::sim::params::SolverParams;

/// The limit that set a step's Δt.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[repr(u8)]
pub enum Limit {
    /// Δt = C_u l0 / u_ref (seed eq. S2).
    Advective = 0,
    /// Δt = C_ac l0 / c_s.
    Acoustic = 1,
    /// Δt = α_v l0² / ν_max.
    Viscous = 2,
    /// Δt = C_a √(l0 / a_max).
    BodyForce = 3,
    /// Δt = the user ceiling.
    Ceiling = 4,
}

impl Limit {
    pub const ALL: [Limit; 5] = [Limit::Advective, Limit::Acoustic, Limit::Viscous, Limit::BodyForce, Limit::Ceiling];

    pub fn name(self) -> &'static str {
        match self {
            Limit::Advective => "advective",
            Limit::Acoustic => "acoustic",
            Limit::Viscous => "viscous",
            Limit::BodyForce => "body_force",
            Limit::Ceiling => "ceiling",
        }
    }
}

/// Δt, the virtual sound speed and what bound them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepSize {
    /// Time step (s).
    pub dt: f64,
    /// Virtual sound speed c_s (m/s).
    pub sound_speed: f64,
    /// Kinematic viscosity used this step, ν_w + α c_s l0 (m²/s).
    pub viscosity: f64,
    pub limit: Limit,
}

/// Chooses Δt from the largest fluid speed `u_max` (m/s) and the largest
/// fluid acceleration of the previous step `a_max` (m/s²).
pub fn choose(params: &SolverParams, u_max: f64, a_max: f64) -> StepSize {
    let u_ref = u_max.max(params.u_floor);
    let sound_speed = u_ref / params.mach;
    let viscosity = params.nu + params.artificial_viscosity * sound_speed * params.l0;
    let l0 = params.l0;
    let candidates = [
        (Limit::Advective, params.courant * l0 / u_ref),
        (Limit::Acoustic, params.acoustic_courant * l0 / sound_speed),
        // With a fixed debris-viscosity cap the cap sets the viscous limit; a
        // cap slaved to the step never binds it (MODEL.md §4.6).
        (Limit::Viscous, {
            let nu = if params.rheology { viscosity.max(params.nu_max.unwrap_or(0.0)) } else { viscosity };
            if nu > 0.0 {
                params.viscous_number * l0 * l0 / nu
            } else {
                f64::INFINITY
            }
        }),
        (Limit::BodyForce, if a_max > 0.0 { params.body_force_number * (l0 / a_max).sqrt() } else { f64::INFINITY }),
        (Limit::Ceiling, params.dt_max),
    ];
    // First minimum wins, so ties resolve in the table's order.
    let (limit, dt) = candidates
        .iter()
        .fold((Limit::Advective, f64::INFINITY), |best, &(l, v)| if v < best.1 { (l, v) } else { best });
    StepSize { dt, sound_speed, viscosity, limit }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slow_flow_is_bound_by_the_floor_speed() {
        let p = SolverParams::water(0.005, 0.2);
        let s = choose(&p, 0.0, 9.81);
        let u_floor = (2.0f64 * 9.81 * 0.2).sqrt();
        assert!((s.sound_speed - u_floor / 0.2).abs() < 1e-12);
        assert_eq!(s.limit, Limit::Advective);
        assert!((s.dt - 0.05 * 0.005 / u_floor).abs() < 1e-15);
    }

    #[test]
    fn large_courant_numbers_are_caught_by_the_acoustic_limit() {
        let mut p = SolverParams::water(0.005, 0.2);
        p.courant = 0.5;
        let s = choose(&p, 3.0, 9.81);
        assert_eq!(s.limit, Limit::Acoustic);
        // With c_s = u/0.2 the acoustic limit is Δt = 0.4·0.2 l0/u = 0.08 l0/u.
        assert!((s.dt - 0.08 * 0.005 / 3.0).abs() < 1e-15);
    }

    #[test]
    fn viscous_and_body_force_limits_bind_when_they_should() {
        let mut p = SolverParams::water(0.005, 0.2);
        p.nu = 1.0;
        assert_eq!(choose(&p, 1.0, 9.81).limit, Limit::Viscous);
        let p = SolverParams::water(0.005, 0.2);
        let s = choose(&p, 1.0, 1.0e7);
        assert_eq!(s.limit, Limit::BodyForce);
        assert!((s.dt - 0.25 * (0.005f64 / 1.0e7).sqrt()).abs() < 1e-18);
    }
}
