//! The paper's control laws, Lyapunov functions and held-input Lyapunov rates.
//!
//! Equations follow `shared/notes/paper-math.md`, which fixes two typos of the paper:
//! the factor λ in (24), and `v_ls = K_v2·d` in (26).

use crate::kinematics::{wrap_angle, Pose, Velocity};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// The state of a reference (virtual robot): its pose and its piecewise-constant velocities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceState {
    /// Reference pose `(x_r, y_r, θ_r)`.
    pub pose: Pose,
    /// Reference velocities `(v_r, w_r)`, constant on the current plan segment.
    pub velocity: Velocity,
}

/// A reference state with its heading's sine and cosine, which the prediction scans walk
/// along the plan's arcs instead of computing them at every look.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferencePoint {
    /// The reference state.
    pub state: ReferenceState,
    /// `sin θ_r`.
    pub sin_theta: f64,
    /// `cos θ_r`.
    pub cos_theta: f64,
}

impl ReferencePoint {
    /// The point of a reference state, computing its heading's sine and cosine.
    #[inline]
    pub fn of(state: ReferenceState) -> Self {
        let (sin_theta, cos_theta) = state.pose.theta.sin_cos();
        Self {
            state,
            sin_theta,
            cos_theta,
        }
    }
}

/// Polar error coordinates of the robot with respect to a reference (eqs. 2–3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorCoords {
    /// Distance to the reference point (m).
    pub d: f64,
    /// Bearing of the reference point seen from the robot, relative to its heading (rad).
    pub alpha: f64,
    /// Heading error `θ_r − θ_c` (rad).
    pub e_theta: f64,
    /// `sin α` (0 where α is set to 0).
    pub sin_alpha: f64,
    /// `cos α` (1 where α is set to 0).
    pub cos_alpha: f64,
}

/// Error coordinates of `robot` with respect to `reference` (eqs. 2–3), angles wrapped to
/// `[−π, π)`. α is set to 0 when `d ≤ alpha_zero_radius` (Remark 1): pass the arrival
/// tolerance for the approach law and `0.0` for the tracking law (where every α term is
/// multiplied by `d`, so only `d = 0` itself is singular).
#[inline]
pub fn error_coords(robot: Pose, reference: Pose, alpha_zero_radius: f64) -> ErrorCoords {
    let (sin_theta, cos_theta) = robot.theta.sin_cos();
    error_coords_with_heading(robot, sin_theta, cos_theta, reference, alpha_zero_radius)
}

/// [`error_coords`] with the robot's `sin θ_c, cos θ_c` already known (the prediction scans
/// walk arcs that provide them). The bearing is taken in the robot's frame, so `sin α` and
/// `cos α` come out of the same rotation as α, without a `sin_cos` of their own.
#[inline]
pub fn error_coords_with_heading(
    robot: Pose,
    sin_theta: f64,
    cos_theta: f64,
    reference: Pose,
    alpha_zero_radius: f64,
) -> ErrorCoords {
    let (d, along, across) = bearing(robot, sin_theta, cos_theta, reference);
    let e_theta = wrap_angle(reference.theta - robot.theta);
    if d <= alpha_zero_radius || d == 0.0 {
        return ErrorCoords {
            d,
            alpha: 0.0,
            e_theta,
            sin_alpha: 0.0,
            cos_alpha: 1.0,
        };
    }
    ErrorCoords {
        d,
        alpha: wrap_angle(across.atan2(along)),
        e_theta,
        sin_alpha: across / d,
        cos_alpha: along / d,
    }
}

/// The reference point seen from the robot: its distance `d` and its coordinates in the
/// robot's frame, `(d cos α, d sin α)` (before α is set to 0 near the reference).
#[inline]
pub fn bearing(robot: Pose, sin_theta: f64, cos_theta: f64, reference: Pose) -> (f64, f64, f64) {
    let ex = reference.x - robot.x;
    let ey = reference.y - robot.y;
    let d = (ex * ex + ey * ey).sqrt();
    (
        d,
        ex * cos_theta + ey * sin_theta,
        ey * cos_theta - ex * sin_theta,
    )
}

