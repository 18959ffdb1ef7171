//! The safety supervisor between the planner and the motors: whatever the
//! planner returns, the command it passes on stays inside the curvature,
//! tendon-travel, rate and motor-position limits; a failed or late plan is
//! replaced by the last feasible plan's next node; a stale target holds and
//! then eases to rest; the start is a slow move and the stop eases to rest.

use crate::config::{HardwareConfig, SafetyConfig};
use sinew_core::KinematicModel;
use sinew_io::locate::ConfigError;

impl HardwareConfig {
    /// The rest pose (`[hardware.safety] rest`, or straight) against the
    /// robot's curvature and tendon-travel limits and the motors' position
    /// limits: the supervisor eases to it when the hand is lost and when
    /// the run stops, so one it cannot reach would leave the robot bent at
    /// a limit until the stop times out. The error names the file, line
    /// and key.
    pub fn check_rest<M: sinew_core::KinematicModel>(&self, model: M) -> Result<(), ConfigError> {
        let n = model.dof();
        let rest = self.safety.rest.clone().unwrap_or_else(|| vec![0.0; n]);
        let mut sup = Supervisor::new(model, self, 1.0, &rest);
        if sup.admissible(&rest) {
            return Ok(());
        }
        let (file, line, column) = self
            .safety
            .rest_location
            .clone()
            .unwrap_or_else(|| (std::path::PathBuf::from("[hardware.safety]"), 1, 1));
        Err(ConfigError::Invalid {
            file,
            line,
            column,
            key: "hardware.safety.rest".into(),
            reason: format!(
                "{rest:?} is outside the robot's limits (a curvature, a tendon's travel or a motor's position limit): the robot could not ease to it"
            ),
        })
    }
}

/// What the supervisor is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Slow move from the measured pose to the plan (at `slow_rate`).
    Start,
    /// Following the plan (at most `max_rate`).
    Follow,
    /// Target stale: holding the pose it had when it went stale.
    Hold,
    /// Target stale for long: easing to the rest pose (at `slow_rate`).
    Rest,
    /// Stopping: easing to the rest pose (at `slow_rate`), then torque off.
    Stop,
}

impl Mode {
    /// Name in the status line and the log.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Start => "start",
            Mode::Follow => "follow",
            Mode::Hold => "hold",
            Mode::Rest => "rest",
            Mode::Stop => "stop",
        }
    }
}

/// What the planner produced this step.
#[derive(Debug, Clone, Copy)]
pub struct PlanOutcome<'a> {
    /// The plan is usable (converged, relaxed or iteration/time-capped
    /// within the deadline). `false`: a failure or a deadline overrun.
    pub usable: bool,
    /// The plan's nodes `0 … T`, `n` values each [rad].
    pub trajectory: &'a [f64],
}

/// Counters of what the supervisor changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SafetyCounts {
    /// Steps commanded from the last feasible plan (planner failed or late).
    pub fallbacks: usize,
    /// Steps whose command the rate limit shortened.
    pub rate_limited: usize,
    /// Steps whose command a position limit (curvature, travel, motor) shortened.
    pub limit_clamped: usize,
    /// Steps with a non-finite planner command (replaced).
    pub non_finite: usize,
    /// Plans reported usable that were not kept as the fallback plan: a
    /// node outside a curvature, travel or motor limit, two nodes further
    /// apart than the robot's rate limits allow, or a non-finite value
    /// (their command still passes through the limits below).
    pub infeasible_plans: usize,
    /// Steps moved towards the admissible set from a command outside it
    /// (a robot started bent past its limits), at the slow rate.
    pub outside_limits: usize,
}

/// Tolerance of the fallback plan's feasibility test (curvature [1/m],
/// tendon displacement [m], rate [rad/s]): the planner meets its limits to
/// 1e-9; 1e-7 leaves room for its rounding and none for a real violation.
const PLAN_TOL: f64 = 1e-7;

