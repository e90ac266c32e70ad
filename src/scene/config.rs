//! The scene file as written: what is simulated (`[scene]`) and how
//! (`[solver]`). All values in SI units. Every field is reachable by a dotted
//! path (`scene.spacing`, `solver.courant`, `scene.walls.0.points`) for
//! `mpsdf run --set` and campaign sweeps.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::sim::geometry::Side;

/// A whole scene file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub scene: Scene,
    pub solver: SolverConfig,
}

/// Geometry, material and initial fluid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Short name, used in labels and output metadata.
    #[schemars(length(min = 1))]
    pub name: String,
    /// Particle spacing l0 (m).
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub spacing: f64,
    /// Gravity vector (m/s²).
    #[serde(default = "default_gravity")]
    #[serde(deserialize_with = "exact_pair")]
    pub gravity: [f64; 2],
    /// A point of the particle lattice is `lattice_origin + (i + ½, j + ½)·l0` (m).
    #[serde(default)]
    #[serde(deserialize_with = "exact_pair")]
    pub lattice_origin: [f64; 2],
    /// Box that fluid particles must stay in (m); leaving it stops the run.
    pub domain: Domain,
    /// Layers of dummy particles behind the wall particle layer.
    #[serde(default = "default_dummy_layers")]
    #[schemars(range(max = 8))]
    pub dummy_layers: u32,
    #[schemars(description = "Fluid material (the table is required; its fields have defaults).")]
    pub material: Material,
    /// Wall surfaces as polylines.
    #[serde(default)]
    pub walls: Vec<Wall>,
    /// Rectangular blocks filled with fluid particles at t = 0.
    #[serde(default)]
    pub fluid: Vec<FluidBlock>,
    #[serde(default)]
    #[schemars(description = "Measurements declared by the scene (optional).")]
    pub gauges: Gauges,
    /// Which physics the scene needs (MODEL.md §4–7); water-only scenes run none of the debris stages.
    #[serde(default)]
    pub physics: Physics,
    /// Bed slope θ (degrees) of a slope-aligned frame: x runs down the slope,
    /// y along the bed normal, and gravity becomes |g| (sin θ, −cos θ).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slope_deg: Option<f64>,
    /// The domain wraps in x: a particle leaving at domain.max[0] enters at
    /// domain.min[0] (periodic uniform-flow tests, MODEL.md §10.5).
    #[serde(default)]
    pub periodic: bool,
    /// Free overfall at the downstream end (MODEL.md §8.2): particles past it leave the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outflow: Option<Outflow>,
    /// Inflow of a discharge q and concentration c_in at the upstream end (MODEL.md §8.1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inflow: Option<Inflow>,
    /// Which model runs the scene: `mps` (the particle model, default) or
    /// `1d` (the depth-averaged comparison model of MODEL.md §9). Absent
    /// from the canonical form when `mps`, so existing case ids stay.
    #[serde(default, skip_serializing_if = "Model::is_mps")]
    pub model: Model,
    /// Settings of the 1D model (`scene.model = "1d"`); unset: the defaults.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub one_d: Option<OneDConfig>,
}

/// The model that runs a scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub enum Model {
    /// The MPS-DF particle model (MODEL.md §1–8).
    #[default]
    #[serde(rename = "mps")]
    Mps,
    /// The 1D depth-averaged model ("1d-sim", MODEL.md §9).
    #[serde(rename = "1d")]
    OneD,
}

impl Model {
    pub fn is_mps(&self) -> bool {
        *self == Model::Mps
    }

    pub fn name(self) -> &'static str {
        match self {
            Model::Mps => "mps",
            Model::OneD => "1d",
        }
    }
}

/// The 1D model's own settings (MODEL.md §9.5). The bed, the erodible
/// layer, the initial flow, inflow, material and gauges come from the rest
/// of the scene.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OneDConfig {
    /// Cell size Δx along the frame x (m); unset: l0 (`scene.spacing`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub dx: Option<f64>,
    /// C_1D of Δt = C_1D Δx / max(|U| + √(g h cos θ0)); unset: 0.2 (MODEL.md §9.5).
    /// The seed's speed comparison uses the scene's C_u.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0), range(max = 1))]
    pub courant: Option<f64>,
    /// h_dry (m): faces between two cells shallower than this carry no flow;
    /// unset: the grain diameter d for debris scenes (MODEL.md §9.5), 1e-9 m for water.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub dry_depth: Option<f64>,
    /// Bed resistance (MODEL.md §9.2); false: frictionless (the dam-break
    /// references of Ritter and Stoker). Unset: true.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<bool>,
    /// Angle θ_w of the erosion velocity E = U tan(θ_w − θ_e) (MODEL.md
    /// §9.3, §12 item 7): `bed` (the bed surface b + η, default) or
    /// `surface` (the flow surface b + η + h, as DFSS).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub erosion_slope: Option<ErosionSlope>,
}

