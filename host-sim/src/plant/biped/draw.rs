//! Recording and drawing rollouts: an animated GIF a person can watch, a stick-figure strip PNG
//! and a CSV of the trajectory.

use std::fmt::Write as _;
use std::path::Path;

use crate::plot::PlotError;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;

use super::Biped;
use super::model::{
    FOOT_X, FOOT_Z, HIP_IN_TORSO, LEFT, RIGHT, SHIN_LENGTH, THIGH_LENGTH, TORSO_X, TORSO_Z,
};
use super::{BipedOptions, BipedState, BodyPose, Controller, JOINT_NAMES, Poses, StepReport};
use crate::io::write_atomic;
use crate::plant::{Env, EnvError};
use crate::plot::register_fonts;

/// One recorded instant: after the reset (step 0) or after a control step.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Frame {
    /// What the step measured (zeros except the metrics at step 0).
    pub report: StepReport,
    /// The true state.
    pub state: BipedState,
    /// Every body's pose.
    pub poses: Poses,
}

/// A recorded episode.
#[derive(Clone, Debug, Serialize)]
pub struct Rollout {
    /// Who controlled it.
    pub controller: String,
    /// The reset seed.
    pub seed: u64,
    /// The plant's options.
    pub options: BipedOptions,
    /// Step 0 (after the reset) and one frame per control step.
    pub frames: Vec<Frame>,
}

/// The numbers a person wants from a rollout.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct RolloutSummary {
    /// Control steps taken.
    pub steps: usize,
    /// Simulated time, s.
    pub time: f32,
    /// Forward distance of the torso, m.
    pub distance: f32,
    /// Sum of rewards.
    pub episode_return: f32,
    /// Why it ended early, if it did.
    pub termination: Option<&'static str>,
    /// Largest joint anchor gap over all physics steps, m.
    pub max_joint_separation: f32,
    /// Deepest foot penetration over all physics steps, m.
    pub max_foot_penetration: f32,
}

/// Runs one episode of `controller` on `biped` from `reset(seed)` and records every step.
pub fn record(
    biped: &mut Biped,
    controller: &mut dyn Controller,
    seed: u64,
) -> Result<Rollout, EnvError> {
    let mut obs = vec![0.0; biped.spec().obs_dim()];
    let mut action = vec![0.0; biped.spec().act_dim()];
    biped.reset(seed, &mut obs)?;
    controller.reset(&obs);
    let frame = |b: &Biped| Frame {
        report: *b.report(),
        state: b.state(),
        poses: b.poses(),
    };
    let mut frames = vec![frame(biped)];
    loop {
        controller.act(&obs, &mut action);
        let step = biped.step(&action, &mut obs)?;
        frames.push(frame(biped));
        if step.done() {
            break;
        }
    }
    Ok(Rollout {
        controller: controller.name().to_string(),
        seed,
        options: *biped.options(),
        frames,
    })
}

impl Rollout {
    /// Totals and worst-case metrics of the episode.
    pub fn summary(&self) -> RolloutSummary {
        let last = self.frames.last().map(|f| f.report).unwrap_or_default();
        let fold = |f: fn(&StepReport) -> f32| {
            self.frames
                .iter()
                .fold(0.0_f32, |m, fr| m.max(f(&fr.report)))
        };
        RolloutSummary {
            steps: last.step,
            time: last.time,
            distance: last.distance,
            episode_return: last.episode_return,
            termination: last.termination.map(|t| t.name()),
            max_joint_separation: fold(|r| r.joint_separation),
            max_foot_penetration: fold(|r| r.foot_penetration),
        }
    }