/// The supervisor. All buffers are allocated at construction.
pub struct Supervisor<M: KinematicModel> {
    model: M,
    safety: SafetyConfig,
    /// Per actuator: allowed tendon displacement range [m] (travel ∩ motor limits).
    disp_range: Vec<(f64, f64)>,
    rest: Vec<f64>,
    /// Per component: the full rate limit [rad/s] (config ∩ robot).
    rate: Vec<f64>,
    /// Per component: the robot's own rate limit [rad/s] (a plan's nodes
    /// must keep it to be kept as the fallback plan).
    model_rate: Vec<f64>,
    dt: f64,
    /// Wall-clock time [s] since the previous command went out, for the
    /// next step's rate limit (`dt` unless told otherwise; see
    /// [`Supervisor::set_command_interval`]).
    period: f64,
    mode: Mode,
    /// Time spent in the present start move [s].
    starting: f64,
    prev: Vec<f64>,
    hold: Vec<f64>,
    goal: Vec<f64>,
    cand: Vec<f64>,
    scratch: Vec<f64>,
    disp: Vec<f64>,
    last_plan: Vec<f64>,
    last_plan_nodes: usize,
    next_node: usize,
    /// Counters.
    pub counts: SafetyCounts,
}

impl<M: KinematicModel> Supervisor<M> {
    /// A supervisor for `model` at period `dt` [s], starting from the
    /// measured configuration `q0` [rad].
    pub fn new(model: M, hw: &HardwareConfig, dt: f64, q0: &[f64]) -> Self {
        let n = model.dof();
        let na = model.actuator_count();
        let mut lim = vec![(0.0, 0.0); na];
        model.actuator_limits(&mut lim);
        let disp_range = lim
            .iter()
            .zip(&hw.motors)
            .map(|((lo, hi), m)| {
                let (a, b) = m.displacement_range();
                (lo.max(a), hi.min(b))
            })
            .collect();
        let rest = hw.safety.rest.clone().unwrap_or_else(|| vec![0.0; n]);
        let mut rate = vec![0.0; n];
        model.rate_limits(&mut rate);
        let model_rate = rate.clone();
        for r in rate.iter_mut() {
            *r = if r.is_finite() && *r > 0.0 {
                r.min(hw.safety.max_rate)
            } else {
                hw.safety.max_rate
            };
        }
        Supervisor {
            rate,
            model_rate,
            starting: 0.0,
            model,
            safety: hw.safety.clone(),
            disp_range,
            rest,
            dt,
            period: dt,
            mode: Mode::Start,
            prev: q0.to_vec(),
            hold: q0.to_vec(),
            goal: vec![0.0; n],
            cand: vec![0.0; n],
            scratch: vec![0.0; n],
            disp: vec![0.0; na],
            last_plan: Vec::new(),
            last_plan_nodes: 0,
            next_node: 0,
            counts: SafetyCounts::default(),
        }
    }

    /// The wall-clock time [s] since the previous command went out, for
    /// the next step only: its rate limit allows `rate·min(elapsed, dt)`.
    /// A step that started late and the next one on time send two commands
    /// less than a period apart; limited per period, the goal would move at
    /// up to twice the rate in wall-clock time.
    pub fn set_command_interval(&mut self, elapsed: f64) {
        self.period = if elapsed.is_finite() {
            elapsed.clamp(0.0, self.dt)
        } else {
            self.dt
        };
    }

    /// Per component: the rate limit commands keep while following
    /// [rad/s] (`max_rate` and the robot's `max_bending_rate`, the smaller).
    pub fn rate_limits(&self) -> &[f64] {
        &self.rate
    }

    /// The mode now.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The last command passed on [rad].
    pub fn last_command(&self) -> &[f64] {
        &self.prev
    }

    /// The rest configuration [rad].
    pub fn rest(&self) -> &[f64] {
        &self.rest
    }

    /// Whether `q` meets the curvature limits and every tendon stays inside
    /// its travel and its motor's position limits.
    pub fn admissible(&mut self, q: &[f64]) -> bool {
        self.within_limits(q, 1e-12)
    }

    /// [`admissible`](Self::admissible) to `tol` (1/m for curvature, m for
    /// tendon displacements).
    fn within_limits(&mut self, q: &[f64], tol: f64) -> bool {
        if q.iter().any(|x| !x.is_finite()) {
            return false;
        }
        for s in 0..self.model.segment_count() {
            match self.model.curvature(q, s) {
                Ok(k) if k <= self.model.curvature_limit(s) + tol => {}
                _ => return false,
            }
        }
        if self
            .model
            .actuator_displacements(q, &mut self.disp)
            .is_err()
        {
            return false;
        }
        self.disp
            .iter()
            .zip(&self.disp_range)
            .all(|(d, (lo, hi))| *d >= *lo - tol && *d <= *hi + tol)
    }

