//! Runs a case with the 1D model (`scene.model = "1d"`, MODEL.md §9)
//! through the same engine contract as the particle model: the same
//! [`Start`] points and checkpoint store, stop requests, output cadence and
//! `Sink`, and the scene's gauges under the same series names
//! (`/series/<gauge>/q`, `q_s`, `c_t`, `c_v`, `/series/budget/…`), so
//! `show`, `series`, `export`, `plot` and `report` read a 1D case as they
//! read a particle case.
//!
//! The 1D gauges: a window gauge averages the cells whose centres lie in its
//! window (the nearest cell if none), q and q_s being the cell-centre means
//! of the face fluxes; a deposit gauge takes the deposit surface b + η of
//! the cells with η > 0 in its X/Z frame. `/profiles/one_d` holds the final
//! h(x), U(x), c̄(x), η(x) and b(x).

use std::time::Instant;

use super::course::Course;
use super::gauges::{self, Deposit};
use super::series::{always, Group, Names, Plan, Series, CLOCK};
use super::{
    case_attributes, Checkpointing, EngineError, Outcome, Progress, RunOptions, RunSummary, Start, StopReason,
};
use crate::checkpoint::{self, Accumulators, Checkpoint, WindowSums};
use crate::oned::OneD;
use crate::output::{AttrValue, Sink};
use crate::scene::config::{DepositGauge, SceneFile};
use crate::scene::Case;

/// A window gauge over cells: [first, last] cell and its sums since the
/// last sample (of Σ q, Σ q_s, Σ c̄h, Σ h over the cells).
#[derive(Clone, Debug)]
struct Window {
    name: String,
    cells: (usize, usize),
    acc: WindowSums,
}

/// The 1D model's observers: gauges, the budget's initial inventory.
pub struct Recorder {
    windows: Vec<Window>,
    deposits: Vec<Deposit>,
    initial: f64,
    front_origin: Option<f64>,
    l0: f64,
    last_dt: f64,
}

type G = Group<Recorder, OneD>;

/// The 1D model's `/series`, in row order: when each group is present,
/// its series, and how they are measured.
pub static SERIES: &[G] = &[
    G {
        present: always,
        names: Names::Fixed(CLOCK),
        measure: |r, m, row| row.extend([m.state.time, m.state.step as f64, r.last_dt]),
    },
    G {
        present: always,
        names: Names::Fixed(&[
            Series::real("u_max", "m/s", "largest face velocity |U|"),
            Series::real("total_fluid_volume", "m^2", "mixture volume per unit width in the domain, sum of h dx"),
            Series::real("front_position", "m", "frame x of the downstream face of the last cell deeper than h_dry"),
            Series::real("eroded_volume", "m^2", "bulk bed volume per unit width eroded so far (eta lost)"),
            Series::real("deposited_volume", "m^2", "bulk volume per unit width deposited so far (eta gained)"),
            Series::real(
                "sediment_volume",
                "m^2",
                "sediment volume per unit width in the flow and the bed, sum of (c h + c* eta) dx",
            ),
            Series::real("mobile_sediment_volume", "m^2", "sediment volume per unit width in the flow, sum of c h dx"),
            Series::real("c_max", "1", "largest depth-averaged concentration"),
            Series::count("clips", "round-off corrections so far (MODEL.md §9.5; by kind in /run)"),
        ]),
        measure: |_, m, row| {
            let (p, s) = (&m.params, &m.state);
            let t = &s.totals;
            let (mobile, bed) = (m.mobile_sediment(), m.bed_sediment());
            let c_max = (0..p.cells()).map(|i| m.c_bar(i)).fold(0.0, f64::max);
            let clips = s.clips.depth + s.clips.sediment + s.clips.concentration;
            row.extend([
                m.u_max(),
                m.volume(),
                m.front(),
                t.eroded * p.dx,
                t.deposited * p.dx,
                mobile + bed,
                mobile,
                c_max,
                clips as f64,
            ]);
        },
    },
    G {
        present: |f| f.scene.gauges.front.is_some(),
        names: Names::Fixed(&[Series::real(
            "front_x",
            "m",
            "surge front: front_position from the upstream inner wall",
        )]),
        measure: |r, m, row| row.push(r.front_origin.map_or(f64::NAN, |o| m.front() - o)),
    },
    G {
        present: |f| f.scene.outflow.is_some(),
        names: Names::Fixed(&[
            Series::real(
                "outflow_volume",
                "m^2",
                "mixture volume per unit width out through the downstream end so far",
            ),
            Series::real(
                "outflow_sediment_volume",
                "m^2",
                "sediment volume per unit width out through the downstream end so far",
            ),
        ]),
        measure: |_, m, row| row.extend([m.state.totals.outflow_volume, m.state.totals.outflow_sediment]),
    },
    G {
        present: |f| f.scene.inflow.is_some(),
        names: Names::Fixed(&[
            Series::real("inflow_volume", "m^2", "mixture volume per unit width in through the upstream end so far"),
            Series::real("inflow_discharge", "m^2/s", "inflow discharge per unit width q(t) at this time"),
        ]),
        measure: |_, m, row| {
            let q = m.params.inflow.as_ref().map_or(f64::NAN, |rule| rule.discharge(m.state.time));
            row.extend([m.state.totals.inflow_volume, q]);
        },
    },
    G {
        present: always,
        // q and q_s are the cell-centre means of the face fluxes over the window's cells.
        names: Names::PerWindow(gauges::WINDOW),
        measure: |r, m, row| {
            for w in &mut r.windows {
                let cells = (w.cells.1 - w.cells.0 + 1) as f64;
                row.extend(gauges::window_sample(&mut w.acc, cells, m.state.time));
            }
        },
    },
    G {
        present: always,
        names: Names::Fixed(gauges::BUDGET),
        measure: |r, m, row| {
            let (p, t) = (&m.params, &m.state.totals);
            let c_star = p.mixture.c_star;
            let volumes = [t.inflow_sediment, t.outflow_sediment, m.mobile_sediment(), m.bed_sediment()];
            let exchange = [c_star * t.deposited * p.dx, c_star * t.eroded * p.dx];
            row.extend(gauges::budget_sample(&mut r.initial, volumes, exchange));
        },
    },
];

