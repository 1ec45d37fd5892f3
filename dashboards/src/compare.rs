//! The dashboard of a comparison recording: finished runs side by side, one colour per
//! controller (the colour its curves have in `balance compare`'s PNG plots).

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, SelectionPanel, TimePanel, TimeSeriesView, Vertical,
};

use crate::{controller_color, line, paths, robot_view};

/// Title of the 3D view of every run's robot.
pub const ROBOTS_VIEW: &str = "Robots, one per run (colours as in the plots)";

/// Titles of the views of [`runs`], top to bottom; `(quantity, title)`.
pub const VIEWS: [(&str, &str); 4] = [
    ("pitch", "Pitch [rad] per run"),
    ("torque", "Applied torque [N·m] per run"),
    ("x", "Position x [m] per run"),
    ("cost", "Running cost J per run"),
];

/// The robots in 3D on top, then one view per quantity; `runs` are `(name, label)` in the comparison's order (the name as
/// in the entity paths, the label as the legend shows it).
pub fn runs(runs: &[(&str, &str)]) -> Blueprint {
    let views = VIEWS.iter().map(|(quantity, title)| {
        let paths: Vec<String> = runs
            .iter()
            .map(|(name, _)| paths::compare_run(name, quantity))
            .collect();
        let mut view = TimeSeriesView::new(*title).with_contents(paths.clone());
        for (i, (path, (_, label))) in paths.iter().zip(runs).enumerate() {
            view = view.with_override(path.as_str(), &line(controller_color(i), label));
        }
        ContainerLike::from(view)
    });
    let mut all: Vec<ContainerLike> = vec![robot_view(ROBOTS_VIEW, paths::COMPARE_ROBOTS).into()];
    all.extend(views);
    let shares = [2.0, 1.0, 1.0, 1.0, 1.0];
    Blueprint::new(
        Vertical::new(all)
            .with_row_shares(shares)
            .with_name("Comparison of runs"),
    )
    .with_time_panel(TimePanel::new().with_timeline(paths::SIM_TIME))
    .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
}
