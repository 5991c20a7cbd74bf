//! The controller's logic: the approach/tracking supervisor of Section 6 around the two laws.
//!
//! Why this file is long: the supervisor's phase logic and the two references it is evaluated
//! against (`ExactReference` on the metric grid, `ReferenceWalk` along a scan) belong together.

use crate::kinematics::{ArcPoint, ArcWalk, Pose, Velocity};
use crate::laws::{
    approach_control, approach_lyapunov, approach_lyapunov_rate, error_coords, error_coords_with_heading,
    tracking_control, tracking_lyapunov_and_rate, ApproachGains, ErrorCoords, ReferencePoint, ReferenceState,
    TrackingGains, TrackingLook,
};
use crate::plan::Plan;
use crate::time::{to_seconds, Nanos};
use serde::{Deserialize, Serialize};

/// Which laws a run uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Approach the reference's start point only (Section 5.1).
    Approach,
    /// Track the reference from t = 0 (Section 5.2).
    Track,
    /// Approach while farther than the switch distance from the path's start, then track;
    /// the reference's clock starts at the switch (Section 6).
    Supervised,
}

/// The phase of a run, i.e. which law is active.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Phase {
    /// The approach law (eqs. 20–21) towards the path's start.
    Approaching,
    /// The tracking law (eqs. 25–28).
    Tracking,
}

impl Phase {
    /// A small integer for wire formats: 0 approaching, 1 tracking.
    pub fn code(self) -> u8 {
        match self {
            Phase::Approaching => 0,
            Phase::Tracking => 1,
        }
    }

    /// The phase of a wire code, if valid.
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Phase::Approaching),
            1 => Some(Phase::Tracking),
            _ => None,
        }
    }

    /// Lower-case name, as in reports.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Approaching => "approaching",
            Phase::Tracking => "tracking",
        }
    }
}

/// Parameters of the controller: mode, gains and distances.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// Which laws are used.
    pub mode: Mode,
    /// Gains of the approach law.
    pub approach: ApproachGains,
    /// Gains of the tracking law.
    pub tracking: TrackingGains,
    /// Distance from the path's start below which the supervisor switches to tracking (m).
    #[serde(default = "default_switch_distance")]
    pub switch_distance_m: f64,
    /// Arrival tolerance of the approach law (m): inside it α := 0 and the robot is stopped.
    #[serde(default = "default_arrival_tolerance")]
    pub arrival_tolerance_m: f64,
    /// The largest `|v|` and `|w|` the robot can do, when the laws' commands are saturated to
    /// them (curvature kept, [`saturate`]). Not written in `[controller]`: a scenario's
    /// `[prediction]` section sets it (`model = "p3dx"`), so that the centre never asks
    /// for more than the robot it drives can do.
    #[serde(skip)]
    pub command_limits: Option<Velocity>,
}

/// `u` scaled into `|v| ≤ limits.v`, `|w| ≤ limits.w` with its curvature `w/v` kept:
/// `u / max(1, |v|/v_max, |w|/w_max)`; a command within the limits is returned as it is.
///
/// Scaling by one positive factor keeps the path the command steers along, and for the
/// approach law, whose `V̇` is linear in the input, keeps `V̇ < 0`: `V̇(u/s) = V̇(u)/s`.
#[inline]
pub fn saturate(u: Velocity, limits: Velocity) -> Velocity {
    let s = (u.v.abs() / limits.v).max(u.w.abs() / limits.w);
    if s > 1.0 {
        Velocity::new(u.v / s, u.w / s)
    } else {
        u
    }
}

impl ControllerConfig {
    /// A command as the controller sends it: saturated when [`command_limits`](Self::command_limits)
    /// are set, as it is otherwise.
    #[inline]
    pub fn limit(&self, u: Velocity) -> Velocity {
        match self.command_limits {
            Some(l) => saturate(u, l),
            None => u,
        }
    }
}

fn default_switch_distance() -> f64 {
    1.0
}
fn default_arrival_tolerance() -> f64 {
    0.01
}

/// Where the reference is, for a phase: the context a prediction needs besides the plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseContext {
    /// The active phase.
    pub phase: Phase,
    /// Run time at which the reference's clock reads 0 (the switch time; 0 in track mode).
    pub reference_epoch: Nanos,
}

