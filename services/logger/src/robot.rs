//! The robot in 3D: the paper's two-wheeled robot drawn with Rerun primitives and posed from
//! the plant's state, for the live dashboard and for any recording that shows robots (the
//! comparison's, one robot per controller under roots of its own).
//!
//! The robot is `robot/balance.urdf` (a chassis and two wheels on continuous joints, from
//! the paper's URDF snippet and parameters). Our Rerun build has no URDF loader, so the same
//! robot is built here from boxes, cylinders, lines and arrows; a test below reads the URDF
//! and checks that both have the same dimensions. The wheel radius and the height of the
//! centre of mass come from the run's [`RobotModel`] (so that `x / r` and the drawing agree
//! with the plant that produced the states); the URDF holds the defaults.
//!
//! Everything is in the frame of [`paths::robot3d`]: x forward, y left (the axle), z up.
//! Entity tree under a root (see [`paths::robot3d`] for units):
//!
//! ```text
//! root                  static: translation (0, offset_y, 0); view coordinates
//! ├─ track              static: a line on the ground along x, marked every 0.1 m
//! └─ axle               per tick: translation (x, 0, r)
//!    ├─ chassis         per tick: rotation about +y by the pitch; static: the box
//!    │  └─ push         at a push: an arrow ending at the centre of mass
//!    ├─ wheel_left      per tick: rotation about +y by x / r; static: the cylinder
//!    │  └─ spoke        static: a line on the wheel's outer face
//!    ├─ wheel_right     (as wheel_left)
//!    └─ torque          per tick: an arrow along x, ∝ the applied torque
//! ```
//!
//! The wheels hang off the axle, not the chassis as the URDF's joints do: their logged
//! rotation is then the wheel's angle in the world, `x / r`, which the reader can check
//! against `/robot/x/true` (the URDF's joint angle would be `x / r − pitch`).
//!
//! All functions are pure apart from what they send to the given stream: the live logger
//! and the comparison tool share them, so there is one drawing of the robot.

use std::f64::consts::{PI, TAU};

use balance_dashboards::paths::{self, robot3d};
use balance_types::model::{ix, StateVec};
use balance_types::RobotModel;
use rerun::{
    Angle, Arrows3D, Boxes3D, Color, Cylinders3D, FillMode, LineStrips3D, RecordingStream,
    RecordingStreamResult, RotationAxisAngle, TimeColumn, Transform3D, ViewCoordinates,
};

/// Width of each wheel: the URDF cylinder's length [m].
pub const WHEEL_WIDTH_M: f64 = 0.037;
/// From the axle's centre to each wheel's centre, across the track [m] (the paper's URDF
/// snippet places its wheel at y = 0.110 m).
pub const WHEEL_OFFSET_Y_M: f64 = 0.110;
/// Depth (along x) and width (along y) of the chassis box [m]; its height is twice the
/// height of the centre of mass, so that the box's centre is the centre of mass.
pub const CHASSIS_DEPTH_M: f64 = 0.06;
pub const CHASSIS_WIDTH_M: f64 = 0.15;

/// The chassis is drawn translucent so that the torque arrow at the axle and the push arrow
/// at the centre of mass, both inside it, show through.
const CHASSIS_ALPHA: u8 = 170;
const WHEEL_COLOR: [u8; 3] = [45, 45, 50];
const SPOKE_COLOR: [u8; 3] = [235, 235, 235];
const TORQUE_COLOR: [u8; 3] = [220, 40, 40];
const PUSH_COLOR: [u8; 3] = [250, 190, 0];
/// The track's colour: a slate blue that is none of the dashboards' colours, so that a test
/// can find the 3D view on a screenshot by it (lines are drawn unlit, in their own colour).
pub const TRACK_COLOR: [u8; 3] = [80, 90, 170];
const TRACK_RADIUS_M: f32 = 0.004;
/// Spacing of the track's marks, and their half-length across the track [m].
const TRACK_MARK_EVERY_M: f64 = 0.1;
const TRACK_MARK_HALF_M: f64 = 0.03;
/// Spoke line radius, and arrow radii (the shaft is drawn half as thick) [m].
const SPOKE_RADIUS_M: f32 = 0.002;
const ARROW_RADIUS_M: f32 = 0.006;

