//! # usn-driving — a procedural urban driving data source for conditional imitation
//!
//! A stand-in for the CARLA imitation-learning dataset (Codevilla et al. 2018) that runs
//! anywhere and is deterministic from its seed (method §6, CIL): a square grid of two-lane roads
//! ([`world`]), a car following a planned route of turns, driven by a pure-pursuit driver
//! ([`car`]), and per frame
//! - a small top-down camera image that turns with the car ([`render`]; `3 × 22 × 50` by
//!   default, a quarter of CARLA's `88 × 200` per side, which `height = 88, width = 200`
//!   gives),
//! - the car's speed (the measurement),
//! - the driver's continuous actions, steer and acceleration in `[-1, 1]`,
//! - the true high-level command: [`world::FOLLOW`], [`world::LEFT`], [`world::RIGHT`] or
//!   [`world::STRAIGHT`] (CARLA's 2, 3, 4, 5 minus 2), the turn's over the last
//!   `command_distance` units before an intersection and inside it, follow elsewhere.
//!
//! What shows the command in a single frame: an intersection ahead (follow or not), and — as
//! a driver takes the turning lane — a lateral shift of `lane_shift` in the lane before a turn
//! (towards the centre line for left, the kerb for right), then the turn itself. With
//! `indicators = true` the car's indicator is also lit before and during a left or right turn.
//!
//! [`generate`] returns [`Demonstrations`] with command labels
//! ([`LabelKind::Command`]), states the images, next states the image after the step, and side
//! columns [`SIDE_COLUMNS`].

pub mod car;
#[cfg(feature = "carla")]
pub mod carla;
pub mod dataset;
pub mod png;
pub mod render;
pub mod world;

#[cfg(feature = "carla")]
pub use carla::CarlaDataset;
pub use dataset::DrivingDataset;

use car::{Car, Controls};
use rand::Rng;
use render::Indicator;
use serde::Deserialize;
use usn_core::demos::{DemoMeta, Demonstrations};
use usn_core::learner::LabelKind;
use usn_core::obs::{NextStates, Observations};
use usn_core::params::ParamError;
use usn_core::rng::derived_rng;
use world::{Grid, Route, LEFT, RIGHT};

/// The side columns of a generated set: the measurement, the two actions, and the car's pose
/// (for checks and pictures; no learner needs it).
pub const SIDE_COLUMNS: [&str; 6] = ["speed", "steer", "accel", "x", "y", "heading"];

/// The number of commands.
pub const NUM_COMMANDS: usize = 4;

/// The generator's parameters (a recipe's `[demonstrations.params]`; every key optional).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrivingParams {
    /// Frames to generate (default 6000); the last episode is cut where they end.
    #[serde(default = "default_steps")]
    pub steps: usize,
    /// Image height in pixels (default 22).
    #[serde(default = "default_height")]
    pub height: usize,
    /// Image width in pixels (default 50); the view is always 20 units across.
    #[serde(default = "default_width")]
    pub width: usize,
    /// Intersections per side of the grid (default 4).
    #[serde(default = "default_nodes")]
    pub grid: usize,
    /// Distance between neighbouring intersections (default 12 units).
    #[serde(default = "default_block")]
    pub block: f64,
    /// Intersections per episode (route) (default 5).
    #[serde(default = "default_turns")]
    pub turns: usize,
    /// How far before an intersection its command starts (default 5 units).
    #[serde(default = "default_command_distance")]
    pub command_distance: f64,
    /// The lateral shift before a left or right turn (default 0.25 units; lanes are 1 wide).
    #[serde(default = "default_lane_shift")]
    pub lane_shift: f64,
    /// Light the car's indicator before and during left and right turns (default false).
    #[serde(default)]
    pub indicators: bool,
}

fn default_steps() -> usize {
    6000
}
fn default_height() -> usize {
    22
}
fn default_width() -> usize {
    50
}
fn default_nodes() -> usize {
    4
}
fn default_block() -> f64 {
    12.0
}
fn default_turns() -> usize {
    5
}
fn default_command_distance() -> f64 {
    5.0
}
fn default_lane_shift() -> f64 {
    0.25
}

impl Default for DrivingParams {
    fn default() -> Self {
        Self {
            steps: default_steps(),
            height: default_height(),
            width: default_width(),
            grid: default_nodes(),
            block: default_block(),
            turns: default_turns(),
            command_distance: default_command_distance(),
            lane_shift: default_lane_shift(),
            indicators: false,
        }
    }
}

/// The most frames one set may have.
pub const MAX_STEPS: usize = 10_000_000;