impl PhaseContext {
    /// The reference state at run time `t` for this phase: the fixed path start while
    /// approaching, the moving reference while tracking.
    #[inline]
    pub fn reference(&self, plan: &Plan, t: Nanos) -> ReferenceState {
        match self.phase {
            Phase::Approaching => ReferenceState {
                pose: plan.start(),
                velocity: Velocity::ZERO,
            },
            Phase::Tracking => plan.state_at(t - self.reference_epoch),
        }
    }
}

/// The reference of a phase at any instants, bit for bit as [`PhaseContext::reference`]
/// gives it, keeping the current piece's start and its heading's sine and cosine between
/// calls: one `sin_cos` per instant instead of two, and the same value whatever instants
/// came before (the metric grid is recorded in differently cut intervals by the simulator
/// and by the monitor, and must give the same sums).
pub struct ExactReference<'a> {
    plan: &'a Plan,
    ctx: PhaseContext,
    /// The piece last used: `[start, end)` in reference time, its start state and heading.
    piece: Option<(Nanos, Nanos, ReferenceState, (f64, f64))>,
}

impl<'a> ExactReference<'a> {
    /// `ctx`'s reference along `plan`.
    pub fn new(plan: &'a Plan, ctx: PhaseContext) -> Self {
        Self {
            plan,
            ctx,
            piece: None,
        }
    }

    /// The reference at run time `t`.
    #[inline]
    pub fn at(&mut self, t: Nanos) -> ReferenceState {
        if self.ctx.phase == Phase::Approaching {
            return self.ctx.reference(self.plan, t);
        }
        let local = t - self.ctx.reference_epoch;
        let piece = match self.piece {
            Some(p) if p.0 <= local && local < p.1 => p,
            _ => {
                let (start, state) = self.plan.piece_at(local);
                // Before the plan and after it the reference is at rest: exact as it is.
                if state.velocity == Velocity::ZERO || start == Nanos::MIN {
                    return self.ctx.reference(self.plan, t);
                }
                let end = self.plan.next_boundary_after(local).unwrap_or(Nanos::MAX);
                let p = (start, end, state, state.pose.theta.sin_cos());
                self.piece = Some(p);
                p
            }
        };
        let (start, _, state, (sin0, cos0)) = piece;
        ReferenceState {
            pose: crate::kinematics::arc_with_heading(
                state.pose,
                sin0,
                cos0,
                state.velocity,
                to_seconds(local - start),
            ),
            velocity: state.velocity,
        }
    }
}

/// The reference of a phase at a sequence of instants, walked along the plan's arcs
/// ([`ArcWalk`]) wherever the instants are evenly spaced inside one piece of the plan: no
/// `sin_cos` per instant. The first instant of a piece, a change of spacing and a piece
/// boundary start over from the exact reference ([`PhaseContext::reference`]). The walk stays
/// within ~1e-12 m of the exact arc (it re-synchronises every [`ArcWalk::RESYNC`] points).
pub struct ReferenceWalk<'a> {
    plan: &'a Plan,
    ctx: PhaseContext,
    /// The piece the last instant fell in: where it ends (run time) and how it moves.
    piece_end: Nanos,
    piece: Piece,
    /// The last instant asked.
    last: Option<Nanos>,
}

enum Piece {
    /// The reference stands still (approaching, a piece at rest, before or after the plan).
    Fixed(ReferencePoint),
    /// A moving piece starting at run time `start` in `state`.
    Moving {
        start: Nanos,
        state: ReferenceState,
        /// The walk and its spacing (ns), from the piece's second instant on.
        walk: Option<(Nanos, ArcWalk)>,
    },
}

impl<'a> ReferenceWalk<'a> {
    /// A walk of `ctx`'s reference along `plan`.
    pub fn new(plan: &'a Plan, ctx: PhaseContext) -> Self {
        Self {
            plan,
            ctx,
            piece_end: Nanos::MIN,
            piece: Piece::Fixed(ReferencePoint::of(ctx.reference(plan, 0))),
            last: None,
        }
    }