    /// Writes one CSV row per frame: time, state, actions, torques, reward, contacts, metrics
    /// and every body's pose (x, z in m, angle in rad, MATLAB sign).
    pub fn write_csv(&self, path: &Path) -> Result<(), PlotError> {
        let mut out = String::new();
        let mut header = vec![
            "step",
            "time_s",
            "x_m",
            "z_m",
            "pitch_rad",
            "vx_mps",
            "vz_mps",
            "pitch_rate_radps",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        for j in JOINT_NAMES {
            header.push(format!("{j}_angle_rad"));
        }
        for j in JOINT_NAMES {
            header.push(format!("{j}_speed_radps"));
        }
        for j in JOINT_NAMES {
            header.push(format!("{j}_action"));
        }
        for j in JOINT_NAMES {
            header.push(format!("{j}_torque_Nm"));
        }
        for h in [
            "reward",
            "return",
            "distance_m",
            "right_contact",
            "left_contact",
            "right_force_N",
            "left_force_N",
            "joint_separation_m",
            "foot_penetration_m",
            "joint_limit_excess_rad",
            "termination",
        ] {
            header.push(h.to_string());
        }
        for body in BODY_NAMES {
            header.push(format!("{body}_x_m"));
            header.push(format!("{body}_z_m"));
            header.push(format!("{body}_angle_rad"));
        }
        out.push_str(&header.join(","));
        out.push('\n');
        for f in &self.frames {
            let (r, s) = (&f.report, &f.state);
            let mut row: Vec<String> = vec![r.step.to_string(), r.time.to_string()];
            for v in [s.x, s.z, s.pitch, s.vx, s.vz, s.pitch_rate] {
                row.push(v.to_string());
            }
            for group in [&s.joint_angle, &s.joint_speed, &r.action, &r.torque] {
                row.extend(group.iter().map(|v| v.to_string()));
            }
            for v in [r.reward, r.episode_return, r.distance] {
                row.push(v.to_string());
            }
            row.extend(r.foot_contact.iter().map(|&c| u8::from(c).to_string()));
            row.extend(r.foot_force.iter().map(|v| v.to_string()));
            for v in [r.joint_separation, r.foot_penetration, r.joint_limit_excess] {
                row.push(v.to_string());
            }
            row.push(r.termination.map_or("", |t| t.name()).to_string());
            for pose in body_poses(&f.poses) {
                for v in [pose.x, pose.z, pose.angle] {
                    row.push(v.to_string());
                }
            }
            out.push_str(&row.join(","));
            out.push('\n');
        }
        write_atomic(path, out.as_bytes())?;
        Ok(())
    }

    /// Writes an animated GIF, one frame per `every` control steps (at `every` x 25 ms per
    /// frame, i.e. real time), `size` pixels, the camera following the torso; time, distance,
    /// reward and return printed on every frame.
    pub fn write_gif(&self, path: &Path, size: (u32, u32), every: usize) -> Result<(), PlotError> {
        register_fonts();
        let every = every.max(1);
        let delay_ms = (every as f32 * super::SAMPLE_TIME * 1000.0).round() as u32;
        let tmp = temp_sibling(path)?;
        {
            let root = BitMapBackend::gif(&tmp, size, delay_ms)
                .map_err(|e| PlotError::Draw(format!("creating GIF {}: {e}", tmp.display())))?
                .into_drawing_area();
            let indices: Vec<usize> = (0..self.frames.len())
                .step_by(every)
                .chain(std::iter::once(self.frames.len() - 1))
                .collect();
            let mut last = usize::MAX;
            for i in indices {
                if i == last {
                    continue;
                }
                last = i;
                self.draw_frame(&root, i, size)?;
                root.present().map_err(draw_err)?;
            }
        }
        Ok(crate::io::step(std::fs::rename(&tmp, path), || {
            format!("renaming into {}", path.display())
        })?)
    }

    /// Writes frame `index` (0 = after the reset) as a PNG still, as it appears in the GIF.
    pub fn write_still(
        &self,
        path: &Path,
        index: usize,
        size: (u32, u32),
    ) -> Result<(), PlotError> {
        register_fonts();
        let index = index.min(self.frames.len() - 1);
        let tmp = temp_sibling(path)?;
        {
            let root = BitMapBackend::new(&tmp, size).into_drawing_area();
            self.draw_frame(&root, index, size)?;
            root.present().map_err(draw_err)?;
        }
        Ok(crate::io::step(std::fs::rename(&tmp, path), || {
            format!("renaming into {}", path.display())
        })?)
    }

    fn draw_frame<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        index: usize,
        size: (u32, u32),
    ) -> Result<(), PlotError> {
        let frame = &self.frames[index];
        let camera = Camera::following(view_x(&frame.poses), size, 1100.0);
        root.fill(&WHITE).map_err(draw_err)?;
        draw_ground(root, &camera, self.options.slope)?;
        draw_robot(root, &camera, &frame.poses, 1.0)?;
        let r = &frame.report;
        let mut text = vec![
            format!("{}   seed {}", self.controller, self.seed),
            format!("t = {:5.2} s", r.time),
            format!("distance = {:6.3} m", tidy(r.distance)),
            format!(
                "reward = {:6.3}   return = {:6.2}",
                r.reward, r.episode_return
            ),
        ];
        if let Some(t) = r.termination {
            text.push(format!("terminated: {}", t.name()));
        } else if r.truncated {
            text.push("time limit".to_string());
        }
        draw_text(root, &text, (10, 8), 16)
    }