/// The colour of a robot that stands for no controller in particular (the live view's).
pub const NEUTRAL_COLOR: [u8; 3] = [170, 160, 140];

/// How one robot looks in a recording: where across the track it runs (so several can run
/// side by side) and its chassis colour (a controller's colour in a comparison).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotStyle {
    /// Offset of the robot's track along y [m] (left positive).
    pub offset_y_m: f64,
    /// Chassis colour, sRGB.
    pub color: [u8; 3],
}

impl Default for RobotStyle {
    fn default() -> Self {
        Self {
            offset_y_m: 0.0,
            color: NEUTRAL_COLOR,
        }
    }
}

/// The dimensions the drawing uses [m]: the URDF's, with the wheel radius and the height of
/// the centre of mass taken from the run's model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    pub wheel_radius_m: f64,
    pub wheel_width_m: f64,
    /// Axle centre to each wheel's centre along y.
    pub wheel_offset_y_m: f64,
    /// Axle to the chassis's centre of mass (the box's centre), l.
    pub com_height_m: f64,
    /// The chassis box: depth (x), width (y), height (z).
    pub chassis_size_m: [f64; 3],
}

impl Geometry {
    pub fn of(model: &RobotModel) -> Self {
        Self {
            wheel_radius_m: model.wheel_radius_m,
            wheel_width_m: WHEEL_WIDTH_M,
            wheel_offset_y_m: WHEEL_OFFSET_Y_M,
            com_height_m: model.com_height_m,
            chassis_size_m: [CHASSIS_DEPTH_M, CHASSIS_WIDTH_M, 2.0 * model.com_height_m],
        }
    }
}

/// A point on the timelines: the plant's tick and the simulated time at its start [ns].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stamp {
    pub tick: i64,
    pub sim_nanos: i64,
}

impl Stamp {
    pub fn new(tick: u64, sim_nanos: u64) -> Self {
        Self {
            tick: tick as i64,
            sim_nanos: sim_nanos as i64,
        }
    }
}

/// A push as the robot shows it: an impulse [N·s] (positive towards +x), drawn from its
/// tick `at` until `until`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PushArrow {
    pub at: Stamp,
    pub until: Stamp,
    pub impulse_ns: f64,
}

impl PushArrow {
    /// A push at `at`, shown for [`robot3d::PUSH_SHOWN_S`] of simulated time on a loop of
    /// `tick_nanos` long ticks.
    pub fn new(at: Stamp, impulse_ns: f64, tick_nanos: u64) -> Self {
        let tick_nanos = tick_nanos.max(1) as i64;
        let ticks = (robot3d::PUSH_SHOWN_S * 1e9 / tick_nanos as f64).ceil() as i64;
        Self {
            at,
            until: Stamp {
                tick: at.tick + ticks,
                sim_nanos: at.sim_nanos + ticks * tick_nanos,
            },
            impulse_ns,
        }
    }
}

/// The axle centre's position in the root's frame [m]: on the track at `x`, r above the
/// ground.
pub fn axle_translation_m(model: &RobotModel, x_m: f64) -> [f64; 3] {
    [x_m, 0.0, model.wheel_radius_m]
}

/// The wheels' angle about +y for axle position `x_m` [rad]: rolling without slipping, a
/// wheel turns `x / r`, positively when the robot rolls forward (a point on top of the wheel
/// moves towards +x). Wrapped to (−π, π] so that the angle keeps its precision in `f32` far
/// down the track.
pub fn wheel_angle_rad(model: &RobotModel, x_m: f64) -> f64 {
    let angle = (x_m / model.wheel_radius_m).rem_euclid(TAU);
    if angle > PI {
        angle - TAU
    } else {
        angle
    }
}

/// A rotation about the axle's axis (+y) by `angle_rad`: right-handed, so a positive angle
/// turns +z towards +x — the chassis leans forward for a positive pitch.
pub fn about_axle(angle_rad: f64) -> RotationAxisAngle {
    RotationAxisAngle::new([0.0, 1.0, 0.0], Angle::from_radians(angle_rad as f32))
}

