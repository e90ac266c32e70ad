//! Egashira's constitutive law for a water–grain mixture as pure functions
//! (MODEL.md §4.1–4.7) and the equilibrium relations of uniform flow built
//! on it (§5.1–5.4).
//!
//! Everything is SI: densities in kg/m³, lengths in m, stresses in Pa,
//! strain rates in 1/s, angles in radians; concentrations are volume
//! fractions. The plain functions (`f`, `big_f`, …) take the concentration
//! as given, because the reference ODE of §5.5 needs them down to c → 0;
//! the per-particle entry points (`gce`, `eta_eff`, `p_s`) evaluate at
//! `c_eff` (§4.7), as a particle must.

/// Strain-rate floor γ̇_ε (1/s) of §4.4: keeps the yield term τ_y/γ̇ finite.
pub const GAMMA_DOT_EPS: f64 = 1e-6;

/// Smallest |F'| used in the equilibrium gradient (§5.2 guard).
const F_PRIME_MIN: f64 = 1e-3;

/// Material parameters of a debris-flow mixture (MODEL.md §0, §4.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mixture {
    /// Water density ρ (kg/m³).
    pub rho: f64,
    /// Grain density σ (kg/m³).
    pub sigma: f64,
    /// tan φs, φs the internal friction angle (dimensionless).
    pub tan_phi: f64,
    /// Packed-bed concentration c* (dimensionless).
    pub c_star: f64,
    /// Restitution coefficient of the grains e (dimensionless).
    pub e: f64,
    /// Grain diameter d (m).
    pub d: f64,
    /// Collision coefficient k_g (dimensionless).
    pub k_g: f64,
    /// Mixing-length coefficient of the interstitial fluid k_f (dimensionless).
    pub k_f: f64,
    /// Smallest concentration the constitutive law is evaluated at (§4.7).
    pub c_min: f64,
}

impl Mixture {
    /// The seed's mixture (MODEL.md §0, §4.2): ρ = 1000 kg/m³, φs = 38.5°,
    /// c* = 0.6, e = 0.78, k_g = 0.0828, k_f = 0.16, c_min = 0.01, with the
    /// scene's grain density `sigma` (kg/m³) and diameter `d` (m).
    pub fn seed_defaults(sigma: f64, d: f64) -> Mixture {
        Mixture {
            rho: 1000.0,
            sigma,
            tan_phi: 38.5f64.to_radians().tan(),
            c_star: 0.6,
            e: 0.78,
            d,
            k_g: 0.0828,
            k_f: 0.16,
            c_min: 0.01,
        }
    }

    /// c_eff = clamp(c, c_min, c*) (§4.7): the constitutive law diverges at
    /// c → 0 and is defined only up to the packed bed.
    pub fn c_eff(&self, c: f64) -> f64 {
        c.clamp(self.c_min, self.c_star)
    }

    /// α = (c/c*)^(1/5) = p_s/(p_s + p_d) (§4.1), the share of the normal
    /// stress carried by enduring contacts.
    pub fn alpha(&self, c: f64) -> f64 {
        (c / self.c_star).powf(0.2)
    }

    /// f_d = k_g (σ/ρ)(1 − e²) c^(1/3) (§4.1): inelastic collisions.
    pub fn f_d(&self, c: f64) -> f64 {
        self.f_d_of_root(c.cbrt())
    }

    /// f_d from q = c^(1/3).
    fn f_d_of_root(&self, q: f64) -> f64 {
        self.k_g * self.sigma / self.rho * (1.0 - self.e * self.e) * q
    }

    /// f_f = k_f (1 − c)^(5/3) c^(−2/3) (§4.1): turbulence of the interstitial water.
    pub fn f_f(&self, c: f64) -> f64 {
        self.f_f_of_roots(c, c.cbrt(), (1.0 - c).cbrt())
    }

    /// f_f from c, q = c^(1/3) and r = (1 − c)^(1/3). Cube roots instead of
    /// powf: this runs per particle and step.
    fn f_f_of_roots(&self, c: f64, q: f64, r: f64) -> f64 {
        self.k_f * (1.0 - c) * r * r / (q * q)
    }