    /// Writes a stick-figure strip PNG: `panels` frames side by side at evenly spaced times
    /// (each centred on the torso, with the ground's distance marks), and below them every
    /// 0.5 s of the episode overlaid at its true position along x.
    pub fn write_strip(&self, path: &Path, panels: usize) -> Result<(), PlotError> {
        register_fonts();
        let panels = panels.max(1);
        let (panel_w, panel_h, overlay_h) = (260_u32, 340_u32, 340_u32);
        let size = (panel_w * panels as u32, panel_h + overlay_h);
        let tmp = temp_sibling(path)?;
        {
            let root = BitMapBackend::new(&tmp, size).into_drawing_area();
            root.fill(&WHITE).map_err(draw_err)?;
            let (top, bottom) = root.split_vertically(panel_h);
            let last = self.frames.len() - 1;
            for (p, area) in top.split_evenly((1, panels)).iter().enumerate() {
                let i = if panels == 1 {
                    last
                } else {
                    p * last / (panels - 1)
                };
                let frame = &self.frames[i];
                let camera = Camera::following(view_x(&frame.poses), (panel_w, panel_h), 950.0);
                draw_ground(area, &camera, self.options.slope)?;
                draw_robot(area, &camera, &frame.poses, 1.0)?;
                let text = [
                    format!("t = {:.2} s", frame.report.time),
                    format!("x = {:.3} m", tidy(frame.report.distance)),
                ];
                draw_text(area, &text, (8, 6), 15)?;
                area.draw(&Rectangle::new(
                    [(0, 0), (panel_w as i32 - 1, panel_h as i32 - 1)],
                    ShapeStyle::from(&RGBColor(200, 200, 200)).stroke_width(1),
                ))
                .map_err(draw_err)?;
            }
            // Overlay along x.
            let xs = self.frames.iter().map(|f| f.state.x);
            let (lo, hi) = xs.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x), hi.max(x))
            });
            let span = (hi - lo + 0.3).max(0.3);
            let scale = (size.0 as f32 / span).min(950.0);
            let camera = Camera {
                centre_x: 0.5 * (lo + hi),
                ground_px: overlay_h as f32 - 40.0,
                scale,
                size: (size.0, overlay_h),
            };
            draw_ground(&bottom, &camera, self.options.slope)?;
            let every = (0.5 / super::SAMPLE_TIME).round() as usize;
            let picks: Vec<usize> = (0..=last)
                .step_by(every)
                .chain(std::iter::once(last))
                .collect();
            let n = picks.len().max(2) as f32;
            for (k, &i) in picks.iter().enumerate() {
                let fade = 0.25 + 0.75 * k as f32 / (n - 1.0);
                draw_robot(&bottom, &camera, &self.frames[i].poses, fade.min(1.0))?;
            }
            let summary = self.summary();
            let text = [format!(
                "{}   seed {}   {:.2} s   distance {:.3} m   return {:.2}{}   (every 0.5 s, later = darker)",
                self.controller,
                self.seed,
                summary.time,
                tidy(summary.distance),
                summary.episode_return,
                summary
                    .termination
                    .map_or(String::new(), |t| format!("   terminated: {t}"))
            )];
            draw_text(&bottom, &text, (8, 6), 15)?;
            root.present().map_err(draw_err)?;
        }
        Ok(crate::io::step(std::fs::rename(&tmp, path), || {
            format!("renaming into {}", path.display())
        })?)
    }
}