/// The series a 1D case writes.
pub fn plan(f: &SceneFile) -> Plan<Recorder, OneD> {
    Plan::new(SERIES, f)
}

impl Recorder {
    fn new(f: &SceneFile, m: &OneD) -> Self {
        let s = &f.scene;
        let p = &m.params;
        let n = p.cells();
        let windows = s
            .gauges
            .window
            .iter()
            .map(|w| {
                let (x0, x1) = gauges::window_span(w, f);
                let inside: Vec<usize> = (0..n).filter(|&i| p.centre(i) >= x0 && p.centre(i) <= x1).collect();
                let cells = match (inside.first(), inside.last()) {
                    (Some(&a), Some(&b)) => (a, b),
                    _ => {
                        let k = (((0.5 * (x0 + x1) - p.x0) / p.dx).floor().max(0.0) as usize).min(n - 1);
                        (k, k)
                    }
                };
                Window { name: w.name.clone(), cells, acc: WindowSums::default() }
            })
            .collect();
        let deposits = s.gauges.deposit.iter().map(Deposit::new).collect();
        Recorder {
            windows,
            deposits,
            initial: f64::NAN,
            front_origin: s.gauges.front.as_ref().map(|g| g.origin_x),
            l0: s.spacing,
            last_dt: 0.0,
        }
    }

    fn note_step(&mut self, m: &OneD, dt: f64) {
        let s = &m.state;
        for w in &mut self.windows {
            let mut v = [0.0; 4];
            for i in w.cells.0..=w.cells.1 {
                v[0] += 0.5 * (s.q[i] + s.q[i + 1]);
                v[1] += 0.5 * (s.qs[i] + s.qs[i + 1]);
                v[2] += s.ch[i];
                v[3] += s.h[i];
            }
            gauges::window_add(&mut w.acc, v, dt);
        }
        let p = &m.params;
        for d in &mut self.deposits {
            let reached = |x| (0..p.cells()).any(|i| p.centre(i) >= x && s.h[i] >= p.dry_depth);
            d.note(s.time, reached, |g| deposit_surface(m, g, self.l0));
        }
        self.last_dt = dt;
    }

    /// What a checkpoint carries besides Δt of the last step (in
    /// `RunPosition::last_step`): the budget's initial inventory, the
    /// windows' integrals and arrivals, the deposits.
    fn save(&self) -> Accumulators {
        Accumulators {
            profile: None,
            windows: self.windows.iter().map(|w| w.acc).collect(),
            deposits: self.deposits.iter().map(|d| d.acc.clone()).collect(),
            budget_initial: Some(self.initial),
        }
    }

    fn restore(&mut self, last_step: Option<[f64; 3]>, a: &Accumulators) {
        self.last_dt = last_step.map_or(0.0, |s| s[0]);
        self.initial = a.budget_initial.unwrap_or(f64::NAN);
        // In scene order; a part the checkpoint lacks (only under --force) stays fresh.
        for (w, saved) in self.windows.iter_mut().zip(&a.windows) {
            w.acc = *saved;
        }
        for (d, saved) in self.deposits.iter_mut().zip(&a.deposits) {
            d.acc = saved.clone();
        }
    }