    /// The reference at run time `t`.
    #[inline]
    pub fn at(&mut self, t: Nanos) -> ReferencePoint {
        let previous = self.last.replace(t);
        let onward = previous.is_some_and(|l| l < t) && t < self.piece_end;
        if !onward {
            self.enter_piece(t);
        }
        let step = previous.filter(|_| onward).map(|l| t - l);
        match &mut self.piece {
            Piece::Fixed(point) => *point,
            Piece::Moving { start, state, walk } => {
                let tau = to_seconds(t - *start);
                let point = match (walk.as_mut(), step) {
                    (Some((h, w)), Some(s)) if *h == s => {
                        w.advance_to(tau);
                        w.point()
                    }
                    // The second instant of the piece, or a new spacing: a walk from here.
                    (_, Some(s)) => {
                        let (sin0, cos0) = state.pose.theta.sin_cos();
                        let w = ArcWalk::new(state.pose, sin0, cos0, state.velocity, tau, to_seconds(s));
                        walk.insert((s, w)).1.point()
                    }
                    // The first instant of the piece: exact.
                    (_, None) => return ReferencePoint::of(self.ctx.reference(self.plan, t)),
                };
                ReferencePoint {
                    state: ReferenceState {
                        pose: point.pose,
                        velocity: state.velocity,
                    },
                    sin_theta: point.sin_theta,
                    cos_theta: point.cos_theta,
                }
            }
        }
    }

    /// Starts over in the piece containing `t`.
    fn enter_piece(&mut self, t: Nanos) {
        match self.ctx.phase {
            Phase::Approaching => {
                self.piece = Piece::Fixed(ReferencePoint::of(self.ctx.reference(self.plan, t)));
                self.piece_end = Nanos::MAX;
            }
            Phase::Tracking => {
                let epoch = self.ctx.reference_epoch;
                let local = t - epoch;
                self.piece_end = self
                    .plan
                    .next_boundary_after(local)
                    .map_or(Nanos::MAX, |b| b.saturating_add(epoch));
                let (t0, state) = self.plan.piece_at(local);
                self.piece = if state.velocity == Velocity::ZERO {
                    Piece::Fixed(ReferencePoint::of(self.ctx.reference(self.plan, t)))
                } else {
                    Piece::Moving {
                        start: t0 + epoch,
                        state,
                        walk: None,
                    }
                };
            }
        }
    }
}

/// V and its held-input rate for `robot` under `u` in `ctx` at run time `t`.
#[inline]
pub fn lyapunov_and_rate(
    cfg: &ControllerConfig,
    plan: &Plan,
    ctx: PhaseContext,
    t: Nanos,
    robot: Pose,
    u: Velocity,
) -> (f64, f64) {
    let reference = ctx.reference(plan, t);
    lyapunov_and_rate_at(cfg, ctx.phase, robot, &reference, u)
}

/// V and its held-input rate given the reference state already evaluated.
#[inline]
pub fn lyapunov_and_rate_at(
    cfg: &ControllerConfig,
    phase: Phase,
    robot: Pose,
    reference: &ReferenceState,
    u: Velocity,
) -> (f64, f64) {
    match phase {
        Phase::Approaching => {
            let e = error_coords(robot, reference.pose, cfg.arrival_tolerance_m);
            (
                approach_lyapunov(&cfg.approach, e),
                approach_lyapunov_rate(&cfg.approach, e, u),
            )
        }
        Phase::Tracking => tracking_lyapunov_and_rate(&cfg.tracking, robot, reference, u),
    }
}

/// [`lyapunov_and_rate_at`] for a point of a walked arc and a walked reference, whose
/// headings' sines and cosines are known (the prediction scans): no `sin_cos` and, while
/// tracking, no `atan2` ([`TrackingLook`]).
#[inline]
pub fn lyapunov_and_rate_at_point(
    cfg: &ControllerConfig,
    phase: Phase,
    robot: ArcPoint,
    reference: &ReferencePoint,
    u: Velocity,
) -> (f64, f64) {
    match phase {
        Phase::Approaching => {
            let e = approach_error_at_point(cfg, robot, &reference.state);
            (
                approach_lyapunov(&cfg.approach, e),
                approach_lyapunov_rate(&cfg.approach, e, u),
            )
        }
        Phase::Tracking => {
            let look = tracking_look(cfg, robot, reference);
            (look.lyapunov(), look.rate(&cfg.tracking, &reference.state, u))
        }
    }
}

/// The tracking law's V and V̇ at a walked point ([`TrackingLook`]).
#[inline]
pub fn tracking_look(cfg: &ControllerConfig, robot: ArcPoint, reference: &ReferencePoint) -> TrackingLook {
    TrackingLook::new(
        &cfg.tracking,
        robot.pose,
        (robot.sin_theta, robot.cos_theta),
        &reference.state,
        (reference.sin_theta, reference.cos_theta),
    )
}