impl DrivingParams {
    /// Check every value is in range; the error names the key.
    pub fn check(&self) -> Result<(), ParamError> {
        let bad = |key: &str, msg: String| Err(ParamError::param(key, msg));
        if !(1..=MAX_STEPS).contains(&self.steps) {
            return bad(
                "steps",
                format!("`steps` must be in 1..={MAX_STEPS}, got {}", self.steps),
            );
        }
        if !(8..=512).contains(&self.height) || !(8..=1024).contains(&self.width) {
            return bad(
                if (8..=512).contains(&self.height) {
                    "width"
                } else {
                    "height"
                },
                format!(
                    "the image must be 8..=512 pixels high and 8..=1024 wide, got {} × {}",
                    self.height, self.width
                ),
            );
        }
        if !(2..=64).contains(&self.grid) {
            return bad(
                "grid",
                format!("`grid` must be in 2..=64, got {}", self.grid),
            );
        }
        if !(self.block.is_finite() && (6.0..=1000.0).contains(&self.block)) {
            return bad(
                "block",
                format!("`block` must be in [6, 1000], got {}", self.block),
            );
        }
        if !(1..=1000).contains(&self.turns) {
            return bad(
                "turns",
                format!("`turns` must be in 1..=1000, got {}", self.turns),
            );
        }
        let room = self.block - 2.0 * world::HALF_ROAD - 1.0;
        if !(self.command_distance > 0.0 && self.command_distance <= room) {
            return bad(
                "command_distance",
                format!(
                    "`command_distance` must be in (0, block − 3] = (0, {room}] (a follow zone \
                     between intersections), got {}",
                    self.command_distance
                ),
            );
        }
        if !(0.0..=0.4).contains(&self.lane_shift) {
            return bad(
                "lane_shift",
                format!(
                    "`lane_shift` must be in [0, 0.4] (within the lane), got {}",
                    self.lane_shift
                ),
            );
        }
        Ok(())
    }

    /// The image's shape `[3, height, width]`.
    pub fn shape(&self) -> [usize; 3] {
        [3, self.height, self.width]
    }
}