/// Body names in [`body_poses`] order (CSV columns).
pub const BODY_NAMES: [&str; 7] = [
    "torso",
    "right_thigh",
    "right_shin",
    "right_foot",
    "left_thigh",
    "left_shin",
    "left_foot",
];

/// The seven body poses in [`BODY_NAMES`] order.
pub fn body_poses(p: &Poses) -> [BodyPose; 7] {
    [
        p.torso,
        p.thigh[RIGHT],
        p.shin[RIGHT],
        p.foot[RIGHT],
        p.thigh[LEFT],
        p.shin[LEFT],
        p.foot[LEFT],
    ]
}

/// Where a picture of the robot is centred: between the torso and the feet, so a robot that
/// leans far still fits its panel.
fn view_x(poses: &Poses) -> f32 {
    (poses.torso.x + poses.foot[RIGHT].x + poses.foot[LEFT].x) / 3.0
}

/// `v` rounded to the millimetre, without a minus sign on a rounded zero ("-0.000 m").
fn tidy(v: f32) -> f32 {
    let r = (v * 1000.0).round() / 1000.0;
    if r == 0.0 { 0.0 } else { r }
}

/// A point of body `pose`'s frame in the world, m.
fn world_point(pose: &BodyPose, px: f32, pz: f32) -> (f32, f32) {
    // MATLAB's angle is clockwise-positive; the picture's is counter-clockwise.
    let (s, c) = (-pose.angle).sin_cos();
    (pose.x + px * c - pz * s, pose.z + px * s + pz * c)
}

/// World-to-pixel mapping: x forward to the right, z up, ground at `ground_px`.
struct Camera {
    centre_x: f32,
    ground_px: f32,
    scale: f32,
    size: (u32, u32),
}

impl Camera {
    fn following(x: f32, size: (u32, u32), scale: f32) -> Self {
        Self {
            centre_x: x,
            ground_px: size.1 as f32 - 45.0,
            scale,
            size,
        }
    }

    fn px(&self, (x, z): (f32, f32)) -> (i32, i32) {
        (
            (0.5 * self.size.0 as f32 + (x - self.centre_x) * self.scale).round() as i32,
            (self.ground_px - z * self.scale).round() as i32,
        )
    }

    fn x_range(&self) -> (f32, f32) {
        let half = 0.5 * self.size.0 as f32 / self.scale;
        (self.centre_x - half, self.centre_x + half)
    }
}

fn draw_err<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError::Draw(format!("drawing failed: {e:?}"))
}

fn draw_ground<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    camera: &Camera,
    slope: f32,
) -> Result<(), PlotError> {
    let (x0, x1) = camera.x_range();
    let t = slope.tan();
    let bottom = -10.0;
    let fill = vec![
        camera.px((x0, x0 * t)),
        camera.px((x1, x1 * t)),
        camera.px((x1, bottom)),
        camera.px((x0, bottom)),
    ];
    area.draw(&Polygon::new(fill, RGBColor(232, 228, 220).filled()))
        .map_err(draw_err)?;
    area.draw(&PathElement::new(
        vec![camera.px((x0, x0 * t)), camera.px((x1, x1 * t))],
        ShapeStyle::from(&RGBColor(90, 80, 70)).stroke_width(2),
    ))
    .map_err(draw_err)?;
    // Labelled marks at least MIN_LABEL_PX apart, on a 1-2-5 sequence of metres (0.1 m in a
    // panel, 1 m or more in a whole-episode overlay), with an unlabelled mark half way.
    let (spacing, decimals) = mark_spacing(camera.scale);
    let first = (x0 / spacing).floor() as i64;
    let last = (x1 / spacing).ceil() as i64;
    let font = ("sans-serif", 12).into_font().color(&RGBColor(90, 80, 70));
    // A view that reaches infinity (a robot flung off by a huge torque) still draws a bounded
    // number of marks.
    const MAX_MARKS: i64 = 1000;
    for k in first..=last.min(first.saturating_add(MAX_MARKS)) {
        let x = k as f32 * spacing;
        let (px, py) = camera.px((x, x * t));
        let long = k % 2 == 0;
        area.draw(&PathElement::new(
            vec![(px, py), (px, py + if long { 10 } else { 5 })],
            ShapeStyle::from(&RGBColor(90, 80, 70)).stroke_width(1),
        ))
        .map_err(draw_err)?;
        if long {
            let label = format!("{x:.decimals$}");
            let half_width = 3 * label.len() as i32;
            area.draw(&Text::new(label, (px - half_width, py + 13), font.clone()))
                .map_err(draw_err)?;
        }
    }
    Ok(())
}