    /// f = f_d + f_f (§4.1): the dynamic stress is ρ f d² u'².
    pub fn f(&self, c: f64) -> f64 {
        self.f_of_roots(c, c.cbrt(), (1.0 - c).cbrt())
    }

    /// f from c and its roots q = c^(1/3), r = (1 − c)^(1/3): one cube root
    /// of c serves both terms (the same value each would take).
    fn f_of_roots(&self, c: f64, q: f64, r: f64) -> f64 {
        self.f_d_of_root(q) + self.f_f_of_roots(c, q, r)
    }

    /// H(c) = (1 − e²)/e² + (k_f/k_g)(ρ/σ)(1 − c)^(5/3)/(e² c) (§5.1): the
    /// ratio of dynamic shear stress to collision normal stress p_d.
    pub fn h(&self, c: f64) -> f64 {
        self.h_and_prime(c).0
    }

    /// H(c) and H'(c) together, from one cube root of 1 − c ((1 − c)^(5/3) =
    /// (1 − c) r², (1 − c)^(2/3) = r²): these run per particle and step.
    fn h_and_prime(&self, c: f64) -> (f64, f64) {
        self.h_and_prime_of_root(c, (1.0 - c).cbrt())
    }

    /// [`Mixture::h_and_prime`] given r = (1 − c)^(1/3).
    fn h_and_prime_of_root(&self, c: f64, r: f64) -> (f64, f64) {
        let e2 = self.e * self.e;
        let k = self.k_f / self.k_g * self.rho / self.sigma / e2;
        let r2 = r * r;
        ((1.0 - e2) / e2 + k * (1.0 - c) * r2 / c, -k * r2 * (1.0 + 2.0 * c / 3.0) / (c * c))
    }

    /// H'(c) = −(k_f/k_g)(ρ/σ)(1 − c)^(2/3)(1 + 2c/3)/(e² c²) (§5.2).
    pub fn h_prime(&self, c: f64) -> f64 {
        self.h_and_prime(c).1
    }

    /// F(c) = α tan φs + (1 − α) H(c) (§5.1): τ/P_e in equilibrium uniform flow.
    pub fn big_f(&self, c: f64) -> f64 {
        let a = self.alpha(c);
        a * self.tan_phi + (1.0 - a) * self.h(c)
    }

    /// F'(c) = α/(5c) (tan φs − H) + (1 − α) H' (§5.2).
    pub fn big_f_prime(&self, c: f64) -> f64 {
        let a = self.alpha(c);
        let (h, hp) = self.h_and_prime(c);
        a / (5.0 * c) * (self.tan_phi - h) + (1.0 - a) * hp
    }

    /// G(c, θ) = F(c) − tan θ (1 + ρ/((σ − ρ)c)) (§5.2); θ in radians, θ ≤ 0
    /// counts as flat (tan θ = 0: grains settle).
    pub fn big_g(&self, c: f64, theta: f64) -> f64 {
        self.big_f(c) - flat_tan(theta) * (1.0 + self.rho / ((self.sigma - self.rho) * c))
    }

    /// Local equilibrium gradient gc_e = dc/dz (1/m, z bed-normal) of §5.2:
    /// (σ − ρ) c G g cos θ / (P_e F'), at c_eff, with the guards of §5.2:
    /// |F'| < 1e-3 → −1e-3, θ ≤ 0 → tan θ = 0, |gc_e| ≤ c*/l0 (also covers
    /// P_e → 0 at the top of a column), and gc_e ≤ 0 (no monotone profile
    /// exists where G < 0, above about 19.2°). `pe` in Pa, `gravity` in m/s²,
    /// `l0` in m.
    pub fn gce(&self, c: f64, pe: f64, theta: f64, gravity: f64, l0: f64) -> f64 {
        self.gce_memo(&mut GceMemo::default(), &Shared::UNKNOWN, c, pe, theta, gravity, l0)
    }

