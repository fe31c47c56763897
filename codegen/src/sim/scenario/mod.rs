//! Scenarios as data: a small TOML file per flight (`schedules/scenarios/`).
//!
//! ```toml
//! name = "circle"
//! description = "..."
//! duration = 4.5                 # s
//! step = 1e-4                    # s, RK4 step; must divide the control period
//! controllers = ["hover-lqr", "scheduled-lqr", "mpc-admm", "mpc-clarabel"]
//!
//! [start]                        # relative to the reference at t = 0
//! position = [0.0, 0.0, 0.0]     # m
//! velocity = [0.0, 0.0, 0.0]     # m/s, body frame
//! attitude = [0.0, 0.0, 0.0]     # deg, roll pitch yaw
//! rates = [0.0, 0.0, 0.0]        # deg/s, body frame (p, q; r is the plant's yaw rate)
//!
//! [reference]                    # one of:
//! kind = "hold"                  #   position = [x, y, z]
//! kind = "circle"                #   radius, speed, center, ramp (s to reach speed), plane "xy"
//! kind = "dash"                  #   speed, max_tilt (deg), hold (s), start (s), direction [x, y]
//! kind = "step"                  #   offset = [x, y, z], at (s)
//!
//! [settle]                       # "settled": error below tolerance over the final window
//! tolerance = 0.001              # m
//! window = 0.2                   # s
//!
//! [realism]                      # everything off by default
//! seed = 1
//! drag = { b_w = 2e-4, r_w = 9e-3 }
//! yaw_rate = 0.0                 # rad/s, constant
//! mocap = { rate = 240.0, position_noise = 2e-4, attitude_noise = 0.3 }   # Hz, m, deg (1 sigma)
//! delay = 0.0                    # s, input delay (rounded to RK4 steps)
//! thrust_scale = 1.0             # multiplies the thrust map
//! roll_torque_scale = 1.0
//! pitch_torque_scale = 1.0
//! tilt = [0.0, 0.0]              # deg, thrust-vector offset about x_b, y_b
//! disturbance = { force = 1e-5, correlation = 0.05 }   # N (1 sigma per axis), s
//! pushes = [{ start = 0.5, duration = 0.02, force = [5e-3, 0.0, 0.0] }]   # s, s, N (world)
//! ```
//!
//! Every error names the file, line and column.

use crate::model::Drag;
use crate::spec::{line_col, one_line};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use toml::Spanned;

mod kind;
pub mod lookup;

pub use kind::ControllerKind;

/// The reference the robot flies.
#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    /// A fixed position.
    Hold {
        /// World position, m.
        position: [f64; 3],
    },
    /// A horizontal circle flown counter-clockwise from `center + (radius, 0, 0)`.
    Circle {
        /// m.
        radius: f64,
        /// Tangential speed once ramped up, m/s.
        speed: f64,
        /// World centre, m.
        center: [f64; 3],
        /// Time to reach `speed` from rest (smooth), s; 0 starts at speed.
        ramp: f64,
    },
    /// Accelerate to `speed`, hold it, brake to a stop, along `direction`.
    Dash {
        /// Cruise speed, m/s.
        speed: f64,
        /// Peak tilt of the feed-forward attitude, rad: sets the peak
        /// acceleration `g tan(max_tilt)`.
        max_tilt: f64,
        /// Cruise time, s.
        hold: f64,
        /// Start of the acceleration, s.
        start: f64,
        /// Unit direction in the world X-Y plane.
        direction: [f64; 2],
    },
    /// A jump of the set point by `offset` at time `at`.
    Step {
        /// World offset, m.
        offset: [f64; 3],
        /// s.
        at: f64,
    },
}

/// Motion capture: pose sampled at `rate`, with noise; velocities and body
/// rates by finite differences of consecutive samples (as in the paper).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mocap {
    /// Hz.
    pub rate: f64,
    /// Position noise, m (1 sigma, per axis).
    pub position_noise: f64,
    /// Attitude noise, rad (1 sigma, per angle).
    pub attitude_noise: f64,
}

/// A random force: first-order Gauss-Markov per world axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disturbance {
    /// Stationary 1-sigma force per axis, N.
    pub force: f64,
    /// Correlation time, s.
    pub correlation: f64,
}