/// Which surface sets θ_w of the 1D erosion velocity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ErosionSlope {
    Bed,
    Surface,
}

/// Inflow through a buffer (MODEL.md §8.1): columns of `columns` particles
/// enter at the buffer's upstream face at U_in = q / (n_col l0) along the
/// bed, move rigidly through a buffer of `buffer_length` l0, and are free
/// once past it. The volume rate is exactly q.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Inflow {
    /// The bed surface at the buffer's upstream face (m): where the upstream
    /// end wall meets the bed.
    #[serde(deserialize_with = "exact_pair")]
    pub start: [f64; 2],
    /// Angle of the bed at the inlet in the frame (degrees, falling toward
    /// +x): the flow enters along (cos a, −sin a). 0 in a slope-aligned frame.
    #[serde(default)]
    pub bed_angle_deg: f64,
    /// Constant discharge per unit width q (m²/s); give this or `hydrograph`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub discharge: Option<f64>,
    /// q(t) as [t (s), q (m²/s)] pairs with ascending t, linear in between,
    /// held at the end values outside; give this or `discharge`.
    #[serde(default, skip_serializing_if = "Vec::is_empty", deserialize_with = "exact_pairs")]
    pub hydrograph: Vec<[f64; 2]>,
    /// Inflow sediment concentration c_in (0 ≤ c_in ≤ c*).
    pub concentration: f64,
    /// Particles per column n_col = round(h_u / l0), h_u the uniform depth for q.
    #[schemars(range(min = 1))]
    pub columns: u32,
    /// Buffer length L_b along the bed, in multiples of l0.
    #[serde(default = "default_buffer_length")]
    pub buffer_length: f64,
}

/// Free overfall (MODEL.md §8.2): the bed ends at `x_end`; a mobile particle
/// is removed once x > x_end + 3 l0, or x > x_end and y < bed_y − 10 l0, and what it
/// carried (volume, sediment, mass, momentum) is added to the outflow totals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Outflow {
    /// x of the downstream end of the bed (m).
    pub x_end: f64,
    /// Bed height at `x_end` (m).
    pub bed_y: f64,
}

/// The debris-flow stages a scene turns on.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Physics {
    /// Egashira's constitutive law as a per-particle viscosity (MODEL.md §4).
    #[serde(default)]
    pub rheology: bool,
    /// Concentration transfer toward the equilibrium gradient with T = K Δt (MODEL.md §6).
    #[serde(default)]
    pub transfer: bool,
    /// Deposition and erosion (MODEL.md §7): mobile debris particles stop
    /// (become STATIC) below yield, static ones are mobilised above it at the
    /// erosion rate. Needs `rheology`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub deposition_erosion: bool,
}

/// An axis-aligned box (m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    #[serde(deserialize_with = "exact_pair")]
    #[schemars(description = "Lower-left corner [x, y] (m).")]
    pub min: [f64; 2],
    #[serde(deserialize_with = "exact_pair")]
    #[schemars(description = "Upper-right corner [x, y] (m).")]
    pub max: [f64; 2],
}

/// Fluid material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Water density ρ (kg/m³).
    #[serde(default = "default_density")]
    pub density: f64,
    /// Water kinematic viscosity ν (m²/s).
    #[serde(default = "default_viscosity")]
    pub viscosity: f64,
    /// Grain density σ (kg/m³); particle density ρ + (σ − ρ) c.
    #[serde(default = "default_sediment_density")]
    pub sediment_density: f64,
    /// Internal friction angle φs (degrees).
    #[serde(default = "default_friction_angle")]
    pub friction_angle: f64,
    /// Packed-bed concentration c*.
    #[serde(default = "default_packed")]
    pub packed_concentration: f64,
    /// Restitution coefficient e of the grains.
    #[serde(default = "default_restitution")]
    pub restitution: f64,
    /// Grain diameter d (m).
    #[serde(default = "default_grain_diameter")]
    pub grain_diameter: f64,
    /// Collision coefficient k_g of Egashira's law.
    #[serde(default = "default_k_g")]
    pub collision_coefficient: f64,
    /// Fluid-turbulence (mixing-length) coefficient k_f.
    #[serde(default = "default_k_f")]
    pub turbulence_coefficient: f64,
    /// c_min: the constitutive functions are evaluated at max(c, c_min) (MODEL.md §4.7).
    #[serde(default = "default_c_min")]
    pub min_concentration: f64,
}

