//! Steady uniform debris flow on a slope of angle θ (MODEL.md §5.5, used by
//! the tests of §10.5).
//!
//! Profiles are dimensionless: ζ = z/h (z bed-normal from the no-slip line,
//! h the flow depth) and u* = u/(√(gh) h/d). Their shape does not depend on
//! h, d or g; [`velocity_scale`] and [`discharge`] turn them into m/s and m²/s.

use super::interp::linear_held;
use crate::sim::egashira::Mixture;

/// Why no reference profile exists for the inputs.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ReferenceError {
    /// The slope admits no erodible-bed equilibrium.
    #[error("no equilibrium uniform flow over an erodible bed at {theta_deg}°: {reason}")]
    NoEquilibrium { theta_deg: f64, reason: String },
    /// K' ≤ 0: the yield stress exceeds the driving stress at every depth.
    #[error("K' = {k_prime:.6} ≤ 0 at slope {theta_deg}° and c = {c}: the yield stress holds the layer at rest (steeper slope or lower c needed)")]
    NoFlow { k_prime: f64, theta_deg: f64, c: f64 },
    /// The concentration is not a flowing mixture.
    #[error("concentration {c} is outside (0, c* = {c_star}]")]
    Concentration { c: f64, c_star: f64 },
    /// Other invalid arguments (ζ outside [0, 1], too few steps, …).
    #[error("{0}")]
    Invalid(String),
}

/// Rigid bed, uniform concentration: the closed form of §5.5.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidProfile {
    /// The (uniform) concentration c.
    pub c: f64,
    /// α = (c/c*)^(1/5).
    pub alpha: f64,
    /// K' = (ρ_m/ρ) sin θ − α ((σ − ρ)/ρ) c cos θ tan φs: the driving minus the
    /// yield stress per unit ρ g (h − z).
    pub k_prime: f64,
    /// f(c) of §4.1.
    pub f: f64,
    /// √(K'/f).
    pub sqrt_k_over_f: f64,
    /// Depth-averaged velocity U* = U/(√(gh) h/d) = (2/5)√(K'/f); also ∫u* dζ.
    pub u_mean_star: f64,
    /// Surface velocity u*(1) = (2/3)√(K'/f).
    pub u_surf_star: f64,
    /// The ζ requested.
    pub zeta: Vec<f64>,
    /// u*(ζ) = (2/3)√(K'/f) [1 − (1 − ζ)^(3/2)].
    pub u_star: Vec<f64>,
}

impl RigidProfile {
    /// Depth h (m) that carries discharge `q` (m²/s) for grain diameter `d`
    /// (m) and gravity `g` (m/s²): q = U h = U* √g h^(5/2)/d, solved for h.
    pub fn depth_for_discharge(&self, q: f64, d: f64, g: f64) -> f64 {
        (q * d / (self.u_mean_star * g.sqrt())).powf(0.4)
    }

    /// Bed friction coefficient f_b = (25/4) f (h/d)^(−2) of §4.1 (τ_b = τ_y,b + ρ f_b U²).
    pub fn f_b(&self, h: f64, d: f64) -> f64 {
        6.25 * self.f * (d / h).powi(2)
    }

    /// Dimensional velocities u (m/s) at `zeta` for depth `h` (m), diameter `d` (m), gravity `g` (m/s²).
    pub fn u_dimensional(&self, h: f64, d: f64, g: f64) -> Vec<f64> {
        let s = velocity_scale(h, d, g);
        self.u_star.iter().map(|u| u * s).collect()
    }
}

