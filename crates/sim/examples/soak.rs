//! Soak test (issue 14): `soak CONFIG [STEPS] [--no-deadline-gate]` runs the configuration's
//! first scenario in closed loop (shortened to STEPS control steps when
//! given) and checks that
//! - no step violates a limit,
//! - memory is flat: resident memory at the end within 10 % of what it was
//!   after the first 10⁴ steps,
//! - no step's planning took more than 2× its deadline in CPU time of the
//!   loop's thread (wall clock where the platform has no thread CPU clock).
//!
//! Prints the figures; exits 1 when one does not hold (Linux: memory from
//! /proc/self/status). The deadline is gated on CPU time because wall-clock
//! time also counts the time the thread was not running: on a machine
//! shared beyond its cores (a CI VM whose host is busy) a preempted step
//! overruns its deadline however fast the planner is. Both figures are
//! printed, with the wall-clock misses whose CPU time was within the
//! deadline counted as preempted. `--no-deadline-gate` prints the deadline
//! figures without failing on them.

use sinew_io::config::Config;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

/// Resident memory of this process [KiB].
fn rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() -> ExitCode {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let gate_deadline = !args.iter().any(|a| a == "--no-deadline-gate");
    args.retain(|a| a != "--no-deadline-gate");
    let Some(path) = args.first() else {
        eprintln!("usage: soak CONFIG [STEPS]");
        return ExitCode::from(2);
    };
    let cfg = match Config::load(Path::new(path)) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let Some(sc) = cfg.scenarios.first() else {
        eprintln!("error: {path}: no [[scenario]]");
        return ExitCode::from(2);
    };
    let rate = cfg.simulation.control_rate;
    let full = sc.runs() * sc.steps_per_run(rate, 1.0);
    let steps: usize = match args.get(1).map(|s| s.parse::<usize>()) {
        None => full,
        Some(Ok(n)) if n >= 2 && n <= full => n,
        Some(_) => {
            eprintln!("error: STEPS must be a whole number in [2, {full}]");
            return ExitCode::from(2);
        }
    };
    let scale = steps as f64 / full as f64;
    let early_at = 10_000.min(steps);
    let mut early = None;
    let start = Instant::now();
    let mut last_report = Instant::now();
    let result = sinew_sim::run(
        &cfg,
        sc,
        &cfg.simulation.solver,
        1,
        scale,
        &mut |done, total| {
            if done == early_at {
                early = rss_kib();
            }
            if last_report.elapsed().as_secs() >= 60 {
                last_report = Instant::now();
                eprintln!(
                    "{done}/{total} steps, {:.0} s, RSS {} KiB",
                    start.elapsed().as_secs_f64(),
                    rss_kib().unwrap_or(0)
                );
            }
        },
    );
    let end = rss_kib();
    let r = match result {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let seconds = start.elapsed().as_secs_f64();
    let (early, end) = (early.unwrap_or(0), end.unwrap_or(0));
    let growth = end as f64 / early.max(1) as f64 - 1.0;
    let fmt3 = |v: Option<[f64; 3]>| {
        v.map_or("–".to_string(), |v| {
            format!("{:.3}/{:.3}/{:.3}", v[0], v[1], v[2])
        })
    };
    println!(
        "soak {path} ({}): {} steps in {seconds:.0} s",
        sc.name, r.steps
    );
    let cpu_ratio = r.worst_cpu_deadline_ratio;
    println!(
        "  violations {}, relaxed {}, deadline misses {} ({} of them preempted: CPU time within the deadline), worst plan time {:.2}× the {:.1} ms deadline (wall clock), {} in CPU time",
        r.violations,
        r.relaxed_steps,
        r.deadline_misses,
        r.preempted_misses,
        r.worst_deadline_ratio,
        cfg.simulation.deadline * 1e3,
        cpu_ratio.map_or("not measured".to_string(), |c| format!("{c:.2}×")),
    );
    println!(
        "  plan µs median/p99/max {:.0}/{:.0}/{:.0}; error cm mean/rms/max {} (vs true {})",
        r.plan_time_us[0],
        r.plan_time_us[1],
        r.plan_time_us[2],
        fmt3(r.error_cm),
        fmt3(r.true_error_cm)
    );
    println!(
        "  RSS after {early_at} steps {early} KiB, at the end {end} KiB ({:+.1} %)",
        growth * 100.0
    );
    let mut ok = true;
    if r.violations > 0 {
        println!("FAIL: {} steps violated a limit", r.violations);
        ok = false;
    }
    if growth > 0.10 {
        println!("FAIL: memory grew by {:.1} % (> 10 %)", growth * 100.0);
        ok = false;
    }
    // CPU time where it can be measured, wall clock otherwise.
    let (gated_ratio, clock) = match cpu_ratio {
        Some(c) => (c, "CPU time"),
        None => (r.worst_deadline_ratio, "wall clock"),
    };
    let deadline_holds = gated_ratio <= 2.0;
    if !deadline_holds {
        println!(
            "{}: a step took {gated_ratio:.2}× its deadline in {clock} (> 2×)",
            if gate_deadline { "FAIL" } else { "NOT GATED" },
        );
        ok &= !gate_deadline;
    }
    if early == 0 || end == 0 {
        println!("FAIL: resident memory could not be read");
        ok = false;
    }
    if ok {
        println!(
            "soak: {}",
            if deadline_holds {
                "all figures hold"
            } else {
                "violations and memory hold; the deadline figure does not (not gated)"
            }
        );
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