    fn run_attributes(&self) -> Vec<(String, AttrValue)> {
        gauges::arrival_attributes(self.windows.iter().map(|w| (w.name.as_str(), &w.acc)), &self.deposits)
    }

    fn profiles(&self, sink: &mut dyn Sink) -> Result<(), EngineError> {
        for (name, attrs, data) in self.deposits.iter().flat_map(|d| d.profiles(self.l0)) {
            sink.profile(&name, &attrs, &data)?;
        }
        Ok(())
    }
}

/// The deposit surface in the gauge's frame (X along the reach from its
/// origin, Z normal to it, m): per X bin of l0, the highest surface point
/// (x, b + η) of the cells with a deposit (η > 0); NaN where none.
pub fn deposit_surface(m: &OneD, g: &DepositGauge, l0: f64) -> Vec<f64> {
    let p = &m.params;
    let a = g.angle_deg.to_radians();
    let (t, n) = ([a.cos(), -a.sin()], [a.sin(), a.cos()]);
    let mut z = vec![f64::NAN; super::gauges::bins(g, l0)];
    for i in (0..p.cells()).filter(|&i| m.state.eta[i] > 0.0) {
        let (dx, dy) = (p.centre(i) - g.origin[0], p.bed[i] + m.state.eta[i] - g.origin[1]);
        let (xx, zz) = (dx * t[0] + dy * t[1], dx * n[0] + dy * n[1]);
        let k = ((xx - g.x_range[0]) / l0).floor();
        if k >= 0.0 && (k as usize) < z.len() {
            let slot = &mut z[k as usize];
            if slot.is_nan() || zz > *slot {
                *slot = zz;
            }
        }
    }
    z
}

/// The final state along x: `/profiles/one_d`.
fn final_profile(m: &OneD) -> (Vec<(String, AttrValue)>, Vec<crate::output::ProfileColumn>) {
    let p = &m.params;
    let n = p.cells();
    let attrs = vec![
        ("time".to_string(), AttrValue::Real(m.state.time)),
        ("dx".to_string(), AttrValue::Real(p.dx)),
        ("theta0_deg".to_string(), AttrValue::Real(p.theta0.to_degrees())),
    ];
    let data = vec![
        ("x".to_string(), "m", (0..n).map(|i| p.centre(i)).collect()),
        ("b".to_string(), "m", p.bed.clone()),
        ("eta".to_string(), "m", m.state.eta.clone()),
        ("h".to_string(), "m", m.state.h.clone()),
        ("U".to_string(), "m/s", (0..n).map(|i| m.centre_velocity(i)).collect()),
        ("c_bar".to_string(), "1", (0..n).map(|i| m.c_bar(i)).collect()),
    ];
    (attrs, data)
}

/// The 1D model of a case (validated at load, so the mapping succeeds).
pub fn model(case: &Case) -> Result<OneD, EngineError> {
    let (params, state) = crate::scene::one_d::build(&case.file)
        .map_err(|(field, message)| EngineError::Unmappable { file: case.source_path.clone(), field, message })?;
    Ok(OneD::new(params, state))
}