/// Distance between ground marks, in metres, and the decimals of their labels, for `scale`
/// pixels per metre: every second mark is labelled, and labelled marks are at least 45 px
/// apart (a label such as "12.5" is about 25 px wide at 12 pt).
fn mark_spacing(scale: f32) -> (f32, usize) {
    const MIN_LABEL_PX: f32 = 45.0;
    let mut label_step = 0.1f32;
    let mut mantissas = [2.0f32, 2.5, 2.0].iter().cycle();
    // 0.1, 0.2, 0.5, 1, 2, 5, ...: the next step is 2x, 2.5x, 2x the previous.
    while label_step * scale < MIN_LABEL_PX && label_step < f32::MAX / 10.0 {
        label_step *= mantissas.next().copied().unwrap_or(2.0);
    }
    let decimals = if label_step < 0.999 { 1 } else { 0 };
    (label_step / 2.0, decimals)
}

/// Draws the robot; `alpha` in (0, 1] fades it towards white (for overlays).
fn draw_robot<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    camera: &Camera,
    poses: &Poses,
    alpha: f32,
) -> Result<(), PlotError> {
    let fade = |c: RGBColor| {
        let mix = |v: u8| (255.0 - alpha * (255.0 - v as f32)).round() as u8;
        RGBColor(mix(c.0), mix(c.1), mix(c.2))
    };
    let width = (camera.scale * 1.5 * super::model::LEG_RADIUS)
        .round()
        .max(2.0) as u32;
    let dot = (width / 2 + 2).max(3);
    // Left leg first (it is behind the right one in a view from the robot's right side).
    for (leg, colour) in [
        (LEFT, RGBColor(255, 150, 40)),
        (RIGHT, RGBColor(31, 100, 180)),
    ] {
        let colour = fade(colour);
        let hip = world_point(&poses.torso, HIP_IN_TORSO[0], HIP_IN_TORSO[1]);
        let knee = world_point(&poses.thigh[leg], 0.0, -0.5 * THIGH_LENGTH);
        let ankle = world_point(&poses.shin[leg], 0.0, -0.5 * SHIN_LENGTH);
        area.draw(&PathElement::new(
            vec![camera.px(hip), camera.px(knee), camera.px(ankle)],
            ShapeStyle::from(&colour).stroke_width(width),
        ))
        .map_err(draw_err)?;
        let foot = &poses.foot[leg];
        let (hx, hz) = (0.5 * FOOT_X, 0.5 * FOOT_Z);
        let corners = [(-hx, -hz), (hx, -hz), (hx, hz), (-hx, hz)]
            .map(|(px, pz)| camera.px(world_point(foot, px, pz)));
        area.draw(&Polygon::new(corners.to_vec(), colour.filled()))
            .map_err(draw_err)?;
        for joint in [knee, ankle] {
            area.draw(&Circle::new(
                camera.px(joint),
                dot,
                fade(RGBColor(40, 40, 40)).filled(),
            ))
            .map_err(draw_err)?;
        }
    }
    let (hx, hz) = (0.5 * TORSO_X, 0.5 * TORSO_Z);
    let torso = [(-hx, -hz), (hx, -hz), (hx, hz), (-hx, hz)]
        .map(|(px, pz)| camera.px(world_point(&poses.torso, px, pz)));
    area.draw(&Polygon::new(
        torso.to_vec(),
        fade(RGBColor(110, 110, 120)).filled(),
    ))
    .map_err(draw_err)?;
    let hip = world_point(&poses.torso, HIP_IN_TORSO[0], HIP_IN_TORSO[1]);
    area.draw(&Circle::new(
        camera.px(hip),
        dot,
        fade(RGBColor(40, 40, 40)).filled(),
    ))
    .map_err(draw_err)?;
    Ok(())
}