/// One wall surface. The wall particle layer lies half a spacing behind the
/// surface, so fluid volume (l0² per particle) fills exactly up to it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Wall {
    /// Vertices (m); a bed with slope breaks is one polyline.
    #[serde(deserialize_with = "exact_pairs")]
    pub points: Vec<[f64; 2]>,
    /// Side of the walking direction (first → last vertex) where the fluid is.
    #[serde(default)]
    #[schemars(schema_with = "side_schema")]
    pub fluid_side: Side,
}

/// A rectangle of fluid (m), filled with lattice points strictly inside it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FluidBlock {
    #[serde(deserialize_with = "exact_pair")]
    #[schemars(description = "Lower-left corner [x, y] (m).")]
    pub min: [f64; 2],
    #[serde(deserialize_with = "exact_pair")]
    #[schemars(description = "Upper-right corner [x, y] (m).")]
    pub max: [f64; 2],
    /// Initial sediment volume concentration c (0 ≤ c ≤ c*).
    #[serde(default)]
    pub concentration: f64,
    /// The block is a bed at rest: STATIC particles (MODEL.md §7.4; an
    /// erodible bed is `concentration = c*`).
    #[serde(default, rename = "static")]
    pub is_static: bool,
    /// Initial velocity (m/s).
    #[serde(default)]
    #[serde(deserialize_with = "exact_pair")]
    pub velocity: [f64; 2],
}

/// Measurements declared by the scene.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Gauges {
    pub front: Option<FrontGauge>,
    /// Time-averaged profile across the flow (uniform-flow tests, MODEL.md §10.5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<ProfileGauge>,
    /// Measurement windows at sections (MODEL.md §8.5): series `<name>/q`, `q_s`, `c_t`, `c_v`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub window: Vec<WindowGauge>,
    /// Deposit profiles at set times after the flow reaches a section.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub deposit: Vec<DepositGauge>,
}

/// A measurement window (MODEL.md §8.5): the mobile particles with
/// x_end − length ≤ x ≤ x_end (frame x). Per output interval it gives
/// q = Σ l0² u_x / length and q_s = Σ l0² c u_x / length (m²/s), averaged over
/// every step of the interval, c_t = ∫q_s / ∫q and c_v = ∫Σ c l0² / ∫Σ l0².
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WindowGauge {
    /// Series group name under `/series` (letters, digits, `_`, `-`).
    #[schemars(length(min = 1))]
    pub name: String,
    /// Downstream end of the window, frame x (m); unset: `scene.outflow.x_end`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_end: Option<f64>,
    /// Window length along frame x (m); unset: 0.02 m horizontal, i.e.
    /// 0.02 / cos θ in a slope-aligned frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length: Option<f64>,
}

/// Deposit profiles (the seed's figure 3): the top of the STATIC particles
/// in a frame X along a reach (from `origin`, falling at `angle_deg`) and Z
/// normal to it, per bin of l0 in X, at each of `times` after the first
/// mobile particle reaches frame x ≥ `arrival_x`. Written to
/// `/profiles/<name>/<k>/` (X, Z in m; attributes time, after_arrival).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DepositGauge {
    #[schemars(length(min = 1))]
    pub name: String,
    /// Section (frame x, m) whose first arrival starts the clock.
    pub arrival_x: f64,
    /// Times after arrival (s).
    pub times: Vec<f64>,
    /// Origin of the X/Z frame (m), e.g. the slope break on the bed surface.
    #[serde(deserialize_with = "exact_pair")]
    pub origin: [f64; 2],
    /// Angle of the X axis (degrees, falling toward +x), e.g. the downstream slope.
    #[serde(default)]
    pub angle_deg: f64,
    /// X range of the profile (m).
    #[serde(deserialize_with = "exact_pair")]
    pub x_range: [f64; 2],
}