/// [`super::run`] for a 1D case.
pub fn run(
    case: &Case,
    start: Start,
    options: &RunOptions,
    sink: &mut dyn Sink,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunSummary, EngineError> {
    let started = Instant::now();
    let mut m = model(case)?;
    let plan = plan(&case.file);
    let columns = plan.columns();
    let mut attrs = case_attributes(case);
    attrs.push(("resolved.one_d.dx".into(), AttrValue::Real(m.params.dx)));
    attrs.push(("resolved.one_d.cells".into(), AttrValue::Int(m.params.cells() as i64)));
    attrs.push(("resolved.one_d.courant".into(), AttrValue::Real(m.params.courant)));
    attrs.push(("resolved.one_d.dry_depth".into(), AttrValue::Real(m.params.dry_depth)));
    sink.begin(columns, &attrs)?;
    let mut recorder = Recorder::new(&case.file, &m);
    let mut course = Course::new(case, options, columns.len(), started);
    let end_time = course.end_time();
    let mut outcome = Outcome::Completed;
    sink.keep_frames(None)?;
    match start {
        Start::Fresh => course.write(sink, plan.sample(&mut recorder, &m))?,
        Start::Resume { path, checkpoint } | Start::Finished { path, checkpoint } => {
            let Checkpoint { header, oned, series, .. } = *checkpoint;
            let Some(state) = oned else {
                return Err(EngineError::Mismatch {
                    path,
                    what: "holds a particle state, this case runs the 1D model".into(),
                });
            };
            if header.run.columns as usize != columns.len() || state.h.len() != m.params.cells() {
                return Err(EngineError::Mismatch {
                    path,
                    what: format!(
                        "holds {} series over {} cells, this case writes {} over {}",
                        header.run.columns,
                        state.h.len(),
                        columns.len(),
                        m.params.cells()
                    ),
                });
            }
            tracing::info!("resuming from {} (step {}, t = {} s)", path.display(), header.step, header.time);
            course.resume(sink, &header, series)?;
            recorder.restore(header.run.last_step, &header.run.accumulators);
            m.state = state;
        }
    }
    let save = |m: &OneD, recorder: &Recorder, course: &Course, end: Option<&Outcome>| -> Result<_, EngineError> {
        let Some(c): Option<&Checkpointing> = options.checkpoints.as_ref() else {
            return Ok(None);
        };
        let t0 = Instant::now();
        let end = end.map(|o| match o {
            Outcome::DivergedCell(d) => d.to_string(),
            _ => "completed".into(),
        });
        let position = course.position(c, (Vec::new(), Some([recorder.last_dt, 0.0, 0.0]), recorder.save()), end);
        let bytes = checkpoint::encode_oned(&m.state, &position, &course.rows, &c.case_id, c.policy.zstd_level);
        Ok(Some(c.store.write(m.state.step, &bytes, c.policy.keep, t0)?))
    };

    while outcome == Outcome::Completed && !course.at_end(m.state.time) {
        match m.step() {
            Ok(r) => recorder.note_step(&m, r.dt),
            Err(d) => {
                tracing::info!("{d}");
                outcome = Outcome::DivergedCell(d);
                break;
            }
        }
        let t = m.state.time;
        if course.sample_due(t) {
            course.sampled(sink, plan.sample(&mut recorder, &m), t)?;
            progress(Progress { time: t, end_time, steps: m.state.step });
        }
        if let Some(reason) = options.control.requested() {
            if reason != StopReason::LeaseLost {
                let written = save(&m, &recorder, &course, None)?;
                course.checkpointed(written, m.state.step, false);
            }
            outcome = Outcome::Stopped(reason);
            break;
        }
        if course.checkpoint_due(m.state.step, t) {
            let written = save(&m, &recorder, &course, None)?;
            course.checkpointed(written, m.state.step, true);
        }
    }
    let empty = crate::sim::particles::Particles::default();
    if let Outcome::Stopped(reason) = outcome {
        if reason != StopReason::LeaseLost {
            sink.finish(&Course::interrupted(m.state.step, m.state.time), &empty)?;
        }
        return Ok(course.summary(outcome, m.state.step, m.state.time));
    }
    if matches!(outcome, Outcome::DivergedCell(_)) && m.state.step > 0 {
        // The failed state as a last row, so the series show how it went.
        course.write(sink, plan.sample(&mut recorder, &m))?;
    }
    let written = save(&m, &recorder, &course, Some(&outcome))?;
    course.checkpointed(written, m.state.step, false);
    let clips = m.state.clips;
    let mut run = course.ended(matches!(outcome, Outcome::DivergedCell(_)), m.state.step, m.state.time);
    run.extend([
        ("model".into(), AttrValue::Text("1d".into())),
        ("cells".into(), AttrValue::Int(m.params.cells() as i64)),
        ("resumed".into(), AttrValue::Int(course.resumed_from.is_some() as i64)),
        ("clips_depth".into(), AttrValue::Int(clips.depth as i64)),
        ("clips_sediment".into(), AttrValue::Int(clips.sediment as i64)),
        ("clips_concentration".into(), AttrValue::Int(clips.concentration as i64)),
    ]);
    if let Outcome::DivergedCell(d) = &outcome {
        run.push(("message".into(), AttrValue::Text(d.to_string())));
        run.push(("diverged_check".into(), AttrValue::Text(d.check.code().into())));
        run.push(("diverged_step".into(), AttrValue::Int(d.step as i64)));
        run.push(("diverged_time".into(), AttrValue::Real(d.time)));
        run.push(("diverged_cell".into(), AttrValue::Int(d.cell as i64)));
        run.push(("diverged_x".into(), AttrValue::Real(d.x)));
    }
    if clips.depth + clips.sediment + clips.concentration > 0 {
        tracing::info!(
            "1D clips of round-off: {} depth, {} sediment, {} concentration",
            clips.depth,
            clips.sediment,
            clips.concentration
        );
    }
    let (attrs, data) = final_profile(&m);
    sink.profile("one_d", &attrs, &data)?;
    recorder.profiles(sink)?;
    run.extend(recorder.run_attributes());
    sink.finish(&run, &empty)?;
    Ok(course.summary(outcome, m.state.step, m.state.time))
}