/// Gains of the approach law (Section 4.1).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApproachGains {
    /// Weight λ of the distance term of V (eq. 22).
    pub lambda: f64,
    /// Linear gain `K_v1` (eq. 20).
    pub k_v1: f64,
    /// Angular gain `K_w1` (eq. 21).
    pub k_w1: f64,
}

/// Gains of the tracking law (Section 4.2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackingGains {
    /// Linear gain `K_v2` (eq. 25).
    pub k_v2: f64,
    /// Angular gain `K_w2` (eq. 26).
    pub k_w2: f64,
}

/// The approach law (eqs. 20–21) towards a fixed target.
///
/// Inside the arrival tolerance (`d < arrival_tolerance`) the robot is told to stop.
#[inline]
pub fn approach_control(g: &ApproachGains, e: ErrorCoords, arrival_tolerance: f64) -> Velocity {
    if e.d < arrival_tolerance {
        return Velocity::ZERO;
    }
    let (sin_a, cos_a) = (e.sin_alpha, e.cos_alpha);
    Velocity {
        v: g.k_v1 * cos_a * e.d,
        w: g.k_w1 * e.alpha + g.k_v1 * cos_a * sin_a,
    }
}

/// The approach Lyapunov function `V = ½λd² + ½α²` (eq. 22).
#[inline]
pub fn approach_lyapunov(g: &ApproachGains, e: ErrorCoords) -> f64 {
    0.5 * g.lambda * e.d * e.d + 0.5 * e.alpha * e.alpha
}

/// `sin α / d`, which is 0 wherever α has been set to 0 (Remark 1), including `d = 0`.
#[inline]
fn sin_alpha_over_d(e: ErrorCoords) -> f64 {
    if e.alpha == 0.0 {
        0.0
    } else {
        e.sin_alpha / e.d
    }
}

/// The approach law's Lyapunov rate along the motion under a held input `u` (eq. 23 with λ):
/// `V̇ = −λ d v cos α + α (−w + v sin α / d)`.
#[inline]
pub fn approach_lyapunov_rate(g: &ApproachGains, e: ErrorCoords, u: Velocity) -> f64 {
    -g.lambda * e.d * u.v * e.cos_alpha + e.alpha * (-u.w + u.v * sin_alpha_over_d(e))
}

/// The approach law's closed-loop Lyapunov rate, eq. (24) with the factor λ:
/// `V̇ = −λ K_v1 d² cos²α − K_w1 α²`.
#[inline]
pub fn approach_closed_loop_rate(g: &ApproachGains, e: ErrorCoords) -> f64 {
    let c = e.cos_alpha;
    -g.lambda * g.k_v1 * e.d * e.d * c * c - g.k_w1 * e.alpha * e.alpha
}

/// The polar error dynamics of the approach problem (eq. 19): `(ḋ, α̇)` under `u`.
#[inline]
pub fn approach_error_rate(e: ErrorCoords, u: Velocity) -> [f64; 2] {
    [-u.v * e.cos_alpha, -u.w + u.v * sin_alpha_over_d(e)]
}

/// Quantities of the tracking law that depend on the geometry only (eqs. 27–28): the desired
/// velocity vector `u_d = v_r·(cos θ_r, sin θ_r) + K_v2·e` and its length v_md. Its heading
/// θ_md (eq. 27) never needs its `atan2`: V and V̇ only use `cos(θ_md − θ_c)` and
/// `sin(θ_md − θ_c)`, which are `u_d`'s components along and across the robot's heading over
/// `v_md` ([`TrackingLook`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackingGeometry {
    /// Position error vector `e = p_r − p_c`.
    pub e: Vector2<f64>,
    /// Desired velocity vector `u_d`.
    pub u_d: Vector2<f64>,
    /// Modified desired linear velocity v_md = |u_d| (eq. 28).
    pub v_md: f64,
}

impl TrackingGeometry {
    /// The geometry of `robot` tracking `reference` with gains `g`.
    #[inline]
    pub fn new(g: &TrackingGains, robot: Pose, reference: &ReferenceState) -> Self {
        Self::with_heading(g, robot, reference, reference.pose.theta.sin_cos())
    }