/// Steady profile of a layer over a bed: bins of height above the no-slip
/// line, averaged over every output sample from `start_time` to the end,
/// written to `/profiles/steady/` (z, c, u) with the flow depth as attribute.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ProfileGauge {
    /// Height y (m) of the no-slip line (the bed surface); z = y − bed.
    pub bed: f64,
    /// Simulated time (s) from which samples are averaged.
    pub start_time: f64,
    /// Bin height in multiples of l0.
    #[serde(default = "default_profile_bin")]
    pub bin: f64,
}

/// Surge-front position: the largest x − origin_x (m) of the centres of
/// fluid particles within `band` of the floor that have at least
/// `min_fluid_neighbours` fluid neighbours within r_e^n (MODEL.md §10.4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FrontGauge {
    /// x of the upstream inner wall surface (m).
    pub origin_x: f64,
    /// y of the floor surface (m).
    pub floor_y: f64,
    /// Height of the band above the floor, in multiples of l0.
    #[serde(default = "default_front_band")]
    pub band: f64,
    #[serde(default = "default_front_neighbours")]
    #[schemars(description = "Fluid neighbours within r_e^n a particle needs to count (so splashes do not).")]
    pub min_fluid_neighbours: usize,
}

/// How the scene is simulated (MODEL.md §2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// Courant number C_u = u_max Δt / l0 (seed eq. S2), in (0, 1].
    #[schemars(extend("exclusiveMinimum" = 0), range(max = 1))]
    pub courant: f64,
    /// Simulated end time (s).
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub end_time: f64,
    /// Interval between output samples (s).
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub output_interval: f64,
    /// u_max / c_s (seed eq. S3).
    #[serde(default = "default_mach")]
    pub sound_speed_ratio: f64,
    /// H_ref (m) of the sound-speed floor √(2 g H_ref); default: the tallest fluid block.
    #[serde(default)]
    pub reference_depth: Option<f64>,
    /// C_ac of the acoustic limit Δt ≤ C_ac l0 / c_s.
    #[serde(default = "default_acoustic")]
    pub acoustic_courant: f64,
    /// α_v of the viscous limit Δt ≤ α_v l0² / ν.
    #[serde(default = "default_viscous")]
    pub viscous_number: f64,
    /// C_a of the body-force limit Δt ≤ C_a √(l0 / a_max).
    #[serde(default = "default_body_force")]
    pub body_force_number: f64,
    /// Ceiling on Δt (s).
    #[serde(default = "default_dt_max")]
    pub max_dt: f64,
    /// Free-surface threshold β on n / n0.
    #[serde(default = "default_beta")]
    pub free_surface_beta: f64,
    /// α of the artificial viscosity ν_art = α c_s l0 (MODEL.md §2.1); 0 turns it off.
    #[serde(default = "default_artificial_viscosity")]
    pub artificial_viscosity: f64,
    /// Influence radius of number density and gradient, in l0.
    #[serde(default = "default_re_n")]
    pub radius_density: f64,
    /// Influence radius of the Laplacian, in l0.
    #[serde(default = "default_re_lap")]
    pub radius_laplacian: f64,
    /// Particle collision model (MODEL.md §1.4).
    #[serde(default = "default_true")]
    pub collision: bool,
    /// Collision distance, in l0.
    #[serde(default = "default_collision_distance")]
    pub collision_distance: f64,
    /// Collision restitution coefficient.
    #[serde(default = "default_collision_restitution")]
    pub collision_restitution: f64,
    /// Verlet skin of the neighbour lists, in l0 (speed only; results do not depend on it).
    #[serde(default = "default_skin")]
    pub neighbor_skin: f64,
    /// Steps between spatial reorderings of the particle arrays, for memory
    /// locality (0: never). Changes the summation order, so results depend on it bitwise.
    #[serde(default = "default_reorder")]
    pub reorder_interval: u64,
    /// Velocity damping u ← f·u per step while t < settle_time (s).
    #[serde(default)]
    pub settle_time: f64,
    #[serde(default = "default_settle_damping")]
    #[schemars(description = "Factor f of the settling damping u ← f·u per step, in (0, 1].")]
    pub settle_damping: f64,
    /// Relaxation factor K of the concentration transfer, T = K Δt (seed eq. S6); at least 2.
    #[serde(default = "default_relaxation_k")]
    pub relaxation_k: f64,
    /// Fixed cap ν_max (m²/s) of the debris viscosity; unset: slaved to the step,
    /// ν_max = α_v l0²/Δt (MODEL.md §4.6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_viscosity: Option<f64>,
    /// Stopping speed u_stop (m/s) of the deposition rule (MODEL.md §7.2);
    /// unset: 0.1 √(g l0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_speed: Option<f64>,
    /// Hysteresis δ_h of mobilisation, τ_drive > (1 + δ_h) τ_res (MODEL.md §7.3); unset: 0.02.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub erosion_hysteresis: Option<f64>,
    /// Limit erosion to Egashira's rate E = U tan(θ − θ_e) with a per-strip
    /// clock (MODEL.md §7.3, revised); false mobilises every exposed bed
    /// particle above yield at once. Unset: true.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub erosion_clock: Option<bool>,
    /// Speed (m/s) above which the run is declared diverged; default 10·√(2 g H_ref).
    #[serde(default)]
    pub max_speed: Option<f64>,
    /// Active set: STATIC particles with no mobile particle within
    /// r_e^L + r_e^n + skin (deep in a bed) get no neighbour list and no
    /// per-particle work. Speed only: results are the same bits either way.
    /// Unset: on if the scene has a static block, else off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_set: Option<bool>,
    /// Interval (s) between particle frames in `DIR/frames.h5` (x, y, u, c,
    /// kind, id at t = 0 and at each multiple); unset: no frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub snapshot_interval: Option<f64>,
}