    /// [`Mixture::gce`], with the library calls (a power, a cube root, a
    /// tangent and a cosine) taken from `known` when it is of this c_eff
    /// (the step's viscosity computed them), else from `memo` when their
    /// argument is the last one's: a loop over particles passes one memo along.
    #[expect(clippy::too_many_arguments, reason = "the arguments of gce, a memo and what is known")]
    pub fn gce_memo(
        &self,
        memo: &mut GceMemo,
        known: &Shared,
        c: f64,
        pe: f64,
        theta: f64,
        gravity: f64,
        l0: f64,
    ) -> f64 {
        let c = self.c_eff(c);
        // F, F′ and G from one α and one (H, H′): the same formulas as
        // `big_f`, `big_f_prime` and `big_g`, evaluated once per particle.
        let (a, h, hp) = if known.c.to_bits() == c.to_bits() {
            let (h, hp) = self.h_and_prime_of_root(c, known.r);
            (known.alpha, h, hp)
        } else {
            memo.of_c.get(c, |c| {
                let (h, hp) = self.h_and_prime(c);
                (self.alpha(c), h, hp)
            })
        };
        let (tan, cos) = memo.of_theta.get(theta, |theta| (flat_tan(theta), theta.cos()));
        let f = a * self.tan_phi + (1.0 - a) * h;
        let fp = a / (5.0 * c) * (self.tan_phi - h) + (1.0 - a) * hp;
        let fp = if fp.abs() < F_PRIME_MIN { -F_PRIME_MIN } else { fp };
        let g = f - tan * (1.0 + self.rho / ((self.sigma - self.rho) * c));
        let num = (self.sigma - self.rho) * c * g * gravity * cos / fp;
        let cap = self.c_star / l0;
        // P_e ≤ 0: the limit P_e → 0⁺, which the cap bounds.
        let raw = if pe > 0.0 { num / pe } else { num.signum() * cap };
        raw.clamp(-cap, 0.0)
    }

    /// Effective viscosity η_eff (Pa s) of §4.3: τ_y/γ̇ + ρ f(c) d² γ̇
    /// (ρ f = k_g σ (1 − e²) c^(1/3) + k_f ρ (1 − c)^(5/3) c^(−2/3)), with
    /// τ_y = p_s tan φs, γ̇ (1/s) floored at γ̇_ε = 1e-6, c at c_eff, `p_s`
    /// in Pa. Not clamped: the caller clamps to [ρ_i ν_w, η_max] (§4.4, §4.6).
    pub fn eta_eff(&self, gamma_dot: f64, c: f64, p_s: f64) -> f64 {
        let g = gamma_dot.max(GAMMA_DOT_EPS);
        let c = self.c_eff(c);
        p_s * self.tan_phi / g + self.rho * self.f(c) * self.d * self.d * g
    }

    /// The two factors of η_eff that depend on c alone, at c_eff: α =
    /// (c/c*)^(1/5) (so p_s = α P_e) and ρ f(c) d² (Pa s²), so that
    /// η_eff = α P_e tan φs / γ̇ + ρ f d² γ̇. Lets a caller evaluate η at
    /// several overburdens (the particle and its bed face) for one c.
    pub fn viscosity_factors(&self, c: f64) -> (f64, f64) {
        self.viscosity_factors_of(&self.shared(c))
    }

    /// [`Mixture::viscosity_factors`] from what they share with gc_e.
    pub fn viscosity_factors_of(&self, s: &Shared) -> (f64, f64) {
        (s.alpha, self.rho * self.f_of_roots(s.c, s.c.cbrt(), s.r) * self.d * self.d)
    }

    /// α and (1 − c)^(1/3) at c_eff: what the viscosity and the equilibrium
    /// gradient of one particle share (a power and a cube root).
    pub fn shared(&self, c: f64) -> Shared {
        let c = self.c_eff(c);
        Shared { c, alpha: self.alpha(c), r: (1.0 - c).cbrt() }
    }

    /// Static (contact) normal stress p_s = (c_eff/c*)^(1/5) P_e (Pa) of §4.5;
    /// `pe` in Pa.
    pub fn p_s(&self, c: f64, pe: f64) -> f64 {
        self.alpha(self.c_eff(c)) * pe
    }

