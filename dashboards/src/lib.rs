//! Rerun blueprints (viewer layouts) for balance, built in Rust so that they are versioned
//! and checked with the entity paths they show ([`paths`]).
//!
//! Two dashboards, sent together with every recording as the tabs of one blueprint
//! ([`blueprint`]):
//! - **live** ([`live`]): the robot in 3D ([`robot_view`]), truth against measurement for
//!   pitch, pitch rate and position, the torque of every controller next to the applied one,
//!   the running cost, the active controller and the events of the run;
//! - **comparison** ([`comparison`]): pitch, torque and cost stacked on one time axis, one
//!   colour per controller (the same colour in every view), for putting controllers side by
//!   side.
//!
//! `balance compare` writes recordings of finished runs with a dashboard of their own
//! ([`compare::runs`]): every run's pitch, torque, position and cost, one colour per run.
//!
//! Colours follow the order of the controllers given ([`controller_color`]), so a
//! configuration always gives the same picture.

pub mod compare;
pub mod paths;

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial3DView, Tabs,
    TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::{Color, SeriesLines};

/// Distinct colours, in the order controllers get them (sRGB). Chosen to stay apart for
/// the common forms of colour blindness; after the last one the list starts over.
/// Twelve, so that `balance compare --paper` (eleven controllers) repeats none.
const PALETTE: [[u8; 3]; 12] = [
    [31, 119, 220],  // blue
    [230, 140, 20],  // orange
    [40, 160, 90],   // green
    [200, 50, 120],  // magenta
    [120, 90, 200],  // violet
    [140, 100, 60],  // brown
    [20, 170, 190],  // teal
    [110, 110, 110], // grey
    [200, 180, 0],   // olive yellow
    [0, 80, 50],     // dark green
    [250, 120, 170], // pink
    [40, 40, 130],   // navy
];

/// Colour of truth in truth-vs-measurement plots; measurements get [`MEASURED_COLOR`].
const TRUE_COLOR: [u8; 3] = [20, 20, 20];
const MEASURED_COLOR: [u8; 3] = [230, 80, 60];

/// The colour of the controller at `index` in the configuration's order.
pub fn controller_color(index: usize) -> [u8; 3] {
    PALETTE[index % PALETTE.len()]
}

pub(crate) fn line(color: [u8; 3], name: &str) -> SeriesLines {
    let [r, g, b] = color;
    SeriesLines::new()
        .with_colors([Color::from_rgb(r, g, b)])
        .with_names([name])
}

/// A time-series view of one quantity, truth against measurement.
fn truth_vs_measured(title: &str, truth: &str, measured: &str) -> TimeSeriesView {
    TimeSeriesView::new(title)
        .with_contents([truth, measured])
        .with_override(truth, &line(TRUE_COLOR, "true"))
        .with_override(measured, &line(MEASURED_COLOR, "measured"))
}

/// A time-series view of one per-controller quantity, one colour per controller; `extra`
/// (e.g. the applied torque) is drawn in the truth colour.
fn per_controller(
    title: &str,
    controllers: &[&str],
    path_of: fn(&str) -> String,
    parent: &str,
    extra: Option<(&str, &str)>,
) -> TimeSeriesView {
    let mut contents = vec![format!("{parent}/**")];
    if let Some((path, _)) = extra {
        contents.push(path.to_owned());
    }
    let mut view = TimeSeriesView::new(title).with_contents(contents);
    if let Some((path, label)) = extra {
        view = view.with_override(path, &line(TRUE_COLOR, label));
    }
    for (i, name) in controllers.iter().enumerate() {
        view = view.with_override(path_of(name), &line(controller_color(i), name));
    }
    view
}

/// A 3D view of what lies under `origin`: the robot of [`paths::robot3d`] (at
/// [`paths::ROBOT3D`] in a live run), or several robots side by side under a common parent.
pub fn robot_view(title: &str, origin: &str) -> Spatial3DView {
    Spatial3DView::new(title).with_origin(origin)
}

/// Title of the live dashboard's 3D view.
pub const ROBOT_VIEW_TITLE: &str = "Robot (3D)";

fn events() -> TextLogView {
    TextLogView::new("Events").with_contents([paths::EVENTS, paths::LOGGER])
}

/// The live dashboard for a run with `controllers` (in configuration order).
pub fn live(controllers: &[&str]) -> Vertical {
    let top = Horizontal::new([
        robot_view(ROBOT_VIEW_TITLE, paths::ROBOT3D).into(),
        truth_vs_measured(
            "Pitch [rad]: true vs measured",
            paths::PITCH_TRUE,
            paths::PITCH_MEASURED,
        )
        .into(),
        truth_vs_measured(
            "Pitch rate [rad/s]",
            paths::PITCH_RATE_TRUE,
            paths::PITCH_RATE_MEASURED,
        )
        .into(),
    ]);
    let middle = Horizontal::new([
        per_controller(
            "Torque [N·m] per controller",
            controllers,
            paths::controller_torque,
            paths::TORQUE_CONTROLLER,
            Some((paths::TORQUE_APPLIED, "applied")),
        )
        .into(),
        per_controller(
            "Running cost J",
            controllers,
            paths::controller_cost,
            paths::COST_CONTROLLER,
            Some((paths::COST_APPLIED, "applied")),
        )
        .into(),
    ]);
    let bottom = Horizontal::new([
        truth_vs_measured("Position x [m]", paths::X_TRUE, paths::X_MEASURED).into(),
        events().into(),
        TextDocumentView::new("Active controller")
            .with_contents([paths::ACTIVE_CONTROLLER])
            .into(),
    ])
    .with_column_shares([2.0, 2.0, 1.0]);
    Vertical::new([top.into(), middle.into(), bottom.into()]).with_name("Live")
}