/// Rigid bed with uniform concentration `c` on slope `theta_rad` (MODEL.md
/// §5.5 closed form): integrating ρ f d² u'² = ρ g K' (h − z) from a no-slip
/// bed. `zeta` are the points to evaluate, each in [0, 1].
pub fn rigid_bed(m: &Mixture, theta_rad: f64, c: f64, zeta: &[f64]) -> Result<RigidProfile, ReferenceError> {
    if !(c > 0.0 && c <= m.c_star) {
        return Err(ReferenceError::Concentration { c, c_star: m.c_star });
    }
    check_zeta(zeta)?;
    let theta_deg = theta_rad.to_degrees();
    if !theta_rad.is_finite() {
        return Err(ReferenceError::Invalid(format!("slope {theta_deg}° is not a number")));
    }
    let alpha = m.alpha(c);
    let k_prime = m.mixture_density(c) / m.rho * theta_rad.sin()
        - alpha * (m.sigma - m.rho) / m.rho * c * theta_rad.cos() * m.tan_phi;
    if k_prime.is_nan() || k_prime <= 0.0 {
        return Err(ReferenceError::NoFlow { k_prime, theta_deg, c });
    }
    let f = m.f(c);
    let s = (k_prime / f).sqrt();
    let u_star = zeta.iter().map(|z| 2.0 / 3.0 * s * (1.0 - (1.0 - z).powf(1.5))).collect();
    Ok(RigidProfile {
        c,
        alpha,
        k_prime,
        f,
        sqrt_k_over_f: s,
        u_mean_star: 0.4 * s,
        u_surf_star: 2.0 / 3.0 * s,
        zeta: zeta.to_vec(),
        u_star,
    })
}

/// Erodible bed in equilibrium: the ODE profile of §5.5 on a uniform ζ grid.
///
/// The arrays end where the sediment does (ζ_end, m_s ≤ 1e-14), and the
/// integrals run over [0, ζ_end], as MODEL.md §5.5 computes its numbers.
/// The clear-water film above (at most 4e-4 h) is left out: at 15° it would
/// add 1.2e-4 to ∫u* and take 1.3e-4 from c_t. Sampling beyond ζ_end holds
/// the end values (c = 0, u* = u*_surf), which is that film.
#[derive(Clone, Debug, PartialEq)]
pub struct ErodibleProfile {
    /// ζ_k = k/steps, k = 0..=n, up to ζ_end.
    pub zeta: Vec<f64>,
    /// c(ζ): c* at the bed, 0 at ζ_end.
    pub c: Vec<f64>,
    /// u*(ζ), 0 at the bed.
    pub u_star: Vec<f64>,
    /// m_s(ζ) = ∫_ζ^1 (σ/ρ − 1) c dζ': the excess grain weight above, in units of ρ h.
    pub m_s: Vec<f64>,
    /// m_t(ζ) = ∫_ζ^1 ρ_m/ρ dζ': the mixture weight above, in units of ρ h.
    pub m_t: Vec<f64>,
    /// c̄ = c̄_e(θ) of §5.3, the depth average (m_s(0) = (σ/ρ − 1) c̄).
    pub c_mean: f64,
    /// Transport concentration c_t = ∫c u* dζ / ∫u* dζ.
    pub c_t: f64,
    /// ∫_0^ζ_end u* dζ (the depth-averaged velocity U*).
    pub int_u_star: f64,
    /// u* at the surface (= u*(ζ_end); the film above moves with it).
    pub u_star_surf: f64,
    /// Where m_s fell to ≤ 1e-14 (1 if it never did); a clear-water film,
    /// 1 − ζ_end thick, lies above.
    pub zeta_end: f64,
}

impl ErodibleProfile {
    /// c at `zeta` (linear interpolation).
    pub fn c_at(&self, zeta: f64) -> f64 {
        linear_held(&self.zeta, &self.c, zeta)
    }

    /// u* at `zeta` (linear interpolation).
    pub fn u_star_at(&self, zeta: f64) -> f64 {
        linear_held(&self.zeta, &self.u_star, zeta)
    }

    /// m_s at `zeta` (linear interpolation).
    pub fn m_s_at(&self, zeta: f64) -> f64 {
        linear_held(&self.zeta, &self.m_s, zeta)
    }
}

/// Below this m_s the sediment is exhausted (§5.5 step 2).
const M_S_END: f64 = 1e-14;