    /// Mixture density ρ_m = ρ + (σ − ρ) c (kg/m³).
    pub fn mixture_density(&self, c: f64) -> f64 {
        self.rho + (self.sigma - self.rho) * c
    }

    /// Depth-averaged equilibrium concentration over an erodible bed (§5.3,
    /// Takahashi's c∞): ρ tan θ / ((σ − ρ)(tan φs − tan θ)). Meaningful for
    /// 0 < θ < φs and a result below c*.
    pub fn c_bar_equilibrium(&self, theta: f64) -> f64 {
        let t = theta.tan();
        self.rho * t / ((self.sigma - self.rho) * (self.tan_phi - t))
    }

    /// Immature (bed-load) form of §5.4: the bed carries β_s = (1/2)^(1/5)
    /// of the full yield stress, c̄ = ρ tan θ / ((σ − ρ)(β_s tan φs − tan θ)).
    pub fn c_bar_equilibrium_immature(&self, theta: f64) -> f64 {
        let t = theta.tan();
        let beta_s = 0.5f64.powf(0.2);
        self.rho * t / ((self.sigma - self.rho) * (beta_s * self.tan_phi - t))
    }

    /// Equilibrium bed slope for a depth-averaged concentration (§5.3, the
    /// inverse of `c_bar_equilibrium`): tan θ_e = (s − 1) c̄ tan φs / ((s − 1) c̄ + 1), s = σ/ρ.
    pub fn tan_theta_equilibrium(&self, c_bar: f64) -> f64 {
        let s1c = (self.sigma / self.rho - 1.0) * c_bar;
        s1c * self.tan_phi / (s1c + 1.0)
    }
}

/// The last argument of a function and its value, by the argument's bits.
#[derive(Clone, Copy, Debug, Default)]
pub struct Memo<T> {
    last: Option<(u64, T)>,
}

impl<T: Copy> Memo<T> {
    /// `f(x)`, computed only when `x` differs (in bits) from the last call's.
    #[inline]
    pub fn get(&mut self, x: f64, f: impl FnOnce(f64) -> T) -> T {
        match self.last {
            Some((bits, v)) if bits == x.to_bits() => v,
            _ => {
                let v = f(x);
                self.last = Some((x.to_bits(), v));
                v
            }
        }
    }
}

/// α = (c/c*)^(1/5) and r = (1 − c)^(1/3) at `c` (= c_eff): a pure
/// function of `c`, so a value kept from any particle or step is right
/// wherever its `c` matches in bits. `UNKNOWN` matches no concentration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shared {
    pub c: f64,
    pub alpha: f64,
    pub r: f64,
}

impl Shared {
    pub const UNKNOWN: Shared = Shared { c: f64::NAN, alpha: f64::NAN, r: f64::NAN };
}

impl Default for Shared {
    fn default() -> Self {
        Shared::UNKNOWN
    }
}

/// What [`Mixture::gce_memo`] keeps between calls, for one `Mixture`
/// (its values depend on the mixture; a new one needs a new memo). In a loop over the
/// particles, consecutive ones mostly share the bed angle (one bed segment
/// under a reach) and the bed's own particles the concentration c*: the
/// library calls then cost nothing, and the result is the same bits.
#[derive(Clone, Copy, Debug, Default)]
pub struct GceMemo {
    /// α, H and H′ at c_eff.
    of_c: Memo<(f64, f64, f64)>,
    /// tan θ (0 for θ ≤ 0) and cos θ.
    of_theta: Memo<(f64, f64)>,
}