    /// Whether a plan's nodes `0 … T` (`n` values each) may serve as the
    /// fallback plan: every value finite, nodes 1 … T inside the limits and
    /// consecutive nodes within the robot's rate limits (to [`PLAN_TOL`]).
    /// The planner's status alone does not say so: an iteration- or
    /// time-capped plan may still violate a limit.
    fn plan_feasible(&mut self, traj: &[f64]) -> bool {
        let n = self.prev.len();
        if traj.len() < 2 * n
            || !traj.len().is_multiple_of(n)
            || traj.iter().any(|x| !x.is_finite())
        {
            return false;
        }
        let dt = self.dt;
        let rates_ok = traj
            .chunks_exact(n)
            .zip(traj.chunks_exact(n).skip(1))
            .all(|(a, b)| {
                a.iter().zip(b).zip(&self.model_rate).all(|((x, y), r)| {
                    !(r.is_finite() && *r > 0.0) || (y - x).abs() <= r * dt + PLAN_TOL * dt
                })
            });
        if !rates_ok {
            return false;
        }
        let mut q = std::mem::take(&mut self.scratch);
        let ok = traj.chunks_exact(n).skip(1).all(|node| {
            q.copy_from_slice(node);
            self.within_limits(&q, PLAN_TOL)
        });
        self.scratch = q;
        ok
    }

    /// Begin the stop: from now on every step eases to rest.
    pub fn stop(&mut self) {
        self.mode = Mode::Stop;
    }

    /// Whether the last command is the rest pose (within 1e-6 rad).
    pub fn at_rest(&self) -> bool {
        self.prev
            .iter()
            .zip(&self.rest)
            .all(|(a, b)| (a - b).abs() <= 1e-6)
    }

