//! PNG plots of a comparison: pitch, torque and position against time, every controller
//! overlaid in its dashboard colour. Text is drawn with the DejaVu font the `dejavu` crate
//! embeds, so the plots need no system font.

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{anyhow, Result};
use balance_dashboards::controller_color;
use plotters::prelude::*;
use plotters::style::FontStyle;

use super::report::sig;
use super::{Plan, Run};

/// Pixels of each plot.
const SIZE: (u32, u32) = (1280, 720);

/// At most this many (min, max) buckets per series: enough for a 1280-pixel-wide plot,
/// and the envelope of a fast oscillation survives (decimating by picking would alias it).
const BUCKETS: usize = 2000;

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| ())
            .expect("the embedded DejaVu Sans is a valid font");
    });
}

/// One curve: its legend text, colour and points.
pub struct Curve {
    pub label: String,
    pub color: [u8; 3],
    pub points: Vec<(f64, f64)>,
}

/// Keeps, per bucket of consecutive points, the lowest and the highest in time order.
pub fn envelope(points: &[(f64, f64)], buckets: usize) -> Vec<(f64, f64)> {
    let size = points.len().div_ceil(buckets.max(1)).max(1);
    if size == 1 {
        return points.to_vec();
    }
    let mut out = Vec::with_capacity(2 * buckets);
    for chunk in points.chunks(size) {
        let lo = chunk
            .iter()
            .enumerate()
            .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
            .unwrap();
        let hi = chunk
            .iter()
            .enumerate()
            .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
            .unwrap();
        let (first, second) = if lo.0 <= hi.0 { (lo, hi) } else { (hi, lo) };
        out.push(*first.1);
        if first.0 != second.0 {
            out.push(*second.1);
        }
    }
    out
}

/// Draws `curves` on one chart; values beyond `y_range` are drawn at its edge.
pub fn draw(
    path: &Path,
    title: &str,
    y_desc: &str,
    t_end: f64,
    y_range: (f64, f64),
    curves: &[Curve],
) -> Result<()> {
    register_font();
    let err = |e: &dyn std::fmt::Display| anyhow!("cannot draw {}: {e}", path.display());
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 26))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(84)
        .build_cartesian_2d(0.0..t_end, y_range.0..y_range.1)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("simulated time [s]")
        .y_desc(y_desc)
        .label_style(("sans-serif", 16))
        .y_label_formatter(&|v| tick_label(*v))
        .x_label_formatter(&|v| tick_label(*v))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(|e| err(&e))?;
    for c in curves {
        let [r, g, b] = c.color;
        // One pixel wide: plotters draws wider polylines with miter spikes at sharp turns,
        // which a chattering torque is full of.
        let style = RGBColor(r, g, b).stroke_width(1);
        let legend = RGBColor(r, g, b).stroke_width(3);
        let clamp = |(t, y): (f64, f64)| (t, y.clamp(y_range.0, y_range.1));
        chart
            .draw_series(LineSeries::new(
                envelope(&c.points, BUCKETS).into_iter().map(clamp),
                style,
            ))
            .map_err(|e| err(&e))?
            .label(c.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], legend));
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// An axis label without a "-0".
fn tick_label(v: f64) -> String {
    let text = format!("{v:.3}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    match text {
        "-0" | "" => "0".into(),
        t => t.to_owned(),
    }
}

/// A symmetric range around 0 that holds `peak` with a margin.
fn symmetric(peak: f64) -> (f64, f64) {
    let p = if peak > 0.0 && peak.is_finite() {
        peak * 1.1
    } else {
        1.0
    };
    (-p, p)
}

/// `pitch.png`, `torque.png` and `position.png` in `dir`; returns their paths.
pub fn plot_all(plan: &Plan, runs: &[Run], dir: &Path) -> Result<Vec<PathBuf>> {
    // The busiest curves first, so a torque chattering between the limits does not hide the
    // others under it (legend order follows); ties keep the comparison's order.
    let mut ok: Vec<(usize, &Run)> = runs
        .iter()
        .enumerate()
        .filter(|(_, r)| r.outcome.is_ok())
        .collect();
    let effort = |r: &Run| r.outcome.as_ref().map_or(0.0, |(_, m)| m.effort_nm2_s);
    ok.sort_by(|a, b| effort(b.1).total_cmp(&effort(a.1)).then(a.0.cmp(&b.0)));
    let label = |r: &Run| {
        let (_, m) = r.outcome.as_ref().unwrap();
        match m.time_to_fall_s {
            Some(t) => format!("{} (fell at {} s)", r.contender.label, sig(t)),
            None => r.contender.label.clone(),
        }
    };
    let curves = |value: &dyn Fn(&super::Trajectory, usize) -> f64| -> Vec<Curve> {
        ok.iter()
            .map(|(i, r)| {
                let (t, _) = r.outcome.as_ref().unwrap();
                Curve {
                    label: label(r),
                    color: controller_color(*i),
                    points: (0..t.seq.len()).map(|k| (t.t_s[k], value(t, k))).collect(),
                }
            })
            .collect()
    };
    let t_end = plan.scenario.duration_s;
    let s = &plan.scenario;
    let title = |what: &str| format!("{what} · scenario {} · {} Hz", s.name, plan.rate_hz);

    // Pitch: scaled to the controllers that stayed up, so a fall does not flatten the rest.
    let standing_peak = ok
        .iter()
        .filter_map(|(_, r)| r.outcome.as_ref().ok())
        .filter(|(_, m)| !m.fell)
        .map(|(t, _)| {
            (0..t.seq.len())
                .map(|k| t.pitch(k).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    let pitch_range = if standing_peak > 0.0 {
        symmetric(standing_peak)
    } else {
        symmetric(super::metrics::FALL_PITCH_RAD)
    };
    let mut written = Vec::new();
    let pitch = dir.join("pitch.png");
    draw(
        &pitch,
        &title("Pitch"),
        "pitch [rad] (true, + leaning forward)",
        t_end,
        pitch_range,
        &curves(&|t, k| t.pitch(k)),
    )?;
    written.push(pitch);

    // Torque: row k + 1 holds the torque applied over tick k, drawn at the tick's start.
    let torque = dir.join("torque.png");
    let shifted = |t: &super::Trajectory, k: usize| t.applied_nm[(k + 1).min(t.seq.len() - 1)];
    draw(
        &torque,
        &title("Wheel torque"),
        "applied torque [N·m]",
        t_end,
        symmetric(plan.base.plant.max_torque_nm),
        &curves(&shifted),
    )?;
    written.push(torque);

    let position = dir.join("position.png");
    let x_peak = ok
        .iter()
        .filter_map(|(_, r)| r.outcome.as_ref().ok())
        .map(|(t, _)| t.state.iter().map(|s| s[0].abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    draw(
        &position,
        &title("Position"),
        "axle position x [m]",
        t_end,
        symmetric(x_peak),
        &curves(&|t, k| t.state[k][0]),
    )?;
    written.push(position);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_envelope_keeps_the_extremes_in_time_order() {
        let points: Vec<(f64, f64)> = (0..10_000)
            .map(|k| (k as f64, if k % 2 == 0 { 1.0 } else { -1.0 }))
            .collect();
        let e = envelope(&points, 100);
        assert!(e.len() <= 200);
        assert!(e.iter().any(|p| p.1 == 1.0) && e.iter().any(|p| p.1 == -1.0));
        assert!(e.windows(2).all(|w| w[0].0 < w[1].0));
        let few = [(0.0, 1.0), (1.0, 2.0)];
        assert_eq!(envelope(&few, 100), few.to_vec());
    }
}