/// A constant world-frame force over an interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    /// s.
    pub start: f64,
    /// s.
    pub duration: f64,
    /// N, world frame.
    pub force: [f64; 3],
}

/// Everything beyond the ideal plant; all off by default.
#[derive(Debug, Clone, PartialEq)]
pub struct Realism {
    /// Seed of every random draw.
    pub seed: u64,
    /// Stroke-averaged drag (MODEL.md); `None` = the paper's model.
    pub drag: Option<Drag>,
    /// Constant yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Motion capture instead of the exact state.
    pub mocap: Option<Mocap>,
    /// Input delay, s.
    pub delay: f64,
    /// Thrust map factor.
    pub thrust_scale: f64,
    /// Roll torque map factor.
    pub roll_torque_scale: f64,
    /// Pitch torque map factor.
    pub pitch_torque_scale: f64,
    /// Thrust-vector tilt about x_b, y_b, rad.
    pub tilt: [f64; 2],
    /// Random force.
    pub disturbance: Option<Disturbance>,
    /// Deterministic pushes.
    pub pushes: Vec<Push>,
}

impl Default for Realism {
    fn default() -> Self {
        Self {
            seed: 1,
            drag: None,
            yaw_rate: 0.0,
            mocap: None,
            delay: 0.0,
            thrust_scale: 1.0,
            roll_torque_scale: 1.0,
            pitch_torque_scale: 1.0,
            tilt: [0.0; 2],
            disturbance: None,
            pushes: Vec::new(),
        }
    }
}

/// The initial state relative to the reference at `t = 0`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Start {
    /// m.
    pub position: [f64; 3],
    /// Body velocity, m/s.
    pub velocity: [f64; 3],
    /// Roll, pitch, yaw, rad.
    pub attitude: [f64; 3],
    /// Body rates p, q, rad/s.
    pub rates: [f64; 2],
}

/// When a flight counts as settled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settle {
    /// Position error bound, m.
    pub tolerance: f64,
    /// Final window over which the bound must hold, s.
    pub window: f64,
}

/// A validated scenario (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name (the file stem by convention).
    pub name: String,
    /// One line for people.
    pub description: String,
    /// Flight time, s.
    pub duration: f64,
    /// RK4 step, s.
    pub step: f64,
    /// Controllers flown when the command line names none.
    pub controllers: Vec<ControllerKind>,
    /// Initial offset.
    pub start: Start,
    /// What to fly.
    pub reference: Reference,
    /// Settling criterion.
    pub settle: Settle,
    /// Plant and sensor options.
    pub realism: Realism,
    /// The file it came from.
    pub file: PathBuf,
}