fn draw_text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lines: &[String],
    (x, y): (i32, i32),
    size: u32,
) -> Result<(), PlotError> {
    let font = ("sans-serif", size).into_font().color(&BLACK);
    for (k, line) in lines.iter().enumerate() {
        area.draw(&Text::new(
            line.clone(),
            (x, y + k as i32 * (size as i32 + 4)),
            font.clone(),
        ))
        .map_err(draw_err)?;
    }
    Ok(())
}

/// A hidden temporary file beside `path` (same directory, so the final rename is atomic).
fn temp_sibling(path: &Path) -> Result<std::path::PathBuf, PlotError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    crate::io::step(std::fs::create_dir_all(&dir), || {
        format!("creating {}", dir.display())
    })?;
    let name = path
        .file_name()
        .and_then(|s| s.to_str())
        .unwrap_or("render");
    let mut tmp = String::new();
    let _ = write!(tmp, ".{name}.tmp-{}", std::process::id());
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("png");
    Ok(dir.join(format!("{tmp}.{ext}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_labels_stay_apart_at_every_zoom() {
        // A panel (950 px/m), whole-episode overlays of 1 to 100 m over 1300 px, and a view
        // of a robot flung a kilometre away.
        for scale in [950.0f32, 1300.0, 130.0, 43.0, 13.0, 1.3, 1e-3] {
            let (spacing, decimals) = mark_spacing(scale);
            let label_px = 2.0 * spacing * scale;
            assert!(
                label_px >= 45.0,
                "scale {scale}: labels {label_px} px apart"
            );
            // No coarser than needed (the finest step, 10 cm, may be wider apart).
            assert!(
                label_px < 2.6 * 45.0 || spacing == 0.05,
                "scale {scale}: labels {label_px} px apart"
            );
            assert_eq!(
                decimals,
                usize::from(2.0 * spacing < 0.999),
                "scale {scale}"
            );
        }
        assert_eq!(mark_spacing(950.0), (0.05, 1));
    }

    #[test]
    fn world_point_turns_clockwise_for_positive_angles() {
        let pose = BodyPose {
            x: 0.0,
            z: 0.0,
            angle: std::f32::consts::FRAC_PI_2,
        };
        // A point ahead of the body (x = 1) turns down under a clockwise quarter turn.
        let (x, z) = world_point(&pose, 1.0, 0.0);
        assert!(x.abs() < 1e-6 && (z + 1.0).abs() < 1e-6, "{x} {z}");
    }

    #[test]
    fn csv_has_one_row_per_frame_and_a_column_per_header() {
        let mut biped = Biped::new(BipedOptions {
            final_time: 0.25,
            ..BipedOptions::default()
        })
        .expect("default options build");
        let rollout =
            record(&mut biped, &mut super::super::ZeroTorque, 1).expect("a short episode runs");
        assert_eq!(rollout.frames.len(), 11);
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("t.csv");
        rollout.write_csv(&path).expect("csv written");
        let text = std::fs::read_to_string(&path).expect("csv readable");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 12);
        let columns = lines[0].split(',').count();
        assert!(lines.iter().all(|l| l.split(',').count() == columns));
        assert_eq!(columns, 8 + 4 * super::super::N_JOINTS + 11 + 21);
    }
}
