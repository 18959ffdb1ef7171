//! The Dynamixel adapter against the virtual chain, over a real pty.

use sinew_hardware::driver::{BusFault, TendonDriver};
use sinew_hardware::dxl::DynamixelDriver;
use sinew_hardware::virtual_chain::{
    Fault, FaultKind, VirtualChain, VirtualMotorSpec, VIRTUAL_MODEL,
};
use sinew_hardware::HardwareConfig;
use std::path::Path;
use std::time::Duration;

const HW: &str = r#"
[hardware]
device = "sim"
[[hardware.motor]]
id = 1
spool_radius = 0.01
zero_offset = 3.0
min_position = 0.0
max_position = 6.0
[[hardware.motor]]
id = 2
spool_radius = 0.01
sign = -1
zero_offset = 3.0
min_position = 0.0
max_position = 6.0
"#;

fn setup(faults: Vec<Fault>) -> (VirtualChain, DynamixelDriver) {
    let hw = HardwareConfig::from_str(HW, Path::new("hw.toml"), 2, 2)
        .unwrap()
        .unwrap();
    let (chain, port) = VirtualChain::start(&VirtualMotorSpec::from_config(&hw), faults).unwrap();
    let drv = DynamixelDriver::new(port, &hw).unwrap();
    (chain, drv)
}

#[test]
fn ping_configure_move_and_read() {
    let (chain, mut drv) = setup(vec![]);
    let found = drv.ping();
    assert_eq!(found.len(), 2);
    for (id, r) in &found {
        let info = r.as_ref().unwrap();
        assert_eq!((info.id, info.model), (*id, VIRTUAL_MODEL));
    }
    drv.configure().unwrap();
    drv.set_torque(true).unwrap();
    let mut p = [0.0; 2];
    drv.read_positions(&mut p).unwrap();
    // Starts a little off the straight pose (−0.02, 0 rad).
    assert!(
        (p[0] - 2.98).abs() < 0.01 && (p[1] - 3.0).abs() < 0.01,
        "{p:?}"
    );
    for _ in 0..20 {
        drv.write_goals(&[3.5, 2.5]).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    drv.read_positions(&mut p).unwrap();
    assert!(
        (p[0] - 3.5).abs() < 0.01 && (p[1] - 2.5).abs() < 0.01,
        "{p:?}"
    );
    drv.set_torque(false).unwrap();
    let r = chain.report();
    assert!(r
        .iter()
        .all(|m| m.goal_writes == 20 && !m.torque && m.torque_was_on));
}

#[test]
fn silent_motor_is_a_timeout_naming_it() {
    let (_chain, mut drv) = setup(vec![Fault {
        kind: FaultKind::Silent,
        id: 2,
        at: 0.0,
    }]);
    let mut p = [0.0; 2];
    let e = drv.read_positions(&mut p).unwrap_err();
    assert_eq!(e.motor, Some(2));
    assert_eq!(e.fault, BusFault::Timeout);
    assert!(e.to_string().contains("motor 2"), "{e}");
}

#[test]
fn bad_crc_is_reported() {
    let (_chain, mut drv) = setup(vec![Fault {
        kind: FaultKind::BadCrc,
        id: 1,
        at: 0.0,
    }]);
    let mut p = [0.0; 2];
    let e = drv.read_positions(&mut p).unwrap_err();
    assert_eq!((e.motor, e.fault), (Some(1), BusFault::Checksum));
}

#[test]
fn hardware_error_bit_is_read_out() {
    let (_chain, mut drv) = setup(vec![Fault {
        kind: FaultKind::HardwareError,
        id: 2,
        at: 0.0,
    }]);
    let mut p = [0.0; 2];
    let e = drv.read_positions(&mut p).unwrap_err();
    assert_eq!(
        (e.motor, e.fault.clone()),
        (Some(2), BusFault::HardwareError(0x20))
    );
    assert!(e.to_string().contains("overload"), "{e}");
}

/// The paper's robot (12 tendons) on the virtual chain through the sink.
fn paper_sink(
    faults: Vec<Fault>,
) -> (
    VirtualChain,
    sinew_hardware::sink::HardwareSink<DynamixelDriver>,
    HardwareConfig,
) {
    use sinew_core::KinematicModel;
    let robot = sinew_models::Robot::from(sinew_models::TendonPccRobot::paper());
    let mut text = String::from(
        "[hardware]\n[hardware.safety]\nmax_following_error = 0.2\nfollowing_timeout = 0.3\n",
    );
    for id in 1..=12 {
        text += &format!(
            "[[hardware.motor]]\nid = {id}\nspool_radius = 0.01\nzero_offset = 3.0\nmin_position = -3.0\nmax_position = 9.0\n"
        );
    }
    let hw = HardwareConfig::from_str(
        &text,
        Path::new("hw.toml"),
        robot.dof(),
        robot.actuator_count(),
    )
    .unwrap()
    .unwrap();
    let (chain, port) = VirtualChain::start(&VirtualMotorSpec::from_config(&hw), faults).unwrap();
    let mut drv = DynamixelDriver::new(port, &hw).unwrap();
    drv.set_torque(true).unwrap();
    let sink = match sinew_hardware::sink::HardwareSink::new(drv, robot, &hw) {
        Ok(s) => s,
        Err((e, _)) => panic!("{e}"),
    };
    (chain, sink, hw)
}

#[test]
fn sink_measures_the_configuration_it_commands() {
    use sinew_io::ports::CommandSink;
    let (_chain, mut sink, _) = paper_sink(vec![]);
    let q = [0.3, -0.2, 0.1, 0.25, -0.15, 0.05];
    for _ in 0..15 {
        sink.apply(&q, 1.0 / 30.0);
        std::thread::sleep(Duration::from_millis(33));
    }
    assert!(sink.fault().is_none());
    // Tick quantization (1.5 mrad of shaft) and the lag's remainder only.
    for (a, b) in sink.state().iter().zip(&q) {
        assert!((a - b).abs() < 5e-3, "{:?} vs {q:?}", sink.state());
    }
}

#[test]
fn stuck_motor_is_reported_as_not_following() {
    use sinew_io::ports::CommandSink;
    let (_chain, mut sink, _) = paper_sink(vec![Fault {
        kind: FaultKind::Stuck,
        id: 5,
        at: 0.0,
    }]);
    // Bend segment 2 hard: its tendons (motors 5–8) must turn ≈ 0.5 rad.
    let q = [0.0, 0.0, 0.45, 0.0, 0.0, 0.0];
    let mut steps = 0;
    while sink.fault().is_none() && steps < 60 {
        sink.apply(&q, 1.0 / 30.0);
        std::thread::sleep(Duration::from_millis(10));
        steps += 1;
    }
    let e = sink.fault().expect("a stuck motor is a fault");
    assert_eq!(e.motor, Some(5));
    assert!(matches!(e.fault, BusFault::NotFollowing { .. }), "{e}");
    // Reported after following_timeout (0.3 s of commanded time), not at once.
    assert!(steps >= 9, "after {steps} steps");
}