/// Erodible bed in equilibrium on slope `theta_rad` (MODEL.md §5.5): from the
/// bed (c = c*, m_s = (σ/ρ − 1) c̄_e, m_t = 1 + m_s) integrate
/// dm_s/dζ = −(σ/ρ − 1) c, dm_t/dζ = −[(σ/ρ − 1) c + 1] by RK4 with `steps`
/// steps over [0, 1], where c = F⁻¹(tan θ m_t/m_s) (the equilibrium
/// τ/P_e = F(c) of §5.1), until m_s ≤ 1e-14 (c = 0 from there); then
/// du*/dζ = √(cos θ (ρ/σ)(1 − α) m_s/(k_g e² c^(1/3))) by the trapezoid rule.
pub fn erodible_bed(m: &Mixture, theta_rad: f64, steps: usize) -> Result<ErodibleProfile, ReferenceError> {
    let theta_deg = theta_rad.to_degrees();
    let none = |reason: String| ReferenceError::NoEquilibrium { theta_deg, reason };
    if steps < 100 {
        return Err(ReferenceError::Invalid(format!(
            "{steps} steps are too few for the profile (at least 100; MODEL.md §5.5 uses ≥ 20000)"
        )));
    }
    let phi_deg = m.tan_phi.atan().to_degrees();
    if !(theta_rad > 0.0 && theta_rad < m.tan_phi.atan()) {
        return Err(none(format!("it must lie in (0, φs = {phi_deg:.1}°)")));
    }
    let c_bar = m.c_bar_equilibrium(theta_rad);
    if !(c_bar > 0.0 && c_bar < m.c_star) {
        let limit = m.tan_theta_equilibrium(m.c_star).atan().to_degrees();
        return Err(none(format!(
            "c̄_e = {c_bar:.5} is not below c* = {} (a packed bed fails above {limit:.2}°)",
            m.c_star
        )));
    }
    // F⁻¹ by bisection needs F decreasing on (0, c*] (true for e = 0.78, §4.2).
    if let Some(k) = (1..=1000).find(|k| m.big_f_prime(*k as f64 * m.c_star / 1000.0) >= 0.0) {
        return Err(none(format!(
            "F(c) is not decreasing on (0, c*] (F' ≥ 0 at c = {:.4}; e = {})",
            k as f64 * m.c_star / 1000.0,
            m.e
        )));
    }

    let s1 = m.sigma / m.rho - 1.0;
    let tan_t = theta_rad.tan();
    let conc = |ms: f64, mt: f64| if ms > 0.0 { inverse_f(m, tan_t * mt / ms) } else { 0.0 };
    let rate = |ms: f64, mt: f64| {
        let c = conc(ms, mt);
        (-s1 * c, -(s1 * c + 1.0))
    };

    let h = 1.0 / steps as f64;
    let (mut ms, mut mt) = (s1 * c_bar, 1.0 + s1 * c_bar);
    let mut m_s = vec![ms];
    let mut m_t = vec![mt];
    let mut c = vec![conc(ms, mt)];
    for _ in 0..steps {
        let (a1, b1) = rate(ms, mt);
        let (a2, b2) = rate(ms + 0.5 * h * a1, mt + 0.5 * h * b1);
        let (a3, b3) = rate(ms + 0.5 * h * a2, mt + 0.5 * h * b2);
        let (a4, b4) = rate(ms + h * a3, mt + h * b3);
        ms += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        mt += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
        if ms <= M_S_END {
            ms = 0.0;
        }
        m_s.push(ms);
        m_t.push(mt);
        c.push(conc(ms, mt));
        if ms == 0.0 {
            break;
        }
    }
    let n = c.len() - 1;
    let zeta: Vec<f64> = (0..=n).map(|k| k as f64 * h).collect();
    let zeta_end = zeta[n];
    let cos_t = theta_rad.cos();
    let du = |c: f64, ms: f64| {
        if c > 0.0 && ms > 0.0 {
            (cos_t * m.rho / m.sigma * (1.0 - m.alpha(c)).max(0.0) * ms / (m.k_g * m.e * m.e * c.cbrt())).sqrt()
        } else {
            0.0
        }
    };
    let slope: Vec<f64> = c.iter().zip(&m_s).map(|(c, ms)| du(*c, *ms)).collect();
    let mut u_star = vec![0.0];
    for k in 1..=n {
        u_star.push(u_star[k - 1] + 0.5 * h * (slope[k - 1] + slope[k]));
    }
    let int_u_star = trapezoid(h, u_star.iter().copied());
    let c_t = trapezoid(h, c.iter().zip(&u_star).map(|(c, u)| c * u)) / int_u_star;
    let u_star_surf = u_star[n];
    Ok(ErodibleProfile { zeta, c, u_star, m_s, m_t, c_mean: c_bar, c_t, int_u_star, u_star_surf, zeta_end })
}