    /// [`TrackingGeometry::new`] with the reference heading's `(sin θ_r, cos θ_r)` known.
    #[inline]
    fn with_heading(
        g: &TrackingGains,
        robot: Pose,
        reference: &ReferenceState,
        (sr, cr): (f64, f64),
    ) -> Self {
        let e = Vector2::new(reference.pose.x - robot.x, reference.pose.y - robot.y);
        let u_d = Vector2::new(cr, sr) * reference.velocity.v + e * g.k_v2;
        Self {
            e,
            u_d,
            v_md: u_d.norm(),
        }
    }

    /// `θ̇_md = (u_d × u̇_d)/|u_d|²` when the robot moves with linear velocity `v`
    /// (`v̇_r = 0`: piecewise-constant reference).
    #[inline]
    pub fn theta_md_rate(&self, g: &TrackingGains, robot: Pose, reference: &ReferenceState, v: f64) -> f64 {
        self.theta_md_rate_with(
            g,
            robot.theta.sin_cos(),
            reference,
            reference.pose.theta.sin_cos(),
            v,
        )
    }

    /// [`TrackingGeometry::theta_md_rate`] with both headings' `(sin, cos)` known.
    #[inline]
    fn theta_md_rate_with(
        &self,
        g: &TrackingGains,
        (sc, cc): (f64, f64),
        reference: &ReferenceState,
        (sr, cr): (f64, f64),
        v: f64,
    ) -> f64 {
        if self.v_md == 0.0 {
            return 0.0;
        }
        let vr = reference.velocity.v;
        let wr = reference.velocity.w;
        let u_d_rate = Vector2::new(-sr, cr) * (vr * wr)
            + (Vector2::new(cr, sr) * vr - Vector2::new(cc, sc) * v) * g.k_v2;
        (self.u_d.x * u_d_rate.y - self.u_d.y * u_d_rate.x) / (self.v_md * self.v_md)
    }
}

/// The tracking law (eqs. 25–28, with `v_ls = K_v2·d`).
#[inline]
pub fn tracking_control(g: &TrackingGains, robot: Pose, reference: &ReferenceState) -> Velocity {
    let (sr, cr) = reference.pose.theta.sin_cos();
    let geo = TrackingGeometry::with_heading(g, robot, reference, (sr, cr));
    let (sc, cc) = robot.theta.sin_cos();
    let vr = reference.velocity.v;
    // Components of u_d along and across the robot's heading:
    // along = K_v2 d cos α + v_r cos e_θ (eq. 25), across = K_v2 d sin α + v_r sin e_θ.
    let heading = Vector2::new(cc, sc);
    let v = geo.u_d.dot(&heading);
    let d_sin_alpha = cc * geo.e.y - sc * geo.e.x;
    let across = g.k_v2 * d_sin_alpha + vr * (cc * sr - sc * cr);
    let w = geo.theta_md_rate_with(g, (sc, cc), reference, (sr, cr), v)
        + geo.v_md * (g.k_w2 * across + d_sin_alpha);
    Velocity { v, w }
}

/// The tracking law's V (eq. 29) and, on demand, its held-input rate, at one point: from the
/// robot's and the reference's headings' sines and cosines, with no `atan2` and no `sin_cos`
/// (the prediction scans walk both headings). `cos(θ_md − θ_c) = u_d·h_c / v_md` and
/// `sin(θ_md − θ_c) = (h_c × u_d) / v_md`, with `h_c = (cos θ_c, sin θ_c)`; where `u_d = 0`
/// (the robot on a stopped reference) θ_md is the robot's own heading, so the heading term of
/// V vanishes.
#[derive(Clone, Copy, Debug)]
pub struct TrackingLook {
    geo: TrackingGeometry,
    robot: (f64, f64),
    reference: (f64, f64),
    cos_heading_error: f64,
    sin_heading_error: f64,
}

impl TrackingLook {
    /// The look at `robot` (heading `(sin θ_c, cos θ_c)`) tracking `reference` (heading
    /// `(sin θ_r, cos θ_r)`).
    #[inline]
    pub fn new(
        g: &TrackingGains,
        robot: Pose,
        (sc, cc): (f64, f64),
        reference: &ReferenceState,
        (sr, cr): (f64, f64),
    ) -> Self {
        let geo = TrackingGeometry::with_heading(g, robot, reference, (sr, cr));
        let (cos_heading_error, sin_heading_error) = if geo.v_md == 0.0 {
            (1.0, 0.0)
        } else {
            (
                (geo.u_d.x * cc + geo.u_d.y * sc) / geo.v_md,
                (cc * geo.u_d.y - sc * geo.u_d.x) / geo.v_md,
            )
        };
        Self {
            geo,
            robot: (sc, cc),
            reference: (sr, cr),
            cos_heading_error,
            sin_heading_error,
        }
    }