/// `sim::geometry::Side` as written (`sim` stays free of schema derives).
fn side_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
    schemars::json_schema!({ "type": "string", "enum": ["left", "right"] })
}

/// A point or vector: exactly two numbers (a third is an error, not dropped).
fn exact_pair<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    <[f64; 2]>::try_from(v.as_slice())
        .map_err(|_| serde::de::Error::custom(format!("expected two numbers [x, y], got {}", v.len())))
}

fn exact_pairs<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<[f64; 2]>, D::Error> {
    let v = Vec::<Vec<f64>>::deserialize(d)?;
    v.iter()
        .enumerate()
        .map(|(k, p)| {
            <[f64; 2]>::try_from(p.as_slice()).map_err(|_| {
                serde::de::Error::custom(format!("point {k}: expected two numbers [x, y], got {}", p.len()))
            })
        })
        .collect()
}

fn default_gravity() -> [f64; 2] {
    [0.0, -9.81]
}
fn default_dummy_layers() -> u32 {
    2
}
fn default_density() -> f64 {
    1000.0
}
fn default_viscosity() -> f64 {
    1.0e-6
}
fn default_front_band() -> f64 {
    2.0
}
fn default_front_neighbours() -> usize {
    3
}
fn default_mach() -> f64 {
    0.2
}
fn default_acoustic() -> f64 {
    0.4
}
fn default_viscous() -> f64 {
    0.2
}
fn default_body_force() -> f64 {
    0.25
}
fn default_dt_max() -> f64 {
    1.0e-3
}
fn default_beta() -> f64 {
    0.97
}
fn default_artificial_viscosity() -> f64 {
    0.01
}
fn default_re_n() -> f64 {
    2.1
}
fn default_re_lap() -> f64 {
    4.0
}
fn default_true() -> bool {
    true
}
fn default_collision_distance() -> f64 {
    0.85
}
fn default_collision_restitution() -> f64 {
    0.2
}
fn default_skin() -> f64 {
    0.4
}
fn default_settle_damping() -> f64 {
    0.99
}
fn default_reorder() -> u64 {
    100
}
fn default_sediment_density() -> f64 {
    2650.0
}
fn default_friction_angle() -> f64 {
    38.5
}
fn default_packed() -> f64 {
    0.6
}
fn default_restitution() -> f64 {
    0.78
}
fn default_grain_diameter() -> f64 {
    0.00342
}
fn default_k_g() -> f64 {
    0.0828
}
fn default_k_f() -> f64 {
    0.16
}
fn default_c_min() -> f64 {
    0.01
}
fn default_relaxation_k() -> f64 {
    5.0
}
fn default_buffer_length() -> f64 {
    5.0
}
fn default_profile_bin() -> f64 {
    1.0
}
