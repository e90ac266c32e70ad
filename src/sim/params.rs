//! Resolved solver parameters: how the scene is simulated (MODEL.md §0–2).
//! Everything in SI units; radii already multiplied by l0.

use super::egashira::Mixture;
use super::kernel::{lattice_constants, LatticeConstants};
use super::neighbors::SearchMethod;

/// Where particles leave at a free overfall (m): past `x_end` + 3 l0, or
/// below `bed_y` − 10 l0 (MODEL.md §8.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutflowRule {
    pub x_end: f64,
    pub bed_y: f64,
}

/// Inflow through a buffer at the upstream end (MODEL.md §8.1). Positions
/// and lengths in m, the hydrograph as (t s, q m²/s) pairs in ascending t.
#[derive(Clone, Debug, PartialEq)]
pub struct InflowRule {
    /// The bed surface at the buffer's upstream face.
    pub start: [f64; 2],
    /// Unit vector downstream along the bed, and the bed normal (up).
    pub tangent: [f64; 2],
    pub normal: [f64; 2],
    /// Particles per column, n_col.
    pub columns: u32,
    /// Buffer length L_b (m).
    pub buffer_length: f64,
    /// c_in.
    pub concentration: f64,
    pub hydrograph: Vec<[f64; 2]>,
}

/// Parameters of the explicit MPS scheme, fixed for a run.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverParams {
    /// Particle spacing l0 (m).
    pub l0: f64,
    /// Influence radius of number density and gradient r_e^n (m).
    pub re_n: f64,
    /// Influence radius of the Laplacian r_e^L (m).
    pub re_lap: f64,
    /// Lattice constants at `re_n` (n0) and at `re_lap` (n0_L, λ).
    pub lattice_n: LatticeConstants,
    pub lattice_lap: LatticeConstants,
    /// Gravity (m/s²).
    pub gravity: [f64; 2],
    /// Kinematic viscosity of water ν_w (m²/s).
    pub nu: f64,
    /// Courant number C_u = u_max Δt / l0 (seed eq. S2).
    pub courant: f64,
    /// u_max / c_s (seed eq. S3), 0.2.
    pub mach: f64,
    /// Lower bound of the reference speed u_floor = √(2 g H_ref) (m/s).
    pub u_floor: f64,
    /// Acoustic limit Δt ≤ C_ac l0 / c_s.
    pub acoustic_courant: f64,
    /// Viscous limit Δt ≤ α_v l0² / ν_max.
    pub viscous_number: f64,
    /// Body-force limit Δt ≤ C_a √(l0 / a_max).
    pub body_force_number: f64,
    /// User ceiling on Δt (s).
    pub dt_max: f64,
    /// Free-surface threshold β on n/n0.
    pub beta: f64,
    /// Artificial viscosity coefficient α: ν_art = α c_s l0.
    pub artificial_viscosity: f64,
    /// Collision model (MODEL.md §1.4): on/off, distance (m), restitution.
    pub collision: bool,
    pub collision_distance: f64,
    pub collision_restitution: f64,
    /// Verlet skin of the neighbour lists (m).
    pub skin: f64,
    pub search: SearchMethod,
    /// Steps between spatial reorderings of the particle arrays (0: never).
    pub reorder_interval: u64,
    /// Velocity damping factor per step applied while t < settle_time (s).
    pub settle_time: f64,
    pub settle_damping: f64,
    /// Speed above which the run is declared diverged (m/s).
    pub max_speed: f64,
    /// Domain box (m): a fluid particle outside it stops the run.
    pub domain_min: [f64; 2],
    pub domain_max: [f64; 2],
    /// Period of x (m): the domain wraps from domain_max[0] to domain_min[0]
    /// (0: not periodic).
    pub period: f64,
    /// The debris-flow stages that run (MODEL.md §4, §6); water scenes run neither.
    pub rheology: bool,
    pub transfer: bool,
    /// Constitutive parameters of the mixture (used only by the debris stages).
    pub mixture: Mixture,
    /// Relaxation factor K of the concentration transfer, T = K Δt.
    pub relaxation_k: f64,
    /// Fixed viscosity cap ν_max (m²/s); None: slaved to the step (MODEL.md §4.6).
    pub nu_max: Option<f64>,
    /// Deposition and erosion (MODEL.md §7): MOBILE ↔ STATIC transitions.
    pub deposition_erosion: bool,
    /// u_stop (m/s) of the stopping rule (§7.2).
    pub stop_speed: f64,
    /// δ_h of the mobilisation rule (§7.3).
    pub erosion_hysteresis: f64,
    /// Erosion limited to Egashira's rate by a per-strip clock (§7.3, revised).
    pub erosion_clock: bool,
    /// Free overfall (MODEL.md §8.2), if the scene has one.
    pub outflow: Option<OutflowRule>,
    /// Inflow at the upstream end (MODEL.md §8.1).
    pub inflow: Option<InflowRule>,
    /// Bed angle θ (rad) of the frame for the column analysis and the
    /// equilibrium gradient: the slope of a slope-aligned frame, 0 otherwise.
    pub slope: f64,
    /// The active set (`stages::active`): deep fixed particles (walls,
    /// dummies, STATIC bed far from the flow) get no neighbour list and are
    /// skipped by the per-particle stages. Speed only:
    /// the results are the same bits either way.
    pub active_set: bool,
}

