//! `sinew hardware ping`, and opening the tendon hardware for `run` and
//! `calibrate`: `--hardware sim` (the virtual chain), `--hardware serial`
//! (the `[hardware]` device) or a device path.

use super::CliResult;
use sinew::hardware::driver::TendonDriver;
use sinew::hardware::dxl::DynamixelDriver;
use sinew::hardware::virtual_chain::{Fault, VirtualChain, VirtualMotorSpec};
use sinew::hardware::HardwareConfig;
use sinew::io::Config;
use std::path::{Path, PathBuf};

#[derive(clap::Subcommand)]
pub enum HardwareCommand {
    /// List the motors found on the bus (id, model, firmware) against the
    /// ones the [hardware] section expects.
    Ping {
        /// Configuration file (TOML) with a [hardware] section.
        config: PathBuf,
        /// `sim` (virtual chain), `serial` (the [hardware] device) or a device path.
        #[arg(long)]
        hardware: String,
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
    },
}

/// An open bus, with the virtual chain behind it for `sim`.
pub(crate) struct Opened {
    pub driver: DynamixelDriver,
    /// Kept alive while the driver runs (`sim` only).
    pub chain: Option<VirtualChain>,
}

/// The configuration and its `[hardware]` section.
pub(crate) fn load_hw(config: &Path) -> Result<(Config, HardwareConfig), String> {
    let cfg = super::load(config)?;
    let hw = HardwareConfig::load(config, cfg.robot.dof(), cfg.robot.actuator_count())
        .map_err(|e| e.to_string())?;
    Ok((cfg, hw))
}

use sinew::core::KinematicModel;

/// Open `target` for the motors of `hw`; `faults` only for `sim`.
pub(crate) fn open(
    target: &str,
    hw: &HardwareConfig,
    faults: Vec<Fault>,
) -> Result<Opened, String> {
    if target == "sim" {
        let (chain, port) = VirtualChain::start(&VirtualMotorSpec::from_config(hw), faults)
            .map_err(|e| format!("--hardware sim: cannot start the virtual chain: {e}"))?;
        let driver = DynamixelDriver::new(port, hw).map_err(|e| e.to_string())?;
        return Ok(Opened {
            driver,
            chain: Some(chain),
        });
    }
    if !faults.is_empty() {
        return Err(
            "--fault needs --hardware sim (faults are injected into the virtual chain)".into(),
        );
    }
    let device = if target == "serial" {
        hw.device.as_str()
    } else {
        target
    };
    let driver =
        DynamixelDriver::open(device, hw).map_err(|e| format!("--hardware {device}: {e}"))?;
    Ok(Opened {
        driver,
        chain: None,
    })
}

/// Ping every expected motor; an error naming the ones that did not answer.
pub(crate) fn check_motors(driver: &mut DynamixelDriver) -> Result<(), String> {
    let missing: Vec<String> = driver
        .ping()
        .into_iter()
        .filter_map(|(_, r)| r.err().map(|e| e.to_string()))
        .collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "expected motors did not answer a ping: {}",
            missing.join("; ")
        ))
    }
}

pub fn run(cmd: HardwareCommand) -> CliResult {
    let HardwareCommand::Ping {
        config,
        hardware,
        json,
    } = cmd;
    let (_, hw) = load_hw(&config)?;
    let mut opened = open(&hardware, &hw, Vec::new())?;
    let expected = opened.driver.ping();
    let found = opened.driver.scan().unwrap_or_default();
    let mut rows = Vec::new();
    for (id, r) in &expected {
        match r {
            Ok(i) => rows.push(serde_json::json!({"id": id, "expected": true, "found": true, "model": i.model, "firmware": i.firmware})),
            Err(e) => rows.push(serde_json::json!({"id": id, "expected": true, "found": false, "error": e.fault.to_string()})),
        }
    }
    for f in found.iter().filter(|f| !hw.ids().contains(&f.id)) {
        rows.push(serde_json::json!({"id": f.id, "expected": false, "found": true, "model": f.model, "firmware": f.firmware}));
    }
    let missing = expected.iter().filter(|(_, r)| r.is_err()).count();
    if json {
        outln!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({"motors": rows, "missing": missing}))
                .map_err(|e| e.to_string())?
        );
    } else {
        outln!(
            "{:>4} {:>9} {:>6} {:>8}  status",
            "id",
            "model",
            "fw",
            "expected"
        );
        for r in &rows {
            let s = |k: &str| r.get(k).map_or("–".to_string(), |v| v.to_string());
            let status = match (r["expected"].as_bool(), r["found"].as_bool()) {
                (Some(true), Some(true)) => "ok".to_string(),
                (Some(true), _) => format!("MISSING: {}", r["error"].as_str().unwrap_or("")),
                _ => "not in the [hardware] section".to_string(),
            };
            outln!(
                "{:>4} {:>9} {:>6} {:>8}  {status}",
                s("id"),
                s("model"),
                s("firmware"),
                if r["expected"].as_bool() == Some(true) {
                    "yes"
                } else {
                    "no"
                }
            );
        }
    }
    if missing > 0 {
        return Err(format!("{missing} expected motor(s) did not answer"));
    }
    Ok(())
}