/// The torque arrow for `torque_nm` [N·m]: a vector along x from the axle's centre [m].
pub fn torque_arrow_m(torque_nm: f64) -> [f64; 3] {
    [robot3d::TORQUE_ARROW_M_PER_NM * torque_nm, 0.0, 0.0]
}

/// The push arrow for `impulse_ns` in the chassis frame: (origin, vector) [m], the vector
/// along the body's x axis and ending at the centre of mass.
pub fn push_arrow_m(model: &RobotModel, impulse_ns: f64) -> ([f64; 3], [f64; 3]) {
    let length = robot3d::PUSH_ARROW_M_PER_NS * impulse_ns;
    ([-length, 0.0, model.com_height_m], [length, 0.0, 0.0])
}

fn f32s<const N: usize>(v: [f64; N]) -> [f32; N] {
    v.map(|c| c as f32)
}

fn color([r, g, b]: [u8; 3]) -> Color {
    Color::from_rgb(r, g, b)
}

fn time_columns(stamps: impl Iterator<Item = Stamp> + Clone) -> [TimeColumn; 2] {
    [
        TimeColumn::new_sequence(paths::TICK, stamps.clone().map(|s| s.tick)),
        TimeColumn::new_duration_nanos(paths::SIM_TIME, stamps.map(|s| s.sim_nanos)),
    ]
}

/// Logs what does not change over a run, once (static): the robot's place across the track,
/// the viewer's axes, the geometry and colours.
///
/// The root gets `ViewCoordinates` RIGHT_HAND_Z_UP (X right, Y forward, Z up): our frame is
/// right-handed with z up as it says, and calling +y "forward" makes the viewer's default
/// camera look along +y, i.e. at the robot's side, where pitch and travel show.
pub fn log_robot_static(
    rec: &RecordingStream,
    root: &str,
    model: &RobotModel,
    style: &RobotStyle,
) -> RecordingStreamResult<()> {
    let g = Geometry::of(model);
    rec.log_static(root, &ViewCoordinates::RIGHT_HAND_Z_UP())?;
    rec.log_static(
        root,
        &Transform3D::from_translation(f32s([0.0, style.offset_y_m, 0.0])),
    )?;
    let half = robot3d::TRACK_HALF_LENGTH_M;
    let marks = (half / TRACK_MARK_EVERY_M).round() as i64;
    let mut track = vec![[f32s([-half, 0.0, 0.0]), f32s([half, 0.0, 0.0])]];
    track.extend((-marks..=marks).map(|i| {
        let x = i as f64 * TRACK_MARK_EVERY_M;
        [
            f32s([x, -TRACK_MARK_HALF_M, 0.0]),
            f32s([x, TRACK_MARK_HALF_M, 0.0]),
        ]
    }));
    rec.log_static(
        robot3d::track(root),
        &LineStrips3D::new(track)
            .with_radii([TRACK_RADIUS_M])
            .with_colors([color(TRACK_COLOR)]),
    )?;
    let [depth, width, height] = g.chassis_size_m;
    let [r, gr, b] = style.color;
    rec.log_static(
        robot3d::chassis(root),
        &Boxes3D::from_centers_and_half_sizes(
            [f32s([0.0, 0.0, g.com_height_m])],
            [f32s([depth / 2.0, width / 2.0, height / 2.0])],
        )
        .with_colors([Color::from_unmultiplied_rgba(r, gr, b, CHASSIS_ALPHA)])
        .with_fill_mode(FillMode::Solid),
    )?;
    for (wheel, side) in [
        (robot3d::wheel_left(root), 1.0),
        (robot3d::wheel_right(root), -1.0),
    ] {
        rec.log_static(
            wheel.as_str(),
            &Cylinders3D::from_lengths_and_radii(
                [g.wheel_width_m as f32],
                [g.wheel_radius_m as f32],
            )
            .with_centers([f32s([0.0, side * g.wheel_offset_y_m, 0.0])])
            // Cylinders stand along +z; the wheel's axis is the axle (y).
            .with_rotation_axis_angles([RotationAxisAngle::new(
                [1.0, 0.0, 0.0],
                Angle::from_radians(std::f32::consts::FRAC_PI_2),
            )])
            .with_colors([color(WHEEL_COLOR)])
            .with_fill_mode(FillMode::Solid),
        )?;
        // Just outside the outer face, so that the cylinder does not hide it.
        let face_y = side * (g.wheel_offset_y_m + g.wheel_width_m / 2.0 + 0.001);
        let reach = 0.8 * g.wheel_radius_m;
        rec.log_static(
            robot3d::spoke(&wheel),
            &LineStrips3D::new([[f32s([0.0, face_y, -reach]), f32s([0.0, face_y, reach])]])
                .with_radii([SPOKE_RADIUS_M])
                .with_colors([color(SPOKE_COLOR)]),
        )?;
    }
    rec.log_static(
        robot3d::torque(root),
        &Arrows3D::update_fields()
            .with_colors([color(TORQUE_COLOR)])
            .with_radii([ARROW_RADIUS_M]),
    )?;
    rec.log_static(
        robot3d::push(root),
        &Arrows3D::update_fields()
            .with_colors([color(PUSH_COLOR)])
            .with_radii([ARROW_RADIUS_M]),
    )?;
    Ok(())
}