impl SolverParams {
    /// Whether steps keep a cache of what depends only on the fixed particles
    /// (`sim::static_bed`): with the rheology or with deposition and erosion.
    pub fn keeps_fixed_bed(&self) -> bool {
        self.rheology || self.deposition_erosion
    }

    /// Reference number density n0 at r_e^n.
    pub fn n0(&self) -> f64 {
        self.lattice_n.n0
    }

    /// The Laplacian prefactor 2·dim / (λ n0_L) (1/m²).
    pub fn laplacian_coefficient(&self) -> f64 {
        4.0 / (self.lattice_lap.lambda * self.lattice_lap.n0)
    }

    /// The gradient prefactor dim / n0.
    pub fn gradient_coefficient(&self) -> f64 {
        2.0 / self.lattice_n.n0
    }

    /// Water parameters on a lattice of spacing `l0` with MODEL.md's
    /// defaults; used by unit tests and as the base of a resolved scene.
    pub fn water(l0: f64, reference_depth: f64) -> Self {
        let re_n = 2.1 * l0;
        let re_lap = 4.0 * l0;
        let g = 9.81;
        let u_floor = (2.0 * g * reference_depth).sqrt();
        SolverParams {
            l0,
            re_n,
            re_lap,
            lattice_n: lattice_constants(re_n, l0),
            lattice_lap: lattice_constants(re_lap, l0),
            gravity: [0.0, -g],
            nu: 1.0e-6,
            courant: 0.05,
            mach: 0.2,
            u_floor,
            acoustic_courant: 0.4,
            viscous_number: 0.2,
            body_force_number: 0.25,
            dt_max: 1.0e-3,
            beta: 0.97,
            artificial_viscosity: 0.01,
            collision: true,
            collision_distance: 0.85 * l0,
            collision_restitution: 0.2,
            skin: 0.4 * l0,
            search: SearchMethod::Cells,
            reorder_interval: 100,
            settle_time: 0.0,
            settle_damping: 1.0,
            max_speed: 10.0 * u_floor,
            domain_min: [-1.0e3, -1.0e3],
            domain_max: [f64::MAX, f64::MAX],
            period: 0.0,
            rheology: false,
            transfer: false,
            mixture: Mixture::seed_defaults(2650.0, 0.00342),
            relaxation_k: 5.0,
            nu_max: None,
            deposition_erosion: false,
            stop_speed: 0.1 * (g * l0).sqrt(),
            erosion_hysteresis: 0.02,
            erosion_clock: true,
            outflow: None,
            inflow: None,
            slope: 0.0,
            active_set: false,
        }
    }
}