/// tan θ with θ ≤ 0 treated as flat (§5.2).
fn flat_tan(theta: f64) -> f64 {
    if theta > 0.0 {
        theta.tan()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = 9.81;

    fn m2650() -> Mixture {
        Mixture::seed_defaults(2650.0, 0.00342)
    }

    /// `x` equals the table entry `given` as rounded to its printed digits:
    /// |x − v| ≤ half a unit in the last place (plus 1e-12 relative slack).
    fn assert_digits(x: f64, given: &str, what: &str) {
        let v: f64 = given.parse().expect("table literal");
        let decimals = given.split_once('.').map_or(0, |(_, f)| f.len()) as i32;
        let tol = 0.5 * 10f64.powi(-decimals) + 1e-12 * v.abs();
        assert!((x - v).abs() <= tol, "{what}: computed {x:.10}, MODEL.md gives {given} (tolerance {tol:e})");
    }

    fn deg(d: f64) -> f64 {
        d.to_radians()
    }

    #[test]
    fn seed_defaults_match_model_section_0() {
        let m = m2650();
        assert_digits(m.tan_phi, "0.795436", "tan φs");
        assert_eq!((m.rho, m.c_star, m.e, m.k_g, m.k_f, m.c_min), (1000.0, 0.6, 0.78, 0.0828, 0.16, 0.01));
        assert_eq!(m.c_eff(0.0), 0.01);
        assert_eq!(m.c_eff(0.7), 0.6);
        assert_eq!(m.c_eff(0.3), 0.3);
        assert_eq!(m.mixture_density(0.6), 1990.0);
    }

    /// MODEL.md §5.2: H(c) = 0.643655 + 1.198546 (1 − c)^(5/3)/c.
    #[test]
    fn h_has_the_coefficients_of_section_5_2() {
        let m = m2650();
        let a = m.h(1.0);
        let b = (m.h(0.5) - a) * 0.5 / 0.5f64.powf(5.0 / 3.0);
        assert_digits(a, "0.643655", "H constant");
        assert_digits(b, "1.198546", "H coefficient");
    }

    /// MODEL.md §5.2 table: F, F', G(θ = 18°) at σ = 2650.
    #[test]
    fn f_f_prime_and_g_match_the_section_5_2_table() {
        let m = m2650();
        let table = [
            (0.05, "9.354648", "-240.6768", "5.091307"),
            (0.10, "3.778087", "-49.73331", "1.483957"),
            (0.20, "1.580469", "-8.967416", "0.270945"),
            (0.30, "1.061194", "-2.822381", "0.079871"),
            (0.40, "0.883232", "-1.045441", "0.066010"),
            (0.50, "0.817037", "-0.376854", "0.098275"),
            (0.60, "0.795436", "-0.094000", "0.142315"),
        ];
        for (c, f, fp, g) in table {
            assert_digits(m.big_f(c), f, &format!("F({c})"));
            assert_digits(m.big_f_prime(c), fp, &format!("F'({c})"));
            assert_digits(m.big_g(c, deg(18.0)), g, &format!("G({c}, 18°)"));
        }
    }

    /// MODEL.md §4.7: F(c*) = tan φs exactly (α = 1).
    #[test]
    fn f_at_the_packed_bed_is_tan_phi() {
        let m = m2650();
        assert!((m.big_f(m.c_star) - m.tan_phi).abs() <= 1e-15);
    }

    /// MODEL.md §4.2, §5.2: with e = 0.78, F' < 0 on (0, c*]; with e = 0.85 it is not.
    #[test]
    fn f_is_strictly_decreasing_with_e_078_and_not_with_e_085() {
        let grid = |m: &Mixture| {
            (1..=6000).map(move |k| k as f64 * 1e-4).map(|c| m.big_f_prime(c)).fold(f64::NEG_INFINITY, f64::max)
        };
        for sigma in [2650.0, 2640.0] {
            let m = Mixture::seed_defaults(sigma, 0.00342);
            let worst = grid(&m);
            assert!(worst < 0.0, "σ = {sigma}: max F' = {worst}");
        }
        let m = Mixture { e: 0.85, ..m2650() };
        assert!(grid(&m) > 0.0, "e = 0.85 should make F non-monotone");
    }

    /// MODEL.md §5.2: G > 0 on (0, c*] up to 19.19° (σ = 2650), minima 0.655
    /// (4°), 0.209 (15°), 0.062 (18°); negative somewhere above 19.2°.
    #[test]
    fn g_stays_positive_below_19_2_degrees() {
        let m = m2650();
        let min_g = |t: f64| (1..=6000).map(|k| m.big_g(k as f64 * 1e-4, deg(t))).fold(f64::INFINITY, f64::min);
        assert_digits(min_g(4.0), "0.655", "min G at 4°");
        assert_digits(min_g(15.0), "0.209", "min G at 15°");
        assert_digits(min_g(18.0), "0.062", "min G at 18°");
        assert!(min_g(19.18) > 0.0);
        assert!(min_g(19.21) < 0.0);
    }

    /// F' and H' against central differences of F and H.
    #[test]
    fn derivatives_match_central_differences() {
        let m = m2650();
        for c in [0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.59] {
            let dc = 1e-6 * c;
            let fd_f = (m.big_f(c + dc) - m.big_f(c - dc)) / (2.0 * dc);
            let fd_h = (m.h(c + dc) - m.h(c - dc)) / (2.0 * dc);
            assert!(
                (fd_f - m.big_f_prime(c)).abs() <= 1e-6 * m.big_f_prime(c).abs(),
                "F'({c}): {fd_f} vs {}",
                m.big_f_prime(c)
            );
            assert!((fd_h - m.h_prime(c)).abs() <= 1e-6 * m.h_prime(c).abs(), "H'({c}): {fd_h} vs {}", m.h_prime(c));
        }
    }

    /// MODEL.md §5.2: gc_e(0.4, 100 Pa) at 18°, 15°, 4° and gc_e(0.3, 100 Pa, 18°).
    #[test]
    fn equilibrium_gradient_matches_section_5_2() {
        let m = m2650();
        let l0 = 0.0025; // cap c*/l0 = 240 1/m does not bind
        assert_digits(m.gce(0.4, 100.0, deg(18.0), G, l0), "-3.8880", "gc_e(0.4, 18°)");
        assert_digits(m.gce(0.4, 100.0, deg(15.0), G, l0), "-12.5206", "gc_e(0.4, 15°)");
        assert_digits(m.gce(0.4, 100.0, deg(4.0), G, l0), "-43.7011", "gc_e(0.4, 4°)");
        assert_digits(m.gce(0.3, 100.0, deg(18.0), G, l0), "-1.30694", "gc_e(0.3, 18°)");
    }

    /// One memo carried along a run of calls whose c and θ repeat, change
    /// and repeat again (and pass through the guards) gives each call's
    /// fresh value bit for bit.
    #[test]
    fn the_memo_gives_the_fresh_gradient_bit_for_bit() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        let l0 = 0.0025;
        let mut memo = GceMemo::default();
        let cs = [0.6, 0.6, 0.3, 0.3, 0.6, 0.005, 0.0, -0.0, 0.7, 0.45, f64::NAN, f64::NAN];
        let thetas = [18.0, 18.0, 18.0, 4.0, -3.0, 0.0, -0.0, 18.0, 18.0, 30.0, f64::NAN, 18.0];
        for (k, (&c, &t)) in cs.iter().zip(&thetas).cycle().take(40).enumerate() {
            let pe = [120.0, 0.0, 3.5][k % 3];
            let fresh = m.gce(c, pe, deg(t), G, l0);
            let kept = m.gce_memo(&mut memo, &Shared::UNKNOWN, c, pe, deg(t), G, l0);
            let same = kept.to_bits() == fresh.to_bits() || kept.is_nan() && fresh.is_nan();
            assert!(same, "call {k}: c {c}, θ {t}°, P_e {pe}: {kept} against {fresh}");
        }
        // The memo really keeps: a value it holds for the last c is returned as held.
        let mut memo = Memo::default();
        assert_eq!(memo.get(2.0, |x| x * 10.0), 20.0);
        assert_eq!(memo.get(2.0, |_| -1.0), 20.0);
        assert_eq!(memo.get(3.0, |_| -1.0), -1.0);
    }

    /// The §5.2 guards: cap, P_e → 0, flat and negative slopes, c_eff, sign clamp, |F'| floor.
    #[test]
    fn equilibrium_gradient_guards() {
        let m = m2650();
        let l0 = 0.0025;
        let cap = m.c_star / l0;
        assert_eq!(m.gce(0.4, 1e-6, deg(4.0), G, l0), -cap);
        assert_eq!(m.gce(0.4, 0.0, deg(4.0), G, l0), -cap);
        let flat = m.gce(0.4, 100.0, 0.0, G, l0);
        assert!((m.gce(0.4, 100.0, deg(-3.0), G, l0) - flat * deg(-3.0).cos()).abs() <= 1e-12 * flat.abs());
        assert!(m.gce(0.4, 100.0, 0.0, G, l0) < m.gce(0.4, 100.0, deg(4.0), G, l0));
        assert_eq!(m.gce(0.0, 100.0, deg(4.0), G, l0), m.gce(0.01, 100.0, deg(4.0), G, l0));
        assert_eq!(m.gce(0.9, 100.0, deg(4.0), G, l0), m.gce(0.6, 100.0, deg(4.0), G, l0));
        // Above 19.2° G < 0 at mid concentrations: the gradient is clamped to 0.
        assert!(m.big_g(0.35, deg(20.0)) < 0.0);
        assert_eq!(m.gce(0.35, 100.0, deg(20.0), G, l0), 0.0);
        // e = 0.85: where F' > 0 (as G > 0) the raw gradient is positive → 0;
        // where |F'| < 1e-3 the floor −1e-3 is used.
        let m85 = Mixture { e: 0.85, ..m };
        let c_pos =
            (1..6000).map(|k| k as f64 * 1e-4).find(|&c| m85.big_f_prime(c) > F_PRIME_MIN).expect("F' > 0 somewhere");
        assert!(m85.big_g(c_pos, deg(4.0)) > 0.0);
        assert_eq!(m85.gce(c_pos, 100.0, deg(4.0), G, l0), 0.0);
        let c_flat = (1..60000)
            .map(|k| k as f64 * 1e-5)
            .find(|&c| m85.big_f_prime(c).abs() < F_PRIME_MIN)
            .expect("F' crosses 0");
        let want = (m.sigma - m.rho) * c_flat * m85.big_g(c_flat, deg(4.0)) * G * deg(4.0).cos() / (-F_PRIME_MIN * 1e6);
        assert!(want > -cap && want < 0.0);
        assert!((m85.gce(c_flat, 1e6, deg(4.0), G, l0) - want).abs() <= 1e-12 * want.abs());
    }

    /// MODEL.md §10.2: c = 0.4, γ̇ = 50 1/s, P_e = 100 Pa, d = 0.342 cm.
    #[test]
    fn effective_viscosity_matches_section_10_2() {
        let m = m2650();
        let ps = m.p_s(0.4, 100.0);
        let tau_y = ps * m.tan_phi;
        assert_digits(tau_y, "73.3478", "τ_y");
        assert_digits(m.f_d(0.4), "0.063310", "f_d(0.4)");
        assert_digits(m.f_f(0.4), "0.125796", "f_f(0.4)");
        let eta = m.eta_eff(50.0, 0.4, ps);
        assert_digits(eta * 50.0, "78.8774", "τ");
        assert_digits(eta, "1.57755", "η_eff");
        // Regularisation: γ̇ = 0 behaves as γ̇_ε; c is used at c_eff.
        assert_eq!(m.eta_eff(0.0, 0.4, ps), m.eta_eff(GAMMA_DOT_EPS, 0.4, ps));
        assert_eq!(m.eta_eff(50.0, 0.0, ps), m.eta_eff(50.0, 0.01, ps));
        assert_eq!(m.p_s(0.8, 100.0), 100.0);
    }

    /// MODEL.md §5.5 rigid-bed example, c = 0.349, σ/ρ = 2.65.
    #[test]
    fn rigid_bed_coefficients_match_section_5_5() {
        let m = m2650();
        assert_digits(m.alpha(0.349), "0.897294", "α(0.349)");
        assert_digits(m.f(0.349), "0.218332", "f(0.349)");
        assert_digits(m.f_d(0.349), "0.06050", "f_d(0.349)");
        assert_digits(m.f_f(0.349), "0.15784", "f_f(0.349)");
    }

    /// MODEL.md §5.3–5.4 equilibrium concentrations and the inverse slope.
    #[test]
    fn equilibrium_concentrations_match_sections_5_3_and_5_4() {
        let m = m2650();
        let m2640 = Mixture::seed_defaults(2640.0, 0.0014);
        assert_digits(m.c_bar_equilibrium(deg(18.0)), "0.41852", "c̄_e(18°)");
        assert_digits(m.c_bar_equilibrium(deg(15.0)), "0.30786", "c̄_e(15°)");
        assert_digits(m2640.c_bar_equilibrium(deg(15.0)), "0.30974", "c̄_e(15°, σ/ρ = 2.64)");
        assert_digits(m.c_bar_equilibrium(deg(4.0)), "0.05841", "c̄_e(4°)");
        assert_digits(m.c_bar_equilibrium_immature(deg(4.0)), "0.06808", "c̄_e immature (4°)");
        for t in [4.0, 15.0, 18.0] {
            let back = m.tan_theta_equilibrium(m.c_bar_equilibrium(deg(t)));
            assert!((back - deg(t).tan()).abs() <= 1e-14, "θ_e round trip at {t}°");
        }
        // §7.1: a saturated bed is stable below 21.6° (c̄_e reaches c* there).
        assert_digits(m.tan_theta_equilibrium(m.c_star).atan().to_degrees(), "21.6", "θ_e(c*)");
    }

    /// f shares one cube root of c between its two terms: the same bits as
    /// adding f_d and f_f, each with its own.
    #[test]
    fn f_is_f_d_plus_f_f_bit_for_bit() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        for k in 1..=7000 {
            let c = k as f64 * 1e-4 + 1e-7 * (k % 7) as f64;
            assert_eq!(m.f(c).to_bits(), (m.f_d(c) + m.f_f(c)).to_bits(), "c = {c}");
        }
    }

    /// What the viscosity hands on to gc_e changes no bit: with its own
    /// concentration's α and root, with another's (not used), or with `UNKNOWN`.
    #[test]
    fn gce_from_shared_factors_is_gce_bit_for_bit() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        let mut memo = GceMemo::default();
        for k in 0..=7000 {
            let c = k as f64 * 1e-4 + 1e-7 * (k % 7) as f64;
            let (pe, theta) = (10.0 + k as f64, deg(2.0 + (k % 15) as f64));
            let want = m.gce(c, pe, theta, G, 0.01).to_bits();
            let other = m.shared(c + 0.05);
            for known in [&m.shared(c), &other, &Shared::UNKNOWN] {
                assert_eq!(m.gce_memo(&mut memo, known, c, pe, theta, G, 0.01).to_bits(), want, "c = {c}");
            }
            // The factors from the shared ones are α and ρ f d² as `f` gives them.
            let ce = m.c_eff(c);
            let (a, dynamic) = m.viscosity_factors_of(&m.shared(c));
            assert_eq!(
                (a.to_bits(), dynamic.to_bits()),
                (m.alpha(ce).to_bits(), (m.rho * m.f(ce) * m.d * m.d).to_bits())
            );
        }
    }

    #[test]
    fn viscosity_factors_reproduce_eta_eff() {
        let m = Mixture::seed_defaults(2650.0, 0.00342);
        for &c in &[0.0, 0.005, 0.1, 0.349, 0.6, 0.7] {
            for &(g, pe) in &[(50.0, 100.0), (1e-9, 3.0), (300.0, 0.0)] {
                let (a, dynamic) = m.viscosity_factors(c);
                let gd: f64 = f64::max(g, GAMMA_DOT_EPS);
                let eta = a * pe * m.tan_phi / gd + dynamic * gd;
                let reference = m.eta_eff(g, c, m.p_s(c, pe));
                assert!((eta - reference).abs() <= 1e-13 * reference, "c {c}, γ̇ {g}: {eta} vs {reference}");
            }
        }
    }
}