/// The approach error coordinates of a point of a walked arc.
#[inline]
pub fn approach_error_at_point(
    cfg: &ControllerConfig,
    robot: ArcPoint,
    reference: &ReferenceState,
) -> ErrorCoords {
    error_coords_with_heading(
        robot.pose,
        robot.sin_theta,
        robot.cos_theta,
        reference.pose,
        cfg.arrival_tolerance_m,
    )
}

/// The control law `K(ξ)` of a phase, for `robot` and an evaluated reference.
#[inline]
pub fn control_law(
    cfg: &ControllerConfig,
    phase: Phase,
    robot: Pose,
    reference: &ReferenceState,
) -> Velocity {
    let u = match phase {
        Phase::Approaching => {
            let e = error_coords(robot, reference.pose, cfg.arrival_tolerance_m);
            approach_control(&cfg.approach, e, cfg.arrival_tolerance_m)
        }
        Phase::Tracking => tracking_control(&cfg.tracking, robot, reference),
    };
    cfg.limit(u)
}

/// What the controller decides at one update.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlDecision {
    /// The velocity command `u_k`.
    pub u: Velocity,
    /// The phase whose law produced it.
    pub phase: Phase,
    /// The context the scheduler predicts in.
    pub context: PhaseContext,
    /// True when the approach law told the robot to stop (arrival).
    pub stopped: bool,
    /// V at the update.
    pub lyapunov: f64,
    /// V̇ at the update, along the motion under `u_k`.
    pub lyapunov_rate: f64,
    /// The run time of the switch to tracking, once it happened (supervised mode only).
    pub switch_time: Option<Nanos>,
}

/// The controller's state across updates: which phase it is in and when it switched.
#[derive(Clone, Debug)]
pub struct Supervisor {
    cfg: ControllerConfig,
    phase: Phase,
    switch_time: Option<Nanos>,
}

impl Supervisor {
    /// A supervisor at the start of a run.
    pub fn new(cfg: ControllerConfig) -> Self {
        let phase = match cfg.mode {
            Mode::Approach | Mode::Supervised => Phase::Approaching,
            Mode::Track => Phase::Tracking,
        };
        Self {
            cfg,
            phase,
            switch_time: None,
        }
    }

    /// A supervisor resuming mid-run in `phase`, switched at `switch_time` (a restarted
    /// controller continuing from the state its last output reported).
    pub fn resume(cfg: ControllerConfig, phase: Phase, switch_time: Option<Nanos>) -> Self {
        Self {
            cfg,
            phase,
            switch_time,
        }
    }

    /// The run time of the switch to tracking, once it happened.
    pub fn switch_time(&self) -> Option<Nanos> {
        self.switch_time
    }

    /// The active phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The context of the active phase.
    pub fn context(&self) -> PhaseContext {
        PhaseContext {
            phase: self.phase,
            reference_epoch: self.switch_time.unwrap_or(0),
        }
    }

    /// The update at run time `t` with the measured pose: switch if due, then apply the law.
    pub fn decide(&mut self, t: Nanos, measured: Pose, plan: &Plan) -> ControlDecision {
        if self.cfg.mode == Mode::Supervised && self.phase == Phase::Approaching {
            let start = plan.start();
            let d = crate::kinematics::distance(start, measured);
            // One switch per run: once tracking, the supervisor never goes back.
            if d <= self.cfg.switch_distance_m {
                self.phase = Phase::Tracking;
                self.switch_time = Some(t);
            }
        }
        let context = self.context();
        let reference = context.reference(plan, t);
        let (u, lyapunov, lyapunov_rate) = match self.phase {
            // The error coordinates once for the law, V and V̇ (an atan2 and a sin_cos).
            Phase::Approaching => {
                let e = error_coords(measured, reference.pose, self.cfg.arrival_tolerance_m);
                let u = self.cfg.limit(approach_control(
                    &self.cfg.approach,
                    e,
                    self.cfg.arrival_tolerance_m,
                ));
                (
                    u,
                    approach_lyapunov(&self.cfg.approach, e),
                    approach_lyapunov_rate(&self.cfg.approach, e, u),
                )
            }
            Phase::Tracking => {
                let u = self
                    .cfg
                    .limit(tracking_control(&self.cfg.tracking, measured, &reference));
                let (v, rate) = tracking_lyapunov_and_rate(&self.cfg.tracking, measured, &reference, u);
                (u, v, rate)
            }
        };
        ControlDecision {
            u,
            phase: self.phase,
            context,
            stopped: self.phase == Phase::Approaching && u == Velocity::ZERO,
            lyapunov,
            lyapunov_rate,
            switch_time: self.switch_time,
        }
    }
}
