//! `mpsdf snapshot FILE|DIR|CASE_ID --time T [--color concentration|speed]
//! [--out F.png]`: draws the particle frame nearest T from `frames.h5`
//! beside the results file (written when the scene sets
//! `solver.snapshot_interval`); `--list` prints the frame times.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};

use super::export_cmd::{number, Target};
use crate::output::frames::{frame_times, frames_path, nearest_frame, read_frame, Frame, FILE_NAME};
use crate::output::hdf5::{case_real, case_text};
use crate::plot::{render_particles, ParticleField};
use crate::sim::particles::Kind;

/// What the colour shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Color {
    /// Sediment concentration c, from 0 to the packed concentration c*.
    Concentration,
    /// Speed |u| (m/s), from 0 to the fastest particle drawn.
    Speed,
}

impl Color {
    fn name(self) -> &'static str {
        match self {
            Color::Concentration => "concentration",
            Color::Speed => "speed",
        }
    }
}

#[derive(Args, Debug)]
pub struct SnapshotArgs {
    #[command(flatten)]
    target: Target,
    /// Simulated time (s): the frame nearest it is drawn.
    #[arg(long, required_unless_present = "list")]
    time: Option<f64>,
    /// Colour by concentration or by speed.
    #[arg(long, value_enum, default_value_t = Color::Concentration)]
    color: Color,
    /// Picture to write (default: snapshot-<frame>-<color>.png in the current directory).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the frame index and time of every frame instead.
    #[arg(long)]
    list: bool,
    /// Picture width and height in pixels.
    #[arg(long, default_value_t = 1600)]
    width: u32,
    #[arg(long, default_value_t = 800)]
    height: u32,
}

/// The picture of one frame.
///
/// Mobile (fluid) particles are coloured by `color`. Dummy particles are
/// left out (they lie behind the walls). Walls are grey (`fixed`). STATIC
/// particles (beds and deposits) are coloured too when colouring by
/// concentration, so a deposit shows its c, and grey when colouring by speed
/// (they are at rest).
///
/// Range: concentration 0..c* with `packed_concentration` (the case's
/// `scene.material.packed_concentration`), else 0..the largest c drawn;
/// speed 0..the largest |u| drawn. `None` (min..max) when that largest value is 0.
pub fn snapshot_field(frame: &Frame, color: Color, packed_concentration: Option<f64>) -> ParticleField {
    let mut field = ParticleField {
        title: format!("t = {:.4} s (step {})", frame.time, frame.step),
        x: Vec::new(),
        y: Vec::new(),
        value: Vec::new(),
        value_label: match color {
            Color::Concentration => "c (1)".into(),
            Color::Speed => "|u| (m/s)".into(),
        },
        range: None,
        fixed: Vec::new(),
        marker_px: 0,
    };
    for i in 0..frame.len() {
        let coloured = match frame.kind[i] {
            Kind::Fluid => true,
            Kind::Static => color == Color::Concentration,
            Kind::Wall => false,
            Kind::Dummy => continue,
        };
        if coloured {
            field.x.push(frame.x[i]);
            field.y.push(frame.y[i]);
            field.value.push(match color {
                Color::Concentration => frame.c[i],
                Color::Speed => frame.vx[i].hypot(frame.vy[i]),
            });
        } else {
            field.fixed.push((frame.x[i], frame.y[i]));
        }
    }
    let largest = field.value.iter().copied().filter(|v| v.is_finite()).fold(0.0, f64::max);
    field.range = match (color, packed_concentration) {
        (Color::Concentration, Some(c_star)) if c_star.is_finite() && c_star > 0.0 => Some((0.0, c_star)),
        _ if largest > 0.0 => Some((0.0, largest)),
        _ => None,
    };
    field
}

/// The results file and the frames file of the target.
fn files(target: &Target) -> anyhow::Result<(PathBuf, PathBuf)> {
    let given = &target.file;
    if given.is_dir() {
        let results = crate::engine::job::results_path(given);
        return Ok((frames_path(&results), results));
    }
    if given.is_file() && given.file_name().is_some_and(|n| n == FILE_NAME) {
        return Ok((given.clone(), given.with_file_name("results.h5")));
    }
    let results = target.resolve()?;
    Ok((frames_path(&results), results))
}