/// Sends the robot's pose for each `(stamp, state)` (state `[x, v, pitch, pitch rate]`, as
/// the plant's): the axle's translation, the chassis's pitch and the wheels' angle, one
/// `send_columns` per entity.
pub fn send_pose_columns(
    rec: &RecordingStream,
    root: &str,
    model: &RobotModel,
    poses: &[(Stamp, StateVec)],
) -> RecordingStreamResult<()> {
    if poses.is_empty() {
        return Ok(());
    }
    let stamps = poses.iter().map(|(s, _)| *s);
    let translations = poses
        .iter()
        .map(|(_, s)| f32s(axle_translation_m(model, s[ix::X])));
    rec.send_columns(
        robot3d::axle(root),
        time_columns(stamps.clone()),
        Transform3D::update_fields()
            .with_many_translation(translations)
            .columns_of_unit_batches()?,
    )?;
    let pitches = poses.iter().map(|(_, s)| about_axle(s[ix::PITCH]));
    rec.send_columns(
        robot3d::chassis(root),
        time_columns(stamps.clone()),
        Transform3D::update_fields()
            .with_many_rotation_axis_angle(pitches)
            .columns_of_unit_batches()?,
    )?;
    for wheel in [robot3d::wheel_left(root), robot3d::wheel_right(root)] {
        let angles = poses
            .iter()
            .map(|(_, s)| about_axle(wheel_angle_rad(model, s[ix::X])));
        rec.send_columns(
            wheel,
            time_columns(stamps.clone()),
            Transform3D::update_fields()
                .with_many_rotation_axis_angle(angles)
                .columns_of_unit_batches()?,
        )?;
    }
    Ok(())
}

/// Sends the torque arrow for each `(stamp, torque [N·m])`: the torque applied over that
/// tick (what `/torque/applied` shows at the same tick).
pub fn send_torque_columns(
    rec: &RecordingStream,
    root: &str,
    torques: &[(Stamp, f64)],
) -> RecordingStreamResult<()> {
    if torques.is_empty() {
        return Ok(());
    }
    rec.send_columns(
        robot3d::torque(root),
        time_columns(torques.iter().map(|(s, _)| *s)),
        Arrows3D::update_fields()
            .with_vectors(torques.iter().map(|(_, t)| f32s(torque_arrow_m(*t))))
            .columns_of_unit_batches()?,
    )
}

/// Sends poses and torque arrows from rows `(stamp, state, torque applied over that tick)`:
/// [`send_pose_columns`] and [`send_torque_columns`] for a trajectory already in one piece
/// (the plant's `--trajectory` rows carry the torque one row later).
pub fn send_robot_columns(
    rec: &RecordingStream,
    root: &str,
    model: &RobotModel,
    rows: &[(Stamp, StateVec, f64)],
) -> RecordingStreamResult<()> {
    let poses: Vec<(Stamp, StateVec)> = rows.iter().map(|(t, s, _)| (*t, *s)).collect();
    let torques: Vec<(Stamp, f64)> = rows.iter().map(|(t, _, u)| (*t, *u)).collect();
    send_pose_columns(rec, root, model, &poses)?;
    send_torque_columns(rec, root, &torques)
}

