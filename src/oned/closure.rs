//! Closures of the 1D model (MODEL.md §9.2–9.4): bed resistance, erosion
//! velocity and the transport concentration. Pure functions of a cell's
//! state and the mixture.

use crate::sim::egashira::Mixture;

/// von Kármán constant κ of the water layer's log law (MODEL.md §0, 1D only).
pub const KAPPA: f64 = 0.4;

/// Below this depth-averaged concentration the bed resistance is the
/// clear-water log law alone (MODEL.md §9.2, the DFSS switch).
pub const CLEAR_WATER: f64 = 0.05;

/// Clear-water resistance f_b = (6 + 2.5 ln(h/d))⁻² (MODEL.md §9.2). The
/// law has a pole at h/d = e^-2.4; h/d is held at 1 or more (choice), so a
/// film thinner than a grain gets the resistance of one grain's depth.
pub fn log_law(h: f64, d: f64) -> f64 {
    let r = (h / d).max(1.0);
    (6.0 + 2.5 * r.ln()).powi(-2)
}

/// Bed resistance coefficient f_b of τ_b = τ_y + ρ f_b U|U| (MODEL.md §9.2):
/// Egashira's 25/4 f(c̄)(h/d)⁻² or the log law, whichever is larger, and the
/// log law alone for clear water (c̄ < 0.05 or no rheology).
pub fn bed_friction(c_bar: f64, h: f64, m: &Mixture, rheology: bool) -> f64 {
    let loglaw = log_law(h, m.d);
    if !rheology || c_bar < CLEAR_WATER {
        return loglaw;
    }
    // h > 0 on every face that carries flow; the floor keeps (h/d)⁻² finite.
    let ratio = (h / m.d).max(1e-9);
    (6.25 * m.f(c_bar) / (ratio * ratio)).max(loglaw)
}

/// Yield stress per unit mass and depth, τ_y / (ρ_m h) (m/s²), MODEL.md §9.2:
/// (c̄/c*)^{1/5} (σ − ρ) c̄ g cos θ tan φs / ρ_m. Independent of h, so it stays
/// finite at the wet/dry front.
pub fn yield_acceleration(c_bar: f64, g_cos: f64, m: &Mixture) -> f64 {
    if c_bar <= 0.0 {
        return 0.0;
    }
    let c = c_bar.min(m.c_star);
    m.alpha(c) * (m.sigma - m.rho) * c * g_cos * m.tan_phi / m.mixture_density(c)
}

/// Egashira's bulk erosion velocity E = U tan(θ_w − θ_e) (m/s, negative:
/// deposition), MODEL.md §9.3, from the flow-surface angle through tan θ_w.
pub fn erosion_velocity(speed: f64, tan_surface: f64, c_bar: f64, m: &Mixture) -> f64 {
    let te = m.tan_theta_equilibrium(c_bar.clamp(0.0, m.c_star));
    speed * (tan_surface - te) / (1.0 + tan_surface * te)
}

/// Transport concentration c_t of a cell (MODEL.md §9.4): c̄ at and above
/// c*/2; below it the two-layer flow of a sediment layer at c_s = c*/2
/// under a log-law water layer. The rule's bias above c*/2 (c_t = c̄ where
/// the exact profiles have c_t < c̄) is the seed's point and is kept.
pub fn transport_concentration(c_bar: f64, h: f64, m: &Mixture) -> f64 {
    TwoLayer::new(m).transport_concentration(c_bar, h)
}

/// The constants of §9.4's two-layer flow for one mixture, so a step does
/// not evaluate f(c_s) per cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoLayer {
    /// c_s = c*/2.
    cs: f64,
    /// d √f(c_s) (m).
    d_sf: f64,
    /// Egashira's mixing length at c_s, the log law's offset length ℓ0 (m).
    ell: f64,
}

impl TwoLayer {
    pub fn new(m: &Mixture) -> Self {
        let cs = 0.5 * m.c_star;
        TwoLayer { cs, d_sf: m.d * m.f(cs).sqrt(), ell: m.k_f.sqrt() * ((1.0 - cs) / cs).cbrt() * m.d }
    }

    /// c_t of a cell of depth h (m) and concentration c̄ (see [`transport_concentration`]).
    pub fn transport_concentration(&self, c_bar: f64, h: f64) -> f64 {
        let cs = self.cs;
        if c_bar >= cs {
            return c_bar;
        }
        if c_bar <= 0.0 || h <= 0.0 {
            return 0.0;
        }
        let hs = h * c_bar / cs;
        let hw = h - hs;
        let l0 = self.ell;
        let qs = 4.0 / 15.0 * hs * hs / self.d_sf;
        let us = 2.0 / 3.0 * hs / self.d_sf;
        let qw = us * hw + ((hw + l0) * ((hw + l0) / l0).ln() - hw) / KAPPA;
        if qs + qw > 0.0 {
            cs * qs / (qs + qw)
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transport_concentration_matches_the_model_md_examples_and_is_continuous_at_half_packing() {
        // MODEL.md §9.4: 4°, c̄ = 0.068: c_t = 0.010 (h/d = 5), 0.013 (10), 0.016 (20).
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        for (ratio, want) in [(5.0, 0.010), (10.0, 0.013), (20.0, 0.016)] {
            let ct = transport_concentration(0.068, ratio * m.d, &m);
            assert!((ct - want).abs() < 0.0006, "h/d = {ratio}: c_t = {ct}, MODEL.md {want}");
        }
        let below = transport_concentration(0.3 - 1e-9, 0.02, &m);
        assert!((below - 0.3).abs() < 1e-6, "continuous at c*/2: {below}");
        assert_eq!(transport_concentration(0.4, 0.02, &m), 0.4, "c_t = c̄ above c*/2 (the seed's bias)");
        assert_eq!(transport_concentration(0.0, 0.02, &m), 0.0);
    }

    #[test]
    fn erosion_stops_at_the_equilibrium_concentration() {
        // At c̄ = c̄_e(15°) the equilibrium slope is 15°: no erosion on a 15° surface.
        let m = Mixture::seed_defaults(2640.0, 0.0014);
        let theta = 15f64.to_radians();
        let ce = m.c_bar_equilibrium(theta);
        assert!(erosion_velocity(1.0, theta.tan(), ce, &m).abs() < 1e-12);
        assert!(erosion_velocity(1.0, theta.tan(), 0.01, &m) > 0.0, "clear water erodes");
        assert!(erosion_velocity(1.0, theta.tan(), 0.5, &m) < 0.0, "over-saturated flow deposits");
    }

    #[test]
    fn bed_friction_switches_to_the_log_law_for_clear_water() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        let h = 0.0194;
        assert_eq!(bed_friction(0.01, h, &m, true), log_law(h, m.d));
        // MODEL.md §5.5: c = 0.349, h = 1.939 cm, d = 0.342 cm: f_b = 0.04243.
        let fb = bed_friction(0.349, 0.01939, &m, true);
        assert!((fb - 0.04243).abs() < 2e-4, "{fb}");
        assert!(log_law(1e-6, m.d).is_finite());
    }
}