/// A scenario file that cannot be used: file, line, column and cause.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}:{column}: {message}", file.display())]
pub struct ScenarioError {
    /// File.
    pub file: PathBuf,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// Cause.
    pub message: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: Spanned<String>,
    #[serde(default)]
    description: String,
    duration: Spanned<f64>,
    #[serde(default)]
    step: Option<Spanned<f64>>,
    #[serde(default)]
    controllers: Option<Spanned<Vec<Spanned<String>>>>,
    #[serde(default)]
    start: Option<RawStart>,
    reference: Spanned<RawReference>,
    #[serde(default)]
    settle: Option<Spanned<RawSettle>>,
    #[serde(default)]
    realism: Option<RawRealism>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawStart {
    #[serde(default)]
    position: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    velocity: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    attitude: Option<Spanned<[f64; 3]>>,
    #[serde(default)]
    rates: Option<Spanned<[f64; 2]>>,
}

#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
enum RawReference {
    Hold {
        #[serde(default)]
        position: [f64; 3],
    },
    Circle {
        radius: f64,
        speed: f64,
        #[serde(default)]
        center: [f64; 3],
        #[serde(default)]
        ramp: f64,
    },
    Dash {
        speed: f64,
        max_tilt: f64,
        hold: f64,
        #[serde(default)]
        start: f64,
        #[serde(default = "x_axis")]
        direction: [f64; 2],
    },
    Step {
        offset: [f64; 3],
        #[serde(default)]
        at: f64,
    },
}

fn x_axis() -> [f64; 2] {
    [1.0, 0.0]
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSettle {
    tolerance: f64,
    window: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMocap {
    rate: f64,
    #[serde(default)]
    position_noise: f64,
    #[serde(default)]
    attitude_noise: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDisturbance {
    force: f64,
    correlation: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPush {
    start: f64,
    duration: f64,
    force: [f64; 3],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDrag {
    b_w: f64,
    r_w: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRealism {
    #[serde(default)]
    seed: Option<u64>,
    #[serde(default)]
    drag: Option<Spanned<RawDrag>>,
    #[serde(default)]
    yaw_rate: Option<Spanned<f64>>,
    #[serde(default)]
    mocap: Option<Spanned<RawMocap>>,
    #[serde(default)]
    delay: Option<Spanned<f64>>,
    #[serde(default)]
    thrust_scale: Option<Spanned<f64>>,
    #[serde(default)]
    roll_torque_scale: Option<Spanned<f64>>,
    #[serde(default)]
    pitch_torque_scale: Option<Spanned<f64>>,
    #[serde(default)]
    tilt: Option<Spanned<[f64; 2]>>,
    #[serde(default)]
    disturbance: Option<Spanned<RawDisturbance>>,
    #[serde(default)]
    pushes: Option<Spanned<Vec<RawPush>>>,
}

const DEG: f64 = std::f64::consts::PI / 180.0;

struct Check<'a> {
    file: &'a Path,
    text: &'a str,
}

impl Check<'_> {
    fn err(&self, span: std::ops::Range<usize>, message: impl Into<String>) -> ScenarioError {
        let (line, column) = line_col(self.text, span.start);
        ScenarioError {
            file: self.file.to_path_buf(),
            line,
            column,
            message: message.into(),
        }
    }

    /// `ok(values)` or an error at `span` saying `what` must be `rule`.
    fn require(
        &self,
        span: std::ops::Range<usize>,
        ok: bool,
        what: &str,
        rule: &str,
    ) -> Result<(), ScenarioError> {
        if ok {
            Ok(())
        } else {
            Err(self.err(span, format!("{what} must be {rule}")))
        }
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Scenario {
    /// Parses and validates scenario `text`; `file` names it in errors.
    pub fn parse(file: &Path, text: &str) -> Result<Self, ScenarioError> {
        let c = Check { file, text };
        let raw: RawScenario = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map_or((1, 1), |s| line_col(text, s.start));
            ScenarioError {
                file: file.to_path_buf(),
                line,
                column,
                message: one_line(e.message()),
            }
        })?;
        let name = raw.name.get_ref().trim().to_string();
        c.require(raw.name.span(), !name.is_empty(), "name", "non-empty")?;
        let duration = *raw.duration.get_ref();
        c.require(
            raw.duration.span(),
            duration.is_finite() && duration > 0.0 && duration <= 600.0,
            "duration",
            "a time in (0, 600] s",
        )?;
        let step = match &raw.step {
            Some(s) => {
                let v = *s.get_ref();
                c.require(
                    s.span(),
                    v.is_finite() && v > 0.0 && v <= 0.01,
                    "step",
                    "a time in (0, 0.01] s",
                )?;
                v
            }
            None => 1e-4,
        };
        let controllers = match &raw.controllers {
            None => ControllerKind::DEFAULT.to_vec(),
            Some(list) => {
                let mut out = Vec::new();
                for n in list.get_ref() {
                    let k = ControllerKind::from_name(n.get_ref()).ok_or_else(|| {
                        c.err(
                            n.span(),
                            format!(
                                "unknown controller '{}' (expected one of: {})",
                                n.get_ref(),
                                ControllerKind::ALL.map(ControllerKind::name).join(", ")
                            ),
                        )
                    })?;
                    if !out.contains(&k) {
                        out.push(k);
                    }
                }
                c.require(list.span(), !out.is_empty(), "controllers", "non-empty")?;
                out
            }
        };
        let start = {
            let s = raw.start.unwrap_or_default();
            let get3 = |v: &Option<Spanned<[f64; 3]>>, what: &str| match v {
                Some(v) => c
                    .require(v.span(), finite(v.get_ref()), what, "finite")
                    .map(|_| *v.get_ref()),
                None => Ok([0.0; 3]),
            };
            let attitude = get3(&s.attitude, "start.attitude")?;
            c.require(
                s.attitude.as_ref().map_or(0..0, |a| a.span()),
                attitude.iter().take(2).all(|a| a.abs() < 89.0),
                "start.attitude",
                "within +-89 deg in roll and pitch",
            )?;
            let rates = match &s.rates {
                Some(v) => {
                    c.require(v.span(), finite(v.get_ref()), "start.rates", "finite")?;
                    *v.get_ref()
                }
                None => [0.0; 2],
            };
            Start {
                position: get3(&s.position, "start.position")?,
                velocity: get3(&s.velocity, "start.velocity")?,
                attitude: attitude.map(|a| a * DEG),
                rates: rates.map(|r| r * DEG),
            }
        };
        let reference = reference(&c, &raw.reference)?;
        let settle = match &raw.settle {
            Some(s) => {
                let r = s.get_ref();
                c.require(
                    s.span(),
                    r.tolerance.is_finite()
                        && r.tolerance > 0.0
                        && r.window.is_finite()
                        && r.window > 0.0
                        && r.window <= duration,
                    "settle",
                    "a positive tolerance (m) and a window (s) no longer than the flight",
                )?;
                Settle {
                    tolerance: r.tolerance,
                    window: r.window,
                }
            }
            None => Settle {
                tolerance: 1e-3,
                window: duration.min(0.2),
            },
        };
        let realism = match raw.realism {
            Some(r) => realism(&c, r)?,
            None => Realism::default(),
        };
        Ok(Scenario {
            name,
            description: one_line(&raw.description),
            duration,
            step,
            controllers,
            start,
            reference,
            settle,
            realism,
            file: file.to_path_buf(),
        })
    }

    /// Reads and validates a scenario file.
    pub fn read(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: path.to_path_buf(),
            line: 1,
            column: 1,
            message: format!("cannot read: {e}"),
        })?;
        Self::parse(path, &text)
    }
}

fn reference(c: &Check<'_>, r: &Spanned<RawReference>) -> Result<Reference, ScenarioError> {
    let span = r.span();
    let need = |ok: bool, rule: &str| c.require(span.clone(), ok, "reference", rule);
    Ok(match r.get_ref() {
        RawReference::Hold { position } => {
            need(finite(position), "a finite position")?;
            Reference::Hold {
                position: *position,
            }
        }
        RawReference::Circle {
            radius,
            speed,
            center,
            ramp,
        } => {
            need(
                radius.is_finite() && *radius > 0.0,
                "a circle with a positive radius (m)",
            )?;
            need(
                speed.is_finite() && *speed > 0.0,
                "a circle with a positive speed (m/s)",
            )?;
            need(
                ramp.is_finite() && *ramp >= 0.0,
                "a circle with a ramp time >= 0 s",
            )?;
            need(finite(center), "a circle with a finite center")?;
            Reference::Circle {
                radius: *radius,
                speed: *speed,
                center: *center,
                ramp: *ramp,
            }
        }
        RawReference::Dash {
            speed,
            max_tilt,
            hold,
            start,
            direction,
        } => {
            need(
                speed.is_finite() && *speed > 0.0,
                "a dash with a positive speed (m/s)",
            )?;
            need(
                max_tilt.is_finite() && *max_tilt > 0.0 && *max_tilt < 80.0,
                "a dash with max_tilt in (0, 80) deg",
            )?;
            need(
                hold.is_finite() && *hold >= 0.0 && start.is_finite() && *start >= 0.0,
                "a dash with hold and start times >= 0 s",
            )?;
            let n = direction[0].hypot(direction[1]);
            need(
                n.is_finite() && n > 0.0,
                "a dash with a non-zero direction [x, y]",
            )?;
            Reference::Dash {
                speed: *speed,
                max_tilt: max_tilt * DEG,
                hold: *hold,
                start: *start,
                direction: [direction[0] / n, direction[1] / n],
            }
        }
        RawReference::Step { offset, at } => {
            need(
                finite(offset) && at.is_finite() && *at >= 0.0,
                "a step with a finite offset (m) and a time at >= 0 s",
            )?;
            Reference::Step {
                offset: *offset,
                at: *at,
            }
        }
    })
}

fn realism(c: &Check<'_>, r: RawRealism) -> Result<Realism, ScenarioError> {
    let mut out = Realism::default();
    if let Some(s) = r.seed {
        out.seed = s;
    }
    if let Some(d) = &r.drag {
        let v = d.get_ref();
        c.require(
            d.span(),
            v.b_w.is_finite() && v.b_w >= 0.0 && v.r_w.is_finite(),
            "realism.drag",
            "b_w >= 0 (N s/m) and a finite r_w (m)",
        )?;
        out.drag = Some(Drag {
            b_w: v.b_w,
            r_w: v.r_w,
        });
    }
    let scalar = |v: &Option<Spanned<f64>>,
                  what: &str,
                  ok: &dyn Fn(f64) -> bool,
                  rule: &str,
                  default: f64|
     -> Result<f64, ScenarioError> {
        match v {
            Some(s) => {
                let x = *s.get_ref();
                c.require(s.span(), x.is_finite() && ok(x), what, rule)?;
                Ok(x)
            }
            None => Ok(default),
        }
    };
    out.yaw_rate = scalar(&r.yaw_rate, "realism.yaw_rate", &|_| true, "finite", 0.0)?;
    out.delay = scalar(
        &r.delay,
        "realism.delay",
        &|x| (0.0..=1.0).contains(&x),
        "a time in [0, 1] s",
        0.0,
    )?;
    let factor = |x: f64| x > 0.0 && x < 10.0;
    out.thrust_scale = scalar(
        &r.thrust_scale,
        "realism.thrust_scale",
        &factor,
        "a factor in (0, 10)",
        1.0,
    )?;
    out.roll_torque_scale = scalar(
        &r.roll_torque_scale,
        "realism.roll_torque_scale",
        &factor,
        "a factor in (0, 10)",
        1.0,
    )?;
    out.pitch_torque_scale = scalar(
        &r.pitch_torque_scale,
        "realism.pitch_torque_scale",
        &factor,
        "a factor in (0, 10)",
        1.0,
    )?;
    if let Some(t) = &r.tilt {
        let v = t.get_ref();
        c.require(
            t.span(),
            v.iter().all(|a| a.is_finite() && a.abs() < 45.0),
            "realism.tilt",
            "two angles within +-45 deg",
        )?;
        out.tilt = v.map(|a| a * DEG);
    }
    if let Some(m) = &r.mocap {
        let v = m.get_ref();
        c.require(
            m.span(),
            v.rate.is_finite()
                && v.rate > 0.0
                && v.position_noise.is_finite()
                && v.position_noise >= 0.0
                && v.attitude_noise.is_finite()
                && v.attitude_noise >= 0.0,
            "realism.mocap",
            "a positive rate (Hz) and noise levels >= 0 (m, deg)",
        )?;
        out.mocap = Some(Mocap {
            rate: v.rate,
            position_noise: v.position_noise,
            attitude_noise: v.attitude_noise * DEG,
        });
    }
    if let Some(d) = &r.disturbance {
        let v = d.get_ref();
        c.require(
            d.span(),
            v.force.is_finite()
                && v.force >= 0.0
                && v.correlation.is_finite()
                && v.correlation > 0.0,
            "realism.disturbance",
            "a force >= 0 (N) and a positive correlation time (s)",
        )?;
        out.disturbance = Some(Disturbance {
            force: v.force,
            correlation: v.correlation,
        });
    }
    if let Some(p) = &r.pushes {
        for (i, push) in p.get_ref().iter().enumerate() {
            c.require(
                p.span(),
                push.start.is_finite()
                    && push.start >= 0.0
                    && push.duration.is_finite()
                    && push.duration > 0.0
                    && finite(&push.force),
                &format!("realism.pushes[{i}]"),
                "a start >= 0 s, a positive duration (s) and a finite force (N)",
            )?;
            out.pushes.push(Push {
                start: push.start,
                duration: push.duration,
                force: push.force,
            });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