/// Sends push arrows, `pushes` in tick order: each is drawn from its `at` and cleared at
/// its `until` — unless the next push comes first and takes its place.
pub fn send_push_columns(
    rec: &RecordingStream,
    root: &str,
    model: &RobotModel,
    pushes: &[PushArrow],
) -> RecordingStreamResult<()> {
    if pushes.is_empty() {
        return Ok(());
    }
    let mut stamps = Vec::with_capacity(2 * pushes.len());
    let mut lengths = Vec::with_capacity(2 * pushes.len());
    let (mut origins, mut vectors) = (Vec::new(), Vec::new());
    for (i, p) in pushes.iter().enumerate() {
        let (origin, vector) = push_arrow_m(model, p.impulse_ns);
        stamps.push(p.at);
        lengths.push(1);
        origins.push(f32s(origin));
        vectors.push(f32s(vector));
        if pushes
            .get(i + 1)
            .is_none_or(|next| next.at.tick > p.until.tick)
        {
            stamps.push(p.until);
            lengths.push(0);
        }
    }
    rec.send_columns(
        robot3d::push(root),
        time_columns(stamps.into_iter()),
        Arrows3D::update_fields()
            .with_origins(origins)
            .with_vectors(vectors)
            .columns(lengths)?,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rerun::external::glam::{DVec3, Quat, Vec3};

    /// Rotates `p` as the viewer does: Rerun's own conversion of the logged rotation.
    fn rotate(rotation: RotationAxisAngle, p: [f64; 3]) -> [f64; 3] {
        let q = Quat::try_from(rotation).unwrap();
        let v = q * Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
        [v.x as f64, v.y as f64, v.z as f64]
    }

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        (DVec3::from(a) - DVec3::from(b)).length() <= tol
    }

    #[test]
    fn a_positive_pitch_leans_the_centre_of_mass_forward() {
        // model.rs: the centre of mass sits at (x + l sin φ, l cos φ) above the axle.
        let model = RobotModel::default();
        let l = model.com_height_m;
        for pitch in [0.0, 0.1, -0.1, 0.5, -1.2, std::f64::consts::FRAC_PI_2] {
            let com = rotate(about_axle(pitch), [0.0, 0.0, l]);
            let expect = [l * pitch.sin(), 0.0, l * pitch.cos()];
            assert!(
                close(com, expect, 1e-6),
                "pitch {pitch}: {com:?} vs {expect:?}"
            );
            // The logged angle is the pitch, to f32 precision.
            assert_eq!(about_axle(pitch).angle.radians(), pitch as f32);
        }
    }

    #[test]
    fn wheels_roll_forward_without_slipping() {
        let model = RobotModel::default();
        let r = model.wheel_radius_m;
        let cases = [
            // (x [m], wheel angle [rad])
            (0.0, 0.0),
            (0.01, 0.01 / r),
            (-0.01, -0.01 / r),
            (PI * r, PI),
            (TAU * r + 0.005, 0.005 / r),
            (-TAU * r - 0.005, -0.005 / r),
        ];
        for (x, expect) in cases {
            let angle = wheel_angle_rad(&model, x);
            assert!((angle - expect).abs() < 1e-9, "x {x}: {angle} vs {expect}");
            assert!(
                angle > -PI && angle <= PI + 1e-12,
                "x {x}: {angle} not wrapped"
            );
        }
        // Rolling forward by dx, the wheel's material point that touches the ground stays
        // put (to first order), and the one on top moves forward twice as far as the axle.
        let (x0, dx) = (0.3, 1e-3);
        let world = |x: f64, local: [f64; 3]| {
            let p = rotate(about_axle(wheel_angle_rad(&model, x)), local);
            let axle = axle_translation_m(&model, x);
            [axle[0] + p[0], axle[1] + p[1], axle[2] + p[2]]
        };
        let unturn = about_axle(-wheel_angle_rad(&model, x0));
        for (at, speed) in [([0.0, 0.0, -r], 0.0), ([0.0, 0.0, r], 2.0)] {
            let local = rotate(unturn, at);
            let (before, after) = (world(x0, local), world(x0 + dx, local));
            assert!(
                close(before, [x0 + at[0], 0.0, r + at[2]], 1e-6),
                "{at:?}: {before:?}"
            );
            let ratio = (after[0] - before[0]) / dx;
            assert!((ratio - speed).abs() < 1e-2, "{at:?}: speed ratio {ratio}");
        }
    }

    #[test]
    fn axle_rides_at_wheel_height_and_arrows_point_the_way_they_act() {
        let model = RobotModel::default();
        assert_eq!(
            axle_translation_m(&model, 1.5),
            [1.5, 0.0, model.wheel_radius_m]
        );
        assert_eq!(
            torque_arrow_m(1.0),
            [robot3d::TORQUE_ARROW_M_PER_NM, 0.0, 0.0]
        );
        assert!(torque_arrow_m(-0.2)[0] < 0.0);
        let (origin, vector) = push_arrow_m(&model, 0.05);
        let tip = [
            origin[0] + vector[0],
            origin[1] + vector[1],
            origin[2] + vector[2],
        ];
        assert!(close(tip, [0.0, 0.0, model.com_height_m], 1e-12));
        assert!(vector[0] > 0.0);
    }

    #[test]
    fn a_push_shows_for_a_quarter_second_of_simulated_time() {
        for (tick_nanos, ticks) in [(1_000_000, 250), (100_000, 2500), (3_000_000, 84)] {
            let p = PushArrow::new(Stamp::new(10, 10 * tick_nanos), 0.05, tick_nanos);
            assert_eq!(p.until.tick, 10 + ticks, "tick {tick_nanos} ns");
            assert_eq!(p.until.sim_nanos, (10 + ticks) * tick_nanos as i64);
        }
    }

    // A tiny reader for the few URDF numbers checked here (no XML dependency for a test).

    /// An element's attributes, in order.
    type Attrs = Vec<(String, String)>;

    /// The attributes of an element, from the text after its name.
    fn attrs(element: &str) -> Attrs {
        let element = &element[..element.find('>').unwrap()];
        let mut out = Vec::new();
        let mut rest = element;
        while let Some(eq) = rest.find("=\"") {
            let key = rest[..eq].trim().to_owned();
            let len = rest[eq + 2..].find('"').unwrap();
            out.push((key, rest[eq + 2..eq + 2 + len].to_owned()));
            rest = &rest[eq + 2 + len + 1..];
        }
        out
    }

    /// `<kind name="name" …> … </kind>`: its own attributes and its body.
    fn element<'a>(urdf: &'a str, kind: &str, name: &str) -> (Attrs, &'a str) {
        let open = format!("<{kind} name=\"{name}\"");
        let start = urdf.find(&open).unwrap_or_else(|| panic!("no {open}")) + kind.len() + 1;
        let body = &urdf[start..];
        let end = body.find(&format!("</{kind}>")).unwrap();
        (attrs(body), &body[..end])
    }

    /// The attributes of every `<tag …>` in `body`.
    fn tags(body: &str, tag: &str) -> Vec<Attrs> {
        let open = format!("<{tag} ");
        body.match_indices(&open)
            .map(|(at, _)| attrs(&body[at + open.len()..]))
            .collect()
    }

    fn get<'a>(attrs: &'a Attrs, key: &str) -> &'a str {
        attrs
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
            .unwrap_or_else(|| panic!("no {key} in {attrs:?}"))
    }

    fn numbers(text: &str) -> Vec<f64> {
        text.split_whitespace()
            .map(|n| n.parse().unwrap())
            .collect()
    }

    /// `attr` of every `<tag>` in `body`, as numbers (one list per tag).
    fn all(body: &str, tag: &str, attr: &str) -> Vec<Vec<f64>> {
        let found: Vec<Vec<f64>> = tags(body, tag)
            .iter()
            .map(|a| numbers(get(a, attr)))
            .collect();
        assert!(!found.is_empty(), "no <{tag}> with {attr}");
        found
    }

    #[test]
    fn the_drawing_has_the_dimensions_of_the_urdf() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../robot/balance.urdf");
        let urdf = std::fs::read_to_string(path).unwrap();
        let model = RobotModel::default();
        let g = Geometry::of(&model);

        let (_, chassis) = element(&urdf, "link", "chassis");
        // Visual and collision boxes are the drawn box; the box's centre, the centre of mass
        // (inertial origin) and the model's l are one point.
        for size in all(chassis, "box", "size") {
            assert_eq!(size, g.chassis_size_m);
        }
        for xyz in all(chassis, "origin", "xyz") {
            assert_eq!(xyz, [0.0, 0.0, g.com_height_m]);
        }
        assert_eq!(all(chassis, "mass", "value"), [[model.body_mass_kg]]);
        assert_eq!(all(chassis, "inertia", "iyy"), [[model.body_inertia_kgm2]]);

        let mut wheel_mass = 0.0;
        for (side, link) in [(1.0, "wheel_left"), (-1.0, "wheel_right")] {
            let (_, wheel) = element(&urdf, "link", link);
            for cylinder in tags(wheel, "cylinder") {
                assert_eq!(numbers(get(&cylinder, "radius")), [g.wheel_radius_m]);
                assert_eq!(numbers(get(&cylinder, "length")), [g.wheel_width_m]);
            }
            assert_eq!(
                tags(wheel, "cylinder").len(),
                2,
                "{link}: visual and collision"
            );
            wheel_mass += all(wheel, "mass", "value")[0][0];

            let (joint_attrs, joint) = element(&urdf, "joint", &format!("{link}_joint"));
            assert_eq!(get(&joint_attrs, "type"), "continuous");
            assert_eq!(get(&tags(joint, "parent")[0], "link"), "chassis");
            assert_eq!(get(&tags(joint, "child")[0], "link"), link);
            assert_eq!(
                all(joint, "origin", "xyz"),
                [[0.0, side * g.wheel_offset_y_m, 0.0]]
            );
            assert_eq!(all(joint, "axis", "xyz"), [[0.0, 1.0, 0.0]]);
        }
        // The two wheels are the paper's cart mass M.
        assert!(
            (wheel_mass - model.cart_mass_kg).abs() < 1e-12,
            "{wheel_mass}"
        );
    }

    /// Logs a robot into memory and returns the entity paths that received data.
    fn logged_entities(send: impl FnOnce(&RecordingStream)) -> Vec<String> {
        let (rec, storage) = rerun::RecordingStreamBuilder::new("balance-test")
            .memory()
            .unwrap();
        send(&rec);
        rec.flush_blocking().unwrap();
        let mut paths: Vec<String> = storage
            .take()
            .into_iter()
            .filter_map(|msg| match msg {
                rerun::log::LogMsg::ArrowMsg(_, arrow) => {
                    let chunk = rerun::log::Chunk::from_arrow_msg(&arrow).unwrap();
                    Some(chunk.entity_path().to_string())
                }
                _ => None,
            })
            // Rerun's own recording properties.
            .filter(|p| !p.starts_with("/__"))
            .collect();
        paths.sort();
        paths.dedup();
        paths
    }

    #[test]
    fn every_part_is_logged_under_the_given_root() {
        let model = RobotModel::default();
        let root = "/compare/lqr/robot";
        let style = RobotStyle {
            offset_y_m: 0.5,
            color: [31, 119, 220],
        };
        let logged = logged_entities(|rec| {
            log_robot_static(rec, root, &model, &style).unwrap();
            let rows: Vec<(Stamp, StateVec, f64)> = (0..10u64)
                .map(|k| {
                    let x = k as f64 * 1e-3;
                    (Stamp::new(k, k * 1_000_000), [x, 1.0, 0.01, 0.0], 0.1)
                })
                .collect();
            send_robot_columns(rec, root, &model, &rows).unwrap();
            let push = PushArrow::new(Stamp::new(3, 3_000_000), 0.05, 1_000_000);
            send_push_columns(rec, root, &model, &[push]).unwrap();
        });
        let mut expect = robot3d::all(root);
        expect.sort();
        assert_eq!(logged, expect);
    }
}