    /// `V = ½d² + 1 − cos(θ_md − θ_c)` (eq. 29).
    #[inline]
    pub fn lyapunov(&self) -> f64 {
        0.5 * self.geo.e.norm_squared() + 1.0 - self.cos_heading_error
    }

    /// The geometry: the position error `e`, `u_d` and `v_md`.
    #[inline]
    pub fn geometry(&self) -> &TrackingGeometry {
        &self.geo
    }

    /// `|θ_md − θ_c|` wrapped to `[0, π]`.
    #[inline]
    pub fn heading_error_abs(&self) -> f64 {
        self.sin_heading_error.abs().atan2(self.cos_heading_error)
    }

    /// V's rate along the motion under a held input `u`:
    /// `V̇ = e·(v_r h_r − v h_c) + sin(θ_md − θ_c)·(θ̇_md(v) − w)`.
    #[inline]
    pub fn rate(&self, g: &TrackingGains, reference: &ReferenceState, u: Velocity) -> f64 {
        let (sc, cc) = self.robot;
        let (sr, cr) = self.reference;
        // d·ḋ = e · (v_r h_r − v h_c), written without α so that it holds at d = 0.
        let e_rate = Vector2::new(cr, sr) * reference.velocity.v - Vector2::new(cc, sc) * u.v;
        let theta_md_rate = self
            .geo
            .theta_md_rate_with(g, self.robot, reference, self.reference, u.v);
        self.geo.e.dot(&e_rate) + self.sin_heading_error * (theta_md_rate - u.w)
    }
}

/// The tracking Lyapunov function `V = ½d² + 1 − cos(θ_md − θ_c)` (eq. 29).
#[inline]
pub fn tracking_lyapunov(g: &TrackingGains, robot: Pose, reference: &ReferenceState) -> f64 {
    TrackingLook::new(
        g,
        robot,
        robot.theta.sin_cos(),
        reference,
        reference.pose.theta.sin_cos(),
    )
    .lyapunov()
}

/// V and its rate along the motion under a held input `u`, for the tracking law:
/// `V̇ = v_r d cos(α − e_θ) − v d cos α + sin(θ_md − θ_c)·(θ̇_md(v) − w)` ([`TrackingLook`]).
#[inline]
pub fn tracking_lyapunov_and_rate(
    g: &TrackingGains,
    robot: Pose,
    reference: &ReferenceState,
    u: Velocity,
) -> (f64, f64) {
    let look = TrackingLook::new(
        g,
        robot,
        robot.theta.sin_cos(),
        reference,
        reference.pose.theta.sin_cos(),
    );
    (look.lyapunov(), look.rate(g, reference, u))
}

/// The tracking law's closed-loop Lyapunov rate, eq. (30):
/// `V̇ = −K_v2 d² − K_w2 (K_v2 d sin α + v_r sin e_θ)²`.
#[inline]
pub fn tracking_closed_loop_rate(g: &TrackingGains, e: ErrorCoords, v_r: f64) -> f64 {
    let across = g.k_v2 * e.d * e.sin_alpha + v_r * e.e_theta.sin();
    -g.k_v2 * e.d * e.d - g.k_w2 * across * across
}

/// The polar error dynamics of the tracking problem (eq. 3): `(ḋ, α̇, ė_θ)` under `u`.
#[inline]
pub fn tracking_error_rate(e: ErrorCoords, u: Velocity, reference: Velocity) -> [f64; 3] {
    let s_over_d = sin_alpha_over_d(e);
    let (s_ae, c_ae) = (e.alpha - e.e_theta).sin_cos();
    let ref_term = if e.d == 0.0 { 0.0 } else { reference.v * s_ae / e.d };
    [
        -u.v * e.cos_alpha + reference.v * c_ae,
        -u.w + u.v * s_over_d - ref_term,
        reference.w - u.w,
    ]
}