/// The comparison dashboard: pitch, torque and cost stacked, one colour per controller.
pub fn comparison(controllers: &[&str]) -> Vertical {
    let pitch = TimeSeriesView::new("Pitch [rad]")
        .with_contents([paths::PITCH_TRUE])
        .with_override(paths::PITCH_TRUE, &line(TRUE_COLOR, "true pitch"));
    Vertical::new([
        pitch.into(),
        per_controller(
            "Torque [N·m]",
            controllers,
            paths::controller_torque,
            paths::TORQUE_CONTROLLER,
            None,
        )
        .into(),
        per_controller(
            "Running cost J",
            controllers,
            paths::controller_cost,
            paths::COST_CONTROLLER,
            None,
        )
        .into(),
    ])
    .with_name("Comparison")
}

/// Names of the views of [`blueprint`], in layout order (what a viewer shows as titles).
pub const VIEW_TITLES: [&str; 11] = [
    ROBOT_VIEW_TITLE,
    "Pitch [rad]: true vs measured",
    "Pitch rate [rad/s]",
    "Torque [N·m] per controller",
    "Running cost J",
    "Position x [m]",
    "Events",
    "Active controller",
    "Pitch [rad]",
    "Torque [N·m]",
    "Running cost J",
];

/// Both dashboards as the tabs of one blueprint, live first, on the `sim_time` timeline;
/// the side panels start collapsed so the plots get the room.
pub fn blueprint(controllers: &[&str]) -> Blueprint {
    let tabs = Tabs::new([
        ContainerLike::from(live(controllers)),
        comparison(controllers).into(),
    ]);
    Blueprint::new(tabs)
        .with_time_panel(TimePanel::new().with_timeline(paths::SIM_TIME))
        .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
        .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sends `blueprint` into memory and returns its views as (display name, space origin).
    fn views(blueprint: &Blueprint) -> Vec<(String, String)> {
        use rerun::external::re_sdk_types::blueprint::archetypes::ViewBlueprint;
        let (rec, storage) = rerun::RecordingStreamBuilder::new("balance-test")
            .memory()
            .unwrap();
        blueprint
            .send(&rec, rerun::blueprint::BlueprintActivation::default())
            .unwrap();
        rec.flush_blocking().unwrap();
        let strings = |chunk: &rerun::log::Chunk, component| -> Vec<String> {
            chunk
                .iter_slices::<String>(component)
                .flat_map(|s| s.iter().map(|n| n.to_string()).collect::<Vec<_>>())
                .collect()
        };
        let mut views = Vec::new();
        for msg in storage.take() {
            let rerun::log::LogMsg::ArrowMsg(_, arrow) = msg else {
                continue;
            };
            let chunk = rerun::log::Chunk::from_arrow_msg(&arrow).unwrap();
            if !chunk.entity_path().to_string().starts_with("/view/") {
                continue;
            }
            let names = strings(&chunk, ViewBlueprint::descriptor_display_name().component);
            let origins = strings(&chunk, ViewBlueprint::descriptor_space_origin().component);
            assert_eq!(names.len(), origins.len(), "a view without its origin");
            views.extend(names.into_iter().zip(origins));
        }
        views
    }

    #[test]
    fn the_runs_dashboard_has_the_robots_and_every_quantity() {
        let views = views(&compare::runs(&[("pid", "pid"), ("lqr-full", "lqr:full")]));
        let mut names: Vec<&str> = views.iter().map(|(n, _)| n.as_str()).collect();
        names.sort();
        let mut expect: Vec<&str> = compare::VIEWS.iter().map(|(_, t)| *t).collect();
        expect.push(compare::ROBOTS_VIEW);
        expect.sort();
        assert_eq!(names, expect);
        let robots = views
            .iter()
            .find(|(n, _)| n == compare::ROBOTS_VIEW)
            .unwrap();
        assert_eq!(robots.1, paths::COMPARE_ROBOTS);
    }

    #[test]
    fn blueprint_has_every_view_of_both_dashboards() {
        for controllers in [&["lqr", "pid", "fuzzy"][..], &[][..]] {
            let views = views(&blueprint(controllers));
            let mut names: Vec<String> = views.iter().map(|(n, _)| n.clone()).collect();
            names.sort();
            let mut expect: Vec<String> = VIEW_TITLES.iter().map(|s| s.to_string()).collect();
            expect.sort();
            assert_eq!(names, expect, "controllers {controllers:?}");
            // The 3D view looks at the robot, and only there: its origin is /robot3d.
            let robot: Vec<&String> = views
                .iter()
                .filter(|(n, _)| n == ROBOT_VIEW_TITLE)
                .map(|(_, o)| o)
                .collect();
            assert_eq!(robot, [paths::ROBOT3D], "controllers {controllers:?}");
        }
    }

    #[test]
    fn colours_repeat_only_after_the_palette() {
        let colours: std::collections::BTreeSet<[u8; 3]> =
            (0..PALETTE.len()).map(controller_color).collect();
        assert_eq!(colours.len(), PALETTE.len());
        assert_eq!(controller_color(PALETTE.len()), controller_color(0));
        assert!(!colours.contains(&TRUE_COLOR) && !colours.contains(&MEASURED_COLOR));
    }
}