/// c ∈ (0, c*] with F(c) = `target`, by bisection (F decreasing; F(0⁺) = ∞).
/// Targets at or below F(c*) = tan φs give c*.
fn inverse_f(m: &Mixture, target: f64) -> f64 {
    if target <= m.big_f(m.c_star) {
        return m.c_star;
    }
    let (mut lo, mut hi) = (0.0, m.c_star);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if m.big_f(mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Trapezoid rule of equally spaced samples `y` with spacing `h`.
fn trapezoid(h: f64, y: impl ExactSizeIterator<Item = f64>) -> f64 {
    let n = y.len();
    y.enumerate().map(|(k, v)| if k == 0 || k + 1 == n { 0.5 * v } else { v }).sum::<f64>() * h
}

fn check_zeta(zeta: &[f64]) -> Result<(), ReferenceError> {
    match zeta.iter().find(|z| !(0.0..=1.0).contains(*z)) {
        Some(z) => Err(ReferenceError::Invalid(format!("ζ = {z} is outside [0, 1]"))),
        None => Ok(()),
    }
}

/// Velocity scale √(gh) h/d (m/s) that turns u* into u, for depth `h` (m),
/// grain diameter `d` (m) and gravity `g` (m/s²).
pub fn velocity_scale(h: f64, d: f64, g: f64) -> f64 {
    (g * h).sqrt() * h / d
}

/// Discharge per unit width q = √(gh) (h²/d) ∫u* dζ (m²/s), §5.5 step 4.
pub fn discharge(int_u_star: f64, h: f64, d: f64, g: f64) -> f64 {
    velocity_scale(h, d, g) * h * int_u_star
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 9.81;
    const STEPS: usize = 20_000;

    fn deg(d: f64) -> f64 {
        d.to_radians()
    }

    /// `x` equals `given` as rounded to its printed digits (half a unit in the last place).
    fn assert_digits(x: f64, given: &str, what: &str) {
        let v: f64 = given.parse().expect("table literal");
        let decimals = given.split_once('.').map_or(0, |(_, f)| f.len()) as i32;
        let tol = 0.5 * 10f64.powi(-decimals) + 1e-12 * v.abs();
        assert!((x - v).abs() <= tol, "{what}: computed {x:.8}, MODEL.md gives {given}");
    }

    /// ζ, then c, u*, m_s at 18° (σ/ρ = 2.65), then at 15° (σ/ρ = 2.64): MODEL.md §5.5.
    const TABLE: [(f64, [f64; 3], [f64; 3]); 12] = [
        (0.00, [0.6000, 0.0000, 0.6906], [0.6000, 0.0000, 0.5080]),
        (0.05, [0.5427, 0.0124, 0.6438], [0.5010, 0.0148, 0.4638]),
        (0.10, [0.5144, 0.0310, 0.6003], [0.4601, 0.0360, 0.4245]),
        (0.20, [0.4786, 0.0745, 0.5186], [0.4094, 0.0845, 0.3536]),
        (0.30, [0.4535, 0.1211, 0.4418], [0.3732, 0.1357, 0.2895]),
        (0.40, [0.4331, 0.1683, 0.3687], [0.3426, 0.1867, 0.2309]),
        (0.50, [0.4149, 0.2143, 0.2987], [0.3142, 0.2360, 0.1770]),
        (0.60, [0.3976, 0.2580, 0.2317], [0.2856, 0.2821, 0.1278]),
        (0.70, [0.3798, 0.2981, 0.1676], [0.2540, 0.3237, 0.0835]),
        (0.80, [0.3596, 0.3334, 0.1065], [0.2149, 0.3593, 0.0449]),
        (0.90, [0.3320, 0.3617, 0.0493], [0.1541, 0.3862, 0.0141]),
        (0.95, [0.3085, 0.3721, 0.0228], [0.0963, 0.3950, 0.0036]),
    ];

    /// c and u* within 2e-4, m_s within one unit of the 4th decimal: the
    /// table rounds to 4 decimals, and 5 of its 72 entries sit up to 1.7e-5
    /// beyond half a unit from this solution (converged: 2e5 steps change
    /// nothing at that level), e.g. m_s(0.5, 18°) = 0.298767 vs 0.2987.
    fn check_table(p: &ErodibleProfile, col: impl Fn(&(f64, [f64; 3], [f64; 3])) -> [f64; 3], label: &str) {
        let (mut worst_c, mut worst_u, mut worst_m) = (0.0f64, 0.0f64, 0.0f64);
        for row in &TABLE {
            let z = row.0;
            let [c, u, ms] = col(row);
            let (dc, du, dm) = ((p.c_at(z) - c).abs(), (p.u_star_at(z) - u).abs(), (p.m_s_at(z) - ms).abs());
            assert!(dc <= 2e-4, "{label} c({z}) = {:.5}, table {c}", p.c_at(z));
            assert!(du <= 2e-4, "{label} u*({z}) = {:.5}, table {u}", p.u_star_at(z));
            assert!(dm <= 1e-4, "{label} m_s({z}) = {:.6}, table {ms}", p.m_s_at(z));
            worst_c = worst_c.max(dc);
            worst_u = worst_u.max(du);
            worst_m = worst_m.max(dm);
        }
        eprintln!("{label}: largest deviation from the table: c {worst_c:.1e}, u* {worst_u:.1e}, m_s {worst_m:.1e}");
    }

    /// MODEL.md §5.5, θ = 18°, σ/ρ = 2.65.
    #[test]
    fn erodible_bed_at_18_degrees_matches_section_5_5() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        let p = erodible_bed(&m, deg(18.0), STEPS).expect("18° has an equilibrium");
        check_table(&p, |r| r.1, "18°");
        assert_digits(p.c_mean, "0.4185", "c̄ (18°)");
        assert_digits(p.c_t, "0.3785", "c_t (18°)");
        assert_digits(p.int_u_star, "0.2050", "∫u* (18°)");
        assert_digits(p.u_star_surf, "0.3779", "u*_surf (18°)");
        // Example: h = 2 cm, d = 0.342 cm → u_surf = 0.98 m/s, q = 106 cm²/s.
        assert_digits(p.u_star_surf * velocity_scale(0.02, 0.00342, G), "0.98", "u_surf (m/s)");
        assert_digits(discharge(p.int_u_star, 0.02, 0.00342, G) * 1e4, "106", "q (cm²/s)");
    }

    /// MODEL.md §5.5, θ = 15°, σ/ρ = 2.64.
    #[test]
    fn erodible_bed_at_15_degrees_matches_section_5_5() {
        let m = Mixture::seed_defaults(2640.0, 0.0014);
        let p = erodible_bed(&m, deg(15.0), STEPS).expect("15° has an equilibrium");
        check_table(&p, |r| r.2, "15°");
        assert_digits(p.c_mean, "0.3097", "c̄ (15°)");
        assert_digits(p.c_t, "0.2452", "c_t (15°)");
        assert_digits(p.int_u_star, "0.2230", "∫u* (15°)");
        assert_digits(p.u_star_surf, "0.3984", "u*_surf (15°)");
    }

    /// §5.5 step 2: the sediment ends at ζ → 1 under a clear-water film of
    /// at most 4e-4 h (15°: 3e-4; 18°: within the last step, where c falls
    /// from 0.03 to 0), the film's weight m_t equals its thickness, all
    /// arrays end there, and ∫c dζ returns c̄ (mass balance; the unresolved
    /// top layer at 18° costs 2.5e-7 in the trapezoid sum).
    #[test]
    fn erodible_profile_closes_at_the_surface() {
        for (sigma, t) in [(2650.0, 18.0), (2640.0, 15.0)] {
            let m = Mixture::seed_defaults(sigma, 0.00342);
            let p = erodible_bed(&m, deg(t), STEPS).expect("equilibrium");
            assert!(1.0 - p.zeta_end <= 4e-4, "{t}°: sediment ends at ζ = {}", p.zeta_end);
            let n = p.zeta.len() - 1;
            assert_eq!((p.zeta[n], p.c[n], p.m_s[n]), (p.zeta_end, 0.0, 0.0));
            assert!([p.c.len(), p.u_star.len(), p.m_s.len(), p.m_t.len()].iter().all(|l| *l == n + 1));
            assert!(
                (p.m_t[n] - (1.0 - p.zeta_end)).abs() < 1e-5,
                "{t}°: film weight {} vs thickness {}",
                p.m_t[n],
                1.0 - p.zeta_end
            );
            assert_eq!((p.c_at(1.0), p.u_star_at(1.0)), (0.0, p.u_star_surf));
            let int_c = trapezoid(1.0 / STEPS as f64, p.c.iter().copied());
            assert!((int_c - p.c_mean).abs() < 1e-6, "{t}°: ∫c = {int_c}, c̄ = {}", p.c_mean);
            assert_eq!(p.c[0], m.c_star);
            assert!(p.c.windows(2).all(|w| w[1] <= w[0]), "{t}°: c must decrease upward");
        }
    }

    /// §5.2 vs §5.5: the profile's dc/dζ (central differences on the grid)
    /// equals gc_e h from egashira.rs at P_e = g cos θ ρ h m_s. Central
    /// differences err by dζ² c'''/6 ≈ 4e-10 c''' (dζ = 5e-5), RK4 by
    /// O(dζ⁴), bisection by ~1e-16/dζ, so 1e-6 relative is a safe bound
    /// (MODEL.md says 6 digits).
    #[test]
    fn ode_gradient_equals_the_local_equilibrium_gradient() {
        let (h, l0) = (0.02, 1e-6); // l0 tiny: the c*/l0 cap does not bind
        for (sigma, t) in [(2650.0, 18.0), (2640.0, 15.0)] {
            let m = Mixture::seed_defaults(sigma, 0.00342);
            let p = erodible_bed(&m, deg(t), STEPS).expect("equilibrium");
            let mut worst = 0.0f64;
            for z in [0.05, 0.2, 0.4, 0.6, 0.8, 0.9, 0.95] {
                let k = (z * STEPS as f64).round() as usize;
                let fd = (p.c[k + 1] - p.c[k - 1]) * STEPS as f64 / 2.0;
                let pe = G * deg(t).cos() * m.rho * h * p.m_s[k];
                let gc = m.gce(p.c[k], pe, deg(t), G, l0) * h;
                let rel = (fd - gc).abs() / gc.abs();
                assert!(rel <= 1e-6, "{t}° ζ = {z}: dc/dζ = {fd}, gc_e h = {gc}");
                worst = worst.max(rel);
            }
            eprintln!("{t}°: largest relative gap between dc/dζ and gc_e h: {worst:.1e}");
        }
    }

    /// MODEL.md §5.5 rigid-bed example (c = 0.349, 18°, σ/ρ = 2.65) and §10.5(a).
    #[test]
    fn rigid_bed_matches_section_5_5() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        let zeta: Vec<f64> = (0..=1000).map(|k| k as f64 / 1000.0).collect();
        let p = rigid_bed(&m, deg(18.0), 0.349, &zeta).expect("flows");
        assert_digits(p.alpha, "0.897294", "α");
        assert_digits(p.k_prime, "0.096073", "K'");
        assert_digits(p.f, "0.218332", "f");
        // MODEL.md prints 0.66334; its own K' and f give 0.663351 (see
        // `model_md_numbers_not_reproduced`). U* and u*_surf below agree.
        assert_digits(p.sqrt_k_over_f, "0.66335", "√(K'/f)");
        assert_digits(p.u_mean_star, "0.26534", "U* (§10.5)");
        assert_digits(p.u_surf_star, "0.44223", "u*_surf (§10.5)");
        assert_eq!(p.u_star[0], 0.0);
        assert!((p.u_star[1000] - p.u_surf_star).abs() <= 1e-15);
        // Mean of the profile = U* (trapezoid on 1000 intervals).
        let mean = trapezoid(1e-3, p.u_star.iter().copied());
        assert!((mean - p.u_mean_star).abs() < 1e-6, "∫u* = {mean}");
        // q = 127.3 cm²/s, d = 0.342 cm → h = 1.939 cm, U = 65.6 cm/s, f_b = 0.04243.
        let (q, d) = (127.3e-4, 0.00342);
        let h = p.depth_for_discharge(q, d, G);
        assert_digits(h * 100.0, "1.939", "h (cm)");
        assert_digits(q / h * 100.0, "65.6", "U (cm/s)");
        assert_digits(p.u_mean_star * velocity_scale(h, d, G) * 100.0, "65.6", "U from U* (cm/s)");
        assert_digits(p.f_b(h, d), "0.04243", "f_b");
        // §10.5(a): h = 2 cm → U = 0.687 m/s.
        assert_digits(p.u_mean_star * velocity_scale(0.02, d, G), "0.687", "U at h = 2 cm (m/s)");
        let u = p.u_dimensional(0.02, d, G);
        assert!((u[1000] - p.u_surf_star * velocity_scale(0.02, d, G)).abs() < 1e-15);
    }

    /// A MODEL.md number this implementation does not reproduce (reported,
    /// not loosened): §5.5 √(K'/f) = 0.66334, while α, K' and f, which all
    /// match, give 0.663351 (and U* = 0.26534, u*_surf = 0.44223 match too).
    /// The spec's 0.66334 is a rounding slip in MODEL.md (reported in the
    /// closing note of 2026-12-17); this pins the value its own α, K', f, U*
    /// and u*_surf imply, so the test says which.
    #[test]
    fn model_md_sqrt_k_over_f_is_0_663351_not_0_66334() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        let p = rigid_bed(&m, deg(18.0), 0.349, &[1.0]).expect("flows");
        assert!((p.sqrt_k_over_f - 0.663351).abs() < 5e-7, "{}", p.sqrt_k_over_f);
        assert!((p.sqrt_k_over_f - 0.66334).abs() > 5e-6);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        let z = [0.0, 0.5, 1.0];
        assert!(matches!(rigid_bed(&m, deg(10.0), 0.6, &z), Err(ReferenceError::NoFlow { .. })));
        assert!(matches!(rigid_bed(&m, deg(-5.0), 0.3, &z), Err(ReferenceError::NoFlow { .. })));
        assert!(matches!(rigid_bed(&m, f64::NAN, 0.3, &z), Err(ReferenceError::Invalid(_))));
        for c in [0.0, -0.1, 0.61, f64::NAN] {
            assert!(matches!(rigid_bed(&m, deg(18.0), c, &z), Err(ReferenceError::Concentration { .. })), "c = {c}");
        }
        assert!(matches!(rigid_bed(&m, deg(18.0), 0.3, &[1.5]), Err(ReferenceError::Invalid(_))));
        for t in [0.0, -4.0, 38.5, 45.0, 25.0, f64::NAN] {
            assert!(matches!(erodible_bed(&m, deg(t), 1000), Err(ReferenceError::NoEquilibrium { .. })), "θ = {t}°");
        }
        let m85 = Mixture { e: 0.85, ..m };
        assert!(matches!(erodible_bed(&m85, deg(18.0), 1000), Err(ReferenceError::NoEquilibrium { .. })));
        assert!(matches!(erodible_bed(&m, deg(18.0), 10), Err(ReferenceError::Invalid(_))));
        let msg = rigid_bed(&m, deg(10.0), 0.6, &z).unwrap_err().to_string();
        assert!(msg.contains("K'"), "{msg}");
    }
}
