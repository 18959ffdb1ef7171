//! `sinew-fuzz [--family config|window|stream|all] [--inputs N] [--seed S]
//! [--rounds R]`: a fuzzing campaign; prints the counts of every round and
//! the total, exits 1 on the first defect (with the shrunk input).

use sinew_fuzz::{run, Family, Tally};
use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let families: Vec<Family> = match get("--family").as_deref() {
        None | Some("all") => Family::ALL.to_vec(),
        Some(name) => match Family::ALL.iter().find(|f| f.name() == name) {
            Some(f) => vec![*f],
            None => {
                eprintln!("error: --family must be config, window, stream or all, got {name:?}");
                return ExitCode::from(2);
            }
        },
    };
    let parse = |name: &str, default: u64| -> Result<u64, String> {
        get(name).map_or(Ok(default), |v| {
            v.parse()
                .map_err(|_| format!("{name}: {v:?} is not a count"))
        })
    };
    let (inputs, seed, rounds) = match (
        parse("--inputs", 10_000),
        parse("--seed", 1),
        parse("--rounds", 1),
    ) {
        (Ok(i), Ok(s), Ok(r)) if i <= u32::MAX as u64 => (i as u32, s, r),
        (Err(e), _, _) | (_, Err(e), _) | (_, _, Err(e)) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
        _ => {
            eprintln!("error: --inputs must be at most {}", u32::MAX);
            return ExitCode::from(2);
        }
    };
    let start = Instant::now();
    let mut total = Tally::default();
    for round in 0..rounds {
        for f in &families {
            let t0 = Instant::now();
            match run(*f, inputs, seed.wrapping_add(round)) {
                Ok(t) => {
                    println!(
                        "round {round} {:<7} inputs {} accepted {} planned/simulated {} lines {} in {:.1} s",
                        f.name(),
                        t.inputs,
                        t.accepted,
                        t.exercised,
                        t.lines,
                        t0.elapsed().as_secs_f64()
                    );
                    total.inputs += t.inputs;
                    total.accepted += t.accepted;
                    total.exercised += t.exercised;
                    total.lines += t.lines;
                }
                Err(e) => {
                    println!(
                        "DEFECT (round {round}, seed {}): {e}",
                        seed.wrapping_add(round)
                    );
                    println!("total before the defect: {total:?}");
                    return ExitCode::from(1);
                }
            }
        }
    }
    println!(
        "total: {} inputs ({} accepted, {} planned/simulated, {} stream lines), 0 panics, 0 non-finite results, {:.0} s",
        total.inputs,
        total.accepted,
        total.exercised,
        total.lines,
        start.elapsed().as_secs_f64()
    );
    ExitCode::SUCCESS
}