    /// The next command [rad], written into `u` (which holds the planner's
    /// command on entry). `target_age` [s]: time since the last accepted
    /// frame (`None`: none yet).
    pub fn step(&mut self, plan: PlanOutcome<'_>, target_age: Option<f64>, u: &mut [f64]) {
        let n = self.prev.len();
        // 1. The planner's command, or the last feasible plan's next node.
        let finite = u.iter().all(|x| x.is_finite());
        if !finite {
            self.counts.non_finite += 1;
        }
        let feasible = plan.usable && self.plan_feasible(plan.trajectory);
        if plan.usable && !feasible {
            self.counts.infeasible_plans += 1;
        }
        if feasible && finite {
            self.last_plan.clear();
            self.last_plan.extend_from_slice(plan.trajectory);
            self.last_plan_nodes = plan.trajectory.len() / n;
            self.next_node = 2;
            self.goal.copy_from_slice(u);
        } else if plan.usable && finite {
            // A plan on time that breaks a limit: its command goes on
            // through the limits below, but it is not kept as the fallback
            // (the kept one's timeline moves on with the steps).
            self.goal.copy_from_slice(u);
            if self.next_node > 0 {
                self.next_node += 1;
            }
        } else {
            self.counts.fallbacks += 1;
            if self.next_node > 0 && self.next_node < self.last_plan_nodes {
                let s = self.next_node * n;
                self.goal.copy_from_slice(&self.last_plan[s..s + n]);
                self.next_node += 1;
            } else if self.last_plan_nodes > 0 {
                // Past the plan's end: its last node.
                let s = (self.last_plan_nodes - 1) * n;
                self.goal.copy_from_slice(&self.last_plan[s..s + n]);
            } else {
                self.goal.copy_from_slice(&self.prev);
            }
        }
        // 2. Stale target: hold, then rest.
        let age = target_age.unwrap_or(f64::INFINITY);
        match self.mode {
            Mode::Stop => self.goal.copy_from_slice(&self.rest),
            _ if age > self.safety.rest_after => {
                self.mode = Mode::Rest;
                self.goal.copy_from_slice(&self.rest);
            }
            _ if age > self.safety.hold_after => {
                if self.mode != Mode::Hold && self.mode != Mode::Rest {
                    self.hold.copy_from_slice(&self.prev);
                }
                if self.mode == Mode::Rest {
                    // Stay where the rest move got to.
                    self.hold.copy_from_slice(&self.prev);
                }
                self.mode = Mode::Hold;
                self.goal.copy_from_slice(&self.hold);
            }
            Mode::Hold | Mode::Rest => {
                // The target is back: a slow move to the plan.
                self.mode = Mode::Start;
                self.starting = 0.0;
            }
            _ => {}
        }
        // 3. Rate limit (direction kept): slow while starting, resting,
        // stopping; the robot's and the configured limit otherwise.
        let slow = !matches!(self.mode, Mode::Follow | Mode::Hold);
        let scale = self.rate_scale(&self.goal, slow);
        if scale < 1.0 {
            self.counts.rate_limited += 1;
        }
        if self.mode == Mode::Start {
            // Caught up with where the plan goes (its last node), or slow for long enough.
            self.starting += self.dt;
            let dest = if plan.usable && plan.trajectory.len() >= n {
                &plan.trajectory[plan.trajectory.len() - n..]
            } else {
                &self.goal[..]
            };
            let caught = dest
                .iter()
                .zip(&self.prev)
                .all(|(a, b)| (a - b).abs() <= self.safety.slow_rate * self.dt);
            if caught || self.starting >= self.safety.start_time {
                self.mode = Mode::Follow;
                self.starting = 0.0;
            }
        }
        for i in 0..n {
            self.cand[i] = self.prev[i] + scale * (self.goal[i] - self.prev[i]);
        }
        if self.cand.iter().any(|x| !x.is_finite()) {
            // (Every goal source is finite: the plan, the rest pose, the
            // previous command. Should one not be, the command stays.)
            self.counts.non_finite += 1;
            self.cand.copy_from_slice(&self.prev);
        }
        // 4. Position limits: the admissible set is convex (curvature balls,
        // linear tendon maps), so from an admissible previous command the
        // largest admissible fraction of the step is found by bisection.
        let cand = std::mem::take(&mut self.cand);
        let ok = self.admissible(&cand);
        self.cand = cand;
        if !ok {
            self.counts.limit_clamped += 1;
            let prev = std::mem::take(&mut self.prev);
            let prev_ok = self.admissible(&prev);
            self.prev = prev;
            if prev_ok {
                let (mut lo, mut hi) = (0.0, 1.0);
                for _ in 0..30 {
                    let mid = 0.5 * (lo + hi);
                    for i in 0..n {
                        self.goal[i] = self.prev[i] + mid * (self.cand[i] - self.prev[i]);
                    }
                    let g = std::mem::take(&mut self.goal);
                    let good = self.admissible(&g);
                    self.goal = g;
                    if good {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                for i in 0..n {
                    self.cand[i] = self.prev[i] + lo * (self.cand[i] - self.prev[i]);
                }
            } else {
                // The previous command is outside the limits (the robot
                // started bent past them, or was moved there by hand): move
                // towards the admissible set at the slow rate, never by a
                // jump (a projection of the command would be one).
                self.counts.outside_limits += 1;
                self.towards_admissible();
            }
        }
        self.prev.copy_from_slice(&self.cand);
        u.copy_from_slice(&self.cand);
        self.period = self.dt;
    }

    /// The largest fraction (≤ 1) of the step from `prev` to `to` that keeps
    /// every component within its rate over this step's period (`slow`:
    /// at most `slow_rate`).
    fn rate_scale(&self, to: &[f64], slow: bool) -> f64 {
        let mut scale: f64 = 1.0;
        for ((t, p), rate) in to.iter().zip(&self.prev).zip(&self.rate) {
            let r = if slow {
                self.safety.slow_rate.min(*rate)
            } else {
                *rate
            };
            let d = (t - p).abs();
            if d > r * self.period {
                scale = scale.min(r * self.period / d);
            }
        }
        scale
    }

    /// `cand` ← one step at `slow_rate` from `prev` (outside the limits)
    /// towards the admissible set: towards `prev` projected onto the
    /// curvature limits, or, where that point still breaks a travel or
    /// motor limit, towards the first admissible point on the way from it
    /// to the rest pose (which the configuration check keeps admissible).
    fn towards_admissible(&mut self) {
        let mut target = std::mem::take(&mut self.scratch);
        target.copy_from_slice(&self.prev);
        self.model.project_to_curvature_limits(&mut target);
        if !self.admissible(&target) {
            let mut point = std::mem::take(&mut self.goal);
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                for ((p, t), r) in point.iter_mut().zip(&target).zip(&self.rest) {
                    *p = t + mid * (r - t);
                }
                if self.admissible(&point) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            for (t, r) in target.iter_mut().zip(&self.rest) {
                *t += hi * (r - *t);
            }
            self.goal = point;
        }
        let scale = self.rate_scale(&target, true);
        for ((c, p), t) in self.cand.iter_mut().zip(&self.prev).zip(&target) {
            *c = p + scale * (t - p);
        }
        if self.cand.iter().any(|x| !x.is_finite()) {
            self.cand.copy_from_slice(&self.prev);
        }
        self.scratch = target;
    }

    /// One step of the stop (ease to rest at `slow_rate`) into `u`.
    pub fn stop_step(&mut self, u: &mut [f64]) {
        self.mode = Mode::Stop;
        u.copy_from_slice(&self.prev);
        let counts = self.counts;
        self.step(
            PlanOutcome {
                usable: false,
                trajectory: &[],
            },
            Some(0.0),
            u,
        );
        // Not a planner fallback: the stop ignores the planner.
        self.counts.fallbacks = counts.fallbacks;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{MotorConfig, OperatingMode};
    use proptest::prelude::*;
    use sinew_models::TendonPccRobot;

    fn hw(n: usize) -> HardwareConfig {
        HardwareConfig {
            device: "sim".into(),
            baud: 1_000_000,
            operating_mode: OperatingMode::ExtendedPosition,
            profile_velocity: 0.0,
            profile_acceleration: 0.0,
            motors: (0..n)
                .map(|i| MotorConfig {
                    id: i as u8 + 1,
                    spool_radius: 0.01,
                    sign: 1.0,
                    zero_offset: 0.0,
                    min_position: -10.0,
                    max_position: 10.0,
                    span: 0..0,
                    id_span: 0..0,
                    zero_offset_span: None,
                })
                .collect(),
            safety: SafetyConfig::default(),
        }
    }

    proptest! {
        /// Whatever the planner returns (huge, NaN, failed, a feasible plan
        /// with a far-off command, an infeasible one), and however close
        /// the commands follow each other, the command moves at most
        /// max_rate·min(interval, dt) per component and stays admissible.
        #[test]
        fn commands_stay_limited(
            cmds in proptest::collection::vec(proptest::collection::vec(-50.0f64..50.0, 6), 1..30),
            usable in proptest::collection::vec(any::<bool>(), 30),
            feasible_plan in proptest::collection::vec(any::<bool>(), 30),
            interval in proptest::collection::vec(0.0f64..0.05, 30),
            nan_at in 0usize..40,
        ) {
            let robot = TendonPccRobot::paper();
            let n = robot.dof();
            let h = hw(robot.actuator_count());
            let dt = 1.0 / 30.0;
            let mut sup = Supervisor::new(robot, &h, dt, &vec![0.0; n]);
            let mut prev = vec![0.0; n];
            for (k, c) in cmds.iter().enumerate() {
                let mut u = c[..n].to_vec();
                if k == nan_at { u[0] = f64::NAN; }
                // A plan that stays (feasible; its command, lead-compensated,
                // may still ask for anything) or one that jumps to the command.
                let traj: Vec<f64> = if feasible_plan[k] {
                    prev.iter().chain(prev.iter()).cloned().collect()
                } else {
                    prev.iter().chain(c[..n].iter()).cloned().collect()
                };
                sup.set_command_interval(interval[k]);
                sup.step(PlanOutcome { usable: usable[k], trajectory: &traj }, Some(0.0), &mut u);
                let allowed = h.safety.max_rate * interval[k].min(dt) + 1e-12;
                for (a, b) in u.iter().zip(&prev) {
                    prop_assert!((a - b).abs() <= allowed);
                }
                prop_assert!(sup.admissible(&u.clone()));
                prev = u;
            }
        }
    }

    /// Two commands a quarter period apart: the second moves at most a
    /// quarter of the per-period step; the one after that the full step.
    #[test]
    fn the_rate_limit_follows_the_wall_clock_between_commands() {
        let robot = TendonPccRobot::paper();
        let n = robot.dof();
        let h = hw(robot.actuator_count());
        let dt = 1.0 / 30.0;
        let mut sup = Supervisor::new(robot, &h, dt, &vec![0.0; n]);
        let far: Vec<f64> = (0..n).map(|i| if i == 0 { 1.0 } else { 0.0 }).collect();
        // (Past the slow start.)
        for _ in 0..200 {
            let here = sup.last_command().to_vec();
            let traj: Vec<f64> = here.iter().chain(&here).copied().collect();
            let mut u = far.clone();
            sup.step(
                PlanOutcome {
                    usable: true,
                    trajectory: &traj,
                },
                Some(0.0),
                &mut u,
            );
        }
        assert_eq!(sup.mode(), Mode::Follow);
        let mut prev = sup.last_command().to_vec();
        let mut target = vec![0.0; n];
        target[0] = -1.0;
        let full = sup.rate[0] * dt;
        // (`None`: not set for this step, so the period is dt again.)
        for (elapsed, want) in [
            (Some(dt / 4.0), full / 4.0),
            (None, full),
            (Some(dt), full),
            (Some(2.0 * dt), full),
            (Some(f64::NAN), full),
        ] {
            if let Some(e) = elapsed {
                sup.set_command_interval(e);
            }
            let mut u = target.clone();
            // (A feasible plan that stays; the command, lead-compensated,
            // asks for more.)
            let traj: Vec<f64> = prev.iter().chain(&prev).copied().collect();
            sup.step(
                PlanOutcome {
                    usable: true,
                    trajectory: &traj,
                },
                Some(0.0),
                &mut u,
            );
            let step = (u[0] - prev[0]).abs();
            assert!((step - want).abs() < 1e-12, "{elapsed:?}: {step} vs {want}");
            prev = u;
        }
    }

    #[test]
    fn failed_plan_uses_last_feasible_next_node() {
        let robot = TendonPccRobot::paper();
        let n = robot.dof();
        let h = hw(robot.actuator_count());
        let mut sup = Supervisor::new(robot, &h, 1.0 / 30.0, &vec![0.0; n]);
        // A feasible plan whose nodes step by 0.001 rad on q[0].
        let traj: Vec<f64> = (0..5)
            .flat_map(|i| {
                let mut q = vec![0.0; n];
                q[0] = 0.001 * i as f64;
                q
            })
            .collect();
        let mut u = traj[n..2 * n].to_vec();
        sup.step(
            PlanOutcome {
                usable: true,
                trajectory: &traj,
            },
            Some(0.0),
            &mut u,
        );
        assert!((u[0] - 0.001).abs() < 1e-12);
        // The planner fails and returns garbage: node 2, then node 3.
        for want in [0.002, 0.003] {
            let mut u = vec![5.0; n];
            sup.step(
                PlanOutcome {
                    usable: false,
                    trajectory: &[],
                },
                Some(0.0),
                &mut u,
            );
            assert!((u[0] - want).abs() < 1e-12, "{} vs {want}", u[0]);
            assert!(u[1..].iter().all(|x| x.abs() < 1e-12));
        }
        assert_eq!(sup.counts.fallbacks, 2);
    }

    #[test]
    fn stale_target_holds_then_rests() {
        let robot = TendonPccRobot::paper();
        let n = robot.dof();
        let mut h = hw(robot.actuator_count());
        h.safety.rest = Some(vec![0.0; n]);
        let dt = 1.0 / 30.0;
        let mut q0 = vec![0.0; n];
        q0[0] = 0.2;
        let mut sup = Supervisor::new(robot, &h, dt, &q0);
        let mut u = q0.clone();
        u[0] = 0.25;
        let traj: Vec<f64> = q0.iter().chain(u.clone().iter()).cloned().collect();
        // Hold: the pose stays, whatever the plan says.
        sup.step(
            PlanOutcome {
                usable: true,
                trajectory: &traj,
            },
            Some(1.0),
            &mut u,
        );
        assert_eq!(sup.mode(), Mode::Hold);
        assert!((u[0] - 0.2).abs() < 1e-12);
        // Rest: moves towards straight at slow_rate.
        let mut u = vec![0.3; n];
        sup.step(
            PlanOutcome {
                usable: true,
                trajectory: &traj,
            },
            Some(5.0),
            &mut u,
        );
        assert_eq!(sup.mode(), Mode::Rest);
        assert!((u[0] - (0.2 - h.safety.slow_rate * dt)).abs() < 1e-9);
    }
}