/// Generate a set of `params.steps` frames from `seed` (episode `i`'s route and start speed
/// from `derived_rng(seed, ["driving", "episode", i])`).
pub fn generate(params: &DrivingParams, seed: u64) -> anyhow::Result<Demonstrations> {
    params
        .check()
        .map_err(|e| anyhow::anyhow!("driving: {}: {}", e.key, e.message))?;
    let grid = Grid {
        nodes: params.grid as i32,
        block: params.block,
    };
    let shape = params.shape();
    let dim: usize = shape.iter().product();
    let size = (params.height, params.width);
    let n = params.steps;
    let mut demos = Demonstrations {
        meta: DemoMeta {
            env_id: "driving".to_string(),
            expert_id: "pure-pursuit".to_string(),
            episodes: 0,
            steps: 0,
            expert_return_mean: None,
            expert_return_std: None,
            episode_returns: Vec::new(),
            seed,
            state_dim: dim,
            state_shape: shape.to_vec(),
            num_actions: NUM_COMMANDS,
            labels: LabelKind::Command,
            side_columns: SIDE_COLUMNS.iter().map(|s| s.to_string()).collect(),
            source: None,
            checksum: None,
        },
        states: Observations::with_capacity(dim, n),
        actions: Vec::with_capacity(n),
        next_states: NextStates::new(dim),
        terminated: Vec::with_capacity(n),
        truncated: Vec::with_capacity(n),
        rewards: Vec::with_capacity(n),
        side: Vec::with_capacity(n * SIDE_COLUMNS.len()),
    };
    while demos.len() < n {
        let episode = demos.meta.episodes;
        demos.meta.episodes += 1;
        let mut rng = derived_rng(seed, &["driving", "episode", &episode.to_string()]);
        let route = Route::random(&grid, params.turns, &mut rng);
        let path = route.path(&grid, params.command_distance, params.lane_shift);
        let d = route.dir(0).v();
        let mut car = Car {
            x: path[0].x,
            y: path[0].y,
            heading: d.1.atan2(d.0),
            speed: rng.gen_range(1.0..car::CRUISE),
        };
        let mut at = 0;
        let mut image = Vec::with_capacity(dim);
        image.clear();
        loop {
            at = car::nearest(&path, &car, at, 40);
            let command = path[at].command;
            let indicator = match command {
                LEFT if params.indicators => Indicator::Left,
                RIGHT if params.indicators => Indicator::Right,
                _ => Indicator::Off,
            };
            if image.is_empty() {
                render::render(&grid, &car, indicator, size, &mut image);
            }
            let controls: Controls = car::drive(&path, &car, at);
            demos.states.push(&image);
            demos.actions.push(command);
            demos.side.extend_from_slice(&[
                car.speed as f32,
                controls.steer as f32,
                controls.accel as f32,
                car.x as f32,
                car.y as f32,
                car.heading as f32,
            ]);
            car.step(controls);
            // The next frame, as the camera sees it after the step (same command's indicator:
            // it is the frame of the next transition unless the episode ends).
            let next_at = car::nearest(&path, &car, at, 40);
            let next_indicator = match path[next_at].command {
                LEFT if params.indicators => Indicator::Left,
                RIGHT if params.indicators => Indicator::Right,
                _ => Indicator::Off,
            };
            image.clear();
            render::render(&grid, &car, next_indicator, size, &mut image);
            demos.rewards.push(0.0);
            demos.terminated.push(false);
            let route_done =
                next_at + (car::lookahead(car.speed) / world::PATH_STEP) as usize + 1 >= path.len();
            let budget_done = demos.len() >= n;
            demos.truncated.push(route_done || budget_done);
            if route_done || budget_done {
                demos.next_states.push_own(&image);
                break;
            }
            // The episode goes on with this very frame as its next state.
            demos.next_states.push_following();
        }
    }
    demos.meta.steps = demos.len();
    Ok(demos)
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::{FOLLOW, STRAIGHT};

    fn small(steps: usize) -> DrivingParams {
        DrivingParams {
            steps,
            ..DrivingParams::default()
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_set_and_another_seed_another() {
        let a = generate(&small(400), 7).unwrap();
        let b = generate(&small(400), 7).unwrap();
        assert_eq!(a, b);
        let c = generate(&small(400), 8).unwrap();
        assert_ne!(a.states, c.states);
        assert_eq!(a.len(), 400);
        assert_eq!((a.states.len(), a.states.dim()), (400, 3 * 22 * 50));
        // Supersampled colours are not bytes over 255: the frames stay f32; next states are
        // stored at the episode ends only.
        assert_eq!(a.states.encoding(), usn_core::obs::Encoding::F32);
        assert_eq!(
            a.next_states.stored(),
            a.truncated.iter().filter(|&&t| t).count()
        );
        assert_eq!(a.side.len(), 400 * SIDE_COLUMNS.len());
        assert!(a.truncated[399]);
        a.check_finite().unwrap();
        // The next state of a transition inside an episode is the next transition's state.
        for i in 0..399 {
            if !a.truncated[i] {
                let mut next = vec![0.0; a.states.dim()];
                a.next_view().row_into(i, &mut next);
                assert_eq!(next, *a.states.row(i + 1), "frame {i}");
            }
        }
    }

    /// "A car told left turns left at the next intersection": over every stretch of frames
    /// under one turn command, the car's heading from the stretch's first frame to 15 frames
    /// (1.5 s) after it — on the road beyond the intersection, under follow — changes by +90°
    /// (left), −90° (right) or 0° (straight), within 10°; and every command occurs.
    #[test]
    fn the_command_is_the_turn_the_car_then_takes() {
        let demos = generate(&small(6000), 11).unwrap();
        let w = SIDE_COLUMNS.len();
        let heading = |i: usize| f64::from(demos.side[i * w + 5]);
        let mut seen = [0usize; NUM_COMMANDS];
        let mut i = 0;
        while i < demos.len() {
            let c = demos.actions[i];
            let mut j = i;
            while j + 1 < demos.len() && demos.actions[j + 1] == c && !demos.truncated[j] {
                j += 1;
            }
            // Judge only stretches that ran to completion inside their episode.
            let after = j + 15;
            let complete = after < demos.len() && !(j..after).any(|k| demos.truncated[k]);
            if c != FOLLOW && complete {
                let turned = car::wrap(heading(after) - heading(i)).to_degrees();
                let expected = match c {
                    LEFT => 90.0,
                    RIGHT => -90.0,
                    STRAIGHT => 0.0,
                    _ => unreachable!(),
                };
                assert!(
                    (turned - expected).abs() < 10.0,
                    "frames {i}..={j} under {}: turned {turned:.1}°",
                    world::COMMAND_NAMES[c as usize]
                );
                assert_eq!(demos.actions[j + 1], FOLLOW, "a turn is followed by follow");
            }
            if complete || c == FOLLOW {
                seen[c as usize] += 1;
            }
            i = j + 1;
        }
        assert!(
            seen.iter().all(|&k| k >= 5),
            "stretches per command: {seen:?}"
        );
    }

    #[test]
    fn params_are_checked_with_the_key_named() {
        let table = |s: &str| s.parse::<toml::Table>().unwrap();
        let parse = |s: &str| usn_core::params::params_from_table::<DrivingParams>(&table(s));
        assert_eq!(parse("").unwrap(), DrivingParams::default());
        assert!(parse("stepz = 3")
            .unwrap_err()
            .message
            .contains("unknown field"));
        let key = |s: &str| parse(s).unwrap().check().unwrap_err().key.to_string();
        assert_eq!(key("steps = 0"), "params.steps");
        assert_eq!(key("height = 4"), "params.height");
        assert_eq!(key("width = 2000"), "params.width");
        assert_eq!(key("command_distance = 9.5"), "params.command_distance");
        assert_eq!(key("lane_shift = 0.6"), "params.lane_shift");
        assert!(parse("height = 88\nwidth = 200").unwrap().check().is_ok());
    }
}