fn no_frames(frames: &Path) -> anyhow::Error {
    super::invalid(format!(
        "no particle frames in {}: set solver.snapshot_interval (s) in the scene or with --set, and run the case",
        frames.display()
    ))
}

pub fn run(a: SnapshotArgs) -> anyhow::Result<u8> {
    let (frames, results) = files(&a.target)?;
    if !frames.is_file() {
        return Err(no_frames(&frames));
    }
    let times = frame_times(&frames)?;
    if times.is_empty() {
        return Err(no_frames(&frames));
    }
    if a.list {
        println!("frame\tt (s)");
        for (k, t) in times.iter().enumerate() {
            println!("{k}\t{}", number(*t));
        }
        return Ok(0);
    }
    let requested = a.time.expect("clap requires --time without --list");
    let k =
        nearest_frame(&times, requested).ok_or_else(|| super::invalid(format!("--time {requested} is not a time")))?;
    let frame = read_frame(&frames, k)?;
    // The results file gives c* and the scene name; without it, fall back.
    let packed = if results.is_file() {
        case_real(&results, "scene.material.packed_concentration").ok().flatten()
    } else {
        None
    };
    let mut field = snapshot_field(&frame, a.color, packed);
    if let Some(name) = results.is_file().then(|| case_text(&results, "scene.name").ok().flatten()).flatten() {
        field.title = format!("{name}: {}", field.title);
    }
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(format!("snapshot-{k:06}-{}.png", a.color.name())));
    render_particles(&field, &out, (a.width.max(16), a.height.max(16)))
        .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", out.display()))?;
    println!(
        "frame {k} at t = {} s (nearest to {} s), coloured by {} -> {}",
        number(frame.time),
        number(requested),
        a.color.name(),
        out.display()
    );
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> Frame {
        Frame {
            time: 0.5,
            step: 12,
            x: vec![0.0, 1.0, 2.0, 3.0, 4.0],
            y: vec![0.5, 1.5, 2.5, 3.5, 4.5],
            vx: vec![3.0, 0.0, 0.0, 0.0, -1.0],
            vy: vec![4.0, 0.0, 0.0, 0.0, 0.0],
            c: vec![0.1, 0.0, 0.0, 0.55, 0.3],
            kind: vec![Kind::Fluid, Kind::Wall, Kind::Dummy, Kind::Static, Kind::Fluid],
            id: vec![7, 1, 2, 3, 9],
        }
    }

    #[test]
    fn concentration_colours_mobile_and_static_particles_over_zero_to_c_star() {
        let f = snapshot_field(&frame(), Color::Concentration, Some(0.6));
        assert_eq!(f.x, vec![0.0, 3.0, 4.0], "fluid and static, dummy left out");
        assert_eq!(f.y, vec![0.5, 3.5, 4.5]);
        assert_eq!(f.value, vec![0.1, 0.55, 0.3]);
        assert_eq!(f.fixed, vec![(1.0, 1.5)], "the wall");
        assert_eq!(f.range, Some((0.0, 0.6)));
        assert_eq!(f.value_label, "c (1)");
        assert!(f.title.contains("t = 0.5000 s") && f.title.contains("step 12"), "{}", f.title);
        // Without c*: up to the largest c drawn.
        assert_eq!(snapshot_field(&frame(), Color::Concentration, None).range, Some((0.0, 0.55)));
        assert_eq!(snapshot_field(&frame(), Color::Concentration, Some(f64::NAN)).range, Some((0.0, 0.55)));
    }

    #[test]
    fn speed_colours_mobile_particles_by_their_speed_and_greys_the_bed() {
        let f = snapshot_field(&frame(), Color::Speed, Some(0.6));
        assert_eq!(f.x, vec![0.0, 4.0]);
        assert_eq!(f.value, vec![5.0, 1.0], "|u| = hypot(vx, vy)");
        assert_eq!(f.fixed, vec![(1.0, 1.5), (3.0, 3.5)], "wall and static");
        assert_eq!(f.range, Some((0.0, 5.0)));
        assert_eq!(f.value_label, "|u| (m/s)");
        // Water at rest: no range to speak of.
        let mut still = frame();
        still.vx = vec![0.0; 5];
        still.vy = vec![0.0; 5];
        assert_eq!(snapshot_field(&still, Color::Speed, None).range, None);
    }
}
